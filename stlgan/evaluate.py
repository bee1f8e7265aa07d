"""Evaluating policies: success rate and robustness against a formula, and the DTW score.

- :func:`evaluate_policy` rolls a policy out from fresh initial states and environments and
  reports the exact robustness of a formula (default: the system's ground truth) — mean ± std —
  and the success rate (share of rollouts whose Boolean semantics holds), overall and per
  situation where the system defines situations (driving: ``pedestrian`` / ``none``).
- :func:`evaluate_policy_file` is ``stlgan evaluate``: a policy file (or run folder) judged by a
  formula file, the system's ground truth, or the run's own learned formula.
- :func:`monitor_summary` is ``stlgan monitor``'s verdict: the exact robustness of a formula on a
  demonstrations file, the verdict statistics and the MCR (numpy only, no torch).
- :func:`dtw_score` is the adversarial loop's model-selection score of paper §4.3:
  ``r(π) = −Σ_i DTW(x^{i,π}, x^i)`` over the expert demonstrations, each rollout started from the
  demonstration's initial state against its environment trajectory.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from stlgan.errors import StlganError
from stlgan.formula import parse, parse_file, to_string
from stlgan.formula.semantics import robustness, satisfied
from stlgan.formula.size import formula_size
from stlgan.input_guard import note_input

if TYPE_CHECKING:
    from stlgan.data import Demonstrations
    from stlgan.envs.base import System
    from stlgan.formula.ast import Formula
    from stlgan.nn.policy import LSTMPolicy

# The local cost matrix is computed as tslearn computed it for each size (its pytorch backend
# below this many cells, pairs × T_a × T_b; its numba backend above), so every score is bit for bit
# the one the earlier tslearn-based selection gave and runs keep selecting the same iterations.
_NUMBA_THRESHOLD_CELLS = 400_000


def _squared_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Local costs ``D[n, i, j] = ‖a[n, i] − b[n, j]‖²`` ``[N, T_a, T_b]``, float64.

    Small batches: ``cdist(a, b)²`` (tslearn's pytorch backend squares ``torch.cdist``); large ones:
    ``Σ_d (a_d − b_d)²`` summed feature by feature from 0 (the order of tslearn's numba loop).
    """
    if a.shape[0] * a.shape[1] * b.shape[1] < _NUMBA_THRESHOLD_CELLS:
        import torch  # deferred: only small batches use it; large ones are numpy only

        return torch.cdist(torch.from_numpy(a), torch.from_numpy(b)).square().numpy()
    cost = np.zeros((a.shape[0], a.shape[1], b.shape[1]))
    for d in range(a.shape[2]):
        diff = a[:, :, None, d] - b[:, None, :, d]
        cost += diff * diff
    return cost


def _accumulated_costs(cost: np.ndarray) -> np.ndarray:
    """DTW's accumulated cost at the end of every pair's matrix, ``[N]``.

    ``C[i, j] = D[i, j] + min(C[i−1, j], C[i, j−1], C[i−1, j−1])`` with ``C[−1, −1] = 0`` and
    infinity elsewhere on the border. Every cell of an anti-diagonal ``i + j = k`` depends only
    on the two diagonals before it, so the recursion runs one diagonal at a time for all pairs at
    once: ``T_a + T_b − 1`` vectorised steps instead of ``N·T_a·T_b`` scalar ones.
    """
    n, rows, cols = cost.shape
    acc = np.full((n, rows + 1, cols + 1), np.inf)
    acc[:, 0, 0] = 0.0
    for k in range(rows + cols - 1):
        i = np.arange(max(0, k - cols + 1), min(rows - 1, k) + 1)
        j = k - i
        best = np.minimum(np.minimum(acc[:, i, j + 1], acc[:, i + 1, j]), acc[:, i, j])
        acc[:, i + 1, j + 1] = cost[:, i, j] + best
    return acc[:, rows, cols]


def paired_dtw(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """DTW distance between each pair of series ``a[i]`` and ``b[i]``, all pairs in one pass.

    Distance: ``sqrt(min over warping paths of Σ ‖a(t) − b(s)‖²)``, exactly tslearn's
    ``tslearn.metrics.dtw`` (no global constraint), to the last bit (tests check it against
    tslearn). tslearn is not called here: importing it costs 3–5 s (scikit-learn, numba), its numba
    backend compiles for seconds in every process, and its pytorch backend runs one Python-level
    recursion per pair; batched over pairs, 300 navigation pairs take about 10 ms.

    Args:
        a, b: series ``[N, T_a, d]`` and ``[N, T_b, d]``.

    Returns:
        ``[N]`` float64 distances.
    """
    a = np.ascontiguousarray(a, dtype=np.float64)
    b = np.ascontiguousarray(b, dtype=np.float64)
    if a.ndim != 3 or b.ndim != 3 or a.shape[0] != b.shape[0] or a.shape[2] != b.shape[2]:
        raise ValueError(f"paired_dtw: expected [N, T, d] pairs, got {a.shape} and {b.shape}")
    if a.shape[0] == 0:
        return np.zeros(0)
    if a.shape[1] == 0 or b.shape[1] == 0:
        raise ValueError(f"paired_dtw: series must have at least one sample, got {a.shape} and {b.shape}")
    return np.sqrt(_accumulated_costs(_squared_distances(a, b)))


def dtw_score(policy_states: np.ndarray, expert_states: np.ndarray) -> float:
    """The paper's policy score ``−Σ_i DTW(x^{i,π}, x^i)`` (higher is better; 0 = identical)."""
    return -float(paired_dtw(policy_states, expert_states).sum())


def ground_truth(system: System) -> Formula | None:
    """The system's ground-truth formula (or its expert rules), or None (the MuJoCo systems)."""
    return system.true_formula


def default_formula(system: System) -> Formula:
    """The formula a system's policies are judged by: its ground truth, or its expert rules.

    Raises:
        StlganError: the system has neither.
    """
    formula = ground_truth(system)
    if formula is None:
        raise StlganError(
            f"the {system.name} system has no ground-truth formula; pass one with --formula FILE"
        )
    return formula


def policy_formula(policy_path: str | os.PathLike[str], meta: dict[str, Any]) -> tuple[Formula, str] | None:
    """The formula a policy was trained to satisfy, and where it was found; None if it has none.

    Looked for in the ``formula.stl`` beside the policy file (a run folder's ``best/``, a finetune
    folder), then in the policy's own ``objective`` metadata (``train-policy``, ``finetune``).

    Raises:
        StlSyntaxError: that formula does not parse.
    """
    beside = Path(policy_path).parent / "formula.stl"
    if beside.is_file():
        return parse_file(str(beside)), str(beside)
    objective = meta.get("objective")
    if isinstance(objective, str) and objective.strip():
        return parse(objective, source=f"{policy_path} (objective)"), f"{policy_path} (objective)"
    return None


def robustness_summary(
    formula: Formula, features: np.ndarray, feature_names: tuple[str, ...]
) -> dict[str, Any]:
    """Exact robustness mean ± std and success rate of ``formula`` on features ``[B, T+1, D]``."""
    rob = robustness(formula, features, feature_names)
    ok = satisfied(formula, features, feature_names)
    return _summary(rob, ok)


def _summary(rob: np.ndarray, ok: np.ndarray) -> dict[str, Any]:
    n = int(rob.shape[0])
    if n == 0:
        return {
            "n": 0,
            "success_rate": float("nan"),
            "robustness_mean": float("nan"),
            "robustness_std": float("nan"),
        }
    return {
        "n": n,
        "success_rate": float(np.mean(ok)),
        "robustness_mean": float(np.mean(rob)),
        "robustness_std": float(np.std(rob)),
    }


def evaluate_features(
    system: System,
    formula: Formula,
    features: np.ndarray,
    env_traj: np.ndarray | None = None,
) -> dict[str, Any]:
    """Summaries of ``formula`` on rollouts' features, overall and per situation of the system.

    Returns:
        ``{"n", "success_rate", "robustness_mean", "robustness_std", "situations": {name: summary}}``
        (``situations`` only when the system defines them).
    """
    names = tuple(system.feature_names)
    rob = robustness(formula, features, names)
    ok = satisfied(formula, features, names)
    result = _summary(rob, ok)
    situations = system.situations(env_traj) if env_traj is not None else None
    if situations:
        result["situations"] = {
            name: _summary(rob[np.asarray(mask, dtype=bool)], ok[np.asarray(mask, dtype=bool)])
            for name, mask in situations.items()
        }
    return result


def evaluate_policy(
    system: System,
    policy: LSTMPolicy,
    formula: Formula | None = None,
    *,
    n: int = 1000,
    seed: int = 0,
    batch_size: int = 1000,
) -> dict[str, Any]:
    """Roll ``policy`` out from ``n`` fresh starts of ``system`` and judge the rollouts by ``formula``.

    Initial agent states come from the system's ``P0`` and environments from its own generator,
    both seeded by ``seed`` (so two policies evaluated with one seed face the same episodes).

    Systems with learned dynamics (:class:`~stlgan.envs.base.LearnedDynamicsSystem`: the MuJoCo
    systems) run the policy in their real simulator instead, and add the environment's own reward
    as ``reward_mean`` and ``reward_std`` (over episodes). They have no ground truth: without a
    ``formula`` only the reward is reported.

    Returns:
        See :func:`evaluate_features`; plus ``"formula"`` (ascii text) and, for simulator systems,
        ``"reward_mean"``, ``"reward_std"``. For a simulator system judged by no formula:
        ``{"n", "formula": None, "reward_mean", "reward_std"}``.

    Raises:
        StlganError: ``n < 1``, or no formula is given and the system has no ground truth (and
            no simulator whose reward could be reported instead).
    """
    # deferred: torch (rollouts) loads only to evaluate a policy; the scores and summaries
    # above run without it
    import torch

    from stlgan.envs.base import LearnedDynamicsSystem
    from stlgan.envs.rollout import rollout, sample_starts

    if n < 1:
        raise StlganError(f"the number of evaluation episodes must be at least 1, got {n}")
    if isinstance(system, LearnedDynamicsSystem):
        # Systems with learned dynamics (MuJoCo) are judged in their real simulator, which also
        # gives the environment's own reward (stlgan.envs.mujoco).
        formula = ground_truth(system) if formula is None else formula
        rewards, sim_features, sim_env = system.evaluate_in_simulator(policy, n, seed)
        if formula is None:
            result: dict[str, Any] = {"n": int(len(rewards)), "formula": None}
        else:
            result = evaluate_features(system, formula, sim_features, sim_env)
            result["formula"] = to_string(formula)
        result["reward_mean"] = float(np.mean(rewards))
        result["reward_std"] = float(np.std(rewards))
        return result
    formula = default_formula(system) if formula is None else formula
    rng = np.random.default_rng(seed)
    starts = sample_starts(system, n, rng)
    features = []
    policy.eval()
    with torch.no_grad():
        for lo in range(0, n, batch_size):
            _, _, feats = rollout(
                system, policy, starts.x_ag0[lo : lo + batch_size], starts.env_traj[lo : lo + batch_size]
            )
            features.append(feats.double().cpu().numpy())
    result = evaluate_features(system, formula, np.concatenate(features), starts.env_traj)
    result["formula"] = to_string(formula)
    return result


def evaluate_expert(
    system: System, formula: Formula | None = None, *, n: int = 1000, seed: int = 0
) -> dict[str, Any]:
    """The same summary for the system's own expert on ``n`` fresh episodes."""
    formula = default_formula(system) if formula is None else formula
    demos = system.expert(n, np.random.default_rng(seed))
    env = None
    if demos.states is not None and demos.state_names is not None:
        from stlgan.envs.rollout import split_states  # deferred: rollouts load torch

        env = split_states(system, demos)[1]
    return evaluate_features(system, formula, np.asarray(demos.features, dtype=np.float64), env)


def evaluate_policy_file(
    system: System,
    policy_path: str | os.PathLike[str],
    formula_path: str | os.PathLike[str] | None = None,
    *,
    n: int = 1000,
    seed: int = 0,
) -> dict[str, Any]:
    """``stlgan evaluate``: the policy at ``policy_path`` (a file or a run folder) on fresh episodes.

    The formula is the one in ``formula_path``, else the system's ground truth. A simulator
    system without one (MuJoCo) is judged by the run's own learned formula
    (:func:`policy_formula`) when there is one, and reports its reward either way.

    Returns:
        :func:`evaluate_policy`'s result, plus ``"formula_source"`` (the formula file, ``"ground
        truth"``, where the run's formula was found, or None when no formula judged) and, when a
        formula judged, its ``"size"`` (:meth:`~stlgan.formula.size.FormulaSize.as_dict`).

    Raises:
        ArtifactError: no policy there, or one that does not fit ``system``.
        StlSyntaxError: a formula that does not parse.
    """
    # deferred: systems and rollouts load torch
    from stlgan.envs.base import LearnedDynamicsSystem
    from stlgan.envs.rollout import load_policy_for

    policy, meta, resolved = load_policy_for(policy_path, system)
    note_input(resolved)  # an -o naming it is refused
    judged: Formula | None = None
    source: str | None = "ground truth"
    if formula_path is not None:
        note_input(formula_path)
        judged, source = parse_file(str(formula_path)), str(formula_path)
    if judged is None and ground_truth(system) is None and isinstance(system, LearnedDynamicsSystem):
        found = policy_formula(resolved, meta)
        judged, source = found if found is not None else (None, None)
    result = evaluate_policy(system, policy, judged, n=n, seed=seed)
    result["formula_source"] = source if result.get("formula") is not None else None
    if result.get("formula") is not None:
        result["size"] = formula_size(parse(result["formula"])).as_dict()
    return result


def monitor_summary(
    formula: Formula, demos: Demonstrations, *, trace: bool = False, expect: str = "labels"
) -> dict[str, Any]:
    """``stlgan monitor``'s verdict and statistics of ``formula`` on ``demos``, as a JSON-ready dict.

    ``expect``: ``"labels"`` (positives must satisfy, negatives violate; unlabelled data: every
    trace satisfies) or ``"satisfied"`` (every trace must satisfy). ``misclassified`` counts the
    traces whose verdict disagrees with ``expect``; ``passed`` is True when there are none.
    ``mcr`` is the share of traces whose verdict disagrees with their label (None without both
    labels). Robustness values are JSON-safe (:func:`json_number`); with ``trace``, also the
    robustness at every step (``"trace"``, one list per trajectory).

    Raises:
        SignalError: the formula names a signal the demonstrations do not have.
    """
    values = robustness(formula, demos.features, demos.feature_names)
    verdicts = satisfied(formula, demos.features, demos.feature_names)
    with np.errstate(over="ignore"):  # a mean of huge robustness values is inf, said as "inf"
        mean = values.mean()
    positive = demos.labels == 1
    both_classes = bool(positive.any() and (~positive).any())
    n_satisfied = int(verdicts.sum())
    wanted = positive if expect == "labels" else np.ones_like(positive)
    misclassified = int(np.count_nonzero(verdicts != wanted))
    result: dict[str, Any] = {
        "formula": to_string(formula, "ascii"),
        "n": len(demos),
        "horizon": demos.horizon,
        "expect": expect,
        "passed": misclassified == 0,
        "misclassified": misclassified,
        "satisfied": n_satisfied,
        "violated": len(demos) - n_satisfied,
        "n_positive": int(positive.sum()),
        "n_negative": int((~positive).sum()),
        "positives_satisfied": int((verdicts & positive).sum()),
        "negatives_violated": int((~verdicts & ~positive).sum()),
        "mcr": float(np.mean(verdicts != positive)) if both_classes else None,
        "min": json_number(values.min()),
        "mean": json_number(mean),
        "max": json_number(values.max()),
        "robustness": [json_number(v) for v in values.tolist()],
        "verdicts": verdicts.tolist(),
    }
    if trace:
        steps = robustness(formula, demos.features, demos.feature_names, trace=True)
        result["trace"] = [[json_number(v) for v in row] for row in steps.tolist()]
    return result


def json_number(value: float) -> float | str | None:
    """A JSON-safe number: NaN (undefined) → null, ±inf → the strings ``"inf"``/``"-inf"``."""
    value = float(value)
    if math.isnan(value):
        return None
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return value
