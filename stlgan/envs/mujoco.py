"""MuJoCo case studies (paper §5.2): ``mujoco-pendulum`` and ``mujoco-reacher``, with learned dynamics.

Needs the optional extra ``stlgan[mujoco]`` (gymnasium's ``-v4`` MuJoCo environments,
stable-baselines3 and imitation). Everything from the extra is imported lazily, inside the
functions that need it, so the core install never imports gymnasium; without the extra those
functions raise a :class:`~stlgan.errors.StlganError` that names the extra to install. The
samplers of initial states and targets are plain numpy copies of gymnasium's ``reset_model``, so
they work without the extra.

Systems (horizon ``T = 50``, as the paper truncates or pads every episode to 50 steps):

- ``mujoco-pendulum`` (``InvertedPendulum-v4``): state = features = the 4-D observation
  ``[p, theta, v, omega]`` (cart position, pole angle, their velocities), all agent state;
  control: the cart force in ``[−3, 3]``. Reward 1 per step while ``|theta| ≤ 0.2``.
- ``mujoco-reacher`` (``Reacher-v4``): agent state ``[cos_th1, cos_th2, sin_th1, sin_th2, omega1,
  omega2]`` (the two joint angles' cosines and sines, their velocities); environment state the
  target ``[target_x, target_y]`` (fixed within an episode); features
  ``[cos_th1, cos_th2, sin_th1, sin_th2, omega1, omega2, d_x, d_y]`` with ``d`` = fingertip −
  target, the fingertip at ``(0.1 cos θ1 + 0.11 cos(θ1+θ2), 0.1 sin θ1 + 0.11 sin(θ1+θ2))``
  (the arm's link lengths in ``reacher.xml``); controls: two joint torques in ``[−1, 1]``.
  Reward ``−‖d‖ − ‖u‖²`` per step.

The dynamics are *unknown*: :meth:`MujocoSystem.step` runs a learned
:class:`~stlgan.nn.dynamics.DynamicsModel`, fitted with :meth:`MujocoSystem.fit_dynamics` on the
demonstrations' transitions (and later on the real-simulator rollouts of the policy, gathered by
:meth:`MujocoSystem.simulate_policy`). Policies are always evaluated in the real simulator.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

from stlgan.data import Demonstrations
from stlgan.envs._gym import GYM_IDS
from stlgan.envs.base import LearnedDynamicsSystem, check_count
from stlgan.envs.mujoco_expert import Episodes, expert_episodes, run_episodes
from stlgan.envs.mujoco_expert_cache import get_expert
from stlgan.errors import SchemaError, StlganError
from stlgan.nn.dynamics import DynamicsModel, Transitions, fit_dynamics
from stlgan.nn.policy import LSTMPolicy
from stlgan.progress import Progress, within

# ---------------------------------------------------------------------- the systems
#: Episode length of the case studies (paper: truncated or padded to 50 steps).
HORIZON = 50
#: Link lengths of the Reacher arm: shoulder → elbow, elbow → fingertip (``reacher.xml``).
REACHER_LINKS = (0.1, 0.11)


class MujocoSystem(LearnedDynamicsSystem):
    """A MuJoCo task with learned dynamics: base of :class:`PendulumSystem` and :class:`ReacherSystem`.

    Args:
        dynamics: a fitted :class:`~stlgan.nn.dynamics.DynamicsModel` of the agent state, or
            None (fit one with :meth:`fit_dynamics` before rolling out).
        cache_dir: the PPO expert cache (default :func:`stlgan.envs.mujoco_expert_cache.default_cache_dir`).
        retrain: train a new PPO expert (replacing the cached one) the next time :meth:`expert` runs.
            (:attr:`train_more`, when set, continues training the expert that many steps then.)
    """

    horizon = HORIZON
    gym_id: str = ""

    def __init__(
        self, dynamics: DynamicsModel | None = None, cache_dir: str | None = None, retrain: bool = False
    ) -> None:
        self.dynamics = dynamics
        self.cache_dir = cache_dir
        self.retrain = retrain
        self.train_more: int | None = None  # continue the cached expert this many steps, once

    def params(self) -> dict[str, Any]:
        return {**super().params(), "gym_id": self.gym_id, "dynamics": "learned"}

    # ---------------------------------------------------------------- observation ↔ state
    def split_observation(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The gymnasium observation ``[..., obs_dim]`` as ``(x_ag [..., n_a], x_env [..., n_e])``."""
        raise NotImplementedError

    def observations(self, demos: Demonstrations) -> np.ndarray:
        """The gymnasium observations ``[N, T+1, obs_dim]`` of this system's demonstrations."""
        return np.asarray(self.states_from_demos(demos), dtype=np.float64)

    # ---------------------------------------------------------------- learned dynamics
    def step(self, x_ag: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """One step of the *learned* dynamics ``x_ag(t+1) = f̂(x_ag(t), u(t))`` (differentiable).

        Raises:
            StlganError: no dynamics model has been fitted or loaded yet.
        """
        if self.dynamics is None:
            raise StlganError(
                f"system {self.name!r} has unknown dynamics: fit a model first "
                f"(system.fit_dynamics(demos)) or pass a trained DynamicsModel"
            )
        return self.dynamics(x_ag, u)

    def transitions(self, demos: Demonstrations) -> Transitions:
        """The agent-state :class:`~stlgan.nn.dynamics.Transitions` of ``demos`` (states and actions;
        padding after an early termination, recorded in ``meta["lengths"]``, is skipped)."""
        if demos.actions is None:
            raise SchemaError(f"fitting the {self.name} dynamics needs demonstrations with actions")
        states = self.states_from_demos(demos)
        return Transitions.from_trajectories(
            states[:, :, : self.n_agent], demos.actions, episode_lengths(demos)
        )

    def fit_dynamics(
        self, demos: Demonstrations, *, epochs: int = 30, seed: int = 0, extra: Transitions | None = None
    ) -> dict[str, float]:
        """Fit (or refine) the learned dynamics on the transitions of ``demos``.

        Args:
            demos: :class:`~stlgan.data.Demonstrations` of this system with states and actions
                (padding after an early termination, recorded in ``meta["lengths"]``, is skipped).
            epochs: training passes.
            seed: seeds the model's initialisation (first fit) and the batches.
            extra: more :class:`~stlgan.nn.dynamics.Transitions` (e.g. real rollouts of a policy).

        Returns:
            the fit's metrics (``train_mse``, ``val_mse``, ``transitions``).
        """
        data = self.transitions(demos)
        if extra is not None:
            data = data.concat(extra)
        if self.dynamics is None:
            torch.manual_seed(seed)
            self.dynamics = DynamicsModel(self.n_agent, self.n_controls)
        return fit_dynamics(self.dynamics, data, epochs=epochs, seed=seed)

    # ---------------------------------------------------------------- the real simulator
    def qstates(self, observations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The MuJoCo state ``(qpos [n, nq], qvel [n, nv])`` behind each observation ``[n, obs_dim]``."""
        raise NotImplementedError

    def simulate_policy(
        self,
        policy: LSTMPolicy,
        n: int,
        seed: int,
        progress: Progress | None = None,
        initial_observations: np.ndarray | None = None,
    ) -> tuple[Episodes, np.ndarray, np.ndarray]:
        """Run an :class:`~stlgan.nn.policy.LSTMPolicy` for ``n`` episodes in the real MuJoCo environment.

        The policy reads :meth:`policy_input` of the state taken from each observation and acts
        in closed loop.
        ``initial_observations`` ``[n, obs_dim]`` (e.g. the demonstrations' first observations)
        start the episodes from those states instead of random resets.

        Returns:
            ``(episodes, x_ag [n, T+1, n_a], x_env [n, T+1, n_e])``: the
            :class:`~stlgan.envs.mujoco_expert.Episodes` (rewards, lengths) and the states.
        """
        n = check_count(n, "number of episodes")
        hidden: list[Any] = []

        def reset() -> None:
            hidden[:] = [policy.initial_hidden(n)]

        def act(obs: np.ndarray, _t: int) -> np.ndarray:
            x_ag, x_env = self.split_observation(obs)
            x = self.policy_input(torch.as_tensor(x_ag), torch.as_tensor(x_env)).to(policy.low.dtype)
            with torch.no_grad():
                u, hidden[0] = policy.step(x, hidden[0])
            return u.numpy()

        qstates = None if initial_observations is None else self.qstates(initial_observations)
        episodes = run_episodes(
            self.name, act, n, self.horizon, seed, reset=reset, initial_qstates=qstates, progress=progress
        )
        x_ag, x_env = self.split_observation(episodes.observations)
        return episodes, x_ag, x_env

    def evaluate_in_simulator(
        self, policy: LSTMPolicy, n: int, seed: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rewards and trajectories of ``policy`` in the real simulator (what ``stlgan evaluate`` reports).

        Returns:
            ``(rewards [n], features [n, T+1, D], env_traj [n, T+1, n_e])``: each episode's return
            (the environment's own reward) and the features of the simulated trajectories.
        """
        episodes, x_ag, x_env = self.simulate_policy(policy, n, seed)
        with torch.no_grad():
            feats = self.features(torch.as_tensor(x_ag), torch.as_tensor(x_env)).numpy()
        return episodes.returns, feats, x_env

    def episodes_to_demonstrations(
        self, episodes: Episodes, labels: np.ndarray, meta: dict[str, Any]
    ) -> Demonstrations:
        """Recorded :class:`~stlgan.envs.mujoco_expert.Episodes` as demonstrations of this system.

        ``meta`` gains ``rewards`` (each episode's return), ``reward_mean``, ``reward_std`` and
        ``lengths`` (steps simulated before any early termination; later samples are padding).
        """
        x_ag, x_env = self.split_observation(episodes.observations)
        returns = episodes.returns
        return self.make_demonstrations(
            x_ag,
            x_env,
            episodes.actions,
            labels,
            {
                **meta,
                "rewards": [round(float(r), 6) for r in returns],
                "reward_mean": float(returns.mean()),
                "reward_std": float(returns.std()),
                "lengths": [int(v) for v in episodes.lengths],
            },
        )

    def expert(
        self,
        n: int,
        rng: np.random.Generator,
        progress: Progress | None = None,
    ) -> Demonstrations:
        """``n`` demonstrations of the cached PPO expert (trained first if the cache has none, or
        if :attr:`retrain` is set), recorded in the real simulator.

        Raises:
            ArtifactError: the cached expert is corrupt (set ``retrain`` to replace it).
        """
        n = check_count(n)
        expert, trained = get_expert(
            self.name, cache_dir=self.cache_dir, retrain=self.retrain, train_more=self.train_more
        )
        self.retrain, self.train_more = False, None  # train once, not on every call
        seed = int(rng.integers(2**31 - n))
        episodes = expert_episodes(
            expert, n, self.horizon, seed=seed, progress=within(progress, phase="expert")
        )
        return self.episodes_to_demonstrations(
            episodes,
            np.ones(n, dtype=np.int64),
            {
                "kind": "expert",
                "expert": {"algorithm": "PPO (stable-baselines3)", "trained_now": trained, **expert.info},
            },
        )

    def negatives(self, n: int, rng: np.random.Generator) -> Demonstrations:
        """``n`` episodes of uniformly random controls in the real simulator (labels −1)."""
        n = check_count(n, "number of negatives")
        low, high = self.control_low, self.control_high
        episodes = run_episodes(
            self.name,
            lambda obs, _t: rng.uniform(low, high, size=(obs.shape[0], low.size)),
            n,
            self.horizon,
            seed=int(rng.integers(2**31 - n)),
        )
        return self.episodes_to_demonstrations(episodes, -np.ones(n, dtype=np.int64), {"kind": "random"})


class PendulumSystem(MujocoSystem):
    """``InvertedPendulum-v4``: balance a pole on a cart; state = features = the observation."""

    name = "mujoco-pendulum"
    description = "MuJoCo InvertedPendulum-v4 with learned dynamics; PPO expert (needs stlgan[mujoco])"
    gym_id = GYM_IDS["mujoco-pendulum"]
    agent_state_names = ("p", "theta", "v", "omega")
    env_state_names = ()
    feature_names = ("p", "theta", "v", "omega")
    control_names = ("force",)
    dt = 0.04  # 2 MuJoCo steps of 0.02 s

    def __init__(
        self, dynamics: DynamicsModel | None = None, cache_dir: str | None = None, retrain: bool = False
    ) -> None:
        super().__init__(dynamics, cache_dir, retrain)
        self.control_low = np.array([-3.0])
        self.control_high = np.array([3.0])

    def split_observation(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        obs = np.asarray(obs, dtype=np.float64)
        return obs, np.zeros(obs.shape[:-1] + (0,))

    def qstates(self, observations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The observation is the state: ``qpos = [p, theta]``, ``qvel = [v, omega]``."""
        obs = np.asarray(observations, dtype=np.float64)
        return obs[:, :2], obs[:, 2:4]

    def features(self, x_ag_traj: torch.Tensor, x_env_traj: torch.Tensor) -> torch.Tensor:
        """The state itself: ``[p, theta, v, omega]`` ``[B, T+1, 4]``."""
        return x_ag_traj

    def sample_initial_agent(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """gymnasium's reset: every component uniform on ``[−0.01, 0.01]``: ``[n, 4]``."""
        return rng.uniform(-0.01, 0.01, size=(n, 4))

    def sample_environment(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """No environment state: ``[n, T+1, 0]``."""
        return np.zeros((n, self.horizon + 1, 0))


class ReacherSystem(MujocoSystem):
    """``Reacher-v4``: bring a two-link arm's fingertip to a random target."""

    name = "mujoco-reacher"
    description = "MuJoCo Reacher-v4 with learned dynamics; PPO expert (needs stlgan[mujoco])"
    gym_id = GYM_IDS["mujoco-reacher"]
    agent_state_names = ("cos_th1", "cos_th2", "sin_th1", "sin_th2", "omega1", "omega2")
    env_state_names = ("target_x", "target_y")
    feature_names = ("cos_th1", "cos_th2", "sin_th1", "sin_th2", "omega1", "omega2", "d_x", "d_y")
    control_names = ("tau1", "tau2")
    dt = 0.02  # 2 MuJoCo steps of 0.01 s

    def __init__(
        self, dynamics: DynamicsModel | None = None, cache_dir: str | None = None, retrain: bool = False
    ) -> None:
        super().__init__(dynamics, cache_dir, retrain)
        self.control_low = np.array([-1.0, -1.0])
        self.control_high = np.array([1.0, 1.0])

    def step(self, x_ag: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """The learned step, with each ``(cos θ, sin θ)`` pair projected back onto the unit circle.

        The projection keeps long rollouts of the learned model on the state manifold (a model
        error in a cosine would otherwise accumulate into an impossible angle).
        """
        nxt = super().step(x_ag, u)
        cos, sin, rest = nxt[..., 0:2], nxt[..., 2:4], nxt[..., 4:]
        norm = torch.sqrt(cos**2 + sin**2 + 1e-12)
        return torch.cat([cos / norm, sin / norm, rest], dim=-1)

    def split_observation(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Observation ``[cos θ1, cos θ2, sin θ1, sin θ2, target_x, target_y, ω1, ω2, d_x, d_y, d_z]``."""
        obs = np.asarray(obs, dtype=np.float64)
        return obs[..., [0, 1, 2, 3, 6, 7]], obs[..., [4, 5]]

    def qstates(self, observations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``qpos = [θ1, θ2, target_x, target_y]`` (angles from their cosines and sines),
        ``qvel = [ω1, ω2, 0, 0]`` (the target does not move)."""
        obs = np.asarray(observations, dtype=np.float64)
        theta = np.arctan2(obs[:, 2:4], obs[:, 0:2])
        qpos = np.concatenate([theta, obs[:, 4:6]], axis=1)
        qvel = np.concatenate([obs[:, 6:8], np.zeros((len(obs), 2))], axis=1)
        return qpos, qvel

    def observations(self, demos: Demonstrations) -> np.ndarray:
        """The 11-D observations ``[N, T+1, 11]`` rebuilt from the states and the ``d_x, d_y`` features.

        (gymnasium's own ``d`` lags one MuJoCo sub-step behind the joint angles, since it reads the
        body positions computed before the last integration; the rebuilt ``d`` is the exact one,
        at most ~0.005 away.)
        """
        states = self.states_from_demos(demos)
        x_ag, x_env = states[..., : self.n_agent], states[..., self.n_agent :]
        names = list(demos.feature_names)
        d = demos.features[..., [names.index("d_x"), names.index("d_y")]]
        zeros = np.zeros(x_ag.shape[:-1] + (1,))
        return np.concatenate([x_ag[..., :4], x_env, x_ag[..., 4:], d, zeros], axis=-1).astype(np.float64)

    def features(self, x_ag_traj: torch.Tensor, x_env_traj: torch.Tensor) -> torch.Tensor:
        """``[cos_th1, cos_th2, sin_th1, sin_th2, omega1, omega2, d_x, d_y]`` ``[B, T+1, 8]``
        (:meth:`fingertip_offset` for ``d``)."""
        return torch.cat([x_ag_traj, self.fingertip_offset(x_ag_traj, x_env_traj)], dim=-1)

    @property
    def policy_input_names(self) -> tuple[str, ...]:
        """The state and the fingertip offset ``d_x, d_y``: what gymnasium's observation (and so
        the PPO expert) gives, less the constant ``d_z``."""
        return self.state_names + ("d_x", "d_y")

    def policy_input(self, x_ag: torch.Tensor, x_env: torch.Tensor) -> torch.Tensor:
        """``[x_ag, x_env, d_x, d_y]`` ``[..., 10]``: the offset is the arm's kinematics of the state,
        which a small LSTM would otherwise have to learn before it can aim precisely."""
        x_env = x_env.to(x_ag.dtype)
        return torch.cat([x_ag, x_env, self.fingertip_offset(x_ag, x_env)], dim=-1)

    @staticmethod
    def fingertip_offset(x_ag: torch.Tensor, x_env: torch.Tensor) -> torch.Tensor:
        """``d = fingertip − target`` ``[..., 2]`` from agent states ``[..., 6]`` and targets ``[..., 2]``.

        The fingertip from the arm's kinematics, ``cos(θ1+θ2) = c1 c2 − s1 s2`` and
        ``sin(θ1+θ2) = s1 c2 + c1 s2``.
        """
        c1, c2, s1, s2 = x_ag[..., 0], x_ag[..., 1], x_ag[..., 2], x_ag[..., 3]
        l1, l2 = REACHER_LINKS
        tip_x = l1 * c1 + l2 * (c1 * c2 - s1 * s2)
        tip_y = l1 * s1 + l2 * (s1 * c2 + c1 * s2)
        target = x_env.to(x_ag.dtype)
        return torch.stack([tip_x - target[..., 0], tip_y - target[..., 1]], dim=-1)

    def sample_initial_agent(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """gymnasium's reset: angles uniform on ``[−0.1, 0.1]``, velocities on ``[−0.005, 0.005]``."""
        theta = rng.uniform(-0.1, 0.1, size=(n, 2))
        omega = rng.uniform(-0.005, 0.005, size=(n, 2))
        return np.concatenate([np.cos(theta), np.sin(theta), omega], axis=-1)

    def sample_environment(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Targets uniform on the disc of radius 0.2 (rejection sampling, as gymnasium), constant in time."""
        targets = np.empty((n, 2))
        filled = 0
        while filled < n:
            draw = rng.uniform(-0.2, 0.2, size=(2 * (n - filled) + 4, 2))
            draw = draw[np.linalg.norm(draw, axis=1) < 0.2][: n - filled]
            targets[filled : filled + len(draw)] = draw
            filled += len(draw)
        return np.repeat(targets[:, None, :], self.horizon + 1, axis=1)


def episode_lengths(demos: Demonstrations) -> np.ndarray:
    """Steps simulated per demonstration ``[N]``: ``meta["lengths"]`` (written by these systems,
    kept aligned by ``subset``/``concatenate``), or ``T`` for every row when absent or mismatched."""
    n, horizon = len(demos.labels), demos.horizon
    lengths = demos.meta.get("lengths") if isinstance(demos.meta, dict) else None
    if isinstance(lengths, list) and len(lengths) == n:
        return np.clip(np.asarray(lengths, dtype=np.int64), 0, horizon)
    return np.full(n, horizon, dtype=np.int64)


def reacher_fingertip(theta1: float, theta2: float) -> tuple[float, float]:
    """The fingertip position for joint angles ``θ1, θ2`` (forward kinematics, for checks and docs)."""
    l1, l2 = REACHER_LINKS
    return (
        l1 * math.cos(theta1) + l2 * math.cos(theta1 + theta2),
        l1 * math.sin(theta1) + l2 * math.sin(theta1 + theta2),
    )
