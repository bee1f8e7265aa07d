"""Navigation: unicycle dynamics, features, samplers, the optimisation expert and negatives."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from stlgan.envs import get_system, simulate
from stlgan.envs.experts import ExpertSettings, optimise_controls
from stlgan.formula.semantics import robustness, satisfied


@pytest.fixture(params=["navigation", "navigation-ood"])
def system(request):
    return get_system(request.param)


def test_step_is_a_unicycle():
    system = get_system("navigation")
    x = torch.tensor([[1.0, 2.0, math.pi / 2]], dtype=torch.float64)
    nxt = system.step(x, torch.tensor([[1.0, 0.4]], dtype=torch.float64))
    expected = [1.0, 2.0 + system.dt, math.pi / 2 + 0.4 * system.dt]
    np.testing.assert_allclose(nxt[0].numpy(), expected, atol=1e-12)


def test_step_is_batched_row_by_row(rng):
    system = get_system("navigation")
    x = torch.as_tensor(system.sample_initial_agent(6, rng))
    u = torch.as_tensor(rng.uniform(system.control_low, system.control_high, (6, 2)))
    batched = system.step(x, u)
    for i in range(6):
        torch.testing.assert_close(system.step(x[i : i + 1], u[i : i + 1])[0], batched[i])


def test_step_and_features_pass_gradcheck(rng):
    system = get_system("navigation")
    x = torch.as_tensor(system.sample_initial_agent(3, rng)).requires_grad_(True)
    u = torch.as_tensor(rng.uniform(system.control_low, system.control_high, (3, 2))).requires_grad_(True)
    assert torch.autograd.gradcheck(system.step, (x, u))
    traj = torch.as_tensor(rng.uniform(0.0, 4.0, (2, 25, 3))).requires_grad_(True)
    env = torch.as_tensor(system.sample_environment(2, rng)).requires_grad_(True)
    assert torch.autograd.gradcheck(system.features, (traj, env))


def test_features_measure_distances_and_pick_the_closer_goal():
    system = get_system("navigation")
    env = torch.tensor([[3.0, 1.0, 6.0, 3.0, 4.5, 2.0]], dtype=torch.float64).expand(1, 25, 6)
    near_a = torch.tensor([2.0, 1.0, 0.0], dtype=torch.float64).expand(1, 25, 3)
    feats = system.features(near_a, env)[0, 0]
    np.testing.assert_allclose(
        feats.numpy(), [2.0, 1.0, 1.0, math.hypot(4, 2), math.hypot(2.5, 1)], atol=1e-5
    )
    near_b = torch.tensor([5.5, 3.0, 0.0], dtype=torch.float64).expand(1, 25, 3)
    feats = system.features(near_b, env)[0, 0]
    np.testing.assert_allclose(feats[2:4].numpy(), [0.5, math.hypot(2.5, 2)], atol=1e-5)


def test_goal_order_is_decided_at_the_start():
    system = get_system("navigation")
    env = torch.tensor([3.0, 1.0, 6.0, 1.0, 4.5, 3.0], dtype=torch.float64).expand(1, 25, 6)
    traj = torch.zeros(1, 25, 3, dtype=torch.float64)
    traj[0, :, 0] = torch.linspace(2.0, 7.0, 25)  # starts near A, ends near B
    traj[0, :, 1] = 1.0
    feats = system.features(traj, env)[0]
    np.testing.assert_allclose(feats[:, 2].numpy(), np.abs(traj[0, :, 0].numpy() - 3.0), atol=1e-5)


def test_samplers_follow_the_documented_distributions(system, rng):
    x0 = system.sample_initial_agent(500, rng)
    assert np.all(x0[:, :2] >= 1.5) and np.all(x0[:, :2] <= 2.5)
    assert np.all(np.abs(x0[:, 2]) <= 0.01)
    env = system.sample_environment(500, rng)
    assert np.all(env == env[:, :1])  # static regions
    ys = env[:, 0, [1, 3, 5]]
    assert np.all(ys >= 0.5) and np.all(ys <= 3.5)
    xs = env[0, 0, [0, 2, 4]]
    assert tuple(xs) == (system.goal_a_x, system.goal_b_x, system.obstacle_x)


def test_ood_moves_the_regions():
    nominal, ood = get_system("navigation"), get_system("navigation-ood")
    assert (nominal.goal_a_x, nominal.obstacle_x) != (ood.goal_a_x, ood.obstacle_x)


def test_true_formula_is_the_papers(system):
    from stlgan.formula import parse

    text = "G[0,24](p_y<4) & G[0,24](p_y>0) & F[0,8](d_g1<0.5) & F[8,24](d_g2<0.5) & G[0,24](d_o>0.5)"
    assert system.true_formula == parse(text)


def test_no_start_is_inside_the_obstacle(system, rng):
    x0 = system.sample_initial_agent(2000, rng)
    # the worst start is the corner of the start box closest to the obstacle's x
    assert np.min(np.abs(x0[:, 0] - system.obstacle_x)) > 0.9


def test_expert_satisfies_the_formula_on_a_batch(system, rng):
    demos = system.expert(12, rng)
    assert demos.env == system.name and np.all(demos.labels == 1)
    assert satisfied(system.true_formula, demos.features, demos.feature_names).all()
    assert np.all(demos.actions >= system.control_low) and np.all(demos.actions <= system.control_high)
    # the stored features are the features of the stored states
    x_ag = torch.as_tensor(demos.states[:, :, :3])
    env = torch.as_tensor(system.env_from_demos(demos))
    np.testing.assert_allclose(system.features(x_ag, env).numpy(), demos.features)
    # the stored states are the rollout of the stored actions
    rolled = simulate(system, x_ag[:, 0], torch.as_tensor(demos.actions))
    np.testing.assert_allclose(rolled.numpy(), demos.states[:, :, :3], atol=1e-10)
    assert demos.meta["system"]["obstacle_x"] == system.obstacle_x


def test_expert_keeps_a_margin(rng):
    system = get_system("navigation")
    demos = system.expert(8, rng)
    assert robustness(system.true_formula, demos.features, demos.feature_names).min() > 0.05


def test_optimiser_repairs_bad_starting_controls(rng):
    system = get_system("navigation")
    x0, env = system.sample_initial_agent(6, rng), system.sample_environment(6, rng)
    standing_still = np.zeros((6, system.horizon, 2))
    result = optimise_controls(
        system, x0, env, initial_controls=standing_still, settings=ExpertSettings(steps=60)
    )
    assert result.success.all()


def test_expert_is_reproducible():
    system = get_system("navigation")
    system.expert_settings = ExpertSettings(steps=30, restarts=1, restart_steps=30)
    a = system.expert(4, np.random.default_rng(7))
    b = system.expert(4, np.random.default_rng(7))
    assert a == b


def test_negatives_violate_the_formula(system, rng):
    demos = system.negatives(8, rng)
    assert np.all(demos.labels == -1)
    assert not satisfied(system.true_formula, demos.features, demos.feature_names).any()
    assert set(demos.meta["behaviour"]) == {"wrong-order", "misses-second-goal", "hits-obstacle", "wandering"}
    assert np.all(demos.actions >= system.control_low) and np.all(demos.actions <= system.control_high)
