"""Closed-loop rollouts of a policy through a system's differentiable dynamics.

A rollout starts from initial agent states ``x_ag(0)`` (sampled from the system's ``P0``) and runs
against given environment trajectories ``x_env(0..T)`` (sampled from the data, as the paper does,
or from the system's own generator):

    u(t) = π(x^{0:t}),   x_ag(t+1) = f(x_ag(t), u(t)),   y(t) = h(x_ag(t), x_env(t)),

with ``x(t) = (x_ag(t), x_env(t))``. Everything stays in torch, so the mean robustness of the
features can be back-propagated to the policy's parameters (paper eq. 4).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from stlgan.data import Demonstrations
from stlgan.envs import get_system
from stlgan.envs.base import System
from stlgan.errors import ArtifactError, StlganError
from stlgan.nn.policy import LSTMPolicy, load_policy
from stlgan.runs import resolve_policy_path

DTYPE = torch.float32


@dataclass(frozen=True)
class Starts:
    """A batch of rollout starting conditions.

    Attributes:
        x_ag0: initial agent states ``[B, n_a]``.
        env_traj: environment trajectories ``[B, T+1, n_e]``.
        indices: for starts taken from a demonstrations file, the row of each start (else None).
    """

    x_ag0: np.ndarray
    env_traj: np.ndarray
    indices: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.x_ag0.shape[0])


def rollout(
    system: System,
    policy: LSTMPolicy,
    x_ag0: torch.Tensor | np.ndarray,
    env_traj: torch.Tensor | np.ndarray,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Roll ``policy`` out in closed loop through ``system``'s dynamics, differentiably.

    Args:
        system: a :class:`stlgan.envs.base.System` (uses ``horizon``, ``step``, ``features``).
        policy: an :class:`stlgan.nn.policy.LSTMPolicy` reading ``x = (x_ag, x_env)``.
        x_ag0: initial agent states ``[B, n_a]``.
        env_traj: environment trajectories ``[B, T+1, n_e]`` (``T = system.horizon``).

    Returns:
        ``(x_ag_traj [B, T+1, n_a], actions [B, T, m], features [B, T+1, D])``, all differentiable
        w.r.t. the policy's parameters.
    """
    device = policy.low.device
    x0 = torch.as_tensor(x_ag0, dtype=DTYPE, device=device)
    env = torch.as_tensor(env_traj, dtype=DTYPE, device=device)
    horizon = int(system.horizon)
    if x0.ndim != 2 or env.ndim != 3 or env.shape[0] != x0.shape[0] or env.shape[1] != horizon + 1:
        raise ValueError(
            f"rollout: expected x_ag0 [B, n_a] and env_traj [B, {horizon + 1}, n_e], "
            f"got {tuple(x0.shape)} and {tuple(env.shape)}"
        )
    hidden = policy.initial_hidden(x0.shape[0])
    weights = policy.closed_loop_weights()  # once per rollout, not per step
    states = [x0]
    actions = []
    for t in range(horizon):
        u, hidden = policy.step(system.policy_input(states[-1], env[:, t]), hidden, weights)
        actions.append(u)
        states.append(system.step(states[-1], u).to(DTYPE))
    x_ag_traj = torch.stack(states, dim=1)
    features = system.features(x_ag_traj, env).to(DTYPE)
    return x_ag_traj, torch.stack(actions, dim=1), features


def random_rollout(system: System, starts: Starts, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Roll out the uniformly random policy (each action drawn independently in the box).

    Used by the adversarial loop's iteration 0 as negatives when the data has none.

    Returns:
        ``(x_ag_traj [B, T+1, n_a], features [B, T+1, D])`` as numpy arrays.
    """
    low = np.asarray(system.control_low, dtype=np.float64)
    high = np.asarray(system.control_high, dtype=np.float64)
    batch, horizon = len(starts), int(system.horizon)
    controls = rng.uniform(low, high, size=(batch, horizon, low.size))
    with torch.no_grad():
        x = torch.as_tensor(starts.x_ag0, dtype=DTYPE)
        states = [x]
        for t in range(horizon):
            states.append(system.step(states[-1], torch.as_tensor(controls[:, t], dtype=DTYPE)).to(DTYPE))
        x_ag_traj = torch.stack(states, dim=1)
        features = system.features(x_ag_traj, torch.as_tensor(starts.env_traj, dtype=DTYPE))
    return x_ag_traj.numpy().astype(np.float64), features.numpy().astype(np.float64)


def policy_input_size(system: System) -> int:
    """Size of the policy's input (:meth:`~stlgan.envs.base.System.policy_input`)."""
    return len(system.policy_input_names)


def policy_inputs(system: System, states: np.ndarray | torch.Tensor) -> torch.Tensor:
    """The policy inputs ``[..., len(policy_input_names)]`` of states ``[..., n_a + n_e]`` (float32)."""
    states = torch.as_tensor(np.asarray(states), dtype=torch.float32)
    return system.policy_input(states[..., : system.n_agent], states[..., system.n_agent :])


def check_policy_fits(policy: LSTMPolicy, system: System, where: str) -> None:
    """Refuse a policy whose input or control sizes are not ``system``'s.

    Raises:
        ArtifactError: naming ``where`` (the file), what the policy reads and what the system gives.
    """
    if policy.n_inputs != policy_input_size(system) or policy.n_controls != len(system.control_low):
        raise ArtifactError(
            f"{where}: the policy reads {policy.n_inputs} inputs and gives {policy.n_controls} controls; "
            f"{system.name} policies read {policy_input_size(system)} "
            f"({', '.join(system.policy_input_names)}) and give {len(system.control_low)}"
        )


def load_policy_for(path: str | os.PathLike[str], system: System) -> tuple[LSTMPolicy, dict[str, Any], Path]:
    """Load the policy at ``path`` (a policy file or a run folder's best) and check it fits ``system``.

    The one compatibility check of every command that takes a policy. A policy fits when it was
    trained for a system with the same state names (``navigation`` and ``navigation-ood`` share
    theirs, so a policy moves between them) and it reads and gives as many values as ``system``'s
    policies do (:func:`check_policy_fits`).

    Returns:
        ``(policy, meta, resolved)``: the policy, its metadata and the file it was loaded from.

    Raises:
        ArtifactError: no policy there, a damaged file, or a policy for other states or sizes.
    """
    resolved = resolve_policy_path(path)
    policy, meta = load_policy(resolved)
    trained_for = meta.get("system")
    states = meta.get("state_names")
    if states is None and isinstance(trained_for, str) and trained_for != system.name:
        # older policy files name their system only: compare that system's states
        try:
            states = list(get_system(trained_for).state_names)
        except StlganError:
            raise ArtifactError(
                f"{resolved}: a policy for the unknown system {trained_for!r}, not for {system.name}"
            ) from None
    if states is not None and tuple(states) != tuple(system.state_names):
        raise ArtifactError(
            f"{resolved}: a policy for the {trained_for or 'unknown'} system (states {list(states)}), "
            f"not usable with {system.name} (states {list(system.state_names)})"
        )
    check_policy_fits(policy, system, str(resolved))
    return policy, meta, resolved


def split_states(system: System, demos: Demonstrations) -> tuple[np.ndarray, np.ndarray]:
    """The agent and environment state trajectories recorded in a demonstrations file.

    Returns:
        ``(x_ag [N, T+1, n_a], x_env [N, T+1, n_e])``.

    Raises:
        SchemaError: the file has no states, or states or horizon of another system
            (checked by :meth:`stlgan.envs.base.System.states_from_demos`).
    """
    states = system.states_from_demos(demos)
    return np.asarray(states[:, :, : system.n_agent], dtype=np.float64), system.env_from_demos(demos)


def sample_starts(
    system: System,
    n: int,
    rng: np.random.Generator,
    env_pool: np.ndarray | None = None,
) -> Starts:
    """Fresh starting conditions: ``x_ag(0) ~ P0``, environments from ``env_pool`` or the system.

    Args:
        env_pool: environment trajectories ``[N, T+1, n_e]`` to resample from (the data's, as the
            paper does); None → the system's own generator.
    """
    x_ag0 = np.asarray(system.sample_initial_agent(n, rng), dtype=np.float64)
    if env_pool is None:
        return Starts(x_ag0, np.asarray(system.sample_environment(n, rng), dtype=np.float64))
    indices = rng.integers(0, env_pool.shape[0], size=n)
    return Starts(x_ag0, env_pool[indices], indices)
