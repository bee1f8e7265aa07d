"""Behavioural cloning: reproduces the recorded actions under teacher forcing; bad data is refused."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from stlgan.envs import get_system
from stlgan.envs.rollout import split_states
from stlgan.errors import ConfigError, SchemaError
from stlgan.train.bc import BCConfig, train_bc


@pytest.fixture(scope="module")
def demos():
    return get_system("navigation").expert(12, np.random.default_rng(3))


def test_cloning_fits_the_expert_actions_better_than_the_untrained_policy(demos):
    system = get_system("navigation")
    cfg = BCConfig(epochs=30, batch_size=6, hidden_size=16, num_layers=1, val_split=0.0, lr=1e-2)
    policy, metrics = train_bc(system, demos, config=cfg, seed=0)
    untrained, _ = train_bc(system, demos, config=cfg.replace(epochs=1, lr=1e-9), seed=0)
    x_ag, x_env = split_states(system, demos)
    states = torch.as_tensor(np.concatenate([x_ag, x_env], -1)[:, :-1], dtype=torch.float32)
    actions = torch.as_tensor(demos.actions, dtype=torch.float32)
    with torch.no_grad():
        trained_mse = float(((policy(states) - actions) ** 2).mean())
        untrained_mse = float(((untrained(states) - actions) ** 2).mean())
    assert trained_mse < 0.5 * untrained_mse
    assert metrics["train_mse"] == pytest.approx(trained_mse, rel=0.5)


def test_validation_split_keeps_the_best_epoch(demos):
    cfg = BCConfig(epochs=4, batch_size=6, hidden_size=8, num_layers=1, val_split=0.25)
    seen = []
    _, metrics = train_bc(get_system("navigation"), demos, config=cfg, seed=1, progress=seen.append)
    assert 1 <= metrics["best_epoch"] <= 4 and np.isfinite(metrics["val_mse"])
    assert [(e.phase, e.done, e.total) for e in seen] == [("bc", k, 4) for k in range(1, 5)]
    assert set(seen[-1].metrics) == {"train_mse", "val_mse"}


def test_demonstrations_without_actions_or_of_another_system_are_refused(demos):
    navigation = get_system("navigation")
    with pytest.raises(SchemaError, match="actions"):
        train_bc(navigation, dataclasses.replace(demos, actions=None), config=BCConfig(epochs=1))
    with pytest.raises(SchemaError, match="driving"):
        train_bc(get_system("driving"), demos, config=BCConfig(epochs=1))


def test_config_rejects_bad_values():
    with pytest.raises(ConfigError, match="val_split"):
        BCConfig(val_split=1.5)
    with pytest.raises(ConfigError, match="epoch: unknown key; known keys: epochs"):
        BCConfig.from_dict({"epoch": 2})
