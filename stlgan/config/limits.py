"""Documented size limits, and memory estimates that refuse a run before it allocates.

Every size in a config has a hard upper bound (the ``MAX_*`` constants, checked when the config is
validated). Within them, the sizes still multiply: a policy batch of 100,000 rollouts through a
16-layer, 4096-unit LSTM would need terabytes. So each trainer first estimates the memory its
largest tensors take, from the config and the data's sizes, and refuses with a
:class:`~stlgan.errors.ConfigError` (exit 2) saying how much it would need, before allocating
anything. The estimates are rough (within a factor of about 3) and count what dominates: the
parameters with their gradients and Adam moments, and the activations autograd keeps for one
step. The budget is the machine's physical memory, or ``STLGAN_MEMORY_LIMIT_GB``.

See docs/training.md ("Limits") and docs/inference.md.
"""

from __future__ import annotations

import os

from stlgan.errors import ConfigError

# TLINet
MAX_PREDICATES = 4096  #: predicate modules (and temporal branches)
MAX_WIDTH = 4096  #: modules of one Boolean layer
MAX_BOOLEAN_LAYERS = 8
MAX_TLINET_BATCH = 1_000_000
MAX_EPOCHS = 1_000_000
# the LSTM policy (train-policy, finetune, adversarial, train-bc)
MAX_HIDDEN_SIZE = 4096
MAX_NUM_LAYERS = 16
MAX_POLICY_BATCH = 100_000
MAX_STEPS = 10_000_000
# the adversarial loop
MAX_ITERATIONS = 10_000
MAX_ROLLOUTS = 1_000_000  #: random negatives or policy rollouts added per iteration
MAX_CONJUNCTS = 4096  #: the learned formula's size budget (max_conjuncts)

_GIB = 1024**3


def memory_budget() -> int:
    """Bytes a run may plan to use: ``STLGAN_MEMORY_LIMIT_GB`` or the machine's physical memory."""
    value = os.environ.get("STLGAN_MEMORY_LIMIT_GB")
    if value:
        try:
            limit = float(value)
        except ValueError:
            raise ConfigError(f"STLGAN_MEMORY_LIMIT_GB={value!r}: expected a number of GiB") from None
        if not limit > 0:
            raise ConfigError(f"STLGAN_MEMORY_LIMIT_GB={value!r}: must be > 0")
        return int(limit * _GIB)
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # not POSIX: assume a generous 64 GiB
        return 64 * _GIB


def check_memory(needed: int, what: str, hint: str) -> None:
    """Refuse (ConfigError) when ``needed`` bytes exceed :func:`memory_budget`."""
    budget = memory_budget()
    if needed > budget:
        raise ConfigError(
            f"{what} would need about {_gib(needed)} of memory, more than the {_gib(budget)} available "
            f"(STLGAN_MEMORY_LIMIT_GB); {hint}"
        )


def _gib(n: int) -> str:
    return f"{n / _GIB:,.1f} GiB" if n >= _GIB / 10 else f"{n / 1024**2:,.0f} MiB"


def lstm_training_bytes(batch: int, steps: int, inputs: int, hidden: int, layers: int, outputs: int) -> int:
    """Memory of training an LSTM policy on ``batch`` sequences of ``steps`` steps (float32).

    Parameters ``4H(I + H + 2)`` per layer (an upper bound for the layers above the first) plus the
    output head, each with its gradient and two Adam moments; activations kept for the backward
    pass: about ``10H`` floats per sample, step and layer (the four gates, cell, hidden state and
    their nonlinearities), plus the inputs.
    """
    params = 4 * hidden * (inputs + hidden + 2) * layers + (hidden + 1) * outputs
    activations = batch * steps * (10 * hidden * layers + 2 * inputs + outputs)
    return 4 * (4 * params + activations)


def check_policy_training(
    batch: int, horizon: int, inputs: int, hidden: int, layers: int, outputs: int, what: str
) -> None:
    """Refuse a policy training whose rollouts of ``horizon`` steps could never fit in memory."""
    needed = lstm_training_bytes(batch, horizon, inputs, hidden, layers, outputs)
    check_memory(needed, what, "lower batch_size, hidden_size or num_layers")


def tlinet_training_bytes(
    *,
    n_train: int,
    batch: int,
    length: int,
    n_features: int,
    n_predicates: int,
    sliding: bool,
    widths: list[int],
    itemsize: int,
) -> int:
    """Memory of training TLINet on ``n_train`` signals ``[·, length, n_features]``.

    A mini-batch (at least the 256 traces of the exact evaluation) passes the predicate layer
    ``[B, P, L]``, an inner sliding temporal layer ``[B, P, L, L]`` (windows unfolded), and the
    Boolean layers ``[B, w_i, w_{i−1}]``; each keeps about 20 tensors of its size for the backward
    pass. Plus the training data on the device.
    """
    rows = max(batch, 256)
    per_trace = n_predicates * length * (length if sliding else 1)
    inputs = [n_predicates, *widths[:-1]]
    per_trace += sum(w * n for w, n in zip(widths, inputs, strict=True))
    params = n_predicates * (n_features + 6) + sum(w * n for w, n in zip(widths, inputs, strict=True))
    return itemsize * (20 * rows * per_trace + 4 * params + 2 * n_train * length * n_features)
