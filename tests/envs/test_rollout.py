"""Closed-loop rollouts: shapes, the control box, gradients through the dynamics, determinism."""

from __future__ import annotations

import numpy as np
import torch

from stlgan.envs import get_system
from stlgan.envs.rollout import policy_input_size, random_rollout, rollout, sample_starts
from stlgan.nn.policy import LSTMPolicy


def make_policy(system, seed: int = 0) -> LSTMPolicy:
    torch.manual_seed(seed)
    return LSTMPolicy(
        policy_input_size(system), system.control_low, system.control_high, hidden_size=16, num_layers=2
    )


def test_rollout_shapes_and_box(rng):
    system = get_system("navigation")
    policy = make_policy(system)
    with torch.no_grad():
        policy.head.bias.fill_(5.0)  # push the raw outputs far out: the squash must still hold the box
    starts = sample_starts(system, 6, rng)
    x_ag, actions, features = rollout(system, policy, starts.x_ag0, starts.env_traj)
    horizon = system.horizon
    assert x_ag.shape == (6, horizon + 1, system.n_agent)
    assert actions.shape == (6, horizon, system.n_controls)
    assert features.shape == (6, horizon + 1, system.n_features)
    low = torch.as_tensor(system.control_low, dtype=actions.dtype)
    high = torch.as_tensor(system.control_high, dtype=actions.dtype)
    assert bool(((actions >= low) & (actions <= high)).all())
    assert torch.allclose(x_ag[:, 0], torch.as_tensor(starts.x_ag0, dtype=x_ag.dtype))


def test_gradients_flow_from_features_to_every_policy_parameter(rng):
    system = get_system("navigation")
    policy = make_policy(system)
    starts = sample_starts(system, 4, rng)
    _, _, features = rollout(system, policy, starts.x_ag0, starts.env_traj)
    features[:, -1, 2].sum().backward()  # distance to the first goal at the end
    for name, parameter in policy.named_parameters():
        assert parameter.grad is not None, name
        assert torch.isfinite(parameter.grad).all(), name
    assert policy.head.weight.grad.abs().sum() > 0


def test_rollout_matches_replaying_its_actions(rng):
    system = get_system("driving")
    policy = make_policy(system)
    starts = sample_starts(system, 3, rng)
    x_ag, actions, _ = rollout(system, policy, starts.x_ag0, starts.env_traj)
    state = torch.as_tensor(starts.x_ag0, dtype=torch.float32)
    for t in range(system.horizon):
        state = system.step(state, actions[:, t])
    assert torch.allclose(state, x_ag[:, -1], atol=1e-5)


def test_sample_starts_from_a_pool_and_random_rollouts_are_seeded():
    system = get_system("navigation")
    pool = sample_starts(system, 10, np.random.default_rng(1)).env_traj
    a = sample_starts(system, 5, np.random.default_rng(2), pool)
    b = sample_starts(system, 5, np.random.default_rng(2), pool)
    assert np.array_equal(a.env_traj, pool[a.indices])
    assert np.array_equal(a.x_ag0, b.x_ag0) and np.array_equal(a.indices, b.indices)
    feats_a = random_rollout(system, a, np.random.default_rng(3))[1]
    feats_b = random_rollout(system, a, np.random.default_rng(3))[1]
    assert feats_a.shape == (5, system.horizon + 1, system.n_features)
    assert np.array_equal(feats_a, feats_b)
