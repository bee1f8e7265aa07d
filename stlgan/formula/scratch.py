"""Scratch memory of the exact monitor, and the recorder that replays a chunk's numpy calls.

Internal to :mod:`stlgan.formula.semantics`. A call cuts its batch into chunks of traces; every
chunk but a shorter last one asks for the same arrays in the same order and runs the same numpy
calls on them, only on other values. :class:`Arena` exploits both:

- the ``i``-th array a chunk asks for is the ``i``-th array of the previous chunk, so after the
  first chunk nothing is allocated (and, through the thread's :class:`_Pool`, little after the
  first call: no page faults per call);
- the first chunk's numpy calls are recorded (the function, the arrays themselves and the other
  arguments) and later chunks replay them, which skips the Python work of walking the formula
  (memo look-ups, window bounds, dispatch): measured, a chunk's fixed cost fell from 33–84 µs
  to 15–42 µs for the five formulas of ``benchmarks/bench_robustness.py`` (one trace per chunk).

Only the code that reads the chunk itself (the evaluator's ``load``) runs again for every chunk:
a recorded call that read the input would replay on the first chunk's values.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np

#: Bytes of free scratch buffers kept per thread after a call, for the next chunk or call.
POOL_BYTES = 32 << 20

#: Arrays of fewer elements than this are not pooled (the pool's bookkeeping would cost more).
_POOLED_SIZE = 1 << 12

#: One recorded numpy call, its arguments bound (calling a ``partial`` is a C-level call).
Call = partial[Any]


class _Pool:
    """Free float64 buffers, by capacity, reused from one call to the next.

    A fresh multi-megabyte numpy array is page-faulted in on first touch, which costs more than the
    arithmetic done on it; the allocator returns such arrays to the kernel when they are freed, so
    without reuse every call pays the faults again. Capacities are rounded up to one of four steps
    per power of two (at most 25 % unused) so that arrays of nearby sizes share buffers.
    """

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self.kept = 0
        self.free: dict[int, list[np.ndarray]] = {}

    @staticmethod
    def capacity(size: int) -> int:
        shift = max(size.bit_length() - 3, 0)
        return max(((size + (1 << shift) - 1) >> shift) << shift, 1)

    def take(self, size: int) -> np.ndarray:
        """A 1-D buffer of at least ``size`` elements (contents undefined)."""
        capacity = self.capacity(size)
        buffers = self.free.get(capacity)
        if buffers:
            self.kept -= capacity * 8
            return buffers.pop()
        return np.empty(capacity)

    def give_back(self, buffers: list[np.ndarray]) -> None:
        for buffer in buffers:
            if buffer.size < _POOLED_SIZE or self.kept + buffer.nbytes > self.limit:
                continue  # dropped: freed as usual
            self.free.setdefault(buffer.size, []).append(buffer)
            self.kept += buffer.nbytes


_POOLS = threading.local()


def pool() -> _Pool:
    """This thread's pool (arrays are never shared between threads)."""
    found = getattr(_POOLS, "pool", None)
    if found is None:
        found = _POOLS.pool = _Pool(POOL_BYTES)
    return found


class Arena:
    """The arrays of one call, handed out again chunk after chunk, and the recorder of calls.

    Attributes:
        batch: B, the traces of the current chunk: :meth:`new` gives ``[rows, B]`` arrays.
        recording: the calls made through :meth:`run` since :meth:`record`, or None.
    """

    def __init__(self, source: _Pool) -> None:
        self.pool = source
        self.buffers: list[np.ndarray] = []
        self.used = 0
        self.batch = 0
        self.recording: list[Call] | None = None

    def reset(self, batch: int) -> None:
        """Start a chunk of ``batch`` traces: the arrays handed out so far may be handed out again."""
        self.batch = batch
        self.used = 0

    def _slot(self, elements: int) -> np.ndarray:
        """The next 1-D float64 buffer, of at least ``elements`` elements."""
        index = self.used
        self.used += 1
        if index < len(self.buffers):
            buffer = self.buffers[index]
            if buffer.size >= elements:
                return buffer
            self.pool.give_back([buffer])
            self.buffers[index] = buffer = self._take(elements)
            return buffer
        buffer = self._take(elements)
        self.buffers.append(buffer)
        return buffer

    def _take(self, elements: int) -> np.ndarray:
        # numpy's allocator keeps small blocks: no page faults to save there
        return self.pool.take(elements) if elements >= _POOLED_SIZE else np.empty(max(elements, 1))

    def new(self, rows: int) -> np.ndarray:
        """An uninitialised ``[rows, B]`` float64 array, live until the next :meth:`reset`."""
        size = rows * self.batch
        return self._slot(size)[:size].reshape(rows, self.batch)

    def new_mask(self, rows: int) -> np.ndarray:
        """An uninitialised ``[rows, B]`` bool array, live until the next :meth:`reset`."""
        size = rows * self.batch
        return self._slot((size + 7) // 8).view(np.bool_)[:size].reshape(rows, self.batch)

    def run(self, function: Callable[..., Any], *args: Any, **kwargs: Any) -> np.ndarray:
        """``function(*args, **kwargs)`` (a numpy function writing ``out=``), recorded if a
        recording is on; returns its result.

        A recorded call must write only into arrays of this arena and read only arrays of this
        arena or constants, so that replaying it on the next chunk computes that chunk's values.
        """
        call = partial(function, *args, **kwargs)
        if self.recording is not None:
            self.recording.append(call)
        result: np.ndarray = call()
        return result

    def copy(self, target: np.ndarray, source: np.ndarray | float, **kwargs: Any) -> None:
        """``np.copyto(target, source, **kwargs)``, recorded as :meth:`run` records."""
        call = partial(np.copyto, target, source, **kwargs)
        if self.recording is not None:
            self.recording.append(call)
        call()

    def record(self) -> None:
        self.recording = []

    def stop(self) -> list[Call]:
        calls, self.recording = self.recording or [], None
        return calls

    def release(self) -> None:
        """Give every buffer back to the pool (the arena is not used afterwards)."""
        self.pool.give_back(self.buffers)
        self.buffers = []
        self.recording = None


def replay(calls: list[Call]) -> None:
    """Run recorded calls again, in order."""
    for call in calls:
        call()
