"""The LSTM control policy ``u(t) = π(x^{0:t})`` with its output squashed into the control box.

The policy reads the full state ``x = (x_ag, x_env)`` at every step (as the system's
``policy_input`` gives it: the state, or the state and quantities derived from it), normalised
with a mean and a standard deviation stored in the policy (so a saved policy carries its own
input scaling), feeds it through a stack of LSTM layers and a linear head, and maps the head's
output ``z`` into the box ``U = [low, high]`` with

    u = low + (high − low) · (tanh(z) + 1) / 2,

so every action respects the box by construction (paper §2.3, after Yaghoubi & Fainekos).

Two ways to run it:

- closed loop, one step at a time (:meth:`LSTMPolicy.initial_hidden`, :meth:`LSTMPolicy.step`),
  carrying the LSTM's hidden state, as rollouts through the dynamics need;
- open loop over a whole recorded state sequence (:meth:`LSTMPolicy.forward`), as behavioural
  cloning with teacher forcing needs. Both give the same actions on the same states (to float32
  rounding: the open loop runs ``nn.LSTM``, which the CPU runs through oneDNN, the closed loop
  runs the same weights one cell at a time, with the input scaling and the squash folded into
  them, :meth:`LSTMPolicy.closed_loop_weights`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from stlgan.artifacts import load_bundle, save_bundle
from stlgan.errors import ArtifactError
from stlgan.runs import resolve_policy_path

POLICY_KIND = "stlgan.policy"

#: The LSTM state between closed-loop steps: ``(h, c)``, each one ``[B, hidden_size]`` tensor per
#: layer (opaque to callers: take it from :meth:`LSTMPolicy.initial_hidden` or :meth:`LSTMPolicy.step`).
Hidden = tuple[tuple[torch.Tensor, ...], tuple[torch.Tensor, ...]]


@dataclass(frozen=True)
class ClosedLoopWeights:
    """The weights of :meth:`LSTMPolicy.step`, input scaling and squash folded in (built by
    :meth:`LSTMPolicy.closed_loop_weights`).

    Attributes:
        layers: per LSTM layer ``(w_ih [4H, n_in], w_hh [4H, H], b_ih [4H], b_hh [4H])``; the
            first layer's ``w_ih``, ``b_ih`` read the raw (unscaled) state.
        head_weight: ``2·W_headᵀ`` ``[H, m]``.
        head_bias: ``2·b_head`` ``[m]``.
        low: the box's lower corner ``[m]``.
        span: ``high − low`` ``[m]``.
    """

    layers: tuple[tuple[torch.Tensor, ...], ...]
    head_weight: torch.Tensor
    head_bias: torch.Tensor
    low: torch.Tensor
    span: torch.Tensor


class LSTMPolicy(nn.Module):
    """A recurrent policy with a box-constrained output.

    Args:
        n_inputs: size ``n`` of the state ``x = (x_ag, x_env)`` it reads each step.
        low: lower corner of the control box, length ``m``.
        high: upper corner of the control box, length ``m`` (each ``high > low``).
        hidden_size: units per LSTM layer (paper: 64).
        num_layers: stacked LSTM layers (paper: 3).
        input_mean: per-input mean used to normalise the state (default 0).
        input_std: per-input standard deviation used to normalise the state (default 1).
    """

    input_mean: torch.Tensor
    input_std: torch.Tensor
    low: torch.Tensor
    high: torch.Tensor

    def __init__(
        self,
        n_inputs: int,
        low: Sequence[float] | np.ndarray,
        high: Sequence[float] | np.ndarray,
        *,
        hidden_size: int = 64,
        num_layers: int = 3,
        input_mean: Sequence[float] | torch.Tensor | None = None,
        input_std: Sequence[float] | torch.Tensor | None = None,
    ) -> None:
        super().__init__()
        low_t = torch.as_tensor(low, dtype=torch.float32).reshape(-1)
        high_t = torch.as_tensor(high, dtype=torch.float32).reshape(-1)
        if low_t.shape != high_t.shape or low_t.numel() == 0:
            raise ValueError(f"control box: low {tuple(low_t.shape)} and high {tuple(high_t.shape)} differ")
        if not bool(torch.all(high_t > low_t)):
            raise ValueError(
                f"control box: every high must exceed its low (low={low_t.tolist()}, high={high_t.tolist()})"
            )
        if n_inputs < 1 or hidden_size < 1 or num_layers < 1:
            raise ValueError("n_inputs, hidden_size and num_layers must be positive")
        self.n_inputs = int(n_inputs)
        self.n_controls = int(low_t.numel())
        self.hidden_size = int(hidden_size)
        self.num_layers = int(num_layers)
        mean = (
            torch.zeros(n_inputs) if input_mean is None else torch.as_tensor(input_mean, dtype=torch.float32)
        )
        std = torch.ones(n_inputs) if input_std is None else torch.as_tensor(input_std, dtype=torch.float32)
        if mean.shape != (n_inputs,) or std.shape != (n_inputs,):
            raise ValueError(f"input_mean and input_std must have shape ({n_inputs},)")
        self.register_buffer("input_mean", mean.clone())
        # A constant input (e.g. a fixed obstacle x-coordinate) has std 0: scale it by 1 instead.
        self.register_buffer("input_std", torch.where(std > 1e-6, std, torch.ones_like(std)).clone())
        self.register_buffer("low", low_t.clone())
        self.register_buffer("high", high_t.clone())
        self.lstm = nn.LSTM(n_inputs, hidden_size, num_layers=num_layers, batch_first=True)
        self.head = nn.Linear(hidden_size, self.n_controls)
        # A small head starts every policy near the middle of the box, with gradients far from
        # tanh's flat tails.
        with torch.no_grad():
            self.head.weight.mul_(0.1)
            self.head.bias.zero_()

    # ------------------------------------------------------------------ normalisation and squashing
    def set_normalisation(self, states: torch.Tensor) -> None:
        """Set the input scaling from example states ``[..., n]`` (their per-input mean and std)."""
        flat = torch.as_tensor(states, dtype=torch.float32).reshape(-1, self.n_inputs)
        std = flat.std(dim=0, unbiased=False) if flat.shape[0] > 1 else torch.ones(self.n_inputs)
        self.input_mean.copy_(flat.mean(dim=0))
        self.input_std.copy_(torch.where(std > 1e-6, std, torch.ones_like(std)))

    def squash(self, z: torch.Tensor) -> torch.Tensor:
        """Map raw head outputs ``z [..., m]`` into the box: ``low + (high − low)(tanh z + 1)/2``."""
        return self.low + (self.high - self.low) * (torch.tanh(z) + 1.0) * 0.5

    def _normalise(self, x: torch.Tensor) -> torch.Tensor:
        return (x.to(self.input_mean.dtype) - self.input_mean) / self.input_std

    # ------------------------------------------------------------------ closed loop
    def initial_hidden(self, batch_size: int) -> Hidden:
        """Zero LSTM state ``(h, c)``: per layer, ``[B, hidden_size]`` zeros."""
        weight = self.head.weight
        zeros = torch.zeros(batch_size, self.hidden_size, dtype=weight.dtype, device=weight.device)
        return (zeros,) * self.num_layers, (zeros,) * self.num_layers

    def closed_loop_weights(self) -> ClosedLoopWeights:
        """The weights of :meth:`step` with the input scaling and the squash folded in.

        The first layer reads the raw state: ``W_ih (x − μ)/σ + b_ih = (W_ih/σ) x + (b_ih −
        (W_ih/σ) μ)``; the head and the squash become one sigmoid, ``low + (high − low)(tanh z +
        1)/2 = low + (high − low)·sigmoid(2z)``, with the head's weights doubled (exactly). Built
        from the parameters by differentiable operations, so gradients reach them; build it once
        per rollout (:func:`stlgan.envs.rollout.rollout` does) and pass it to every :meth:`step`:
        per step it saves five operations and their backward passes.
        """
        layers: list[list[torch.Tensor]] = [list(weights) for weights in self.lstm.all_weights]
        # each layer: [w_ih, w_hh, b_ih, b_hh]
        first = layers[0]
        w_ih = first[0] / self.input_std
        first[0], first[2] = w_ih, first[2] - w_ih.mv(self.input_mean)
        return ClosedLoopWeights(
            layers=tuple(tuple(layer) for layer in layers),
            head_weight=(2.0 * self.head.weight).t(),
            head_bias=2.0 * self.head.bias,
            low=self.low,
            span=self.high - self.low,
        )

    def step(
        self, x: torch.Tensor, hidden: Hidden, weights: ClosedLoopWeights | None = None
    ) -> tuple[torch.Tensor, Hidden]:
        """One closed-loop step.

        Runs the stack one ``torch.lstm_cell`` per layer on ``nn.LSTM``'s own weights (so files
        keep their keys): a single-step ``nn.LSTM`` call pays the whole sequence machinery (and, on
        the CPU, oneDNN's set-up) for one time step; with the cells, a policy-training step (rollout,
        objective, backward, update) costs 1.5× less (docs/benchmarks.md). The input scaling and
        the squash are folded into the weights (:meth:`closed_loop_weights`).

        Args:
            x: the current state ``[B, n]``.
            hidden: the LSTM state from the previous step (or :meth:`initial_hidden`).
            weights: from :meth:`closed_loop_weights` (built here when None; a rollout builds it
                once for all its steps).

        Returns:
            ``(u [B, m], hidden)``: the action in the box and the updated LSTM state.
        """
        if weights is None:
            weights = self.closed_loop_weights()
        out = x.to(self.input_mean.dtype)
        h_in, c_in = hidden
        h_out, c_out = [], []
        for layer, cell in enumerate(weights.layers):
            h, c = torch.lstm_cell(out, (h_in[layer], c_in[layer]), *cell)
            h_out.append(h)
            c_out.append(c)
            out = h
        gate = torch.sigmoid(torch.addmm(weights.head_bias, out, weights.head_weight))
        return torch.addcmul(weights.low, weights.span, gate), (tuple(h_out), tuple(c_out))

    # ------------------------------------------------------------------ open loop (teacher forcing)
    def forward(self, states: torch.Tensor) -> torch.Tensor:
        """Actions for a whole recorded state sequence ``[B, T, n]`` → ``[B, T, m]``.

        Action ``t`` depends on ``states[:, :t+1]`` only (the LSTM is causal), exactly as in a
        closed-loop rollout that visited these states.
        """
        out, _ = self.lstm(self._normalise(states))
        return self.squash(self.head(out))

    # ------------------------------------------------------------------ persistence
    def config(self) -> dict[str, Any]:
        """The constructor arguments (without the learned weights), JSON-serialisable."""
        return {
            "n_inputs": self.n_inputs,
            "low": self.low.tolist(),
            "high": self.high.tolist(),
            "hidden_size": self.hidden_size,
            "num_layers": self.num_layers,
        }


def save_policy(path: str | os.PathLike[str], policy: LSTMPolicy, meta: dict[str, Any]) -> None:
    """Write ``policy`` and JSON ``meta`` (with ``system``) atomically as an ``stlgan.policy`` bundle."""
    save_bundle(path, POLICY_KIND, policy.state_dict(), {**meta, "policy": policy.config()})


MAX_POLICY_SIZE = 1024
"""The largest ``n_inputs``, ``hidden_size`` or number of controls a stored policy may have."""
MAX_POLICY_LAYERS = 16


def load_policy(path: str | os.PathLike[str]) -> tuple[LSTMPolicy, dict[str, Any]]:
    """Load a policy written by :func:`save_policy`, from its file or from a run folder.

    ``path`` may be an adversarial or finetune run folder: its best policy is loaded
    (:func:`stlgan.runs.resolve_policy_path`).

    The stored configuration is checked before the network is built: integer sizes within
    :data:`MAX_POLICY_SIZE` / :data:`MAX_POLICY_LAYERS`, a control box of finite ``low < high``
    of one size, and a parameter count that the stored tensors actually hold (so a hostile file
    cannot make stlgan allocate more than the file itself contains). After loading, every tensor
    must be finite and the input scaling positive.

    Returns:
        ``(policy, meta)``; ``meta["system"]`` names the system it was trained for.

    Raises:
        ArtifactError: not a policy file or run folder, corrupt, or its weights do not fit its
            configuration.
    """
    path = resolve_policy_path(path)
    state, meta = load_bundle(path, POLICY_KIND)
    cfg = meta.get("policy")
    if not isinstance(cfg, dict):
        raise ArtifactError(f"{path}: policy file without its configuration")
    n_inputs, hidden_size, num_layers, low, high = _check_policy_config(path, cfg)
    stored = sum(tensor.numel() for tensor in state.values())
    n_controls = len(low)
    # nn.LSTM's weights and biases, the head, the normalisation and the box.
    needed = (
        4 * hidden_size * (n_inputs + hidden_size + 2)
        + 4 * hidden_size * (2 * hidden_size + 2) * (num_layers - 1)
        + n_controls * (hidden_size + 1)
        + 2 * (n_inputs + n_controls)
    )
    if needed > stored:
        raise ArtifactError(
            f"{path}: damaged policy file: its configuration needs {needed} weights, the file holds {stored}"
        )
    try:
        policy = LSTMPolicy(n_inputs, low, high, hidden_size=hidden_size, num_layers=num_layers)
        policy.load_state_dict(state)
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise ArtifactError(f"{path}: damaged policy file ({str(exc).splitlines()[0][:300]})") from None
    for name, tensor in policy.state_dict().items():
        if tensor.is_floating_point() and not bool(torch.isfinite(tensor).all()):
            raise ArtifactError(f"{path}: damaged policy file: tensor {name} holds NaN or infinite values")
    if not bool((policy.input_std > 0).all()):
        raise ArtifactError(f"{path}: damaged policy file: tensor input_std must be positive")
    box = (policy.low.new_tensor(low), policy.high.new_tensor(high))
    if not (torch.equal(policy.low, box[0]) and torch.equal(policy.high, box[1])):
        raise ArtifactError(
            f"{path}: damaged policy file: the stored control box differs from its configuration"
        )
    policy.eval()
    return policy, meta


def _check_policy_config(
    path: str | os.PathLike[str], cfg: dict[str, Any]
) -> tuple[int, int, int, list[float], list[float]]:
    """``(n_inputs, hidden_size, num_layers, low, high)`` of a stored configuration, or an error."""

    def bad(what: str) -> ArtifactError:
        return ArtifactError(f"{path}: damaged policy file: {what}")

    sizes = []
    for key, largest in (
        ("n_inputs", MAX_POLICY_SIZE),
        ("hidden_size", MAX_POLICY_SIZE),
        ("num_layers", MAX_POLICY_LAYERS),
    ):
        value = cfg.get(key)
        if not isinstance(value, int) or isinstance(value, bool) or not 1 <= value <= largest:
            raise bad(f"policy.{key} must be an integer in [1, {largest}]")
        sizes.append(value)
    box = []
    for key in ("low", "high"):
        value = cfg.get(key)
        if (
            not isinstance(value, list)
            or not 1 <= len(value) <= MAX_POLICY_SIZE
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
            or not all(math.isfinite(v) for v in value)
        ):
            raise bad(f"policy.{key} must be a list of 1 to {MAX_POLICY_SIZE} finite numbers")
        box.append([float(v) for v in value])
    low, high = box
    if len(low) != len(high) or not all(h > lo for lo, h in zip(low, high, strict=True)):
        raise bad("the control box needs low and high of one length with every high > low")
    return sizes[0], sizes[1], sizes[2], low, high
