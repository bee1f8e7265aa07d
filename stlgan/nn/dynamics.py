"""A learned, differentiable model of unknown dynamics ``x(t+1) = f(x(t), u(t))``.

Used by the MuJoCo systems (paper §5.2), whose dynamics are not known in closed form: the policy
is trained by rolling out this model, and always evaluated in the real simulator.

The model is an MLP on the normalised state and control that predicts the normalised change of
the state::

    x̂(t+1) = x(t) + μ_Δ + σ_Δ · MLP([(x − μ_x)/σ_x, (u − μ_u)/σ_u])

with the means ``μ`` and standard deviations ``σ`` of states, controls and state changes
``Δ = x(t+1) − x(t)`` taken from the training transitions (stored as buffers, so a saved model
carries its own scaling). Predicting the change, not the next state, makes the identity the
starting point, which is what a small time step makes nearly true.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from stlgan.artifacts import load_bundle, save_bundle
from stlgan.errors import ArtifactError, SchemaError

DYNAMICS_KIND = "stlgan.dynamics"


@dataclass(frozen=True)
class Transitions:
    """Flat one-step transitions ``(x, u, x_next)``: ``[K, n]``, ``[K, m]``, ``[K, n]`` (float64)."""

    states: np.ndarray
    controls: np.ndarray
    next_states: np.ndarray

    def __len__(self) -> int:
        return int(self.states.shape[0])

    @classmethod
    def from_trajectories(
        cls, states: np.ndarray, actions: np.ndarray, lengths: np.ndarray | None = None
    ) -> Transitions:
        """The transitions of trajectories ``states [N, T+1, n]`` under ``actions [N, T, m]``.

        Args:
            lengths: steps actually simulated per trajectory ``[N]``; transitions past them
                (padding after an early termination) are dropped. None: all ``T`` are real.

        Raises:
            SchemaError: shapes that do not fit, or non-finite values.
        """
        states = np.asarray(states, dtype=np.float64)
        actions = np.asarray(actions, dtype=np.float64)
        if states.ndim != 3 or actions.ndim != 3 or states.shape[0] != actions.shape[0]:
            raise SchemaError(
                f"transitions need states [N, T+1, n] and actions [N, T, m]; "
                f"got {states.shape} and {actions.shape}"
            )
        n_traj, horizon = actions.shape[:2]
        if states.shape[1] != horizon + 1:
            raise SchemaError(
                f"states have {states.shape[1]} samples but actions {horizon} steps (need T+1 and T)"
            )
        keep = np.ones((n_traj, horizon), dtype=bool)
        if lengths is not None:
            keep = np.arange(horizon)[None, :] < np.asarray(lengths).reshape(-1, 1)
        out = cls(states[:, :-1][keep], actions[keep], states[:, 1:][keep])
        for name in ("states", "controls", "next_states"):
            if not np.isfinite(getattr(out, name)).all():
                raise SchemaError(f"transitions: {name} contain NaN or infinite values")
        return out

    def concat(self, other: Transitions) -> Transitions:
        """Both sets of transitions in one."""
        return Transitions(
            np.concatenate([self.states, other.states]),
            np.concatenate([self.controls, other.controls]),
            np.concatenate([self.next_states, other.next_states]),
        )


def _std(values: torch.Tensor) -> torch.Tensor:
    std = values.std(dim=0, unbiased=False) if values.shape[0] > 1 else torch.ones(values.shape[1])
    # A constant component (std 0) is scaled by 1: it then carries no information but no NaN either.
    return torch.where(std > 1e-8, std, torch.ones_like(std))


class DynamicsModel(nn.Module):
    """``x̂(t+1) = x + μ_Δ + σ_Δ · MLP(normalised x, u)`` (see the module docstring).

    Args:
        n_states: size ``n`` of the state.
        n_controls: size ``m`` of the control.
        hidden: sizes of the MLP's hidden layers (SiLU activations, smooth for gradients).
    """

    state_mean: torch.Tensor
    state_std: torch.Tensor
    control_mean: torch.Tensor
    control_std: torch.Tensor
    delta_mean: torch.Tensor
    delta_std: torch.Tensor

    def __init__(self, n_states: int, n_controls: int, hidden: Sequence[int] = (128, 128)) -> None:
        super().__init__()
        #: Whether a fit has set the scaling (a warm start then keeps it).
        self.fitted = False
        if n_states < 1 or n_controls < 1 or not hidden or min(hidden) < 1:
            raise ValueError("n_states, n_controls and every hidden size must be positive")
        self.n_states = int(n_states)
        self.n_controls = int(n_controls)
        self.hidden = tuple(int(h) for h in hidden)
        layers: list[nn.Module] = []
        width = self.n_states + self.n_controls
        for size in self.hidden:
            layers += [nn.Linear(width, size), nn.SiLU()]
            width = size
        layers.append(nn.Linear(width, self.n_states))
        self.net = nn.Sequential(*layers)
        for name, size in (("state", n_states), ("control", n_controls), ("delta", n_states)):
            self.register_buffer(f"{name}_mean", torch.zeros(size))
            self.register_buffer(f"{name}_std", torch.ones(size))

    def forward(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """Predicted next states ``[B, n]`` from states ``[B, n]`` and controls ``[B, m]``, differentiably."""
        dtype = x.dtype
        xs = (x.to(self.state_mean.dtype) - self.state_mean) / self.state_std
        us = (u.to(self.state_mean.dtype) - self.control_mean) / self.control_std
        delta = self.delta_mean + self.delta_std * self.net(torch.cat([xs, us], dim=-1))
        return x + delta.to(dtype)

    def set_normalisation(self, data: Transitions) -> None:
        """Set the input and output scaling from ``data`` (done once, on the first fit)."""
        x = torch.as_tensor(data.states, dtype=torch.float32)
        u = torch.as_tensor(data.controls, dtype=torch.float32)
        d = torch.as_tensor(data.next_states - data.states, dtype=torch.float32)
        for name, values in (("state", x), ("control", u), ("delta", d)):
            getattr(self, f"{name}_mean").copy_(values.mean(dim=0))
            getattr(self, f"{name}_std").copy_(_std(values))

    def config(self) -> dict[str, Any]:
        """Constructor arguments, JSON-serialisable."""
        return {"n_states": self.n_states, "n_controls": self.n_controls, "hidden": list(self.hidden)}


def fit_dynamics(
    model: DynamicsModel,
    data: Transitions,
    *,
    epochs: int = 30,
    batch_size: int = 256,
    lr: float = 1e-3,
    seed: int = 0,
    validation: float = 0.1,
    renormalise: bool | None = None,
) -> dict[str, float]:
    """Fit ``model`` to ``data`` by minimising the mean squared error of the normalised change.

    Loss: ``mean ‖(x(t+1) − x(t) − μ_Δ)/σ_Δ − MLP(·)‖²`` (Adam). A warm start (a model fitted
    before) keeps its scaling unless ``renormalise`` is set, so more data refines it.

    Args:
        model: the model to train in place.
        data: the transitions.
        epochs: passes over the training split.
        batch_size: transitions per Adam step.
        lr: Adam's learning rate.
        seed: seeds the split and the batch order.
        validation: share of transitions held out to report ``val_mse``.
        renormalise: recompute the scaling from ``data``; default: only if never fitted.

    Returns:
        ``{"train_mse", "val_mse", "transitions"}`` (MSE of the normalised change; 1.0 = no better
        than predicting the mean change).
    """
    if len(data) < 2:
        raise SchemaError(f"fitting dynamics needs at least 2 transitions, got {len(data)}")
    if renormalise or (renormalise is None and not model.fitted):
        model.set_normalisation(data)
    generator = torch.Generator().manual_seed(seed)
    x = torch.as_tensor(data.states, dtype=torch.float32)
    u = torch.as_tensor(data.controls, dtype=torch.float32)
    target = (
        torch.as_tensor(data.next_states - data.states, dtype=torch.float32) - model.delta_mean
    ) / model.delta_std
    xs = (x - model.state_mean) / model.state_std
    us = (u - model.control_mean) / model.control_std
    inputs = torch.cat([xs, us], dim=-1)
    order = torch.randperm(len(data), generator=generator)
    n_val = int(len(data) * validation) if len(data) >= 20 else 0
    val_idx, train_idx = order[:n_val], order[n_val:]
    optimiser = torch.optim.Adam(model.parameters(), lr=lr)
    model.train()
    train_mse = float("nan")
    for _ in range(max(1, int(epochs))):
        perm = train_idx[torch.randperm(train_idx.numel(), generator=generator)]
        total, count = 0.0, 0
        for start in range(0, perm.numel(), batch_size):
            idx = perm[start : start + batch_size]
            loss = ((model.net(inputs[idx]) - target[idx]) ** 2).mean()
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            total += float(loss.detach()) * idx.numel()
            count += idx.numel()
        train_mse = total / max(count, 1)
    model.eval()
    model.fitted = True
    with torch.no_grad():
        val_mse = (
            float(((model.net(inputs[val_idx]) - target[val_idx]) ** 2).mean()) if n_val else float("nan")
        )
    return {"train_mse": train_mse, "val_mse": val_mse, "transitions": float(len(data))}


def save_dynamics(path: str | os.PathLike[str], model: DynamicsModel, meta: dict[str, Any]) -> None:
    """Write ``model`` with JSON ``meta`` atomically as an ``stlgan.dynamics`` bundle."""
    save_bundle(path, DYNAMICS_KIND, model.state_dict(), {**meta, "dynamics": model.config()})


def load_dynamics(path: str | os.PathLike[str]) -> tuple[DynamicsModel, dict[str, Any]]:
    """Load a model written by :func:`save_dynamics`.

    Raises:
        ArtifactError: not a dynamics bundle, corrupt, or its weights do not fit its configuration.
    """
    state, meta = load_bundle(path, DYNAMICS_KIND)
    cfg = meta.get("dynamics")
    try:
        model = DynamicsModel(int(cfg["n_states"]), int(cfg["n_controls"]), tuple(cfg["hidden"]))  # type: ignore[index]
        model.load_state_dict(state)
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise ArtifactError(f"{path}: damaged dynamics model ({str(exc).splitlines()[0]})") from None
    model.eval()
    model.fitted = True
    return model, meta
