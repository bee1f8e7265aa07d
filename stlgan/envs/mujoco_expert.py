"""PPO experts for the MuJoCo systems (paper §5.2): training and recording episodes.

The paper first trains PPO on each task and records 1000 expert trajectories, truncated or padded
to 50 steps. This module trains that expert with stable-baselines3 and records episodes with it;
:mod:`stlgan.envs.mujoco_expert_cache` keeps trained experts in a verified cache folder so
``stlgan generate`` does not retrain them every time.

An expert is saved as an stlgan bundle (:func:`stlgan.artifacts.save_bundle`: plain tensors read
back with ``weights_only=True``, JSON metadata) holding the policy network's weights and the
observation-normalisation statistics. stable-baselines3's own ``.zip`` files contain pickles,
which would run code on load; stlgan never writes or reads them.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from stlgan.artifacts import load_bundle, save_bundle
from stlgan.envs._gym import gym_id, require_extra
from stlgan.errors import ArtifactError, StlganError
from stlgan.progress import Progress, report

EXPERT_KIND = "stlgan.ppo-expert"


#: SB3's VecNormalize defaults, reproduced when the expert acts outside SB3.
_OBS_CLIP = 10.0
_OBS_EPS = 1e-8


@dataclass(frozen=True)
class PPOSettings:
    """How the PPO expert of one system is trained.

    Attributes:
        timesteps: environment steps of PPO training.
        ppo: keyword arguments of ``stable_baselines3.PPO`` (hyperparameters).
        net_arch: hidden layer sizes of the policy and value networks.
        n_envs: environments stepped side by side (one process); a PPO rollout is
            ``n_steps · n_envs`` steps.
    """

    timesteps: int
    ppo: dict[str, Any] = field(default_factory=dict)
    net_arch: tuple[int, ...] = (64, 64)
    n_envs: int = 1

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable, for the expert's manifest."""
        return {**self.ppo, "net_arch": list(self.net_arch), "n_envs": self.n_envs}


#: Per-system PPO settings. The reacher's: 8 environments side by side, rollouts of 2048 steps
#: in minibatches of 256, 10 epochs, γ = 0.95 (its 50-step episodes want a short horizon). On
#: this machine they reach about −4.1 in 300 000 steps (95 s on one core), where the RL
#: Baselines3 Zoo's (one environment, minibatches of 32) stopped at −4.6 after 2 million
#: (docs/benchmarks.md).
EXPERT_SETTINGS: dict[str, PPOSettings] = {
    "mujoco-pendulum": PPOSettings(
        timesteps=60_000,
        ppo={"n_steps": 1024, "batch_size": 64, "n_epochs": 10, "learning_rate": 3e-4, "gamma": 0.99},
    ),
    "mujoco-reacher": PPOSettings(
        timesteps=1_000_000,
        ppo={
            "n_steps": 256,
            "batch_size": 256,
            "n_epochs": 10,
            "learning_rate": 3e-4,
            "gamma": 0.95,
            "gae_lambda": 0.95,
            "clip_range": 0.2,
        },
        net_arch=(128, 128),
        n_envs=8,
    ),
}


def make_env(system_name: str) -> Any:
    """A fresh gymnasium environment of ``system_name`` (passive checker off: gymnasium 0.29's
    checker uses ``np.bool8``, which numpy 2 removed)."""
    gym = require_extra("gymnasium")
    require_extra("mujoco")
    return gym.make(gym_id(system_name), disable_env_checker=True)


class PPOExpert:
    """A trained PPO policy that acts deterministically on raw observations.

    Args:
        system_name: ``mujoco-pendulum`` or ``mujoco-reacher``.
        policy_state: the SB3 ``ActorCriticPolicy`` state dict (tensors).
        obs_mean, obs_var: observation-normalisation statistics ``[obs_dim]``.
        net_arch: hidden layer sizes the policy was built with.
        info: JSON metadata (training steps, seed, evaluation return ...).
        obs_clip: normalised observations are clipped to ``±obs_clip`` (None: no clipping).
    """

    def __init__(
        self,
        system_name: str,
        policy_state: dict[str, Any],
        obs_mean: np.ndarray,
        obs_var: np.ndarray,
        net_arch: tuple[int, ...],
        info: dict[str, Any] | None = None,
        obs_clip: float | None = _OBS_CLIP,
    ) -> None:
        require_extra("stable_baselines3", "PPO experts")
        from stable_baselines3.common.policies import ActorCriticPolicy  # optional extra: only here

        self.system_name = system_name
        self.net_arch = tuple(int(n) for n in net_arch)
        self.obs_mean = np.asarray(obs_mean, dtype=np.float64)
        self.obs_var = np.asarray(obs_var, dtype=np.float64)
        self.info = dict(info or {})
        self.obs_clip = None if obs_clip is None else float(obs_clip)
        env = make_env(system_name)
        self.observation_space = env.observation_space
        self.action_space = env.action_space
        env.close()
        self.policy = ActorCriticPolicy(
            self.observation_space,
            self.action_space,
            lambda _: 0.0,
            net_arch=dict(pi=list(self.net_arch), vf=list(self.net_arch)),
        )
        try:
            self.policy.load_state_dict({k: torch.as_tensor(v) for k, v in policy_state.items()})
        except (RuntimeError, KeyError) as exc:
            raise ArtifactError(
                f"PPO expert weights do not fit its network ({str(exc).splitlines()[0]})"
            ) from None
        self.policy.set_training_mode(False)

    def normalise(self, obs: np.ndarray) -> np.ndarray:
        """Observations scaled as during training: ``clip((o − mean) / sqrt(var + 1e-8), ±obs_clip)``."""
        scaled = (obs - self.obs_mean) / np.sqrt(self.obs_var + _OBS_EPS)
        return scaled if self.obs_clip is None else np.clip(scaled, -self.obs_clip, self.obs_clip)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic actions ``[B, m]`` (inside the action box) for observations ``[B, obs_dim]``."""
        actions, _ = self.policy.predict(
            self.normalise(np.asarray(obs, dtype=np.float64)).astype(np.float32), deterministic=True
        )
        return np.clip(actions, self.action_space.low, self.action_space.high)

    # ------------------------------------------------------------------ persistence
    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the expert as an stlgan bundle (tensors + JSON; no pickled objects)."""
        state = {f"policy.{k}": v for k, v in self.policy.state_dict().items()}
        state["obs_mean"] = torch.as_tensor(self.obs_mean)
        state["obs_var"] = torch.as_tensor(self.obs_var)
        meta = {
            "system": self.system_name,
            "net_arch": list(self.net_arch),
            "info": self.info,
            "obs_clip": self.obs_clip,
        }
        save_bundle(path, EXPERT_KIND, state, meta)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> PPOExpert:
        """Read a bundle written by :meth:`save` (no checksum check: see :func:`load_cached_expert`)."""
        state, meta = load_bundle(path, EXPERT_KIND)
        try:
            policy_state = {k.removeprefix("policy."): v for k, v in state.items() if k.startswith("policy.")}
            return cls(
                str(meta["system"]),
                policy_state,
                state["obs_mean"].numpy(),
                state["obs_var"].numpy(),
                tuple(meta["net_arch"]),
                meta.get("info", {}),
                meta.get("obs_clip", _OBS_CLIP),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ArtifactError(f"{path}: damaged PPO expert ({exc!r})") from None


# ---------------------------------------------------------------------- training
def new_ppo(system_name: str, venv: Any, seed: int, net_arch: tuple[int, ...] | None = None) -> Any:
    """An untrained SB3 ``PPO`` on ``venv`` with the system's expert settings (seeds ``venv`` too);
    ``net_arch`` overrides the settings' hidden layer sizes."""
    require_extra("stable_baselines3")
    from stable_baselines3 import PPO  # optional extra: only when training
    from stable_baselines3.common.logger import Logger

    settings = EXPERT_SETTINGS[system_name]
    arch = list(settings.net_arch if net_arch is None else net_arch)
    venv.seed(seed)
    model = PPO(
        "MlpPolicy",
        venv,
        seed=seed,
        verbose=0,
        device="cpu",
        policy_kwargs={"net_arch": dict(pi=arch, vf=arch)},
        **settings.ppo,
    )
    # Without a logger of its own, every ``learn`` makes an empty folder /tmp/SB3-<date> that
    # nothing removes; one without outputs writes nowhere (GAIL replaces it with imitation's).
    model.set_logger(Logger(folder=None, output_formats=[]))
    return model


def train_expert(
    system_name: str,
    *,
    timesteps: int | None = None,
    seed: int = 0,
    progress: Progress | None = None,
    start_from: PPOExpert | None = None,
) -> PPOExpert:
    """Train a PPO expert on the real MuJoCo environment of ``system_name``.

    Observations are normalised with running statistics (SB3 ``VecNormalize``, rewards too
    during training); the statistics are kept with the expert.

    Args:
        system_name: ``mujoco-pendulum`` or ``mujoco-reacher``.
        timesteps: training steps (default: :data:`EXPERT_SETTINGS`).
        seed: seeds PPO and the environment.
        progress: ``"ppo"`` events (timesteps done of all) as training advances.
        start_from: continue training this expert (its policy and value weights and its
            observation statistics) for ``timesteps`` more steps; the reward statistics and
            Adam's moments start afresh.
    """
    require_extra("stable_baselines3")
    from stable_baselines3.common.callbacks import BaseCallback  # optional extra: only when training
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    gym_id(system_name)  # an unknown system: the clear error
    settings = EXPERT_SETTINGS[system_name]
    total = int(timesteps if timesteps is not None else settings.timesteps)
    if total < 1:
        raise StlganError(f"PPO training steps must be positive, got {total}")

    class _Report(BaseCallback):
        def _on_step(self) -> bool:
            # every ~1000 steps, whatever the number of environments stepped per call
            if progress is not None and self.n_calls % max(1, 1000 // settings.n_envs) == 0:
                report(progress, "ppo", self.num_timesteps, total)
            return True

    started = time.perf_counter()
    venv = VecNormalize(
        DummyVecEnv([lambda: make_env(system_name)] * settings.n_envs),
        norm_obs=True,
        norm_reward=True,
        gamma=settings.ppo.get("gamma", 0.99),
    )
    if start_from is not None and start_from.system_name != system_name:
        raise StlganError(f"cannot continue a {start_from.system_name} expert as {system_name}")
    net_arch = settings.net_arch if start_from is None else start_from.net_arch
    model = new_ppo(system_name, venv, seed, net_arch)
    trained_before = 0
    if start_from is not None:
        model.policy.load_state_dict(start_from.policy.state_dict())
        trained_before = int(start_from.info.get("timesteps", 0))
        obs_stats: Any = venv.obs_rms
        obs_stats.mean = start_from.obs_mean.copy()
        obs_stats.var = start_from.obs_var.copy()
        obs_stats.count = float(max(trained_before, 1))
    model.learn(total_timesteps=total, callback=_Report())
    obs_rms: Any = venv.obs_rms  # one RunningMeanStd for a Box observation
    report(progress, "ppo", total, total)
    done = int(model.num_timesteps)  # whole rollouts: at least the ``total`` asked for
    info: dict[str, Any] = {
        "timesteps": trained_before + done,
        "seed": seed,
        "settings": settings.to_dict(),
        "train_seconds": round(time.perf_counter() - started, 1),
    }
    if start_from is not None:  # the first training's seed; each continuation's steps
        info["seed"] = start_from.info.get("seed", seed)
        info["train_seconds"] += float(start_from.info.get("train_seconds", 0.0))
        info["continued"] = [*start_from.info.get("continued", []), done]
    expert = PPOExpert(system_name, model.policy.state_dict(), obs_rms.mean, obs_rms.var, net_arch, info)
    venv.close()
    return expert


# ---------------------------------------------------------------------- recording episodes
@dataclass(frozen=True)
class Episodes:
    """Episodes recorded in the real simulator, truncated or padded to ``horizon`` steps.

    Attributes:
        observations: ``[N, T+1, obs_dim]``; after an early termination the last observation is
            repeated (padding).
        actions: ``[N, T, m]``; zero after an early termination.
        rewards: ``[N, T]``; zero after an early termination.
        lengths: ``[N]`` steps actually simulated (``T`` unless the episode terminated).
    """

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    lengths: np.ndarray

    @property
    def returns(self) -> np.ndarray:
        """The environment's return of each episode ``[N]`` (sum of rewards)."""
        return self.rewards.sum(axis=1)


def run_episodes(
    system_name: str,
    act: Callable[[np.ndarray, int], np.ndarray],
    n: int,
    horizon: int,
    seed: int,
    *,
    reset: Callable[[], None] | None = None,
    initial_qstates: tuple[np.ndarray, np.ndarray] | None = None,
    progress: Progress | None = None,
) -> Episodes:
    """Run ``n`` episodes of ``horizon`` steps in the real MuJoCo environment, batched.

    Args:
        system_name: the system whose gymnasium environment is simulated.
        act: ``act(obs [B, obs_dim], t) -> actions [B, m]`` for the episodes still running
            (a recurrent actor keeps its own state across calls; ``B`` is always ``n``).
        n: number of episodes (environment ``i`` is reset with seed ``seed + i``).
        horizon: steps per episode ``T``.
        seed: base seed of the resets.
        reset: called once before the first step (to reset a recurrent actor).
        initial_qstates: ``(qpos [n, nq], qvel [n, nv])``: start episode ``i`` from this MuJoCo
            state instead of the reset's random one (e.g. a demonstration's first state).
        progress: ``"episodes"`` events (steps done of the horizon).
    """
    envs = [make_env(system_name) for _ in range(n)]
    obs0 = np.stack([env.reset(seed=seed + i)[0] for i, env in enumerate(envs)])
    if initial_qstates is not None:
        qpos, qvel = (np.asarray(q, dtype=np.float64) for q in initial_qstates)
        if len(qpos) != n or len(qvel) != n:
            raise StlganError(f"initial_qstates: expected {n} states, got {len(qpos)} and {len(qvel)}")
        for i, env in enumerate(envs):
            env.unwrapped.set_state(qpos[i], qvel[i])
            obs0[i] = env.unwrapped._get_obs()  # the observation of the state just set
    obs_dim = obs0.shape[1]
    m = envs[0].action_space.shape[0]
    observations = np.zeros((n, horizon + 1, obs_dim))
    actions = np.zeros((n, horizon, m))
    rewards = np.zeros((n, horizon))
    lengths = np.full(n, horizon, dtype=np.int64)
    observations[:, 0] = obs0
    alive = np.ones(n, dtype=bool)
    if reset is not None:
        reset()
    for t in range(horizon):
        u = np.asarray(act(observations[:, t], t), dtype=np.float64).reshape(n, m)
        observations[:, t + 1] = observations[:, t]
        for i in np.flatnonzero(alive).tolist():
            obs, reward, terminated, _, _ = envs[i].step(u[i].astype(np.float32))
            observations[i, t + 1] = obs
            actions[i, t] = u[i]
            rewards[i, t] = reward
            if terminated:
                alive[i] = False
                lengths[i] = t + 1
        report(progress, "episodes", t + 1, horizon)
    for env in envs:
        env.close()
    return Episodes(observations, actions, rewards, lengths)


def expert_episodes(
    expert: PPOExpert, n: int, horizon: int, seed: int, progress: Progress | None = None
) -> Episodes:
    """``n`` episodes of the expert, ``horizon`` steps each (paper: 1000 × 50)."""
    return run_episodes(
        expert.system_name, lambda obs, _t: expert.act(obs), n, horizon, seed, progress=progress
    )
