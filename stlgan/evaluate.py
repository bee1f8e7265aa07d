"""Evaluating policies: success rate and robustness against a formula, and the DTW score.

- :func:`evaluate_policy` rolls a policy out from fresh initial states and environments and
  reports the exact robustness of a formula (default: the system's ground truth) — mean ± std —
  and the success rate (share of rollouts whose Boolean semantics holds), overall and per
  situation where the system defines situations (driving: ``pedestrian`` / ``none``).
- :func:`dtw_score` is the adversarial loop's model-selection score of paper §4.3:
  ``r(π) = −Σ_i DTW(x^{i,π}, x^i)`` over the expert demonstrations, each rollout started from the
  demonstration's initial state against its environment trajectory.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from stlgan.errors import StlganError

# Below this many DTW cells (pairs × T²), tslearn's pytorch backend is cheaper than paying the
# numba backend's ~7 s just-in-time compilation once per process (measured, benchmarks/bench_navigation.py).
_NUMBA_THRESHOLD_CELLS = 400_000


def paired_dtw(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """DTW distance between each pair of series ``a[i]`` and ``b[i]``, using tslearn.

    Distance: ``sqrt(min over warping paths of Σ ‖a(t) − b(s)‖²)`` (tslearn's ``dtw``).

    Args:
        a, b: series ``[N, T_a, d]`` and ``[N, T_b, d]``.

    Returns:
        ``[N]`` float64 distances.
    """
    from tslearn.metrics import dtw  # imported lazily: tslearn costs seconds at import

    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.ndim != 3 or b.ndim != 3 or a.shape[0] != b.shape[0] or a.shape[2] != b.shape[2]:
        raise ValueError(f"paired_dtw: expected [N, T, d] pairs, got {a.shape} and {b.shape}")
    cells = a.shape[0] * a.shape[1] * b.shape[1]
    if cells >= _NUMBA_THRESHOLD_CELLS:
        return np.array([dtw(x, y) for x, y in zip(a, b, strict=True)], dtype=np.float64)
    import torch

    at, bt = torch.from_numpy(a), torch.from_numpy(b)
    return np.array([float(dtw(x, y, be="pytorch")) for x, y in zip(at, bt, strict=True)], dtype=np.float64)


def dtw_score(policy_states: np.ndarray, expert_states: np.ndarray) -> float:
    """The paper's policy score ``−Σ_i DTW(x^{i,π}, x^i)`` (higher is better; 0 = identical)."""
    return -float(paired_dtw(policy_states, expert_states).sum())


def default_formula(system: Any) -> Any:
    """The formula a system's policies are judged by: its ground truth, or its expert rules."""
    formula = getattr(system, "true_formula", None)
    if formula is None:
        formula = getattr(system, "expert_formula", None)
    if formula is None:
        raise StlganError(
            f"the {system.name} system has no ground-truth formula; pass one with --formula FILE"
        )
    return formula


def robustness_summary(formula: Any, features: np.ndarray, feature_names: tuple[str, ...]) -> dict[str, Any]:
    """Exact robustness mean ± std and success rate of ``formula`` on features ``[B, T+1, D]``."""
    from stlgan.formula.robustness import robustness, satisfied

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
    system: Any,
    formula: Any,
    features: np.ndarray,
    env_traj: np.ndarray | None = None,
) -> dict[str, Any]:
    """Summaries of ``formula`` on rollouts' features, overall and per situation of the system.

    Returns:
        ``{"n", "success_rate", "robustness_mean", "robustness_std", "situations": {name: summary}}``
        (``situations`` only when the system defines them).
    """
    from stlgan.formula.robustness import robustness, satisfied

    names = tuple(system.feature_names)
    rob = robustness(formula, features, names)
    ok = satisfied(formula, features, names)
    result = _summary(rob, ok)
    situations = (
        system.situations(env_traj) if env_traj is not None and hasattr(system, "situations") else None
    )
    if situations:
        result["situations"] = {
            name: _summary(rob[np.asarray(mask, dtype=bool)], ok[np.asarray(mask, dtype=bool)])
            for name, mask in situations.items()
        }
    return result


def evaluate_policy(
    system: Any,
    policy: Any,
    formula: Any | None = None,
    *,
    n: int = 1000,
    seed: int = 0,
    batch_size: int = 1000,
) -> dict[str, Any]:
    """Roll ``policy`` out from ``n`` fresh starts of ``system`` and judge the rollouts by ``formula``.

    Initial agent states come from the system's ``P0`` and environments from its own generator,
    both seeded by ``seed`` (so two policies evaluated with one seed face the same episodes).

    Systems with an ``evaluate_in_simulator`` method (the MuJoCo systems, whose dynamics are
    learned) run the policy in their real simulator instead, and add the environment's own reward
    as ``reward_mean`` and ``reward_std`` (over episodes).

    Returns:
        See :func:`evaluate_features`; plus ``"formula"`` (ascii text) and, for simulator systems,
        ``"reward_mean"``, ``"reward_std"``.
    """
    import torch

    from stlgan.formula import to_string
    from stlgan.train.rollout import rollout, sample_starts

    if n < 1:
        raise StlganError(f"the number of evaluation episodes must be at least 1, got {n}")
    formula = default_formula(system) if formula is None else formula
    if hasattr(system, "evaluate_in_simulator"):
        # Systems with learned dynamics (MuJoCo) are judged in their real simulator, which also
        # gives the environment's own reward (stlgan.envs.mujoco).
        rewards, sim_features, sim_env = system.evaluate_in_simulator(policy, n, seed)
        result = evaluate_features(system, formula, sim_features, sim_env)
        result["formula"] = to_string(formula)
        result["reward_mean"] = float(np.mean(rewards))
        result["reward_std"] = float(np.std(rewards))
        return result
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
    system: Any, formula: Any | None = None, *, n: int = 1000, seed: int = 0
) -> dict[str, Any]:
    """The same summary for the system's own expert on ``n`` fresh episodes."""
    formula = default_formula(system) if formula is None else formula
    demos = system.expert(n, np.random.default_rng(seed))
    env = None
    if demos.states is not None and demos.state_names is not None:
        from stlgan.train.rollout import split_states

        env = split_states(system, demos)[1]
    return evaluate_features(system, formula, np.asarray(demos.features, dtype=np.float64), env)
