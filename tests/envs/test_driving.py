"""Driving: ego dynamics, the scripted other vehicle, expert behaviour and the expert rules."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from stlgan.envs import get_system
from stlgan.envs.driving import CROSSWALK, driving_rules
from stlgan.formula.ast import And
from stlgan.formula.semantics import robustness, satisfied


@pytest.fixture
def system():
    return get_system("driving")


def test_step_is_a_double_integrator(system):
    x = torch.tensor([[10.0, 4.0]], dtype=torch.float64)
    nxt = system.step(x, torch.tensor([[2.0]], dtype=torch.float64))
    v_next = 4.0 + 2.0 * system.dt
    np.testing.assert_allclose(nxt[0].numpy(), [10.0 + system.dt * (4.0 + v_next) / 2, v_next])


def test_ego_never_drives_backwards(system):
    x = torch.tensor([[0.0, 0.5]], dtype=torch.float64)
    for _ in range(10):
        x = system.step(x, torch.tensor([[system.control_low[0]]], dtype=torch.float64))
        assert x[0, 1] >= 0.0
    assert x[0, 1] == 0.0 and x[0, 0] > 0.0  # it stopped, moving forward only


def test_step_and_features_pass_gradcheck(system, rng):
    x = torch.as_tensor(np.stack((rng.uniform(0, 40, 4), rng.uniform(2, 8, 4)), -1)).requires_grad_(True)
    u = torch.as_tensor(rng.uniform(-3, 3, (4, 1))).requires_grad_(True)  # away from the v = 0 clamp
    assert torch.autograd.gradcheck(system.step, (x, u))
    traj = torch.as_tensor(rng.normal(size=(2, 58, 2))).requires_grad_(True)
    env = torch.as_tensor(rng.normal(size=(2, 58, 2))).requires_grad_(True)
    assert torch.autograd.gradcheck(system.features, (traj, env))


def test_features_are_the_state(system, rng):
    traj, env = torch.rand(3, 58, 2, dtype=torch.float64), torch.rand(3, 58, 2, dtype=torch.float64)
    torch.testing.assert_close(system.features(traj, env), torch.cat((traj, env), -1))


def test_other_vehicle_brakes_only_for_a_pedestrian(system, rng):
    pedestrian = np.array([True] * 20 + [False] * 20)
    env = system.sample_environment(40, rng, pedestrian)
    p, v = env[..., 0], env[..., 1]
    assert np.all(v >= 0) and np.all(np.diff(p, axis=1) >= 0)
    # with a pedestrian: slows to a stop before the crosswalk and never reaches it
    assert np.all(p[:20] < CROSSWALK) and np.all(v[:20].min(1) < 2.0)
    # without: constant cruising speed of 3-5
    assert np.all(v[20:] == v[20:, :1]) and np.all((v[20:, 0] >= 3) & (v[20:, 0] <= 5))
    np.testing.assert_array_equal(system.situations(env)["pedestrian"], pedestrian)
    np.testing.assert_array_equal(system.situations(env)["none"], ~pedestrian)


def test_rules_contain_the_speed_limit(system):
    from stlgan.formula import parse

    assert parse("G[0,57]((v_eg <= 10) & (v_eg > -1))") in system.true_formula.operands
    assert system.true_formula == driving_rules(57)


def test_dataset_quarters_and_labels(system, rng):
    demos = system.dataset(24, rng)
    assert len(demos) == 24 and demos.env == "driving"
    positive = demos.labels == 1
    pedestrian = np.array(demos.meta["pedestrian"])
    for want_label in (True, False):
        for want_ped in (True, False):
            assert np.sum((positive == want_label) & (pedestrian == want_ped)) == 6
    np.testing.assert_array_equal(system.situations(system.env_from_demos(demos))["pedestrian"], pedestrian)
    ok = satisfied(system.true_formula, demos.features, demos.feature_names)
    np.testing.assert_array_equal(ok, positive)


def test_every_negative_breaks_at_least_one_rule(system, rng):
    demos = system.negatives(14, rng)
    rules = system.true_formula
    assert isinstance(rules, And)
    per_rule = np.stack([satisfied(rule, demos.features, demos.feature_names) for rule in rules.operands])
    assert np.all(~per_rule.all(axis=0))
    behaviours = set(demos.meta["behaviour"])
    assert {"drives-through", "hesitates", "stops-late", "stops-for-nothing", "speeding"} <= behaviours


def test_experts_stop_for_pedestrians_and_respect_the_limit(system, rng):
    demos = system.expert(16, rng)
    ped = np.array(demos.meta["pedestrian"])
    v, p = demos.features[..., 1], demos.features[..., 0]
    assert np.all(v.max(1) <= 10.0) and np.all(v.max(1) > 4.0)  # the tightened limit 4 is violated
    assert np.all(v[ped].min(1) < 0.01) and np.all(p[ped] < CROSSWALK)
    assert np.all(v[~ped].min(1) > 1.0) and np.all(p[~ped, -1] > CROSSWALK)
    tight = robustness(_limit(4.0), demos.features, demos.feature_names)
    assert np.all(tight < 0)
    assert np.all(demos.actions >= system.control_low) and np.all(demos.actions <= system.control_high)


def _limit(value: float):
    from stlgan.formula import parse

    return parse(f"G[0,57]((v_eg <= {value}) & (v_eg > -1))")


def test_dataset_size_must_split_in_quarters(system, rng):
    from stlgan.errors import StlganError

    with pytest.raises(StlganError, match="multiple of 4"):
        system.dataset(10, rng)
