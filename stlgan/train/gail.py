"""The GAIL baseline of the MuJoCo case studies (paper §5.2, Table 2), from the ``imitation`` library.

GAIL (Ho & Ermon, 2016) trains a discriminator ``D(o, a)`` to tell expert transitions from the
policy's and a PPO generator to maximise the discriminator's confusion, all in the real
simulator. It learns from the same demonstrations as stlgan (their observations and actions),
and needs the extra ``stlgan[mujoco]``.

The generator's PPO uses the same hyperparameters as the system's PPO expert
(:data:`stlgan.envs.mujoco_expert.EXPERT_SETTINGS`); the discriminator is imitation's
``BasicRewardNet`` with running input normalisation. The trained policy is returned as a
:class:`~stlgan.envs.mujoco_expert.PPOExpert` (deterministic actor on raw observations), so it is
saved, loaded and evaluated exactly as the expert is.
"""

from __future__ import annotations

import tempfile
import time
from typing import Any

import numpy as np
import torch

from stlgan.data import Demonstrations
from stlgan.envs._gym import require_extra
from stlgan.envs.base import LearnedDynamicsSystem, System
from stlgan.envs.mujoco import episode_lengths
from stlgan.envs.mujoco_expert import EXPERT_SETTINGS, PPOExpert, make_env, new_ppo
from stlgan.errors import SchemaError, StlganError
from stlgan.progress import Progress, report

#: Default GAIL training steps (generator environment steps) per system.
GAIL_TIMESTEPS = {"mujoco-pendulum": 60_000, "mujoco-reacher": 300_000}


def demonstration_transitions(system: LearnedDynamicsSystem, demos: Demonstrations) -> dict[str, np.ndarray]:
    """The demonstrations as flat observation transitions for imitation.

    Returns:
        ``{"obs", "acts", "next_obs", "dones"}`` with ``[K, obs_dim]``, ``[K, m]``,
        ``[K, obs_dim]``, ``[K]`` (float32 / bool); padding after an early termination
        (``meta["lengths"]``) is left out and the last real step is marked done.

    Raises:
        SchemaError: demonstrations of another system, or without states or actions.
    """
    if demos.actions is None:
        raise SchemaError("GAIL needs demonstrations with actions")
    obs = system.observations(demos)  # checks the states are this system's
    horizon = demos.horizon
    lengths = episode_lengths(demos)
    keep = np.arange(horizon)[None, :] < lengths[:, None]
    dones = np.arange(horizon)[None, :] == (lengths[:, None] - 1)
    return {
        "obs": obs[:, :-1][keep].astype(np.float32),
        "acts": np.asarray(demos.actions)[keep].astype(np.float32),
        "next_obs": obs[:, 1:][keep].astype(np.float32),
        "dones": dones[keep],
    }


def train_gail(
    system: System,
    demos: Demonstrations,
    *,
    timesteps: int | None = None,
    seed: int = 0,
    progress: Progress | None = None,
) -> tuple[PPOExpert, dict[str, Any]]:
    """Train GAIL on the positive demonstrations of a MuJoCo system.

    Args:
        system: a :class:`~stlgan.envs.mujoco.MujocoSystem`.
        demos: its demonstrations (only label +1 rows are used).
        timesteps: generator environment steps (default :data:`GAIL_TIMESTEPS`).
        seed: seeds PPO, the discriminator and the environment.
        progress: ``"gail"`` events (timesteps done of all) after each GAIL round.

    Returns:
        ``(policy, metrics)``: the trained deterministic actor and ``{"timesteps", "seconds",
        "demonstrations"}``.
    """
    require_extra("imitation", "the GAIL baseline")
    # the optional MuJoCo extra, loaded only when GAIL trains
    from imitation.algorithms.adversarial.gail import GAIL
    from imitation.data import types
    from imitation.rewards.reward_nets import BasicRewardNet
    from imitation.util import logger as imit_logger
    from imitation.util import networks
    from imitation.util.networks import RunningNorm
    from stable_baselines3.common.vec_env import DummyVecEnv

    if system.name not in EXPERT_SETTINGS or not isinstance(system, LearnedDynamicsSystem):
        raise StlganError(f"GAIL runs on the MuJoCo systems {sorted(EXPERT_SETTINGS)}, not {system.name!r}")
    positives = demos.positives()
    if len(positives.labels) == 0:
        raise SchemaError("GAIL needs positive (expert) demonstrations; the file has none")
    flat = demonstration_transitions(system, positives)
    transitions = types.Transitions(
        obs=flat["obs"],
        acts=flat["acts"],
        infos=np.array([{}] * len(flat["obs"])),
        next_obs=flat["next_obs"],
        dones=flat["dones"],
    )
    total = int(timesteps if timesteps is not None else GAIL_TIMESTEPS[system.name])
    if total < 1:
        raise StlganError(f"GAIL training steps must be positive, got {total}")
    settings = EXPERT_SETTINGS[system.name]
    torch.manual_seed(seed)
    started = time.perf_counter()
    venv = DummyVecEnv([lambda: make_env(system.name)] * settings.n_envs)
    learner = new_ppo(system.name, venv, seed)
    reward_net = BasicRewardNet(venv.observation_space, venv.action_space, normalize_input_layer=RunningNorm)
    n_steps = int(settings.ppo.get("n_steps", 2048)) * settings.n_envs  # one PPO rollout
    obs_dim = int(np.prod(venv.observation_space.shape or (1,)))
    with tempfile.TemporaryDirectory(prefix="stlgan-gail-") as log_dir:
        trainer = GAIL(
            demonstrations=transitions,
            demo_batch_size=min(1024, len(transitions)),
            gen_replay_buffer_capacity=n_steps,
            n_disc_updates_per_round=8,
            venv=venv,
            gen_algo=learner,
            reward_net=reward_net,
            allow_variable_horizon=True,
            log_dir=log_dir,
            custom_logger=imit_logger.configure(log_dir, format_strs=[]),
        )
        # imitation's own ``train`` draws a tqdm bar on stderr; this is the same loop (generator
        # round, then discriminator updates in training mode), reporting through ``progress``.
        rounds = total // trainer.gen_train_timesteps
        if rounds < 1:
            raise StlganError(
                f"GAIL needs at least {trainer.gen_train_timesteps} steps (one PPO rollout), got {total}"
            )
        for r in range(rounds):
            trainer.train_gen(trainer.gen_train_timesteps)
            for _ in range(trainer.n_disc_updates_per_round):
                with networks.training(trainer.reward_train):
                    trainer.train_disc()
            trainer.logger.dump(trainer._global_step)
            report(progress, "gail", (r + 1) * trainer.gen_train_timesteps, total)
    policy = PPOExpert(
        system.name,
        learner.policy.state_dict(),
        np.zeros(obs_dim),
        # Unit variance less SB3's epsilon and no clipping: the actor sees the raw observations.
        np.full(obs_dim, 1.0 - 1e-8),
        settings.net_arch,
        {"algorithm": "GAIL (imitation)", "timesteps": total, "seed": seed},
        obs_clip=None,
    )
    venv.close()
    metrics = {
        "timesteps": rounds * n_steps,
        "seconds": round(time.perf_counter() - started, 1),
        "demonstrations": int(len(positives.labels)),
    }
    return policy, metrics
