"""Behavioural cloning: the paper's baseline — the same LSTM policy, supervised on the expert's actions.

Teacher forcing: the policy reads the recorded states ``x^{0:t}`` of each positive demonstration
and is trained to reproduce its recorded action ``u(t)``, minimising the mean squared error

    L = mean_{i,t} ‖π(x^{i,0:t}) − u^i(t)‖²

with Adam over shuffled mini-batches. No formula and no dynamics are involved, which is why BC
cannot be retrained in a new environment without new expert data (the paper's OOD comparison).
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch

from stlgan.config import BCConfig
from stlgan.config.limits import check_policy_training
from stlgan.data import Demonstrations
from stlgan.envs.base import System
from stlgan.envs.rollout import policy_input_size, policy_inputs, split_states
from stlgan.errors import SchemaError
from stlgan.nn.policy import LSTMPolicy
from stlgan.progress import Progress, report


def train_bc(
    system: System,
    demos: Demonstrations,
    *,
    config: BCConfig | None = None,
    seed: int = 0,
    progress: Progress | None = None,
    device: str = "cpu",
) -> tuple[LSTMPolicy, dict[str, Any]]:
    """Clone the positive demonstrations' actions into an :class:`LSTMPolicy` for ``system``.

    Raises:
        SchemaError: the demonstrations have no actions, no states, no positives, or another
            system's state or control sizes.
        ConfigError: a batch would need more memory than the machine has (estimated before
            anything is allocated).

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
    check_policy_training(
        config.batch_size,
        actions.shape[1],
        policy_input_size(system),
        config.hidden_size,
        config.num_layers,
        actions.shape[-1],
        "behavioural cloning",
    )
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
        report(progress, "bc", epoch, config.epochs, {"train_mse": train_mse, "val_mse": val_mse})
    if best_state is not None:
        policy.load_state_dict(best_state)
        val_mse = best_val
    policy.cpu().eval()
    return policy, {"train_mse": train_mse, "val_mse": val_mse, "best_epoch": best_epoch}
