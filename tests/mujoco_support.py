"""Test support for the MuJoCo extra: a PPO small enough to train in a test."""

from __future__ import annotations

import pytest


def use_tiny_ppo(monkeypatch: pytest.MonkeyPatch, n_envs: int = 1) -> None:
    """Make every MuJoCo system's PPO (expert and GAIL generator) train in ~100 steps
    (rollouts of ``64 · n_envs`` steps).

    Enough to exercise training, caching and loading, not to balance a pole.
    """
    from stlgan.envs import mujoco_expert

    tiny = mujoco_expert.PPOSettings(
        timesteps=64, ppo={"n_steps": 64, "batch_size": 32, "n_epochs": 1}, net_arch=(8,), n_envs=n_envs
    )
    for name in ("mujoco-pendulum", "mujoco-reacher"):
        monkeypatch.setitem(mujoco_expert.EXPERT_SETTINGS, name, tiny)
