"""`stlgan generate` for the MuJoCo systems: the verified expert cache through the CLI (needs the extra)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.cli.support import run_main
from tests.mujoco_support import use_tiny_ppo


@pytest.fixture
def cached_expert(tmp_path, monkeypatch):
    """A tiny PPO pendulum expert stored in a fresh cache folder (trained in-process, ~100 steps)."""
    pytest.importorskip("gymnasium")
    pytest.importorskip("stable_baselines3")
    from stlgan.envs.mujoco_expert import train_expert
    from stlgan.envs.mujoco_expert_cache import store_expert

    use_tiny_ppo(monkeypatch)
    cache = tmp_path / "cache"
    store_expert(train_expert("mujoco-pendulum", seed=0), cache)
    return cache


def test_generate_uses_the_cached_expert(cli, cached_expert, tmp_path):
    out = tmp_path / "demos.npz"
    result = cli("generate", "mujoco-pendulum", "-n", "3", "--cache", str(cached_expert), "-o", str(out))
    assert result.exit_code == 0, result.stderr
    from stlgan.data import load_demonstrations

    demos = load_demonstrations(out)
    assert demos.env == "mujoco-pendulum" and demos.features.shape == (3, 51, 4)
    assert demos.meta["expert"]["trained_now"] is False and len(demos.meta["rewards"]) == 3
    assert np.isclose(demos.meta["reward_mean"], np.mean(demos.meta["rewards"]))


def test_a_corrupt_cached_expert_is_refused_and_names_retrain(cli, cached_expert, tmp_path):
    bundle = cached_expert / "mujoco-pendulum.pt"
    manifest = json.loads((cached_expert / "mujoco-pendulum.json").read_text())
    bundle.write_bytes(bundle.read_bytes()[:-10] + b"0123456789")
    out = tmp_path / "demos.npz"
    result = cli("generate", "mujoco-pendulum", "-n", "2", "--cache", str(cached_expert), "-o", str(out))
    assert result.exit_code == 2
    assert (
        "corrupt expert" in result.stderr
        and "--retrain" in result.stderr
        and "Traceback" not in result.stderr
    )
    assert not out.exists()
    # The refused files are left for the user to inspect or replace with --retrain.
    assert json.loads((cached_expert / "mujoco-pendulum.json").read_text()) == manifest


def test_cache_options_are_refused_for_other_systems(cli, tmp_path):
    result = cli("generate", "navigation", "-n", "2", "--retrain", "-o", str(tmp_path / "d.npz"))
    assert result.exit_code == 2 and "MuJoCo systems only" in result.stderr
    result = cli("generate", "navigation", "-n", "2", "--train-more", "5", "-o", str(tmp_path / "d.npz"))
    assert result.exit_code == 2 and "MuJoCo systems only" in result.stderr


def test_train_more_continues_the_cached_expert_and_replaces_it(cli, cached_expert, tmp_path):
    from stlgan.envs.mujoco_expert_cache import load_cached_expert

    before = load_cached_expert("mujoco-pendulum", cached_expert)
    out = tmp_path / "demos.npz"
    args = ("generate", "mujoco-pendulum", "-n", "2", "--cache", str(cached_expert), "-o", str(out))
    result = cli(*args, "--train-more", "64")
    assert result.exit_code == 0, result.stderr
    manifest = json.loads((cached_expert / "mujoco-pendulum.json").read_text())
    (more,) = manifest["continued"]  # whole PPO rollouts: at least the 64 steps asked for
    assert more >= 64 and manifest["timesteps"] == before.info["timesteps"] + more
    assert manifest["seed"] == before.info["seed"]
    from stlgan.data import load_demonstrations

    assert load_demonstrations(out).meta["expert"]["trained_now"] is True
    after = load_cached_expert("mujoco-pendulum", cached_expert)  # the checksum matches
    # continued from the cached weights and statistics, not from scratch
    assert not np.array_equal(after.obs_mean, before.obs_mean)
    changed = [
        not np.allclose(a.detach().numpy(), b.detach().numpy())
        for a, b in zip(after.policy.state_dict().values(), before.policy.state_dict().values(), strict=True)
    ]
    assert any(changed)
    bad = cli(*args, "--train-more", "0")
    assert bad.exit_code == 2 and "--train-more must be a positive" in bad.stderr


def test_evaluate_reports_the_environment_reward(cli, tmp_path):
    pytest.importorskip("gymnasium")
    from stlgan.envs.mujoco import PendulumSystem
    from stlgan.nn.policy import LSTMPolicy, save_policy

    system = PendulumSystem()
    policy = LSTMPolicy(4, system.control_low, system.control_high, hidden_size=8, num_layers=1)
    save_policy(tmp_path / "p.pt", policy, {"system": system.name, "state_names": list(system.state_names)})
    (tmp_path / "f.stl").write_text("G[0,50] (theta < 0.2 & theta > -0.2)\n")
    args = (
        "evaluate",
        str(tmp_path / "p.pt"),
        "--env",
        "mujoco-pendulum",
        "--formula",
        str(tmp_path / "f.stl"),
    )
    result = cli(*args, "-n", "3", "--json")
    assert result.exit_code == 0, result.stderr
    report = json.loads(result.stdout)
    assert 1.0 <= report["reward_mean"] <= 50.0 and report["reward_std"] >= 0.0 and report["n"] == 3
    text = cli(*args, "-n", "2")
    assert text.exit_code == 0 and "reward:" in text.stdout


def test_adversarial_on_learned_dynamics_refits_selects_in_the_simulator_and_resumes(
    cli, monkeypatch, tmp_path
):
    pytest.importorskip("gymnasium")
    pytest.importorskip("stable_baselines3")
    import yaml

    from stlgan.data import save_demonstrations
    from stlgan.envs.mujoco import PendulumSystem

    use_tiny_ppo(monkeypatch)
    demos = tmp_path / "demos.npz"
    save_demonstrations(
        demos, PendulumSystem(cache_dir=str(tmp_path / "cache")).expert(6, np.random.default_rng(0))
    )
    config = tmp_path / "tiny.yaml"
    config.write_text(
        yaml.safe_dump(
            {
                "iterations": 2,
                "inference": {"epochs": 2, "eval_every": 1, "val_split": 0.5},
                "policy": {"steps": 2, "batch_size": 4, "hidden_size": 8, "num_layers": 1, "eval_every": 0},
            }
        )
    )
    run = tmp_path / "run"
    small = ("--real-rollouts", "2", "--exploration-episodes", "2", "--selection-episodes", "3")
    base = ("adversarial", str(demos), "--env", "mujoco-pendulum", "-o", str(run), "-c", str(config))
    result = cli(*base, "--refit-every", "1", *small, "--dynamics-epochs", "1", "--json")
    assert result.exit_code == 0, result.stderr
    report = json.loads(result.stdout)
    assert [f["round"] for f in report["dynamics"]] == [0, 1]  # one refit between the 2 iterations
    scores = [s["simulator_dtw_score"] for s in report["simulator_selection"]]
    assert len(scores) == 2 and report["best_iteration"] == int(np.argmax(scores))
    assert json.loads((run / "best" / "best.json").read_text())["iteration"] == report["best_iteration"]
    again = cli("adversarial", str(demos), "--env", "mujoco-pendulum", "-o", str(run), "--resume", "--json")
    assert again.exit_code == 0, again.stderr
    assert json.loads(again.stdout)["simulator_selection"] == report["simulator_selection"]
    # bad combinations: one clear line each, exit 2
    for args, message in (
        (("-o", str(run), "--resume", "--real-rollouts", "5"), "keeps its own settings"),
        (("-o", str(tmp_path / "other"), "--refit-every", "3"), "divisor of the 2 iterations"),
    ):
        refused = cli("adversarial", str(demos), "--env", "mujoco-pendulum", "-c", str(config), *args)
        assert refused.exit_code == 2 and message in refused.stderr and "Traceback" not in refused.stderr
    assert not (tmp_path / "other").exists()
    nav = cli(
        "adversarial", str(demos), "--env", "navigation", "-o", str(tmp_path / "nav"), "--refit-every", "1"
    )
    assert nav.exit_code == 2 and "only for systems with learned dynamics" in nav.stderr


def test_evaluate_without_a_formula_reports_the_reward_and_the_runs_own_formula(capsys, tmp_path):
    pytest.importorskip("gymnasium")
    from stlgan.envs.mujoco import PendulumSystem
    from stlgan.nn.policy import LSTMPolicy, save_policy
    from stlgan.runs import write_run

    system = PendulumSystem()
    policy = LSTMPolicy(4, system.control_low, system.control_high, hidden_size=8, num_layers=1)
    meta = {"system": system.name, "state_names": list(system.state_names)}
    run = tmp_path / "run"
    save_policy(run / "best" / "policy.pt", policy, meta)
    (run / "best" / "formula.stl").write_text("G[0,50] (theta < 0.2 & theta > -0.2)\n")
    write_run(run, {"kind": "adversarial", "env": system.name})
    code, out, err = run_main(capsys, "evaluate", str(run), "--env", "mujoco-pendulum", "-n", "2", "--json")
    assert code == 0, err
    report = json.loads(out)
    from stlgan.formula import parse

    assert parse(report["formula"]) == parse("G[0,50] (theta < 0.2 & theta > -0.2)")
    assert report["formula_source"] == str(run / "best" / "formula.stl")
    assert report["n"] == 2 and 0.0 <= report["success_rate"] <= 1.0 and report["reward_mean"] >= 1.0
    code, out, _ = run_main(capsys, "evaluate", str(run), "--env", "mujoco-pendulum", "-n", "2")
    assert code == 0 and "reward:" in out and "success" in out
    # a bare policy file with no formula of its own: the reward alone
    save_policy(tmp_path / "bare.pt", policy, meta)
    bare = ("evaluate", str(tmp_path / "bare.pt"), "--env", "mujoco-pendulum", "-n", "2")
    code, out, err = run_main(capsys, *bare, "--json")
    assert code == 0, err
    report = json.loads(out)
    assert report["formula"] is None and report["formula_source"] is None and "success_rate" not in report
    assert report["n"] == 2 and report["reward_mean"] >= 1.0
    code, out, _ = run_main(capsys, *bare)
    assert code == 0 and "formula: none" in out and "reward:" in out
