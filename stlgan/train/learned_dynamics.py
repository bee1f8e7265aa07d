"""The adversarial loop on a system with unknown dynamics (paper §5.2, after Liu et al. 2023).

The MuJoCo systems roll policies out through a learned model ``x(t+1) = f̂(x(t), u(t))``
(:class:`stlgan.nn.dynamics.DynamicsModel`). This driver fits the model on the demonstrations,
runs the adversarial loop (:func:`stlgan.train.adversarial.run_adversarial`) through it, and
between rounds runs the current policy in the *real* simulator, adds those transitions to the
model's data and refits it (warm start), so the model learns the states the policy actually
visits, not only the expert's. The loop resumes from its run folder each round, so its usual
guarantees (atomic iterations, resume) hold unchanged.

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
from stlgan.errors import ArtifactError, StlganError

#: run.json's key for the procedure's own settings, so that a resumed run uses the same ones
RUN_INFO_KEY = "learned_dynamics"
SETTINGS = (
    "rounds",
    "iterations_per_round",
    "real_rollouts",
    "dynamics_epochs",
    "exploration_episodes",
    "selection_episodes",
)


def run_with_learned_dynamics(
    system: Any,
    demos: Any,
    run_dir: str | Path,
    *,
    config: Any = None,
    seed: int = 0,
    rounds: int = 2,
    iterations_per_round: int | None = None,
    real_rollouts: int = 100,
    dynamics_epochs: int = 30,
    exploration_episodes: int = 200,
    selection_episodes: int = 200,
    resume: bool = False,
    data_path: str | None = None,
    progress: Any = None,
    device: str = "cpu",
) -> dict[str, Any]:
    """Fit the dynamics, then alternate adversarial iterations and refits on real rollouts.

    Args:
        system: a system with ``fit_dynamics`` and ``simulate_policy`` (the MuJoCo systems).
        demos: its demonstrations (with states and actions).
        run_dir: the adversarial run folder to create (or, with ``resume``, to continue).
        config: an :class:`~stlgan.train.adversarial.AdversarialConfig` (default settings if None;
            on resume: None to reuse the run's).
        seed: the run's seed (on resume: taken from the run).
        rounds: rounds of (adversarial iterations, then a dynamics refit); the last round does
            not refit.
        iterations_per_round: adversarial iterations per round (default: ``config.iterations``).
        real_rollouts: real-simulator episodes of the current policy added after each round.
        dynamics_epochs: epochs of each dynamics fit.
        exploration_episodes: real episodes under uniformly random controls added to every fit.
        selection_episodes: demonstrations whose first states start the real-simulator
            selection of ``best/`` (0: keep the loop's own selection on the learned model).
        resume: continue the run in ``run_dir``. Its settings (``run.json``) are used; the
            fits of the complete rounds are replayed (the real rollouts of their saved policies
            and the refits are deterministic from the seed on the CPU), so a resumed run trains
            through the same models as an uninterrupted one.
        data_path: the demonstrations file, recorded in the run (see ``run_adversarial``).
        progress: passed to ``run_adversarial``; also gets ``{"phase": "dynamics"}`` before each
            fit and ``{"phase": "selection"}`` before the selection in the simulator.
        device: passed to ``run_adversarial``.

    Returns:
        ``run_adversarial``'s result (``best_iteration`` and ``best`` as chosen in the simulator
        when ``selection_episodes > 0``), plus ``"dynamics"``: the fit metrics of every round, and
        ``"simulator_selection"``: each iteration's real-simulator DTW score and reward.
    """
    from stlgan.artifacts import atomic_write_json
    from stlgan.nn.dynamics import Transitions, save_dynamics
    from stlgan.nn.policy import load_policy
    from stlgan.runs import iteration_dir
    from stlgan.train.adversarial import AdversarialConfig, run_adversarial

    if not hasattr(system, "fit_dynamics") or not hasattr(system, "simulate_policy"):
        raise StlganError(f"system {system.name!r} has known dynamics; use the adversarial loop directly")
    run_path = Path(run_dir)
    if resume:
        info = runs.read_run(run_path)
        settings, seed = info.get(RUN_INFO_KEY), int(info["seed"])
        if not isinstance(settings, dict) or set(settings) != set(SETTINGS):
            raise ArtifactError(
                f"{run_path}: not a run with learned dynamics (run.json has no {RUN_INFO_KEY} settings: "
                "a run of the loop alone, or of an older stlgan); start a new run"
            )
    else:
        config = config or AdversarialConfig()
        settings = {
            "rounds": rounds,
            "iterations_per_round": int(iterations_per_round or config.iterations),
            "real_rollouts": real_rollouts,
            "dynamics_epochs": dynamics_epochs,
            "exploration_episodes": exploration_episodes,
            "selection_episodes": selection_episodes,
        }
    _check_settings(settings)
    rounds, per_round = settings["rounds"], settings["iterations_per_round"]
    done = len(runs.read_metrics(run_path)) if resume else 0

    def write_record(fits: list[dict[str, Any]], selection: list[dict[str, Any]]) -> None:
        atomic_write_json(
            run_path / "dynamics.json", {"settings": settings, "fits": fits, "simulator_selection": selection}
        )

    def report(phase: str, iteration: int) -> None:
        if progress is not None:
            progress(
                {
                    "iteration": iteration,
                    "iterations": rounds * per_round,
                    "phase": phase,
                    "done": 0,
                    "total": 1,
                }
            )

    extra: Transitions | None = None
    if settings["exploration_episodes"]:
        extra = system.transitions(
            system.negatives(settings["exploration_episodes"], np.random.default_rng([int(seed), 7]))
        )
    report("dynamics", min(done, rounds * per_round - 1))
    first = system.fit_dynamics(demos, epochs=settings["dynamics_epochs"], seed=seed, extra=extra)
    fits = [{"round": 0, "real_transitions": 0 if extra is None else len(extra), **first}]
    result: dict[str, Any] = {}
    first_call = True  # the caller's config goes to the first call (on resume: checked against the run's)
    for r in range(rounds):
        end = per_round * (r + 1)
        if done < end or r == rounds - 1:  # complete rounds are only replayed (their refits below)
            result = run_adversarial(
                system,
                demos,
                run_path,
                config=config if first_call else None,
                seed=seed,
                resume=resume,
                iterations=end,
                data_path=data_path,
                progress=progress,
                device=device,
                run_info={RUN_INFO_KEY: settings},
            )
            resume, first_call = True, False
            save_dynamics(run_path / "dynamics.pt", system.dynamics, {"system": system.name, "round": r})
        if r == rounds - 1:
            break
        report("dynamics", end - 1)
        policy, _ = load_policy(iteration_dir(run_path, end - 1) / "policy.pt")
        episodes, x_ag, _ = system.simulate_policy(
            policy, settings["real_rollouts"], seed=int(seed) * 1000 + r
        )
        new = Transitions.from_trajectories(x_ag, episodes.actions, episodes.lengths)
        extra = new if extra is None else extra.concat(new)
        metrics = system.fit_dynamics(
            demos, epochs=settings["dynamics_epochs"], seed=seed + r + 1, extra=extra
        )
        fits.append(
            {
                "round": r + 1,
                "real_transitions": len(extra),
                "policy_reward_mean": float(np.mean(episodes.returns)),
                **metrics,
            }
        )
        write_record(fits, [])
    selection: list[dict[str, Any]] = []
    if settings["selection_episodes"]:
        report("selection", rounds * per_round - 1)
        selection = _select_in_simulator(
            system, demos, run_path, result["metrics"], settings["selection_episodes"], seed
        )
        best = runs.sync_best(run_path, selection, SIMULATOR_KEY)
        result = {**result, "best_iteration": best, "best": result["metrics"][best]}
    write_record(fits, selection)
    return {**result, "dynamics": fits, "simulator_selection": selection}


def _check_settings(settings: dict[str, Any]) -> None:
    for name in ("rounds", "iterations_per_round", "real_rollouts", "dynamics_epochs"):
        value = settings[name]
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise StlganError(f"{name} must be a positive integer, got {value!r}")
    for name in ("exploration_episodes", "selection_episodes"):
        value = settings[name]
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise StlganError(f"{name} must be 0 or more, got {value!r}")


#: the record field the simulator selection maximises
SIMULATOR_KEY = "simulator_dtw_score"


def _select_in_simulator(
    system: Any, demos: Any, run_path: Path, records: list[dict[str, Any]], n: int, seed: int
) -> list[dict[str, Any]]:
    """Each iteration's real-simulator DTW score from the first states of ``n`` demonstrations.

    The score compares *features* (the signals the formulas are about), each column divided by
    its spread in the demonstrations: the agent state alone cannot tell whether the reacher's
    fingertip is at the target (the target is environment state), and unscaled, the joint
    velocities (rad/s) would outweigh everything else.
    """
    from stlgan.evaluate import dtw_score
    from stlgan.nn.policy import load_policy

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
            policy, expert.size, seed=int(seed) * 1000 + 999, initial_observations=start_obs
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
