"""MuJoCo systems: features, samplers, learned dynamics, the PPO expert cache and the missing extra.

Tests marked by the ``mujoco`` fixtures need the extra ``stlgan[mujoco]`` and skip cleanly without it;
the others (kinematics, samplers, error messages, lazy registry) run everywhere.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile

import numpy as np
import pytest
import torch

from stlgan.envs import get_system
from stlgan.envs._gym import MUJOCO_EXTRA_HINT, require_extra
from stlgan.envs.mujoco import (
    PendulumSystem,
    ReacherSystem,
    episode_lengths,
    reacher_fingertip,
)
from stlgan.envs.rollout import check_policy_fits, policy_input_size
from stlgan.errors import ArtifactError, StlganError
from tests.mujoco_support import use_tiny_ppo


@pytest.fixture
def extra():
    """Skip unless the MuJoCo extra is importable."""
    pytest.importorskip("gymnasium")
    pytest.importorskip("mujoco")
    pytest.importorskip("stable_baselines3")


@pytest.fixture
def tiny_settings(monkeypatch):
    """A PPO expert trained in ~100 steps: enough to exercise the cache, not to balance anything."""
    use_tiny_ppo(monkeypatch)


# ---------------------------------------------------------------------- without the extra
def test_listing_and_building_the_systems_does_not_import_gymnasium():
    code = (
        "import sys, stlgan.envs as e; names = e.list_systems(); "
        "[e.get_system(n) for n in ('mujoco-pendulum', 'mujoco-reacher')]; "
        "print('mujoco-reacher' in names, 'gymnasium' in sys.modules, 'stable_baselines3' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["True", "False", "False"]


def test_interface_names_and_sizes():
    pendulum, reacher = get_system("mujoco-pendulum"), get_system("mujoco-reacher")
    assert pendulum.feature_names == ("p", "theta", "v", "omega") and pendulum.n_env == 0
    assert reacher.feature_names[-2:] == ("d_x", "d_y") and reacher.env_state_names == (
        "target_x",
        "target_y",
    )
    assert pendulum.horizon == reacher.horizon == 50
    assert reacher.control_low.tolist() == [-1.0, -1.0] and pendulum.control_high.tolist() == [3.0]


def test_a_missing_extra_names_the_extra_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "gymnasium", None)  # makes `import gymnasium` raise ImportError
    with pytest.raises(StlganError, match=r"pip install 'stlgan\[mujoco\]'"):
        require_extra("gymnasium")
    with pytest.raises(StlganError, match="MuJoCo extra"):
        PendulumSystem().simulate_policy(None, 2, seed=0)


def test_cli_without_the_extra_exits_2_with_the_install_line(cli, tmp_path, monkeypatch):
    # A stand-in `gymnasium` package that fails to import, first on the path: the extra is "absent".
    fake = tmp_path / "fake"
    (fake / "gymnasium").mkdir(parents=True)
    (fake / "gymnasium" / "__init__.py").write_text(
        "raise ImportError('simulated: gymnasium not installed')\n"
    )
    monkeypatch.setenv("PYTHONPATH", str(fake))
    monkeypatch.setenv("STLGAN_CACHE", str(tmp_path / "cache"))
    result = cli("generate", "mujoco-pendulum", "-n", "2", "-o", str(tmp_path / "d.npz"))
    assert result.exit_code == 2, result.stderr
    assert MUJOCO_EXTRA_HINT in result.stderr and "Traceback" not in result.stderr
    assert not (tmp_path / "d.npz").exists()


def test_reacher_features_are_the_arm_kinematics():
    reacher = ReacherSystem()
    theta = np.array([[0.3, -1.2], [2.0, 0.5]])
    x_ag = np.concatenate([np.cos(theta), np.sin(theta), np.zeros((2, 2))], axis=-1)[:, None, :]
    target = np.array([[0.05, -0.1], [-0.15, 0.02]])[:, None, :]
    feats = reacher.features(torch.tensor(x_ag), torch.tensor(target)).numpy()
    for i in range(2):
        tip = reacher_fingertip(*theta[i])
        assert np.allclose(feats[i, 0, 6:], np.array(tip) - target[i, 0])
        assert np.allclose(feats[i, 0, :6], x_ag[i, 0])


def test_reacher_policy_reads_the_state_and_the_fingertip_offset(rng):
    reacher = ReacherSystem()
    x_ag = torch.as_tensor(reacher.sample_initial_agent(5, rng))
    x_env = torch.as_tensor(reacher.sample_environment(5, rng)[:, 0])
    inputs = reacher.policy_input(x_ag, x_env)
    assert reacher.policy_input_names[-2:] == ("d_x", "d_y") and inputs.shape == (5, 10)
    assert policy_input_size(reacher) == 10
    assert torch.equal(inputs[:, :8], torch.cat([x_ag, x_env], dim=-1))
    feats = reacher.features(x_ag[:, None], x_env[:, None])[:, 0]
    assert torch.allclose(inputs[:, 8:], feats[:, 6:8])
    # a policy that reads only the state is refused, naming what it lacks
    from stlgan.nn.policy import LSTMPolicy

    with pytest.raises(ArtifactError, match=r"p.pt: the policy reads 8 inputs.*read 10 .*d_x, d_y"):
        check_policy_fits(LSTMPolicy(8, reacher.control_low, reacher.control_high), reacher, "p.pt")


def test_samplers_follow_gymnasium_reset(rng):
    pendulum, reacher = PendulumSystem(), ReacherSystem()
    x0 = pendulum.sample_initial_agent(200, rng)
    assert x0.shape == (200, 4) and np.abs(x0).max() <= 0.01
    assert pendulum.sample_environment(3, rng).shape == (3, 51, 0)
    r0 = reacher.sample_initial_agent(200, rng)
    assert np.allclose(r0[:, 0:2] ** 2 + r0[:, 2:4] ** 2, 1.0)
    assert np.abs(np.arctan2(r0[:, 2:4], r0[:, 0:2])).max() <= 0.1 and np.abs(r0[:, 4:]).max() <= 0.005
    env = reacher.sample_environment(300, rng)
    assert env.shape == (300, 51, 2) and np.linalg.norm(env[:, 0], axis=1).max() < 0.2
    assert np.array_equal(env[:, 0], env[:, -1])


def test_rollouts_need_a_fitted_dynamics_model():
    with pytest.raises(StlganError, match="fit_dynamics"):
        ReacherSystem().step(torch.zeros(1, 6), torch.zeros(1, 2))


def test_reacher_step_keeps_angles_on_the_unit_circle(rng):
    from stlgan.nn.dynamics import DynamicsModel

    torch.manual_seed(0)
    reacher = ReacherSystem(dynamics=DynamicsModel(6, 2, hidden=(8,)))
    with torch.no_grad():
        reacher.dynamics.delta_std.fill_(0.3)  # an untrained model with large errors
    x = torch.as_tensor(reacher.sample_initial_agent(5, rng), dtype=torch.float32)
    for _ in range(10):
        x = reacher.step(x, torch.ones(5, 2))
    assert torch.allclose(x[:, 0:2] ** 2 + x[:, 2:4] ** 2, torch.ones(5, 2), atol=1e-5)


def test_fit_dynamics_from_demonstrations_skips_padding(rng):
    pendulum = PendulumSystem()
    x = rng.normal(size=(6, 51, 4)) * 0.01
    demos = pendulum.make_demonstrations(
        x,
        np.zeros((6, 51, 0)),
        rng.uniform(-3, 3, size=(6, 50, 1)),
        np.ones(6),
        {"lengths": [50, 50, 50, 50, 50, 3]},
    )
    assert episode_lengths(demos).tolist() == [50] * 5 + [3]
    assert episode_lengths(demos.subset([5, 0])).tolist() == [3, 50]
    metrics = pendulum.fit_dynamics(demos, epochs=1)
    assert metrics["transitions"] == 5 * 50 + 3
    out = pendulum.step(torch.zeros(2, 4), torch.zeros(2, 1))
    assert out.shape == (2, 4) and torch.isfinite(out).all()


# ---------------------------------------------------------------------- with the extra
def test_reacher_features_match_the_simulator(extra):
    from stlgan.envs.mujoco_expert import run_episodes

    reacher = ReacherSystem()
    gen = np.random.default_rng(3)
    episodes = run_episodes(
        "mujoco-reacher", lambda o, _t: gen.uniform(-1, 1, (o.shape[0], 2)), 3, 50, seed=5
    )
    demos = reacher.episodes_to_demonstrations(episodes, -np.ones(3), {"kind": "random"})
    # gymnasium's d lags one MuJoCo sub-step behind the angles; ours is the exact kinematics.
    assert np.abs(demos.features[..., 6:] - episodes.observations[..., 8:10]).max() < 0.01
    assert np.abs(reacher.observations(demos) - episodes.observations).max() < 0.01
    assert np.allclose(demos.meta["rewards"], episodes.returns, atol=1e-5)


def test_expert_cache_round_trip_corruption_and_retrain(extra, tiny_settings, tmp_path):
    from stlgan.envs.mujoco_expert_cache import cache_paths, get_expert, load_cached_expert

    assert load_cached_expert("mujoco-pendulum", tmp_path) is None
    expert, trained = get_expert("mujoco-pendulum", cache_dir=tmp_path, seed=1)
    assert trained
    again, trained_again = get_expert("mujoco-pendulum", cache_dir=tmp_path)
    assert not trained_again
    obs = np.random.default_rng(0).normal(size=(5, 4)) * 0.05
    assert np.array_equal(expert.act(obs), again.act(obs))
    assert np.all(np.abs(expert.act(obs)) <= 3.0)

    bundle, manifest = cache_paths("mujoco-pendulum", tmp_path)
    data = bytearray(bundle.read_bytes())
    data[len(data) // 2] ^= 0xFF
    bundle.write_bytes(bytes(data))
    with pytest.raises(ArtifactError, match=r"corrupt expert.*--retrain"):
        get_expert("mujoco-pendulum", cache_dir=tmp_path)
    fresh, retrained = get_expert("mujoco-pendulum", cache_dir=tmp_path, retrain=True)
    assert retrained and load_cached_expert("mujoco-pendulum", tmp_path) is not None

    manifest.unlink()
    with pytest.raises(ArtifactError, match="incomplete expert cache"):
        load_cached_expert("mujoco-pendulum", tmp_path)


def test_expert_trains_on_several_environments_and_records_its_settings(extra, monkeypatch, tmp_path):
    from stlgan.envs.mujoco_expert import train_expert

    use_tiny_ppo(monkeypatch, n_envs=3)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # where SB3 would make its log folder
    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    seen = []
    expert = train_expert("mujoco-reacher", timesteps=100, progress=seen.append)
    assert [p.name for p in tmp_path.glob("SB3-*")] == []  # no /tmp/SB3-<date> folder left behind
    # whole rollouts of 64 steps in each of the 3 environments: at least the 100 asked for
    assert expert.info["timesteps"] == 192
    assert expert.info["settings"] == {
        "n_steps": 64,
        "batch_size": 32,
        "n_epochs": 1,
        "net_arch": [8],
        "n_envs": 3,
    }
    assert {e.phase for e in seen} == {"ppo"} and (seen[-1].done, seen[-1].total) == (100, 100)
    assert expert.act(np.zeros((2, 11))).shape == (2, 2)


def test_expert_demonstrations_and_policy_in_the_real_simulator(extra, tiny_settings, tmp_path, rng):
    from stlgan.envs.rollout import rollout
    from stlgan.nn.policy import LSTMPolicy

    reacher = ReacherSystem(cache_dir=str(tmp_path))
    demos = reacher.expert(4, rng)
    assert demos.features.shape == (4, 51, 8) and demos.actions.shape == (4, 50, 2)
    assert demos.states.shape == (4, 51, 8) and demos.env == "mujoco-reacher"
    assert len(demos.meta["rewards"]) == 4 and demos.meta["lengths"] == [50] * 4
    assert np.abs(demos.actions).max() <= 1.0

    reacher.fit_dynamics(demos, epochs=2)
    policy = LSTMPolicy(10, reacher.control_low, reacher.control_high, hidden_size=8, num_layers=1)
    x_ag, actions, feats = rollout(
        reacher, policy, reacher.agent_initial_from_demos(demos), reacher.env_from_demos(demos)
    )
    feats.sum().backward()
    assert feats.shape == (4, 51, 8) and policy.head.weight.grad is not None

    episodes, sim_x_ag, sim_env = reacher.simulate_policy(policy, 3, seed=0)
    assert episodes.returns.shape == (3,) and np.all(episodes.returns < 0)
    assert sim_x_ag.shape == (3, 51, 6) and sim_env.shape == (3, 51, 2)


def test_pendulum_episodes_are_padded_after_the_pole_falls(extra):
    from stlgan.envs.mujoco_expert import run_episodes

    # Full force one way topples the pole within 50 steps; the rest is padding.
    episodes = run_episodes("mujoco-pendulum", lambda o, _t: np.full((o.shape[0], 1), 3.0), 2, 50, seed=0)
    length = int(episodes.lengths[0])
    assert length < 50 and episodes.returns[0] == length
    assert np.array_equal(episodes.observations[0, length], episodes.observations[0, -1])
    assert np.all(episodes.actions[0, length:] == 0)


def test_evaluate_policy_runs_mujoco_systems_in_the_simulator_and_reports_reward(extra):
    from stlgan.evaluate import evaluate_policy
    from stlgan.formula import parse
    from stlgan.nn.policy import LSTMPolicy

    pendulum = PendulumSystem()  # no dynamics model: evaluation never uses the learned model
    policy = LSTMPolicy(4, pendulum.control_low, pendulum.control_high, hidden_size=8, num_layers=1)
    result = evaluate_policy(pendulum, policy, parse("G[0,50] (theta < 0.2 & theta > -0.2)"), n=3, seed=0)
    assert result["n"] == 3 and 0.0 <= result["success_rate"] <= 1.0
    assert 1.0 <= result["reward_mean"] <= 50.0 and result["reward_std"] >= 0.0
    # A pole kept upright for all 50 steps earns 50 and satisfies the formula, and only then.
    rewards, feats, _ = pendulum.evaluate_in_simulator(policy, 3, 0)
    upright = np.all(np.abs(feats[:, :, 1]) < 0.2, axis=1)
    assert np.array_equal(rewards == 50.0, upright)


@pytest.mark.parametrize("system", [PendulumSystem(), ReacherSystem()], ids=lambda s: s.name)
def test_episodes_can_start_from_given_observations(extra, system):
    """Episodes started from recorded first observations replay them (used to pair a policy's
    real trajectories with the demonstrations for selection)."""
    from stlgan.envs.mujoco_expert import run_episodes
    from stlgan.nn.policy import LSTMPolicy

    gen = np.random.default_rng(1)
    m = system.n_controls
    recorded = run_episodes(system.name, lambda o, _t: gen.uniform(-1, 1, (o.shape[0], m)), 3, 50, seed=11)
    first = recorded.observations[:, 10]  # states no reset would produce
    policy = LSTMPolicy(policy_input_size(system), system.control_low, system.control_high, hidden_size=8)
    episodes, _, _ = system.simulate_policy(policy, 3, seed=0, initial_observations=first)
    # (the reacher's recorded d_x, d_y lag one sub-step, ~1e-6, behind the state just set)
    assert np.allclose(episodes.observations[:, 0], first, atol=1e-4)
    elsewhere, _, _ = system.simulate_policy(policy, 3, seed=0)
    assert not np.allclose(elsewhere.observations[:, 0], first)
    with pytest.raises(StlganError, match="expected 3 states"):
        run_episodes(
            system.name, lambda o, _t: np.zeros((3, m)), 3, 5, seed=0, initial_qstates=(first[:2], first[:2])
        )
