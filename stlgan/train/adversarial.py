"""The generative adversarial loop of paper §4.3: infer a formula, train a policy, repeat.

Iteration ``k`` (0-based):

1. **Negatives.** Iteration 0 starts the negative pool with the data's negatives, or — when the
   data has only positives — with rollouts of the uniformly random policy.
2. **Inference.** Train TLINet on the positives against an equal-size sample of the negative pool;
   decode its formula. By default (``accumulate_formulas``) the earlier iterations' formulas are
   frozen rules of the model, TLINet starts from its search initialisation, and the sample puts
   first the counterexamples — negatives the frozen part still accepts. The paper's loop
   (``accumulate_formulas: false``) warm-starts TLINet from iteration ``k−1`` on a random sample.
3. **Policy.** Train the policy (warm-started) to maximise the decoded formula's robustness
   (``policy_objective: formula``, the default) or the network's ∧ any rules (``network``).
4. **Score.** Roll the policy out from every expert demonstration's initial state against its
   environment trajectory and score it by ``r(π) = −Σ_i DTW(x^{i,π}, x^i)``; also record the
   success rate against the system's true formula when it has one.
5. **Grow the pool.** Roll the policy out from fresh starts and add the rollouts as negatives.

``best/`` is the last iteration (``selection: last``, the default: the specification only
tightens) or the one with the highest DTW score (``dtw``, the paper's).

The run folder (:mod:`stlgan.runs`) keeps every iteration's formula, model, policy and rollouts;
the metrics line of an iteration is written last and marks it complete, so an interrupted run
resumes from the last complete iteration. Each iteration draws its randomness from
``(seed, iteration)`` alone and reloads its warm starts from disk, so a resumed run reproduces an
uninterrupted one with the same seed exactly (on the CPU).
"""

from __future__ import annotations

import io
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from stlgan.artifacts import atomic_write_bytes, atomic_write_text
from stlgan.errors import ArtifactError, ConfigError, SchemaError
from stlgan.train.policy import (
    PolicyConfig,
    build_objective,
    config_from_dict,
    top_level_conjuncts,
    train_policy,
)
from stlgan.train.rollout import Starts, random_rollout, rollout, sample_starts, split_states

#: ``progress(event)`` with ``event = {"iteration", "iterations", "phase", "done", "total", ...}``;
#: phases: ``"negatives"``, ``"inference"``, ``"policy"``, ``"score"``, ``"done"``.
AdversarialProgress = Callable[[dict[str, Any]], None]

RUN_KIND = "adversarial"
SELECTIONS = ("dtw", "last")
#: which record field each selection maximises
SELECTION_KEYS = {"dtw": "dtw_score", "last": "iteration"}
POLICY_OBJECTIVES = ("network", "formula")


@dataclass
class AdversarialConfig:
    """Settings of the adversarial loop (a YAML file with these keys).

    Attributes:
        iterations: number of iterations.
        boolean_layers: TLINet structure: 1 (navigation) or 2 (driving: an extra Boolean layer).
        inference: TLINet config keys overriding :func:`stlgan.nn.config.default_config`
            (``epochs``, ``lr``, ``batch_size``, ``beta`` ...).
        policy: :class:`PolicyConfig` keys.
        random_negatives: random-policy rollouts for iteration 0 (default: the number of positives).
        rollouts_per_iteration: policy rollouts added to the pool each iteration (default: the
            number of positives).
        rules: formulas (text) conjoined to the learned one as frozen rules (``φ_θ ∧ φ_sl``).
        warm_start_inference: continue training iteration ``k−1``'s TLINet (True) or start each
            iteration from TLINet's data-driven search initialisation on the current data (False).
        accumulate_formulas: counterexample-guided inference. Iteration ``k``'s model is
            ``φ_θ ∧ φ_{k−1} ∧ … ∧ φ_0 ∧ rules``, the earlier iterations' learned formulas frozen as
            rules, so the specification only ever tightens (every ``φ_j`` was fitted to hold on the
            positives) and the policy cannot forget a conjunct it once learned. TLINet starts from
            its search initialisation each iteration (it need not relearn what the frozen part
            says) and trains against the pool's negatives that still satisfy the frozen part —
            the counterexamples — topped up with a random sample of the others.
        conjunct_coverage: after each TLINet training, loosen every conjunct of the decoded
            formula until it accepts this share of the positives (conjunction-shaped networks
            only), so that accumulated conjuncts do not reject ever more of the expert's
            demonstrations; None keeps the trained thresholds.
        tighten_conjuncts: with ``conjunct_coverage``, also tighten the conjuncts that accept more
            than that share onto the demonstrations' envelope. TLINet puts a threshold halfway
            between positives and negatives, so a formula can be far looser than what the expert
            does (a fingertip "within 0.1 of the target" when the expert gets within 0.01), and a
            policy that satisfies it need not be expert-like; tightened, the formula says what
            the expert does.
        selection: which iteration ``best/`` holds: ``"dtw"`` (the paper: the highest DTW score)
            or ``"last"`` (the latest; natural with ``accumulate_formulas``, where the
            specification only tightens).
        policy_objective: what the policy maximises: ``"network"`` (the paper: the smooth TLINet
            ∧ rules) or ``"formula"`` (the decoded, pruned formula — the one printed — compiled
            into a frozen module, one hinge term per top-level conjunct).
    """

    iterations: int = 8
    boolean_layers: int = 1
    inference: dict[str, Any] = field(default_factory=dict)
    policy: dict[str, Any] = field(default_factory=dict)
    random_negatives: int | None = None
    rollouts_per_iteration: int | None = None
    rules: list[str] = field(default_factory=list)
    warm_start_inference: bool = True
    # The counterexample-guided loop by default; the paper's is
    # ``accumulate_formulas: false, selection: dtw, policy_objective: network``.
    accumulate_formulas: bool = True
    conjunct_coverage: float | None = None
    tighten_conjuncts: bool = False
    selection: str = "last"
    policy_objective: str = "formula"

    def __post_init__(self) -> None:
        if isinstance(self.iterations, bool) or not isinstance(self.iterations, int) or self.iterations < 1:
            raise ConfigError(f"iterations must be a positive integer, got {self.iterations!r}")
        if self.boolean_layers not in (1, 2):
            raise ConfigError(f"boolean_layers must be 1 or 2, got {self.boolean_layers!r}")
        for name in ("random_negatives", "rollouts_per_iteration"):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
                raise ConfigError(f"{name} must be a positive integer, got {value!r}")
        coverage = self.conjunct_coverage
        if coverage is not None and (
            isinstance(coverage, bool) or not isinstance(coverage, (int, float)) or not 0 < coverage <= 1
        ):
            raise ConfigError(f"conjunct_coverage must be a number in (0, 1] or null, got {coverage!r}")
        for name, choices in (("selection", SELECTIONS), ("policy_objective", POLICY_OBJECTIVES)):
            if getattr(self, name) not in choices:
                raise ConfigError(f"{name} must be one of {', '.join(choices)}, got {getattr(self, name)!r}")
        if not isinstance(self.inference, dict):
            raise ConfigError("inference: expected a mapping of TLINet config keys")
        for name in ("warm_start_inference", "accumulate_formulas", "tighten_conjuncts"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"{name} must be true or false, got {getattr(self, name)!r}")
        if not isinstance(self.rules, list) or not all(isinstance(r, str) for r in self.rules):
            raise ConfigError("rules: expected a list of formulas (strings)")
        self.policy_config()  # validate early

    def policy_config(self) -> PolicyConfig:
        return PolicyConfig.from_dict(self.policy, "policy")

    def tlinet_config(self, n_features: int, horizon: int) -> Any:
        """The TLINet config: the default structure for the features, with :attr:`inference` applied."""
        from stlgan.nn.config import TLINetConfig, default_config

        base = default_config(n_features, horizon, self.boolean_layers).to_dict()
        return TLINetConfig.from_dict({**base, **self.inference}, where="inference")

    @classmethod
    def from_dict(cls, data: dict[str, Any] | None, where: str = "adversarial config") -> AdversarialConfig:
        return config_from_dict(cls, data, where)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def load_adversarial_config(path: str | Path) -> AdversarialConfig:
    """Read an adversarial config YAML file (``yaml.safe_load``; unknown keys are errors)."""
    import yaml

    source = Path(path)
    try:
        data = yaml.safe_load(source.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"{source}: cannot read config ({exc.strerror or exc})") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{source}: not valid YAML ({str(exc).splitlines()[0]})") from None
    return AdversarialConfig.from_dict(data or {}, where=str(source))


def derived_seed(seed: int, iteration: int, purpose: int) -> int:
    """A 31-bit seed that depends only on ``(seed, iteration, purpose)``."""
    return int(np.random.SeedSequence([seed, iteration, purpose]).generate_state(1)[0] & 0x7FFFFFFF)


def _save_features(path: Path, features: np.ndarray) -> None:
    """Write rollout features ``[N, T+1, D]`` as an ``.npz`` atomically (no pickles)."""
    buffer = io.BytesIO()
    np.savez(buffer, features=features)
    atomic_write_bytes(path, buffer.getvalue())


def _load_npz(path: Path, name: str) -> np.ndarray:
    try:
        with np.load(path, allow_pickle=False) as data:
            return np.asarray(data[name])
    except (OSError, KeyError, ValueError) as exc:
        raise ArtifactError(f"{path}: damaged rollouts file ({exc})") from None


def _parse_rules(rules: Sequence[str]) -> list[Any]:
    from stlgan.formula import parse

    return [parse(text, source=f"rule {i + 1}") for i, text in enumerate(rules)]


def _policy_rollouts(system: Any, policy: Any, starts: Starts) -> tuple[np.ndarray, np.ndarray]:
    with torch.no_grad():
        x_ag, _, feats = rollout(system, policy, starts.x_ag0, starts.env_traj)
    return x_ag.double().numpy(), feats.double().numpy()


def run_adversarial(
    system: Any,
    demos: Any,
    run_dir: str | Path,
    *,
    config: AdversarialConfig | None = None,
    seed: int = 0,
    resume: bool = False,
    iterations: int | None = None,
    data_path: str | None = None,
    progress: AdversarialProgress | None = None,
    device: str = "cpu",
    run_info: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Run (or resume) the adversarial loop, writing everything to ``run_dir``.

    Args:
        system: the system the demonstrations come from.
        demos: :class:`stlgan.data.Demonstrations` with states (positives; negatives optional).
        run_dir: the run folder; must not hold a run unless ``resume``.
        config: loop settings (on resume: must equal the run's, or be None to reuse them).
        seed: the run's seed (on resume: taken from the run).
        resume: continue the run in ``run_dir`` from its last complete iteration.
        iterations: total iterations (overrides the config; on resume it may extend the run).
        data_path: the demonstrations file, recorded with its SHA-256 in ``run.json`` (on resume
            the hash must match).
        progress: called as the work advances.
        device: ``"cpu"`` or ``"cuda"`` for policy training.
        run_info: more keys for ``run.json`` (a driver's own settings); on resume the run's
            keys are kept and these update them.

    Returns:
        ``{"run_dir", "iterations", "best_iteration", "best": metrics of the best iteration,
        "metrics": all iterations' metrics}``.

    Raises:
        ArtifactError: ``run_dir`` already holds a run (without ``resume``), is not a run (with
            ``resume``), or its data or config differ from the ones given.
        SchemaError: the demonstrations have no positives or no states, or are of another system.
    """
    from stlgan import runs

    run_path = Path(run_dir)
    data_hash = runs.file_sha256(data_path) if data_path is not None else None
    if resume:
        info = runs.read_run(run_path)
        if info.get("kind") != RUN_KIND:
            raise ArtifactError(f"{run_path}: a {info.get('kind')} folder, not an adversarial run")
        if info.get("env") != system.name:
            raise ArtifactError(
                f"{run_path}: this run is for the {info.get('env')} system, not {system.name}"
            )
        if data_hash is not None and info.get("data", {}).get("sha256") not in (None, data_hash):
            raise ArtifactError(f"{run_path}: the run was trained on other data than {data_path}")
        stored = AdversarialConfig.from_dict(info["config"], where=f"{run_path}/run.json")
        if config is not None and config.to_dict() != {**stored.to_dict(), "iterations": config.iterations}:
            raise ConfigError(f"{run_path}: the config differs from the run's; resume without -c to reuse it")
        config = stored
        seed = int(info["seed"])
    else:
        if run_path.exists() and (not run_path.is_dir() or any(run_path.iterdir())):
            raise ArtifactError(f"{run_path}: already exists and is not empty; pass --resume to continue it")
        config = config or AdversarialConfig()
        info = {}
    total = int(iterations if iterations is not None else config.iterations)
    if total < 1:
        raise ConfigError(f"iterations must be a positive integer, got {total}")
    config.iterations = total

    positives = demos.positives()
    n_pos = int(positives.features.shape[0])
    if n_pos == 0:
        raise SchemaError("the adversarial loop needs positive demonstrations; the file has none")
    if tuple(demos.feature_names) != tuple(system.feature_names):
        raise SchemaError(
            f"the demonstrations' features are {list(demos.feature_names)}, the {system.name} system's "
            f"are {list(system.feature_names)}"
        )
    if getattr(system, "fit_dynamics", None) is not None and system.dynamics is None:
        # Unknown dynamics (the MuJoCo systems): learn them from the demonstrations first,
        # deterministically from the seed, so a resumed run rolls out through the same model.
        system.fit_dynamics(demos, seed=seed)
    expert_ag, expert_env = split_states(system, positives)
    expert_starts = Starts(expert_ag[:, 0], expert_env)
    pos_features = np.asarray(positives.features, dtype=np.float64)
    data_negatives = np.asarray(demos.negatives().features, dtype=np.float64)
    rules = _parse_rules(config.rules)
    rule_labels = {_ascii(part) for rule in rules for part in top_level_conjuncts(rule)}
    tlinet_config = config.tlinet_config(len(system.feature_names), int(system.horizon))
    policy_config = config.policy_config()
    normalisation = np.concatenate([expert_ag, expert_env], axis=-1)

    run_path.mkdir(parents=True, exist_ok=True)
    runs.write_run(
        run_path,
        {
            **{k: v for k, v in info.items() if k != "format"},
            **(run_info or {}),
            "kind": RUN_KIND,
            "env": system.name,
            "seed": seed,
            "config": config.to_dict(),
            "data": info.get("data") or {"path": data_path, "sha256": data_hash, "positives": n_pos},
            "created": info.get("created") or time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        },
    )
    records = runs.read_metrics(run_path)
    runs.remove_incomplete(run_path, len(records))
    selection_key = SELECTION_KEYS[config.selection]
    runs.sync_best(run_path, records, selection_key)

    def report(**event: Any) -> None:
        if progress is not None:
            progress({"iterations": total, **event})

    # The negative pool: the data's negatives, iteration 0's random rollouts (regenerated
    # deterministically from the seed), and every complete iteration's policy rollouts.
    pool = [data_negatives] if data_negatives.shape[0] else []
    if not pool:
        report(iteration=0, phase="negatives", done=0, total=1)
        rng0 = np.random.default_rng(derived_seed(seed, 0, 0))
        starts = sample_starts(system, config.random_negatives or n_pos, rng0, expert_env)
        pool.append(random_rollout(system, starts, rng0)[1])
    for done in records:
        pool.append(_load_npz(runs.iteration_dir(run_path, done["iteration"]) / "rollouts.npz", "features"))

    model = policy = None
    if records:
        from stlgan.nn.inference_model import InferenceModel
        from stlgan.nn.policy import load_policy

        last = runs.iteration_dir(run_path, len(records) - 1)
        model = InferenceModel.load(last / "model.pt")
        policy, _ = load_policy(last / "policy.pt")

    for k in range(len(records), total):
        started = time.perf_counter()
        rng = np.random.default_rng(derived_seed(seed, k, 1))
        negatives = np.concatenate(pool)
        # Accumulating: the earlier iterations' learned formulas (read back from the metrics, so a
        # resumed run rebuilds exactly the same rules) join the frozen part.
        earlier = _parse_rules([r["learned"] for r in records]) if config.accumulate_formulas else []
        frozen = rules + [part for formula in earlier for part in top_level_conjuncts(formula)]
        if config.accumulate_formulas and records:
            chosen, counterexamples = _counterexamples_first(
                negatives, frozen, tuple(system.feature_names), n_pos, rng
            )
        else:
            counterexamples = None
            chosen = rng.choice(negatives.shape[0], size=min(n_pos, negatives.shape[0]), replace=False)

        report(iteration=k, phase="inference", done=0, total=int(tlinet_config.epochs))
        warm = model is not None and config.warm_start_inference and not config.accumulate_formulas
        model, inf_metrics = _train_inference(
            model if warm else tlinet_config,
            pos_features,
            negatives[chosen],
            tuple(system.feature_names),
            rules=frozen,
            conjunct_coverage=config.conjunct_coverage,
            tighten_conjuncts=config.tighten_conjuncts,
            seed=derived_seed(seed, k, 2),
            progress=_phase_reporter(report, k, "inference"),
        )
        formula = model.decode()

        if config.policy_objective == "formula":
            objective = build_objective(system, formulas=[formula])
        else:
            objective = build_objective(system, models=[model])
        # Only the config's rules are requirements (weighted by policy.rule_weight); frozen
        # learned formulas weigh as much as the network's own.
        objective.is_rule = [label in rule_labels for label in objective.labels]
        policy, pol_metrics = train_policy(
            system,
            objective,
            config=policy_config,
            policy=policy,
            seed=derived_seed(seed, k, 3),
            env_pool=expert_env,
            normalisation_states=normalisation,
            reference_features=pos_features,
            progress=_phase_reporter(report, k, "policy"),
            device=device,
        )

        report(iteration=k, phase="score", done=0, total=1)
        policy_ag, policy_feats = _policy_rollouts(system, policy, expert_starts)
        from stlgan.evaluate import dtw_score, evaluate_features

        score = dtw_score(policy_ag, expert_ag)
        record: dict[str, Any] = {
            "iteration": k,
            "formula": _ascii(formula),
            "learned": _ascii(model.learned_formula()),
            "train_mcr": _number(inf_metrics.get("train_mcr")),
            "val_mcr": _number(inf_metrics.get("val_mcr")),
            "margin": _number(inf_metrics.get("margin")),
            "negatives": int(chosen.size),
            "pool": int(negatives.shape[0]),
            "counterexamples": counterexamples,
            "policy_robustness": pol_metrics["robustness_mean"],
            "policy_satisfaction": pol_metrics["satisfaction"],
            "dtw_score": score,
        }
        true_formula = getattr(system, "true_formula", None)
        if true_formula is not None:
            summary = evaluate_features(system, true_formula, policy_feats, expert_env)
            record["success_rate"] = summary["success_rate"]
            record["true_robustness_mean"] = summary["robustness_mean"]
            if "situations" in summary:
                record["situations"] = {n: s["success_rate"] for n, s in summary["situations"].items()}

        fresh_rng = np.random.default_rng(derived_seed(seed, k, 4))
        fresh = sample_starts(system, config.rollouts_per_iteration or n_pos, fresh_rng, expert_env)
        new_negatives = _policy_rollouts(system, policy, fresh)[1]

        folder = runs.iteration_dir(run_path, k)
        folder.mkdir(parents=True, exist_ok=True)
        from stlgan.nn.policy import save_policy

        meta = {"system": system.name, "iteration": k, "seed": seed, "formula": _ascii(formula)}
        atomic_write_text(folder / "formula.stl", _ascii(formula) + "\n")
        model.save(folder / "model.pt", meta)
        save_policy(folder / "policy.pt", policy, meta)
        _save_features(folder / "rollouts.npz", new_negatives)
        record["seconds"] = round(time.perf_counter() - started, 3)
        runs.append_metrics(run_path, record)  # the completion marker: written last
        records.append(record)
        runs.sync_best(run_path, records, selection_key)
        pool.append(new_negatives)
        report(iteration=k, phase="done", done=1, total=1, record=record)

    best = runs.best_iteration(records, selection_key)
    return {
        "run_dir": str(run_path),
        "iterations": len(records),
        "best_iteration": best,
        "best": records[best] if best is not None else None,
        "metrics": records,
    }


def _counterexamples_first(
    negatives: np.ndarray,
    frozen: list[Any],
    feature_names: tuple[str, ...],
    size: int,
    rng: np.random.Generator,
) -> tuple[np.ndarray, int]:
    """Indices of ``size`` negatives (and how many of the pool are counterexamples).

    Those the ``frozen`` conjunction still accepts come first.

    The accepted ones are the counterexamples the new conjunct has to reject; the rest (already
    rejected) are a random top-up that keeps TLINet's search from overfitting a handful.
    """
    from stlgan.formula.robustness import robustness

    size = min(size, negatives.shape[0])
    accepted = np.ones(negatives.shape[0], dtype=bool)
    for rule in frozen:
        accepted &= robustness(rule, negatives, feature_names) > 0
    survivors, others = np.flatnonzero(accepted), np.flatnonzero(~accepted)
    take = rng.permutation(survivors)[:size]
    rest = rng.choice(others, size=size - take.size, replace=False) if size > take.size else others[:0]
    return np.sort(np.concatenate([take, rest])), int(survivors.size)


def _phase_reporter(report: Callable[..., None], iteration: int, phase: str) -> Callable[..., None]:
    """A trainer's ``progress(done, total, metrics)`` turned into loop progress events."""

    def callback(done: int, total: int, metrics: dict[str, Any] | None = None, *_: Any) -> None:
        reserved = ("iteration", "iterations", "phase", "done", "total")
        extra = {
            k: v for k, v in (metrics or {}).items() if isinstance(v, (int, float)) and k not in reserved
        }
        report(iteration=iteration, phase=phase, done=done, total=total, **extra)

    return callback


def _number(value: Any) -> float | None:
    """A metric as a float, or None when the trainer reports none (kept JSON-clean: no NaN)."""
    return None if value is None or not np.isfinite(value) else float(value)


def _ascii(formula: Any) -> str:
    from stlgan.formula import to_string

    return to_string(formula)


def _train_inference(
    model_or_config: Any,
    positives: np.ndarray,
    negatives: np.ndarray,
    feature_names: tuple[str, ...],
    *,
    rules: list[Any],
    conjunct_coverage: float | None,
    tighten_conjuncts: bool,
    seed: int,
    progress: Callable[..., None] | None,
) -> tuple[Any, dict[str, Any]]:
    """Train (or continue training) TLINet with frozen ``rules`` conjoined."""
    from stlgan.train.inference import train_inference

    return train_inference(
        model_or_config,
        positives,
        negatives,
        feature_names,
        rules=rules,
        conjunct_coverage=conjunct_coverage,
        tighten_conjuncts=tighten_conjuncts,
        seed=seed,
        progress=progress,
    )
