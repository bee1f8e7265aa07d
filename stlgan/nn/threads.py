"""The one torch thread policy of every command (and every trial of a sweep) that runs torch.

Every network here is small (a 3 × 64 LSTM on batches of 64, TLINet on a few hundred traces): its
operations are too short for torch's intra-op threads to pay for their synchronisation, and on a
shared machine extra threads oversubscribe the cores. Measured on 2 shared cores: a 2-thread
``train-policy`` used 5× the CPU time of a 1-thread one for the same steps, and ``stlgan infer``
on 1,600 traces took 410 s at load 5 with torch's default threads against 29 s alone (20 epochs
with two CPU-bound processes beside it: 16.2 s with the default threads, 8.7 s with one).

So torch runs on **one** intra-op thread unless ``STLGAN_TORCH_THREADS`` asks for more.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

from stlgan.errors import ConfigError

#: The environment variable that sets torch's intra-op thread count (default 1).
THREADS_ENV = "STLGAN_TORCH_THREADS"
#: The most threads it may ask for (more would only oversubscribe any machine stlgan runs on).
MAX_THREADS = 1024


def torch_threads() -> int:
    """The thread count the policy asks for: ``STLGAN_TORCH_THREADS`` (a positive integer), else 1.

    Raises:
        ConfigError: the variable is set to something other than an integer in 1..MAX_THREADS.
    """
    raw = os.environ.get(THREADS_ENV, "").strip()
    if not raw:
        return 1
    try:
        threads = int(raw) if len(raw) <= 8 else 0  # a longer number is no thread count
    except ValueError:
        threads = 0
    if not 1 <= threads <= MAX_THREADS:
        shown = raw if len(raw) <= 40 else raw[:40] + "…"
        raise ConfigError(
            f"{THREADS_ENV} must be an integer from 1 to {MAX_THREADS} (torch threads), got {shown!r}"
        )
    return threads


def apply_thread_policy() -> int:
    """Set torch's intra-op threads to :func:`torch_threads`; returns the count set.

    Call it once at the start of anything that runs torch (each CLI command does; a sweep calls it
    in each trial's process).
    """
    import torch  # deferred: the CLI reads the thread policy before it knows it needs torch

    threads = torch_threads()
    if torch.get_num_threads() != threads:
        torch.set_num_threads(threads)
    return threads


@contextlib.contextmanager
def thread_policy() -> Iterator[int]:
    """:func:`apply_thread_policy` for a block, restoring torch's previous thread count after it.

    For library callers (a sweep trial, a notebook) that must not change the process's setting.
    """
    import torch  # deferred: as in apply_thread_policy

    previous = torch.get_num_threads()
    try:
        yield apply_thread_policy()
    finally:
        torch.set_num_threads(previous)
