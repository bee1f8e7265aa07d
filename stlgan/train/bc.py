"""Behavioural cloning: the paper's baseline — the same LSTM policy, supervised on the expert's actions.

Teacher forcing: the policy reads the recorded states ``x^{0:t}`` of each positive demonstration
and is trained to reproduce its recorded action ``u(t)``, minimising the mean squared error

    L = mean_{i,t} ‖π(x^{i,0:t}) − u^i(t)‖²

with Adam over shuffled mini-batches. No formula and no dynamics are involved, which is why BC
cannot be retrained in a new environment without new expert data (the paper's OOD comparison).
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch

from stlgan.errors import ConfigError, SchemaError
from stlgan.nn.policy import LSTMPolicy
from stlgan.train.policy import config_from_dict
from stlgan.train.rollout import policy_input_size, policy_inputs, split_states

#: ``progress(done, total, metrics)``: called after every epoch.
BCProgress = Callable[[int, int, dict[str, float]], None]


@dataclass
class BCConfig:
    """Settings of behavioural cloning (YAML keys of a ``bc:`` section or a whole file).

    Attributes:
        epochs: passes over the demonstrations.
        batch_size: demonstrations per Adam step.
        lr: Adam learning rate.
        hidden_size: LSTM units per layer (paper: 64).
        num_layers: LSTM layers (paper: 3).
        val_split: share of demonstrations held out to pick the best epoch (0 = keep the last).
    """

    epochs: int = 200
    batch_size: int = 64
    lr: float = 3e-3
    hidden_size: int = 64
    num_layers: int = 3
    val_split: float = 0.1

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size", "hidden_size", "num_layers"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"bc.{name} must be a positive integer, got {value!r}")
        if not (isinstance(self.lr, (int, float)) and self.lr > 0):
            raise ConfigError(f"bc.lr must be a positive number, got {self.lr!r}")
        if not (isinstance(self.val_split, (int, float)) and 0 <= self.val_split < 1):
            raise ConfigError(f"bc.val_split must be in [0, 1), got {self.val_split!r}")

    @classmethod
    def from_dict(cls, data: dict[str, Any] | None, where: str = "bc") -> BCConfig:
        return config_from_dict(cls, data, where)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def train_bc(
    system: Any,
    demos: Any,
    *,
    config: BCConfig | None = None,
    seed: int = 0,
    progress: BCProgress | None = None,
    device: str = "cpu",
) -> tuple[LSTMPolicy, dict[str, Any]]:
    """Clone the positive demonstrations' actions into an :class:`LSTMPolicy` for ``system``.

    Raises:
        SchemaError: the demonstrations have no actions, no states, no positives, or another
            system's state or control sizes.

    Returns:
        ``(policy, metrics)`` with ``train_mse``, ``val_mse`` (NaN without a validation split) and
        ``best_epoch``.
    """
    config = config or BCConfig()
    positives = demos.positives()
    if positives.features.shape[0] == 0:
        raise SchemaError("behavioural cloning needs positive demonstrations; the file has none")
    if positives.actions is None:
        raise SchemaError("behavioural cloning needs the demonstrations' actions; the file records none")
    x_ag, x_env = split_states(system, positives)
    actions = np.asarray(positives.actions, dtype=np.float32)
    if actions.shape[-1] != len(system.control_low):
        raise SchemaError(
            f"the demonstrations' actions have {actions.shape[-1]} components, the {system.name} system "
            f"has {len(system.control_low)} controls"
        )
    # x(0..T-1) → u(0..T-1), as the policy reads them
    states = policy_inputs(system, np.concatenate([x_ag, x_env], axis=-1)[:, :-1]).numpy()
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    policy = LSTMPolicy(
        policy_input_size(system),
        system.control_low,
        system.control_high,
        hidden_size=config.hidden_size,
        num_layers=config.num_layers,
    )
    policy.set_normalisation(torch.from_numpy(states))
    # Targets on the box's boundary are reachable by tanh only asymptotically: pull them a hair
    # inside so the loss has a finite minimiser.
    low, high = policy.low.numpy(), policy.high.numpy()
    inset = 1e-3 * (high - low)
    actions = np.clip(actions, low + inset, high - inset)

    order = rng.permutation(states.shape[0])
    n_val = int(round(config.val_split * states.shape[0])) if states.shape[0] > 1 else 0
    val_idx, train_idx = order[:n_val], order[n_val:]
    x_train, u_train = torch.from_numpy(states[train_idx]), torch.from_numpy(actions[train_idx])
    x_val, u_val = torch.from_numpy(states[val_idx]), torch.from_numpy(actions[val_idx])
    policy.to(device).train()
    optimiser = torch.optim.Adam(policy.parameters(), lr=config.lr)
    best_state, best_val, best_epoch = None, float("inf"), config.epochs
    train_mse = val_mse = float("nan")
    for epoch in range(1, config.epochs + 1):
        total = 0.0
        permutation = rng.permutation(len(train_idx))
        for lo in range(0, len(train_idx), config.batch_size):
            idx = torch.from_numpy(permutation[lo : lo + config.batch_size])
            pred = policy(x_train[idx].to(device))
            loss = torch.mean((pred - u_train[idx].to(device)) ** 2)
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            optimiser.step()
            total += float(loss.detach()) * len(idx)
        train_mse = total / len(train_idx)
        if n_val:
            with torch.no_grad():
                val_mse = float(torch.mean((policy(x_val.to(device)) - u_val.to(device)) ** 2))
            if val_mse < best_val:
                best_val, best_epoch = val_mse, epoch
                best_state = copy.deepcopy(policy.state_dict())
        if progress is not None:
            progress(epoch, config.epochs, {"train_mse": train_mse, "val_mse": val_mse})
    if best_state is not None:
        policy.load_state_dict(best_state)
        val_mse = best_val
    policy.cpu().eval()
    return policy, {"train_mse": train_mse, "val_mse": val_mse, "best_epoch": best_epoch}
