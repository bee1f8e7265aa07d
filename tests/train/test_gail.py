"""The GAIL baseline: its view of the demonstrations, a tiny training run, and the missing extra."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from stlgan.envs.mujoco import PendulumSystem, ReacherSystem
from stlgan.errors import SchemaError, StlganError
from stlgan.train.gail import demonstration_transitions, train_gail
from tests.mujoco_support import use_tiny_ppo


def _pendulum_demos(rng, lengths):
    system = PendulumSystem()
    n = len(lengths)
    states = rng.normal(size=(n, 51, 4)) * 0.01
    actions = rng.uniform(-3, 3, size=(n, 50, 1))
    return system, system.make_demonstrations(
        states, np.zeros((n, 51, 0)), actions, np.ones(n), {"lengths": lengths}
    )


def test_transitions_drop_padding_and_mark_the_last_real_step_done(rng):
    system, demos = _pendulum_demos(rng, [50, 4])
    flat = demonstration_transitions(system, demos)
    assert (
        flat["obs"].shape == (54, 4) and flat["acts"].shape == (54, 1) and flat["next_obs"].shape == (54, 4)
    )
    assert np.flatnonzero(flat["dones"]).tolist() == [49, 53]
    assert np.allclose(flat["next_obs"][50], demos.states[1, 1]) and np.allclose(
        flat["obs"][53], demos.states[1, 3]
    )


def test_reacher_transitions_use_the_11d_observation(rng):
    system = ReacherSystem()
    x_ag = system.sample_initial_agent(2, rng)[:, None, :].repeat(51, axis=1)
    demos = system.make_demonstrations(
        x_ag, system.sample_environment(2, rng), np.zeros((2, 50, 2)), np.ones(2), {}
    )
    flat = demonstration_transitions(system, demos)
    assert flat["obs"].shape == (100, 11)
    assert np.allclose(flat["obs"][:, 4:6], demos.states[:, :-1, 6:8].reshape(-1, 2))


def test_demonstrations_without_actions_are_refused(rng):
    system, demos = _pendulum_demos(rng, [50])
    bare = demos.__class__(demos.features, demos.feature_names, demos.labels, demos.states, demos.state_names)
    with pytest.raises(SchemaError, match="actions"):
        demonstration_transitions(system, bare)


def test_a_missing_imitation_names_the_extra(monkeypatch, rng):
    monkeypatch.setitem(sys.modules, "imitation", None)
    system, demos = _pendulum_demos(rng, [50])
    with pytest.raises(StlganError, match=r"pip install 'stlgan\[mujoco\]'"):
        train_gail(system, demos, timesteps=10)


def test_tiny_gail_run_gives_a_policy_that_acts_in_the_box(monkeypatch, rng):
    pytest.importorskip("imitation")
    pytest.importorskip("gymnasium")
    from stlgan.envs import mujoco_expert

    use_tiny_ppo(monkeypatch)
    system, demos = _pendulum_demos(rng, [50, 50, 20])
    seen = []
    policy, metrics = train_gail(system, demos, timesteps=128, seed=0, progress=seen.append)
    assert metrics["timesteps"] == 128 and metrics["demonstrations"] == 3
    assert seen and {e.phase for e in seen} == {"gail"} and seen[-1].total == 128
    actions = policy.act(rng.normal(size=(6, 4)) * 0.1)
    assert actions.shape == (6, 1) and np.all(np.abs(actions) <= 3.0)
    episodes = mujoco_expert.expert_episodes(policy, 2, 10, seed=0)
    assert episodes.returns.shape == (2,) and np.all(episodes.returns <= 10)


def test_gail_generator_steps_count_every_environment(monkeypatch, rng):
    pytest.importorskip("imitation")
    pytest.importorskip("gymnasium")
    use_tiny_ppo(monkeypatch, n_envs=2)
    system, demos = _pendulum_demos(rng, [50, 50])
    _, metrics = train_gail(system, demos, timesteps=300, seed=0)
    # rounds of one generator rollout, 64 steps in each of the 2 environments
    assert metrics["timesteps"] == 256
