"""The adversarial loop on a system with unknown dynamics (paper §5.2, after Liu et al. 2023).

The MuJoCo systems roll policies out through a learned model ``x(t+1) = f̂(x(t), u(t))``
(:class:`stlgan.nn.dynamics.DynamicsModel`). Two plug-ins of the adversarial loop
(:class:`stlgan.train.adversarial.AdversarialLoop`) make the method: :class:`DynamicsRefits`, a
callback that fits the model on the demonstrations before the loop and, after every round of
``iterations_per_round`` iterations, runs the current policy in the *real* simulator, adds those
transitions to the model's data and refits it (warm start), so the model learns the states the
policy actually visits, not only the expert's; and :class:`SimulatorSelection`, the strategy
that chooses ``best/`` at the end. The model is the loop's own (its copy of the system carries
it); the loop's guarantees (atomic iterations, the lock, resume) hold unchanged: on resume the
refits of the complete rounds are replayed, deterministically from the seed, before the loop
continues.

Exploration data: the expert's demonstrations cover only the small actions and states the
expert uses, so a model fitted on them alone is free to be wrong elsewhere, and a policy trained
through it can exploit that (e.g. saturated torques the model wrongly predicts to help). The
first fit therefore also sees ``exploration_episodes`` real episodes under uniformly random
controls (the same kind of episodes as the loop's random negatives).

Selection in the simulator: the loop's own DTW score compares rollouts of the *learned* model
with the demonstrations, and a policy can look expert-like there while the model is wrong about
the states it reaches. At the end every iteration's policy is therefore run in the real simulator
from the first states of ``selection_episodes`` demonstrations, and ``best/`` becomes the
iteration whose real trajectories are closest to the demonstrations by DTW over the features,
each scaled by its spread in the demonstrations, ``−Σ_i DTW(y^{i,π}_real / σ, y^i / σ)``.
No reward is used to choose (the rewards are logged beside it).

The run folder gains ``dynamics.pt`` (the final model, an ``stlgan.dynamics`` bundle) and
``dynamics.json`` (the fit metrics of every round and the simulator selection).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from stlgan import runs
from stlgan.artifacts import atomic_write_json
from stlgan.config import LearnedDynamicsConfig
from stlgan.data import Demonstrations
from stlgan.envs.base import LearnedDynamicsSystem, System
from stlgan.errors import ArtifactError, StlganError
from stlgan.evaluate import dtw_score
from stlgan.nn.dynamics import Transitions, save_dynamics
from stlgan.nn.policy import load_policy
from stlgan.progress import Progress
from stlgan.runs import IterationMetrics
from stlgan.train.adversarial import (
    AdversarialConfig,
    AdversarialLoop,
    LoopCallback,
    Selection,
    run_adversarial,
)
from stlgan.train.seeds import Purpose

#: run.json's key for the procedure's own settings, so that a resumed run uses the same ones
RUN_INFO_KEY = "learned_dynamics"
#: the record field the simulator selection maximises
SIMULATOR_KEY = "simulator_dtw_score"
DYNAMICS_FILE = "dynamics.pt"
RECORD_FILE = "dynamics.json"


def _learned(loop: AdversarialLoop) -> LearnedDynamicsSystem:
    """The loop's system, which these callbacks need to have learned dynamics."""
    if not isinstance(loop.system, LearnedDynamicsSystem):
        raise StlganError(f"system {loop.system.name!r} has known dynamics: nothing to fit or refit")
    return loop.system


class DynamicsRefits(LoopCallback):
    """Fit the loop's dynamics model before the run; refit it on real rollouts after each round.

    Fit 0 sees the demonstrations and ``exploration_episodes`` random-control episodes; after
    round ``r`` (every ``iterations_per_round`` complete iterations, the last round excepted) the
    round's last policy runs ``real_rollouts`` episodes in the real simulator, their transitions
    join the data and fit ``r + 1`` continues training the same model. The loop's negative pool is
    then rebuilt, because its random negatives roll out through the model.

    ``dynamics.pt`` holds the model of the latest round, ``dynamics.json`` the settings, every
    fit's metrics and (at the end) the simulator selection.
    """

    def __init__(self, settings: LearnedDynamicsConfig) -> None:
        self.settings = settings
        self.fits: list[dict[str, Any]] = []
        self.extra: Transitions | None = None

    def run_info(self) -> dict[str, Any]:
        return {RUN_INFO_KEY: self.settings.to_dict()}

    @property
    def per_round(self) -> int:
        return int(self.settings.iterations_per_round or 1)  # filled in when the run starts

    def on_run_start(self, loop: AdversarialLoop) -> None:
        system, seeds, settings = _learned(loop), loop.seeds, self.settings
        done = len(loop.folder.metrics())
        self.extra = None
        if settings.exploration_episodes:
            self.extra = system.transitions(
                system.negatives(settings.exploration_episodes, seeds.rng(Purpose.EXPLORATION))
            )
        loop.report("dynamics", min(done, loop.iterations - 1))
        first = system.fit_dynamics(
            loop.demos,
            epochs=settings.dynamics_epochs,
            seed=seeds(Purpose.DYNAMICS_FIT, 0),
            extra=self.extra,
        )
        self.fits = [{"round": 0, "real_transitions": 0 if self.extra is None else len(self.extra), **first}]
        for r in range(settings.rounds - 1):  # the complete rounds' refits, replayed
            if done < self.per_round * (r + 1):
                break
            self._refit(loop, r)

    def on_iteration_end(self, loop: AdversarialLoop, record: IterationMetrics) -> None:
        end = record.iteration + 1
        r = end // self.per_round - 1
        if end % self.per_round or r == self.settings.rounds - 1:
            return
        self._save_model(loop, r)
        self._refit(loop, r)
        loop.reset_pool()

    def on_run_end(self, loop: AdversarialLoop) -> None:
        self._save_model(loop, self.settings.rounds - 1)
        self._write_record(loop, loop.selection_rows)

    def _refit(self, loop: AdversarialLoop, r: int) -> None:
        """Round ``r``'s refit: its last policy in the real simulator, then fit ``r + 1``."""
        system, seeds, settings = _learned(loop), loop.seeds, self.settings
        end = self.per_round * (r + 1)
        loop.report("dynamics", end - 1)
        policy, _ = load_policy(loop.folder.iteration_dir(end - 1) / "policy.pt")
        episodes, x_ag, _ = system.simulate_policy(
            policy, settings.real_rollouts, seed=seeds(Purpose.REAL_ROLLOUTS, r)
        )
        new = Transitions.from_trajectories(x_ag, episodes.actions, episodes.lengths)
        self.extra = new if self.extra is None else self.extra.concat(new)
        metrics = system.fit_dynamics(
            loop.demos,
            epochs=settings.dynamics_epochs,
            seed=seeds(Purpose.DYNAMICS_FIT, r + 1),
            extra=self.extra,
        )
        self.fits.append(
            {
                "round": r + 1,
                "real_transitions": len(self.extra),
                "policy_reward_mean": float(np.mean(episodes.returns)),
                **metrics,
            }
        )
        self._write_record(loop, [])

    def _save_model(self, loop: AdversarialLoop, r: int) -> None:
        dynamics = _learned(loop).dynamics
        if dynamics is None:  # saved after a fit only
            raise StlganError(f"round {r}: no dynamics model has been fitted to save")
        save_dynamics(loop.folder.path / DYNAMICS_FILE, dynamics, {"system": loop.system.name, "round": r})

    def _write_record(self, loop: AdversarialLoop, selection: list[dict[str, Any]]) -> None:
        atomic_write_json(
            loop.folder.path / RECORD_FILE,
            {"settings": self.settings.to_dict(), "fits": self.fits, "simulator_selection": selection},
        )


class SimulatorSelection(Selection):
    """``best/`` is the iteration whose real-simulator trajectories are closest to the demonstrations.

    Asked once, at the end of the run (it runs every iteration's policy in the simulator).
    """

    def __init__(self, episodes: int) -> None:
        super().__init__("simulator", SIMULATOR_KEY)
        self.episodes = episodes
        self.rows: list[dict[str, Any]] = []

    def scores(self, loop: AdversarialLoop) -> list[dict[str, Any]]:
        self.rows = _select_in_simulator(
            _learned(loop),
            loop.demos,
            loop.folder.path,
            [r.to_json() for r in loop.records],
            self.episodes,
            loop.seeds(Purpose.SELECTION),
        )
        return self.rows


def run_with_learned_dynamics(
    system: System,
    demos: Demonstrations,
    run_dir: str | Path,
    *,
    config: AdversarialConfig | None = None,
    settings: LearnedDynamicsConfig | None = None,
    seed: int = 0,
    resume: bool = False,
    data_path: str | None = None,
    progress: Progress | None = None,
    device: str = "cpu",
) -> dict[str, Any]:
    """The adversarial loop with :class:`DynamicsRefits` and :class:`SimulatorSelection` plugged in.

    Args:
        system: a system with ``fit_dynamics`` and ``simulate_policy`` (the MuJoCo systems).
        demos: its demonstrations (with states and actions).
        run_dir: the adversarial run folder to create (or, with ``resume``, to continue).
        config: an :class:`~stlgan.train.adversarial.AdversarialConfig` (default settings if None;
            on resume: None to reuse the run's).
        settings: rounds, refits, exploration and selection (:class:`LearnedDynamicsConfig`;
            default settings if None; ``iterations_per_round`` None: ``config.iterations``;
            ignored on resume, which uses the run's).
        seed: the run's seed (on resume: taken from the run).
        resume: continue the run in ``run_dir``. Its settings (``run.json``) are used; the
            fits of the complete rounds are replayed (the real rollouts of their saved policies
            and the refits are deterministic from the seed on the CPU), so a resumed run trains
            through the same models as an uninterrupted one.
        data_path: the demonstrations file, recorded in the run (see ``run_adversarial``).
        progress: the loop's progress; also gets ``"dynamics"`` events before each fit and a
            ``"selection"`` event before the selection in the simulator.
        device: passed to ``run_adversarial``.

    Returns:
        ``run_adversarial``'s result (``best_iteration`` and ``best`` as chosen in the simulator
        when ``selection_episodes > 0``), plus ``"dynamics"``: the fit metrics of every round, and
        ``"simulator_selection"``: each iteration's real-simulator DTW score and reward.
    """
    if not isinstance(system, LearnedDynamicsSystem):
        raise StlganError(f"system {system.name!r} has known dynamics; use the adversarial loop directly")
    run_path = Path(run_dir)
    if resume:
        stored = runs.read_run(run_path).get(RUN_INFO_KEY)
        if not isinstance(stored, dict) or stored.get("iterations_per_round") is None:
            raise ArtifactError(
                f"{run_path}: not a run with learned dynamics (run.json has no {RUN_INFO_KEY} settings: "
                "a run of the loop alone, or of an older stlgan); start a new run"
            )
        try:
            settings = LearnedDynamicsConfig.from_dict(stored, where=f"{run_path}/run.json: {RUN_INFO_KEY}")
        except StlganError as exc:  # a tampered run.json is a damaged file
            raise ArtifactError(str(exc)) from None
    else:
        settings = settings or LearnedDynamicsConfig()
        if settings.iterations_per_round is None:
            settings = settings.replace(iterations_per_round=(config or AdversarialConfig()).iterations)
    refits = DynamicsRefits(settings)
    chooser = SimulatorSelection(settings.selection_episodes) if settings.selection_episodes else None
    result = run_adversarial(
        system,
        demos,
        run_path,
        config=config,
        seed=seed,
        resume=resume,
        iterations=settings.rounds * refits.per_round,
        data_path=data_path,
        progress=progress,
        device=device,
        callbacks=[refits],
        selection=chooser,
    )
    selection = chooser.rows if chooser is not None else []
    return {**result, "dynamics": refits.fits, "simulator_selection": selection}


def _select_in_simulator(
    system: LearnedDynamicsSystem,
    demos: Demonstrations,
    run_path: Path,
    records: list[dict[str, Any]],
    n: int,
    simulation_seed: int,
) -> list[dict[str, Any]]:
    """Each iteration's real-simulator DTW score from the first states of ``n`` demonstrations.

    Every iteration's policy faces the same episodes (``simulation_seed``).

    The score compares *features* (the signals the formulas are about), each column divided by
    its spread in the demonstrations: the agent state alone cannot tell whether the reacher's
    fingertip is at the target (the target is environment state), and unscaled, the joint
    velocities (rad/s) would outweigh everything else.
    """
    expert = np.flatnonzero(np.asarray(demos.labels) == 1)[:n]
    if expert.size == 0:
        raise StlganError("selecting in the simulator needs expert demonstrations (label 1)")
    start_obs = system.observations(demos)[expert, 0]
    all_feats = np.asarray(demos.features, dtype=np.float64)
    scale = all_feats.reshape(-1, all_feats.shape[-1]).std(axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    expert_feats = all_feats[expert] / scale
    selection = []
    for record in records:
        k = int(record["iteration"])
        policy, _ = load_policy(runs.iteration_dir(run_path, k) / "policy.pt")
        episodes, x_ag, x_env = system.simulate_policy(
            policy, expert.size, seed=simulation_seed, initial_observations=start_obs
        )
        with torch.no_grad():
            feats = system.features(torch.as_tensor(x_ag), torch.as_tensor(x_env)).numpy()
        selection.append(
            {
                "iteration": k,
                SIMULATOR_KEY: dtw_score(feats / scale, expert_feats),
                "simulator_reward_mean": float(np.mean(episodes.returns)),  # logged, not used
            }
        )
    return selection
