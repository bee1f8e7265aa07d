"""Policy training on formulas: objectives bind by name, training raises robustness, seeds reproduce."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from stlgan.envs import get_system
from stlgan.envs.rollout import rollout, sample_starts
from stlgan.errors import ConfigError, EvaluationError, SignalError
from stlgan.formula import parse
from stlgan.nn.objective import build_objective
from stlgan.train.policy import (
    ExpertTargets,
    PolicyConfig,
    expert_targets,
    policy_loss,
    train_policy,
)

TINY = PolicyConfig(
    steps=12, batch_size=16, hidden_size=16, num_layers=1, eval_every=4, eval_size=32, lr=1e-2
)


def test_hinge_loss_ignores_rollouts_satisfied_by_the_margin_and_mean_uses_the_minimum():
    rob = torch.tensor([[0.5, -0.2, 0.05], [1.0, 0.3, -0.1]])
    hinge = policy_loss(rob, "hinge", 0.1)
    expected = (0.0 + 0.3 + 0.05) / 3 + (0.0 + 0.0 + 0.2) / 3
    assert float(hinge) == pytest.approx(expected)
    assert float(policy_loss(rob, "mean", 0.1)) == pytest.approx(-(0.5 - 0.2 - 0.1) / 3)


def test_weights_scale_the_hinge_terms():
    rob = torch.tensor([[0.5, -0.2, 0.05], [1.0, 0.3, -0.1]])
    weighted = policy_loss(rob, "hinge", 0.1, torch.tensor([1.0, 10.0]))
    assert float(weighted) == pytest.approx((0.3 + 0.05) / 3 + 10 * 0.2 / 3)
    assert float(policy_loss(rob, "mean", 0.1, torch.tensor([1.0, 10.0]))) == pytest.approx(
        float(policy_loss(rob, "mean", 0.1))
    )


def test_expert_loss_counts_the_shortfall_from_each_target_in_units_of_its_spread():
    rob = torch.tensor([[0.5, -0.2, 0.05], [1.0, 3.0, -1.0]])
    expert = ExpertTargets(targets=torch.tensor([0.2, 0.0]), scales=torch.tensor([0.1, 2.0]))
    shortfall = [(0.0 + 0.4 + 0.15) / 0.1 / 3, (0.0 + 0.0 + 1.0) / 2.0 / 3]
    assert float(policy_loss(rob, "expert", 0.1, expert=expert)) == pytest.approx(sum(shortfall) / 2)
    weighted = policy_loss(rob, "expert", 0.1, torch.tensor([1.0, 10.0]), expert)
    assert float(weighted) == pytest.approx((shortfall[0] + 10 * shortfall[1]) / 2)
    at_targets = torch.tensor([[0.2, 0.9], [0.0, 5.0]])
    assert float(policy_loss(at_targets, "expert", 0.1, expert=expert)) == 0.0
    with pytest.raises(ConfigError, match="calibrated"):
        policy_loss(rob, "expert", 0.1)


def test_expert_targets_are_the_demonstrations_typical_robustness_and_never_below_zero():
    system = get_system("navigation")
    objective = build_objective(system, formulas=[parse("G[0,24] (p_x < 5) & G[0,24] (p_y < -100)")])
    features = np.zeros((9, system.horizon + 1, len(system.feature_names)))
    features[..., 0] = np.arange(9)[:, None] * 0.5  # p_x = 0, 0.5, ..., 4: robustness 5 ... 1
    calibrated = expert_targets(objective, features)
    # the median margin (3) and its interquartile range (4 - 2); the violated conjunct is
    # still required (target 0), its spread floored at 1% of its typical magnitude
    torch.testing.assert_close(calibrated.targets, torch.tensor([3.0, 0.0]))
    torch.testing.assert_close(calibrated.scales, torch.tensor([2.0, 1.0]))
    torch.testing.assert_close(expert_targets(objective, features, 0.25).targets, torch.tensor([2.0, 0.0]))
    with pytest.raises(SignalError, match=r"\[N, T\+1, D\]"):
        expert_targets(objective, features[0])


def test_the_expert_objective_pulls_the_policy_to_the_demonstrations_margin():
    # A demonstration that gets to p_y = 3 satisfies F[0,24] (p_y > 0.5) by 2.5. The hinge stops
    # pulling at its 0.1 margin; the expert objective keeps pulling to the demonstrations' 2.5.
    system = get_system("navigation")
    objective = build_objective(system, formulas=[parse("F[0,24] (p_y > 0.5)")])
    reference = np.zeros((8, system.horizon + 1, len(system.feature_names)))
    reference[:, 12:, 1] = 3.0
    starts = sample_starts(system, 64, np.random.default_rng(7))
    as_good_as_the_demonstrations = {}
    for kind in ("hinge", "expert"):
        cfg = PolicyConfig(**{**TINY.to_dict(), "steps": 40, "objective": kind})
        policy, metrics = train_policy(system, objective, config=cfg, seed=3, reference_features=reference)
        with torch.no_grad():
            rob = objective(rollout(system, policy, starts.x_ag0, starts.env_traj)[2])[0]
        assert metrics["satisfaction"] == 1.0
        as_good_as_the_demonstrations[kind] = float((rob >= 2.5).float().mean())
    assert as_good_as_the_demonstrations["hinge"] < 0.5
    assert as_good_as_the_demonstrations["expert"] > 0.9


def test_the_expert_objective_needs_demonstrations():
    system = get_system("navigation")
    objective = build_objective(system, formulas=[parse("F[0,24] (p_x > 3)")])
    cfg = PolicyConfig(**{**TINY.to_dict(), "objective": "expert"})
    with pytest.raises(ConfigError, match="demonstrations.*--data"):
        train_policy(system, objective, config=cfg, seed=0)


def test_formulas_split_into_conjuncts_and_rules_are_flagged():
    system = get_system("navigation")
    objective = build_objective(
        system,
        formulas=[parse("F[0,24] (p_x > 3) & G[0,24] (p_y < 4)")],
        rules=[parse("G[0,24] (d_o > 0.5)")],
    )
    assert objective.labels == ["F[0,24] (p_x > 3)", "G[0,24] (p_y < 4)", "G[0,24] (d_o > 0.5)"]
    assert objective.is_rule == [False, False, True]
    assert objective.weights(10.0).tolist() == [1.0, 1.0, 10.0]


def test_a_model_enters_as_its_network_and_its_rules_unweighted():
    from stlgan.nn.config import default_config
    from stlgan.nn.inference_model import InferenceModel

    system = get_system("navigation")
    names = tuple(system.feature_names)
    model = InferenceModel(default_config(len(names), system.horizon), names, [parse("G[0,24] (p_y < 4)")])
    objective = build_objective(system, models=[model], rules=[parse("G[0,24] (d_o > 0.5)")])
    assert objective.labels == ["model", "G[0,24] (p_y < 4)", "G[0,24] (d_o > 0.5)"]
    assert objective.is_rule == [False, False, True]
    feats = torch.as_tensor(np.random.default_rng(0).normal(size=(4, system.horizon + 1, len(names))))
    parts = objective(feats)
    torch.testing.assert_close(parts[0], model.tlinet(feats))  # the network alone


def test_a_heavier_rule_wins_a_conflict_with_a_learned_conjunct():
    # Reach p_x > 5 soon (the "learned" conjunct) against a rule that keeps p_x below 4: they
    # conflict, and the rule's weight decides which one the policy keeps.
    system = get_system("navigation")
    learned, rule = parse("F[0,10] (p_x > 5)"), parse("G[0,24] (p_x < 4)")
    objective = build_objective(system, formulas=[learned], rules=[rule])
    rng = np.random.default_rng(1)
    starts = sample_starts(system, 64, rng)
    kept = {}
    for weight in (0.1, 10.0):
        cfg = PolicyConfig(**{**TINY.to_dict(), "steps": 25, "rule_weight": weight})
        policy, _ = train_policy(system, objective, config=cfg, seed=2)
        with torch.no_grad():
            rob = objective(rollout(system, policy, starts.x_ag0, starts.env_traj)[2])
        kept[weight] = float((rob[1] > 0).float().mean())
    assert kept[10.0] > kept[0.1] + 0.3


def test_the_control_weight_trades_effort_for_nothing_once_the_formula_holds():
    # The formula holds for any policy (the robot stays in the room), so with a control weight
    # the loss is pure effort and the policy learns to barely act; without it, nothing pulls.
    system = get_system("navigation")
    objective = build_objective(system, formulas=[parse("G[0,24] (p_y > -100)")])
    starts = sample_starts(system, 32, np.random.default_rng(4))
    effort = {}
    for weight in (0.0, 1.0):
        cfg = PolicyConfig(**{**TINY.to_dict(), "steps": 20, "control_weight": weight})
        policy, metrics = train_policy(system, objective, config=cfg, seed=2)
        with torch.no_grad():
            actions = rollout(system, policy, starts.x_ag0, starts.env_traj)[1]
        scale = torch.as_tensor(np.maximum(abs(system.control_low), abs(system.control_high)))
        effort[weight] = float((actions / scale).square().sum(-1).mean())
        assert metrics["satisfaction"] == 1.0
    assert effort[1.0] < 0.5 * effort[0.0]


def test_the_anchor_keeps_a_warm_started_policy_where_the_objective_does_not_pull():
    # The formula holds for any policy, so the control effort is all that moves the fine-tune;
    # anchored to the starting policy, it keeps that policy's controls instead.
    system = get_system("navigation")
    objective = build_objective(system, formulas=[parse("G[0,24] (p_y > -100)")])
    starts = sample_starts(system, 32, np.random.default_rng(4))
    start, _ = train_policy(system, objective, config=TINY, seed=1)
    with torch.no_grad():
        before = rollout(system, start, starts.x_ag0, starts.env_traj)[1]
    moved = {}
    for anchor in (0.0, 10.0):
        cfg = PolicyConfig(**{**TINY.to_dict(), "steps": 20, "control_weight": 1.0, "anchor_weight": anchor})
        policy, _ = train_policy(system, objective, config=cfg, policy=start, seed=2)
        with torch.no_grad():
            after = rollout(system, policy, starts.x_ag0, starts.env_traj)[1]
        moved[anchor] = float((after - before).abs().mean())
    assert moved[10.0] < 0.5 * moved[0.0]
    # a new policy has nothing to anchor to: the setting changes nothing
    plain, _ = train_policy(system, objective, config=TINY, seed=3)
    anchored, _ = train_policy(
        system, objective, config=PolicyConfig(**{**TINY.to_dict(), "anchor_weight": 10.0}), seed=3
    )
    pairs = zip(plain.state_dict().values(), anchored.state_dict().values(), strict=True)
    assert all(torch.equal(a, b) for a, b in pairs)


def test_objective_refuses_unknown_signals_and_windows_starting_past_the_end():
    system = get_system("navigation")
    with pytest.raises(SignalError, match="v_eg.*p_x, p_y, d_g1, d_g2, d_o"):
        build_objective(system, formulas=[parse("G[0,5] (v_eg <= 4)")])
    with pytest.raises(EvaluationError, match="past the end"):
        build_objective(system, formulas=[parse("F[30,40] (p_y < 4)")])
    build_objective(system, formulas=[parse("G[0,40] (p_y < 4)")])  # windows running past the end are cut


def test_training_raises_the_robustness_of_a_reachable_formula():
    system = get_system("navigation")
    formula = parse("F[0,24] (p_y > 3.5)")  # the robot starts facing +x: it must learn to turn left
    objective = build_objective(system, formulas=[formula])
    rng = np.random.default_rng(0)
    starts = sample_starts(system, 32, rng)
    seen = []
    policy, metrics = train_policy(system, objective, config=TINY, seed=3, progress=seen.append)
    assert [(e.phase, e.done) for e in seen] == [("policy", k) for k in range(1, TINY.steps + 1)]
    assert set(seen[-1].metrics) == {"loss", "robustness"}
    with torch.no_grad():
        after = objective(rollout(system, policy, starts.x_ag0, starts.env_traj)[2]).mean()
    untrained, _ = train_policy(
        system, objective, config=PolicyConfig(**{**TINY.to_dict(), "steps": 1}), seed=3
    )
    with torch.no_grad():
        before = objective(rollout(system, untrained, starts.x_ag0, starts.env_traj)[2]).mean()
    assert float(after) > float(before) + 0.2
    assert metrics["satisfaction"] > 0.9


def test_same_seed_same_policy_and_warm_start_does_not_touch_the_original():
    system = get_system("navigation")
    objective = build_objective(system, formulas=[parse("F[0,24] (p_x > 3)")])
    cfg = PolicyConfig(**{**TINY.to_dict(), "steps": 3})
    a, ma = train_policy(system, objective, config=cfg, seed=5)
    b, mb = train_policy(system, objective, config=cfg, seed=5)
    assert ma == mb
    assert all(
        torch.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values(), strict=True)
    )
    before = {k: v.clone() for k, v in a.state_dict().items()}
    train_policy(system, objective, config=cfg, policy=a, seed=6)
    assert all(torch.equal(before[k], v) for k, v in a.state_dict().items())


def test_config_rejects_unknown_keys_and_bad_values():
    with pytest.raises(ConfigError, match="stepz: unknown key; known keys: steps"):
        PolicyConfig.from_dict({"stepz": 3})
    with pytest.raises(ConfigError, match="objective"):
        PolicyConfig(objective="max")
    with pytest.raises(ConfigError, match="steps"):
        PolicyConfig(steps=0)
    with pytest.raises(ConfigError, match="rule_weight"):
        PolicyConfig(rule_weight=0)
    with pytest.raises(ConfigError, match="control_weight"):
        PolicyConfig(control_weight=-1)
    for bad in (1.5, -0.1, True, "half", float("nan")):
        with pytest.raises(ConfigError, match="expert_quantile"):
            PolicyConfig(expert_quantile=bad)
    for name, bad in (("grad_clip", "x"), ("lr", float("nan")), ("steps", True), ("hidden_size", 10**9)):
        with pytest.raises(ConfigError, match=name):
            PolicyConfig(**{name: bad})
