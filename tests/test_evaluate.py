"""Evaluation: success rate and robustness statistics, per situation, and the DTW score."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from stlgan.envs import get_system
from stlgan.envs.rollout import policy_input_size
from stlgan.errors import StlganError
from stlgan.evaluate import dtw_score, evaluate_features, evaluate_policy, paired_dtw
from stlgan.formula import parse
from stlgan.nn.policy import LSTMPolicy


def reference_dtw(a: np.ndarray, b: np.ndarray) -> float:
    """Textbook DTW: sqrt of the cheapest warping path's summed squared distances."""
    cost = ((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)
    acc = np.full((len(a) + 1, len(b) + 1), np.inf)
    acc[0, 0] = 0.0
    for i in range(1, len(a) + 1):
        for j in range(1, len(b) + 1):
            acc[i, j] = cost[i - 1, j - 1] + min(acc[i - 1, j], acc[i, j - 1], acc[i - 1, j - 1])
    return float(np.sqrt(acc[-1, -1]))


def test_paired_dtw_matches_the_textbook_recursion(rng):
    a, b = rng.normal(size=(4, 7, 3)), rng.normal(size=(4, 9, 3))
    expected = [reference_dtw(x, y) for x, y in zip(a, b, strict=True)]
    assert paired_dtw(a, b) == pytest.approx(expected, rel=1e-9)
    assert dtw_score(a, a) == 0.0
    assert dtw_score(a, b) == pytest.approx(-sum(expected))


@pytest.mark.parametrize("pairs", [5, 700])  # below and above the cells where tslearn switched backend
def test_paired_dtw_equals_tslearn_bit_for_bit(rng, pairs):
    """The batched recursion gives exactly tslearn's values (the scores the loop recorded before)."""
    from tslearn.metrics import dtw

    a, b = rng.normal(size=(pairs, 25, 3)) * 3, rng.normal(size=(pairs, 24, 3)) * 3
    if pairs * 25 * 24 < 400_000:
        at, bt = torch.from_numpy(a), torch.from_numpy(b)
        expected = [float(dtw(x, y, be="pytorch")) for x, y in zip(at, bt, strict=True)]
    else:
        expected = [dtw(x, y) for x, y in zip(a[:3], b[:3], strict=True)]
    got = paired_dtw(a, b)
    assert got[: len(expected)].tolist() == expected


def test_paired_dtw_edge_cases(rng):
    assert paired_dtw(np.zeros((0, 5, 2)), np.zeros((0, 4, 2))).shape == (0,)
    single = paired_dtw(np.ones((2, 1, 2)), np.zeros((2, 3, 2)))  # one sample against three
    assert single.tolist() == pytest.approx([np.sqrt(6.0)] * 2)
    with pytest.raises(ValueError, match="expected"):
        paired_dtw(np.zeros((2, 5, 2)), np.zeros((3, 5, 2)))


def test_evaluate_features_summarises_overall_and_per_situation(rng):
    system = get_system("driving")
    env = system.sample_environment(40, rng)
    features = np.zeros((40, system.horizon + 1, system.n_features))
    features[:20, :, 1] = 5.0  # v_eg = 5 for the first half, 0 for the rest
    result = evaluate_features(system, parse("G[0,57] (v_eg > 1)"), features, env)
    assert result["n"] == 40 and result["success_rate"] == 0.5
    assert result["robustness_mean"] == pytest.approx(1.5) and result["robustness_std"] == pytest.approx(2.5)
    situations = result["situations"]
    assert set(situations) == {"pedestrian", "none"}
    assert situations["pedestrian"]["n"] + situations["none"]["n"] == 40


def test_evaluate_policy_is_seeded_and_uses_the_ground_truth_by_default():
    system = get_system("navigation")
    torch.manual_seed(0)
    policy = LSTMPolicy(
        policy_input_size(system), system.control_low, system.control_high, hidden_size=8, num_layers=1
    )
    a = evaluate_policy(system, policy, n=20, seed=4)
    b = evaluate_policy(system, policy, n=20, seed=4)
    assert a == b and a["n"] == 20
    assert a["formula"].startswith("G[0,24] (p_y < 4)")
    with pytest.raises(StlganError, match="at least 1"):
        evaluate_policy(system, policy, n=0)


def test_evaluate_policy_on_a_simulator_without_ground_truth_reports_the_reward():
    pytest.importorskip("gymnasium")
    from stlgan.envs.mujoco import PendulumSystem

    system = PendulumSystem()
    torch.manual_seed(0)
    policy = LSTMPolicy(4, system.control_low, system.control_high, hidden_size=8, num_layers=1)
    reward_only = evaluate_policy(system, policy, n=2, seed=1)
    assert reward_only["formula"] is None and reward_only["n"] == 2 and "success_rate" not in reward_only
    judged = evaluate_policy(system, policy, parse("G[0,50] (theta < 10)"), n=2, seed=1)
    assert judged["reward_mean"] == reward_only["reward_mean"]  # same seed, same episodes
    assert judged["success_rate"] == 1.0 and judged["formula"] == "G[0,50] (theta < 10)"


def test_policy_formula_is_the_formula_beside_the_policy_or_its_objective(tmp_path):
    from stlgan.evaluate import policy_formula

    (tmp_path / "best").mkdir()
    (tmp_path / "best" / "formula.stl").write_text("# learned\nG[0,5] (x <= 4)\n")
    formula, where = policy_formula(tmp_path / "best" / "policy.pt", {"objective": "F[0,2] (y > 1)"})
    assert formula == parse("G[0,5] (x <= 4)") and where.endswith("formula.stl")
    formula, where = policy_formula(tmp_path / "policy.pt", {"objective": "F[0,2] (y > 1)"})
    assert formula == parse("F[0,2] (y > 1)") and "objective" in where
    assert policy_formula(tmp_path / "policy.pt", {}) is None


def test_evaluate_policy_without_ground_truth_or_simulator_is_refused():
    class NoTruth:
        name = "nameless"
        true_formula = None

    with pytest.raises(StlganError, match="no ground-truth formula; pass one with --formula"):
        evaluate_policy(NoTruth(), None, n=1)
