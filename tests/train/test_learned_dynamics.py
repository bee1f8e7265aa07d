"""The adversarial loop through learned dynamics, refitted on real-simulator rollouts (needs the extra)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from stlgan.config import LearnedDynamicsConfig
from stlgan.envs.mujoco import PendulumSystem
from stlgan.errors import ArtifactError, StlganError
from stlgan.train.learned_dynamics import run_with_learned_dynamics
from tests.configs import tiny_policy
from tests.mujoco_support import use_tiny_ppo


def _tiny_config():
    from stlgan.train.adversarial import AdversarialConfig

    return AdversarialConfig(
        iterations=1,
        inference={"epochs": 2, "eval_every": 1, "val_split": 0.5},
        policy=tiny_policy(steps=2, batch_size=4, eval_size=4),
    )


def test_systems_with_known_dynamics_are_refused(tmp_path):
    from stlgan.envs import get_system

    with pytest.raises(StlganError, match="known dynamics"):
        run_with_learned_dynamics(get_system("navigation"), None, tmp_path / "run")


def test_two_rounds_refit_the_model_on_real_rollouts(tmp_path, monkeypatch):
    pytest.importorskip("gymnasium")
    pytest.importorskip("stable_baselines3")
    from stlgan.nn.dynamics import load_dynamics

    use_tiny_ppo(monkeypatch)
    system = PendulumSystem(cache_dir=str(tmp_path / "cache"))
    demos = system.expert(10, np.random.default_rng(0))
    config = _tiny_config()
    run = tmp_path / "run"
    result = run_with_learned_dynamics(
        system,
        demos,
        run,
        config=config,
        seed=0,
        settings=LearnedDynamicsConfig(
            rounds=2, real_rollouts=3, dynamics_epochs=1, exploration_episodes=2, selection_episodes=4
        ),
    )
    assert result["iterations"] == 2
    assert system.dynamics is None  # the loop fitted its own model, not the caller's system
    fits = json.loads((run / "dynamics.json").read_text())["fits"]
    assert [f["round"] for f in fits] == [0, 1]
    # the first fit already sees the random-control episodes (a falling pole: short episodes)
    assert 0 < fits[0]["real_transitions"] <= 2 * 50
    added = fits[1]["real_transitions"] - fits[0]["real_transitions"]
    assert 0 < added <= 3 * 50 and fits[1]["transitions"] == fits[0]["transitions"] + added
    # best/ is the iteration whose real-simulator trajectories are closest to the demonstrations
    selection = json.loads((run / "dynamics.json").read_text())["simulator_selection"]
    assert [s["iteration"] for s in selection] == [0, 1]
    scores = [s["simulator_dtw_score"] for s in selection]
    assert all(score < 0 for score in scores)
    assert result["best_iteration"] == int(np.argmax(scores))
    assert json.loads((run / "best" / "best.json").read_text())["iteration"] == result["best_iteration"]
    model, meta = load_dynamics(run / "dynamics.pt")
    assert meta["system"] == "mujoco-pendulum" and model.n_states == 4


def test_an_interrupted_run_resumes_through_the_same_models(tmp_path, monkeypatch):
    pytest.importorskip("gymnasium")
    pytest.importorskip("stable_baselines3")
    use_tiny_ppo(monkeypatch)
    cache = str(tmp_path / "cache")
    demos = PendulumSystem(cache_dir=cache).expert(10, np.random.default_rng(0))
    settings = {
        "settings": LearnedDynamicsConfig(
            rounds=2, real_rollouts=3, dynamics_epochs=1, exploration_episodes=2, selection_episodes=4
        )
    }

    class Interrupted(Exception):
        pass

    fits_seen = []

    def stop_at_the_refit(event):
        if event.phase == "dynamics":
            fits_seen.append(event.iteration)
            if len(fits_seen) == 2:  # the first fit went by; stop before the refit
                raise Interrupted

    whole = run_with_learned_dynamics(
        PendulumSystem(cache_dir=cache), demos, tmp_path / "whole", config=_tiny_config(), seed=3, **settings
    )
    cut = tmp_path / "cut"
    with pytest.raises(Interrupted):
        run_with_learned_dynamics(
            PendulumSystem(cache_dir=cache), demos, cut, config=_tiny_config(), seed=3,
            progress=stop_at_the_refit, **settings,
        )  # fmt: skip
    assert (cut / "metrics.jsonl").read_text().count("\n") == 1 and not (cut / "iter_001").exists()
    with pytest.raises(ArtifactError, match="--resume"):
        run_with_learned_dynamics(
            PendulumSystem(cache_dir=cache), demos, cut, config=_tiny_config(), **settings
        )
    # resumed with other settings: the run's own (run.json) are used
    other = LearnedDynamicsConfig(rounds=5)
    resumed = run_with_learned_dynamics(
        PendulumSystem(cache_dir=cache), demos, cut, resume=True, settings=other
    )
    assert resumed["iterations"] == 2
    drop = ("seconds", "train_seconds")
    for a, b in zip(whole["metrics"], resumed["metrics"], strict=True):
        assert {k: v for k, v in a.items() if k not in drop} == {k: v for k, v in b.items() if k not in drop}
    assert [f["train_mse"] for f in whole["dynamics"]] == [f["train_mse"] for f in resumed["dynamics"]]
    assert whole["simulator_selection"] == resumed["simulator_selection"]
    assert json.loads((cut / "run.json").read_text())["learned_dynamics"]["rounds"] == 2
    plain = tmp_path / "plain"  # a run folder without the procedure's settings
    plain.mkdir()
    (plain / "run.json").write_text((cut / "run.json").read_text().replace("learned_dynamics", "other"))
    with pytest.raises(ArtifactError, match="not a run with learned dynamics"):
        run_with_learned_dynamics(PendulumSystem(cache_dir=cache), demos, plain, resume=True)


def test_the_adversarial_loop_fits_unknown_dynamics_from_the_demonstrations_first(tmp_path, rng):
    from stlgan.train.adversarial import run_adversarial

    class Fitted(Exception):
        pass

    system = PendulumSystem()
    calls = []

    def fit(demos, *, seed):
        calls.append((len(demos.labels), seed))
        raise Fitted  # stop before the (slow) loop itself

    system.fit_dynamics = fit
    demos = system.make_demonstrations(
        rng.normal(size=(3, 51, 4)) * 0.01, np.zeros((3, 51, 0)), np.zeros((3, 50, 1)), np.ones(3), {}
    )
    with pytest.raises(Fitted):
        run_adversarial(system, demos, tmp_path / "run", seed=7)
    assert calls == [(3, 7)]
    assert not (tmp_path / "run").exists()  # stopped before its run.json: no folder left behind
