"""The adversarial loop as an object: :class:`AdversarialLoop`, its hooks and its choice of ``best/``.

:func:`stlgan.train.adversarial.run_adversarial` opens the run folder and runs the loop; this
module is the loop itself. One iteration is :meth:`AdversarialLoop.step` (negatives → inference →
minimisation → policy → score → grow the pool, paper §4.3; the steps are described in
:mod:`stlgan.train.adversarial`). Around it:

- :class:`LoopCallback` hooks (``on_run_start``, ``on_iteration_start``, ``on_iteration_end``,
  ``on_run_end``, and ``run_info`` for ``run.json``): the learned-dynamics refits
  (:class:`stlgan.train.learned_dynamics.DynamicsRefits`) are one;
- a :class:`Selection` strategy for ``best/``: the config's ``selection`` (``last``, the default,
  or ``dtw``) after every iteration, or one given in its place and asked once at the end
  (:class:`stlgan.train.learned_dynamics.SimulatorSelection`);
- the run folder (:class:`stlgan.runs.RunFolder`), which the loop writes through;
- the seed scheme (:class:`stlgan.train.seeds.Seeds`): every draw by ``(purpose, iteration)``;
- progress as :class:`stlgan.progress.ProgressEvent` s, metrics as
  :class:`stlgan.runs.IterationMetrics`.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from stlgan.artifacts import atomic_write_text
from stlgan.config import AdversarialConfig
from stlgan.data import Demonstrations
from stlgan.envs.base import LearnedDynamicsSystem, System
from stlgan.envs.rollout import Starts, random_rollout, rollout, sample_starts, split_states
from stlgan.errors import SignalError
from stlgan.evaluate import dtw_score, evaluate_features
from stlgan.formula import parse, to_string
from stlgan.formula.edit import top_level_conjuncts
from stlgan.formula.printer import file_text
from stlgan.nn.inference_model import InferenceModel
from stlgan.nn.objective import build_objective
from stlgan.nn.policy import LSTMPolicy, load_policy, save_policy
from stlgan.progress import Progress, ProgressEvent, within
from stlgan.runs import IterationMetrics, RunFolder
from stlgan.train.accumulation import counterexamples_first, minimize_accumulated
from stlgan.train.inference import train_inference
from stlgan.train.policy import train_policy
from stlgan.train.seeds import Purpose, Seeds

#: which metrics field each of the config's ``selection`` choices maximises
SELECTION_KEYS = {"dtw": "dtw_score", "last": "iteration"}


class LoopCallback:
    """Hooks into :class:`AdversarialLoop`; override the ones you need (each does nothing here).

    The order within a run: :meth:`on_run_start` (before the negative pool is built, so a
    callback can still change the system's dynamics), then per iteration
    :meth:`on_iteration_start` and :meth:`on_iteration_end` (after the iteration's metrics line
    is written, i.e. once it is complete), and :meth:`on_run_end` after ``best/`` is final.
    :meth:`run_info` adds the callback's settings to ``run.json`` (read back on resume).
    """

    def on_run_start(self, loop: AdversarialLoop) -> None:
        """Before the loop builds its negative pool and loads its warm starts."""

    def on_iteration_start(self, loop: AdversarialLoop, iteration: int) -> None:
        """Before iteration ``iteration`` (0-based) starts."""

    def on_iteration_end(self, loop: AdversarialLoop, record: IterationMetrics) -> None:
        """After an iteration is complete (its files and its metrics line written)."""

    def on_run_end(self, loop: AdversarialLoop) -> None:
        """After the last iteration and the final choice of ``best/``."""

    def run_info(self) -> dict[str, Any]:
        """Keys this callback stores in ``run.json``."""
        return {}


class Selection:
    """Which complete iteration ``best/`` holds: the one with the highest :attr:`key`.

    The loop keeps ``best/`` in step with its config's ``selection`` after every iteration; a
    strategy given to the loop in its place (choosing in a real simulator, say: its
    :meth:`scores` may be expensive) is asked once, at the end of the run, and its choice is final.

    Attributes:
        name: how the choice is made, as the run's result reports it (``selected_by``):
            ``"last"`` or ``"dtw"`` (the config's ``selection``), ``"simulator"`` ...
        key: the field of each :meth:`scores` row that is maximised (the earliest wins ties).
    """

    def __init__(self, name: str, key: str) -> None:
        self.name = name
        self.key = key

    def scores(self, loop: AdversarialLoop) -> list[dict[str, Any]]:
        """One row per complete iteration, with ``"iteration"`` and :attr:`key`."""
        return [record.to_json() for record in loop.records]


class AdversarialLoop:
    """The adversarial loop over a run folder: :meth:`step` is one iteration, :meth:`run` all of them.

    Build it with an open :class:`~stlgan.runs.RunFolder` whose ``run.json`` matches ``config``
    and ``seeds`` (:func:`run_adversarial` does that), then call :meth:`run`. Every iteration draws
    its randomness from :class:`~stlgan.train.seeds.Seeds` by ``(purpose, iteration)`` and the
    loop's state between iterations (the negative pool, the warm starts) is rebuilt from the
    folder, so a resumed run equals an uninterrupted one.

    Attributes:
        system: the loop's own system. A system with learned dynamics is a copy carrying the
            loop's own dynamics model, so fitting it never changes the caller's system.
        records: the complete iterations' metrics, in order.
        pool: the negative pool, as a list of feature arrays ``[N_j, T+1, D]``.
        model, policy: the latest TLINet model and policy (the warm starts of the next step).
    """

    def __init__(
        self,
        system: System,
        demos: Demonstrations,
        folder: RunFolder,
        config: AdversarialConfig,
        *,
        seeds: Seeds,
        iterations: int,
        device: str = "cpu",
        progress: Progress | None = None,
        callbacks: Sequence[LoopCallback] = (),
        selection: Selection | None = None,
    ) -> None:
        self.system = _own_system(system)
        self.demos = demos
        self.folder = folder
        self.config = config
        self.seeds = seeds
        self.iterations = iterations
        self.device = device
        self.progress = progress
        self.callbacks = list(callbacks)
        self.loop_selection = Selection(config.selection, SELECTION_KEYS[config.selection])
        self.selection = selection or self.loop_selection
        self.positives = demos.positives()
        self.n_pos = int(self.positives.features.shape[0])
        self.pos_features = np.asarray(self.positives.features, dtype=np.float64)
        self.data_negatives = np.asarray(demos.negatives().features, dtype=np.float64)
        self.rules = _parse_rules(config.rules)
        for i, rule in enumerate(self.rules):  # refused before the run folder holds anything
            unknown = sorted(rule.signals() - set(system.feature_names))
            if unknown:
                raise SignalError(
                    f"rule {i + 1} names unknown signal(s) {', '.join(unknown)}; the {system.name} "
                    f"system's are {', '.join(system.feature_names)}"
                )
        self.rule_labels = {to_string(part) for rule in self.rules for part in top_level_conjuncts(rule)}
        self.tlinet_config = config.tlinet_config(len(system.feature_names), int(system.horizon))
        # No early stopping inside the loop unless its inference section asks for it: the loop's
        # iterations keep training every epoch, as before TLINet had a patience.
        self.tlinet_training = config.inference.training(default_patience=0)
        self.policy_config = config.policy
        self.records: list[IterationMetrics] = []
        self.pool: list[np.ndarray] = []
        self.model: InferenceModel | None = None
        self.policy: LSTMPolicy | None = None
        self.best_iteration: int | None = None
        self.best_restored: str | None = None
        self.selection_rows: list[dict[str, Any]] = []

    # ---- reporting
    def report(self, phase: str, iteration: int, done: int = 0, total: int = 1, **extra: Any) -> None:
        """Send a :class:`~stlgan.progress.ProgressEvent` to the loop's progress, if any."""
        if self.progress is not None:
            self.progress(
                ProgressEvent(phase, done, total, iteration=iteration, iterations=self.iterations, **extra)
            )

    def _reporter(self, iteration: int) -> Progress | None:
        """The loop's progress for a trainer run in ``iteration``: its events tagged with it."""
        return within(self.progress, iteration=iteration, iterations=self.iterations)

    # ---- set-up
    def start(self, run_info: dict[str, Any]) -> None:
        """Write ``run.json``, read the complete iterations back, and build the loop's state.

        ``run_info``: the ``run.json`` fields (kind, env, seed, config, data ...), to which the
        callbacks' :meth:`LoopCallback.run_info` are added.
        """
        for callback in self.callbacks:
            callback.on_run_start(self)
        system = self.system
        if isinstance(system, LearnedDynamicsSystem) and system.dynamics is None:
            # Unknown dynamics (the MuJoCo systems) and no callback fitted them: learn them from
            # the demonstrations, deterministically from the seed (the same model on resume).
            system.fit_dynamics(self.demos, seed=self.seeds(Purpose.DYNAMICS_FIT, 0))
        self.expert_ag, self.expert_env = split_states(system, self.positives)
        self.expert_starts = Starts(self.expert_ag[:, 0], self.expert_env)
        self.normalisation = np.concatenate([self.expert_ag, self.expert_env], axis=-1)
        extra = {k: v for c in self.callbacks for k, v in c.run_info().items()}
        self.folder.write_info({**run_info, **extra})
        self.records = self.folder.metrics()
        self.folder.remove_incomplete(len(self.records))
        self.best_restored = self.folder.best_damage(len(self.records))
        self.sync_best()
        self.reset_pool()
        if self.records:
            last = self.folder.iteration_dir(len(self.records) - 1)
            self.model = InferenceModel.load(last / "model.pt")
            self.policy, _ = load_policy(last / "policy.pt")

    def reset_pool(self) -> None:
        """Rebuild the negative pool: the data's negatives or iteration 0's random rollouts
        (regenerated from the seed through the current dynamics), and every complete
        iteration's stored policy rollouts."""
        system = self.system
        self.pool = [self.data_negatives] if self.data_negatives.shape[0] else []
        if not self.pool:
            self.report("negatives", 0)
            rng = self.seeds.rng(Purpose.NEGATIVES, 0)
            starts = sample_starts(system, self.config.random_negatives or self.n_pos, rng, self.expert_env)
            self.pool.append(random_rollout(system, starts, rng)[1])
        shape = (int(system.horizon) + 1, len(system.feature_names))
        for record in self.records:
            self.pool.append(self.folder.load_rollouts(record.iteration, shape))

    def sync_best(self) -> int | None:
        """Keep ``best/`` on the loop's choice (the config's ``selection``)."""
        self.best_iteration = self.folder.sync_best(
            [r.to_json() for r in self.records], self.loop_selection.key
        )
        return self.best_iteration

    # ---- one iteration
    def step(self, k: int) -> IterationMetrics:
        """Iteration ``k``: negatives → inference → policy → score → grow the pool; returns its metrics.

        Writes ``iter_XXX/`` and then the metrics line (the completion marker), and updates
        ``best/``. ``k`` must be the next iteration (``len(records)``).
        """
        if k != len(self.records):
            raise ValueError(f"the next iteration is {len(self.records)}, not {k}")
        config, system, seeds = self.config, self.system, self.seeds
        started = time.perf_counter()
        rng = seeds.rng(Purpose.NEGATIVE_SAMPLE, k)
        negatives = np.concatenate(self.pool)
        # Accumulating: the earlier iterations' learned conjuncts (read back from the metrics, so a
        # resumed run rebuilds exactly the same rules) join the frozen part.
        earlier = self.accumulated_conjuncts() if config.accumulate_formulas else []
        frozen = self.rules + earlier
        if config.accumulate_formulas and self.records:
            chosen, counterexamples = counterexamples_first(
                negatives, frozen, tuple(system.feature_names), self.n_pos, rng
            )
        else:
            counterexamples = None
            chosen = rng.choice(negatives.shape[0], size=min(self.n_pos, negatives.shape[0]), replace=False)

        self.report("inference", k, 0, self.tlinet_training.epochs)
        warm = self.model is not None and config.warm_start_inference and not config.accumulate_formulas
        model, inf_metrics = train_inference(
            self.model if warm else self.tlinet_config,
            self.pos_features,
            negatives[chosen],
            tuple(system.feature_names),
            training=self.tlinet_training,
            rules=frozen,
            conjunct_coverage=config.conjunct_coverage,
            tighten_conjuncts=config.tighten_conjuncts,
            seed=seeds(Purpose.INFERENCE, k),
            progress=self._reporter(k),
            device=self.device,
        )
        formula = model.decode()
        accumulated: str | None = None
        minimization: dict[str, Any] | None = None
        if config.minimize_formula:
            formula, accumulated, minimization = self.minimized(
                [*top_level_conjuncts(model.learned_formula()), *earlier], negatives
            )

        if config.policy_objective == "formula":
            objective = build_objective(system, formulas=[formula])
        else:
            objective = build_objective(system, models=[model])
        # Only the config's rules are requirements (weighted by policy.rule_weight); frozen
        # learned formulas weigh as much as the network's own.
        objective.is_rule = [label in self.rule_labels for label in objective.labels]
        policy, pol_metrics = train_policy(
            system,
            objective,
            config=self.policy_config,
            policy=self.policy,
            seed=seeds(Purpose.POLICY, k),
            env_pool=self.expert_env,
            normalisation_states=self.normalisation,
            reference_features=self.pos_features,
            progress=self._reporter(k),
            device=self.device,
        )

        self.report("score", k)
        score, truth = self._score(policy)
        fresh = sample_starts(
            system,
            config.rollouts_per_iteration or self.n_pos,
            seeds.rng(Purpose.ROLLOUTS, k),
            self.expert_env,
        )
        new_negatives = _policy_rollouts(system, policy, fresh)[1]

        text = to_string(formula)
        folder = self.folder.iteration_dir(k)
        folder.mkdir(parents=True, exist_ok=True)
        meta = {"system": system.name, "iteration": k, "seed": seeds.seed, "formula": text}
        atomic_write_text(folder / "formula.stl", file_text(formula))  # the form `fmt --check` expects
        model.save(folder / "model.pt", meta)
        save_policy(folder / "policy.pt", policy, meta)
        self.folder.save_rollouts(k, new_negatives)
        record = IterationMetrics(
            iteration=k,
            formula=text,
            learned=to_string(model.learned_formula()),
            train_mcr=_number(inf_metrics.get("train_mcr")),
            val_mcr=_number(inf_metrics.get("val_mcr")),
            margin=_number(inf_metrics.get("margin")),
            negatives=int(chosen.size),
            pool=int(negatives.shape[0]),
            counterexamples=counterexamples,
            policy_robustness=pol_metrics["robustness_mean"],
            policy_satisfaction=pol_metrics["satisfaction"],
            dtw_score=score,
            seconds=round(time.perf_counter() - started, 3),
            accumulated=accumulated,
            minimization=minimization,
            **truth,
        )
        self.folder.append(record)  # the completion marker: written last
        self.records.append(record)
        self.sync_best()
        self.pool.append(new_negatives)
        self.model, self.policy = model, policy
        self.report("done", k, 1, 1, record=record)
        return record

    def accumulated_conjuncts(self) -> list[Any]:
        """The learned conjuncts the next iteration freezes, read back from the metrics lines.

        With the minimisation: the conjuncts the last iteration kept (its ``accumulated``);
        without it (or for lines written before it existed): every iteration's learned formula.
        """
        if not self.records:
            return []
        last = self.records[-1]
        if last.accumulated is not None:
            source = f"{self.folder.path / 'metrics.jsonl'}: iteration {last.iteration}: accumulated"
            return list(top_level_conjuncts(parse(last.accumulated, source=source)))
        earlier = _parse_rules([r.learned for r in self.records])
        return [part for formula in earlier for part in top_level_conjuncts(formula)]

    def minimized(self, learned: Sequence[Any], negatives: np.ndarray) -> tuple[Any, str, dict[str, Any]]:
        """The learned conjuncts minimised against the positives and ``negatives`` (the pool), ∧ the
        rules: :func:`stlgan.train.accumulation.minimize_accumulated`."""
        return minimize_accumulated(
            learned, self.rules, self.pos_features, negatives, tuple(self.system.feature_names), self.config
        )

    def _score(self, policy: LSTMPolicy) -> tuple[float, dict[str, Any]]:
        """The policy's DTW score from the expert's starts, and its success against the true formula."""
        system = self.system
        policy_ag, policy_feats = _policy_rollouts(system, policy, self.expert_starts)
        score = dtw_score(policy_ag, self.expert_ag)
        truth: dict[str, Any] = {}
        true_formula = system.true_formula
        if true_formula is not None:
            summary = evaluate_features(system, true_formula, policy_feats, self.expert_env)
            truth["success_rate"] = summary["success_rate"]
            truth["true_robustness_mean"] = summary["robustness_mean"]
            if "situations" in summary:
                truth["situations"] = {n: s["success_rate"] for n, s in summary["situations"].items()}
        return score, truth

    # ---- the whole run
    def run(self) -> dict[str, Any]:
        """Run the iterations left (after :meth:`start`), choose ``best/``; returns the result.

        Returns:
            ``{"run_dir", "iterations", "best_iteration", "best": metrics of the chosen
            iteration, "metrics": all iterations' metrics, "selected_by": the
            :attr:`Selection.name` that chose ``best/``, "best_restored": what was wrong with
            ``best/`` when the run was opened and has been repaired (None: nothing)}``, each
            metrics a dict.
        """
        for k in range(len(self.records), self.iterations):
            for callback in self.callbacks:
                callback.on_iteration_start(self, k)
            record = self.step(k)
            for callback in self.callbacks:
                callback.on_iteration_end(self, record)
        if self.selection is not self.loop_selection and self.records:
            self.report("selection", len(self.records) - 1)
            self.selection_rows = self.selection.scores(self)
            self.best_iteration = self.folder.sync_best(self.selection_rows, self.selection.key)
        for callback in self.callbacks:
            callback.on_run_end(self)
        best = self.best_iteration
        metrics = [r.to_json() for r in self.records]
        return {
            "run_dir": str(self.folder.path),
            "iterations": len(self.records),
            "best_iteration": best,
            "best": metrics[best] if best is not None else None,
            "metrics": metrics,
            "selected_by": self.selection.name,
            "best_restored": self.best_restored,
        }


def _own_system(system: System) -> System:
    """``system``, or for a system with learned dynamics a copy with its own copy of the model.

    The loop fits and refits the dynamics model; working on a copy keeps the caller's system
    (and any model it carries) as it was.
    """
    if not isinstance(system, LearnedDynamicsSystem):
        return system
    own = copy.copy(system)
    own.dynamics = copy.deepcopy(system.dynamics)
    return own


# ----------------------------------------------------------------------------------- helpers
def _parse_rules(rules: Sequence[str]) -> list[Any]:
    return [parse(text, source=f"rule {i + 1}") for i, text in enumerate(rules)]


def _policy_rollouts(system: System, policy: LSTMPolicy, starts: Starts) -> tuple[np.ndarray, np.ndarray]:
    with torch.no_grad():
        x_ag, _, feats = rollout(system, policy, starts.x_ag0, starts.env_traj)
    return x_ag.double().numpy(), feats.double().numpy()


def _number(value: Any) -> float | None:
    """A metric as a float, or None when the trainer reports none (kept JSON-clean: no NaN)."""
    return None if value is None or not np.isfinite(value) else float(value)
