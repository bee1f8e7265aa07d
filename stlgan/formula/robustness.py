"""Exact (quantitative and Boolean) semantics of STL formulas on discrete-time signals, in numpy.

Signals are ``[B, T+1, D]`` float arrays: B traces, T+1 samples (steps ``0..T``), D named features.
Every rule works on a whole batch and a whole range of time steps at once; the only Python loops
are over formula nodes and over the ``log2(window)`` passes of the sliding-window scheme below.

Semantics (robustness ``r(φ, t)``, see :mod:`stlgan.formula.ast`):

- ``aᵀy ≥ b`` / ``aᵀy > b``: ``aᵀy(t) − b``;  ``aᵀy ≤ b`` / ``aᵀy < b``: ``b − aᵀy(t)``.
- ``true`` / ``false``: ``+inf`` / ``−inf``;  ``!φ``: ``−r(φ)``;  ``&`` / ``|``: min / max;
  ``φ -> ψ``: ``max(−r(φ), r(ψ))``.
- ``G[a,b] φ`` / ``F[a,b] φ``: min / max of ``r(φ, t')`` over ``t' ∈ [t+a, min(t+b, T)]``.
- ``φ U[a,b] ψ``: ``max_{t' ∈ [t+a, min(t+b, T)]} min(r(ψ, t'), min_{t ≤ t'' < t'} r(φ, t''))``.
- Unbounded operators (``interval=None``) run from ``t`` to ``T``.

These are rtamt's discrete-time offline semantics (windows that run past the end of the signal are
cut to the samples that exist), checked against rtamt in ``tests/formula/test_rtamt_oracle.py``.

**Windows that start past the end.** Where rtamt silently returns ``±inf`` for a window with no
samples (``t + a > T``), stlgan refuses: if the value at ``t = 0`` depends on such a window,
:func:`robustness` and :func:`satisfied` raise :class:`~stlgan.errors.EvaluationError` naming the
operator, its interval and the signal length. With ``trace=True`` the value at every later step
that depends on such a window is ``NaN`` ("undefined: the signal is too short to decide"); the
NaN propagates to every value that depends on it, and to nothing else.

**Evaluation is demand-driven.** For the value at ``t = 0`` each subformula is computed only on the
steps its parent needs: in ``G[45,47] φ`` the child ``φ`` is evaluated on steps 45..47 only.

**Sliding windows** use a doubling (sparse-table) scheme: ``m_{k+1}(t) = min(m_k(t), m_k(t+2^k))``
gives minima over blocks of ``2^k`` samples, and a window of width ``w`` is the min of two
overlapping blocks of ``2^⌊log2 w⌋`` — ``O(log w)`` elementwise passes. Until uses the same doubling
on pairs ``(U, L)`` (until value and running left minimum over a block), which compose
associatively: ``U_{AB} = max(U_A, min(L_A, U_B))``, ``L_{AB} = min(L_A, L_B)``.

**Boolean semantics.** :func:`satisfied` runs the same machinery with every predicate replaced by
``+1`` where it holds and ``−1`` where it does not (honouring ``>`` vs ``>=`` at equality): min and
max of ±1 values are exactly conjunction and disjunction, so the verdict is exact, including at a
robustness of exactly 0.

Internally arrays are time-major, ``[steps, B]``, so that shifts in time are contiguous row blocks.
"""

from __future__ import annotations

import math
import sys
import threading
import types
from collections.abc import Sequence

import numpy as np

from stlgan.errors import EvaluationError, SchemaError, SignalError
from stlgan.formula.ast import (
    Always,
    And,
    Const,
    Eventually,
    Formula,
    Implies,
    Interval,
    Not,
    Or,
    Predicate,
    Until,
)

__all__ = ["check_defined", "robustness", "satisfied"]

_INF = np.inf


def robustness(
    formula: Formula, signals: np.ndarray, names: Sequence[str], *, trace: bool = False
) -> np.ndarray:
    """Exact robustness of ``formula`` on a batch of signals.

    Args:
        formula: the formula (any node of :mod:`stlgan.formula.ast`).
        signals: ``[B, T+1, D]`` real array (converted to float64); column ``d`` is ``names[d]``.
            Rank 3 only: pass ``signals[None]`` for a single trace.
        names: the D feature names; predicates bind to columns by name.
        trace: return the robustness at every step instead of at ``t = 0`` only.

    Returns:
        float64 ``[B]`` (robustness at ``t = 0``), or ``[B, T+1]`` with ``trace=True``, where steps
        whose value depends on a window starting past the end of the signal are ``NaN``.

    Raises:
        SchemaError: ``signals`` is not a finite real ``[B, T+1, D]`` array matching ``names``
            (only the values the formula reads are checked for NaN/inf).
        SignalError: the formula names a signal that is not in ``names``.
        EvaluationError: the value at ``t = 0`` needs a window that starts past the end.
    """
    return _evaluate(formula, signals, names, trace=trace, boolean=False)


def check_defined(formula: Formula, length: int) -> None:
    """Check that ``formula`` has a value at ``t = 0`` on signals of ``length`` samples.

    Integer arithmetic on the windows only: nothing the size of a signal is allocated, so any
    window and length can be checked.

    Raises:
        EvaluationError: the value at ``t = 0`` needs a window that starts past the end (the
            message names the operator, as :func:`robustness` does).
    """
    if length < 1:
        raise ValueError(f"length must be at least 1, got {length}")
    _plan(formula, 0, 0, length - 1, {}, strict=True)


def satisfied(formula: Formula, signals: np.ndarray, names: Sequence[str]) -> np.ndarray:
    """Boolean verdict of ``formula`` at ``t = 0`` for each trace (exact, strictness honoured).

    ``x >= 0`` holds at ``x = 0`` and ``x > 0`` does not; where the robustness is nonzero the
    verdict is its sign.

    Args:
        formula: the formula.
        signals: ``[B, T+1, D]`` real array.
        names: the D feature names.

    Returns:
        bool ``[B]``.

    Raises:
        The same errors as :func:`robustness`.
    """
    return _evaluate(formula, signals, names, trace=False, boolean=True) > 0


# --------------------------------------------------------------------------------------------
# Input checks


def _checked_inputs(
    formula: Formula, signals: np.ndarray, names: Sequence[str]
) -> tuple[np.ndarray, dict[str, int]]:
    """Validate ``signals``/``names`` against each other and the formula; return float64 + columns."""
    if isinstance(names, str):
        raise SchemaError(f"names must be a sequence of feature names, got the string {names!r}")
    names = tuple(names)
    for name in names:
        if not isinstance(name, str):
            raise SchemaError(f"feature names must be strings, got {name!r}")
    if len(set(names)) != len(names):
        duplicates = sorted({name for name in names if names.count(name) > 1})
        raise SchemaError(f"duplicate feature names: {', '.join(duplicates)}")
    array = np.asarray(signals)
    if array.dtype.kind not in "fiu":
        raise SchemaError(f"signals must be a real-valued array, got dtype {array.dtype}")
    if array.ndim != 3:
        raise SchemaError(
            f"signals must have shape [B, T+1, D] (rank 3), got shape {list(array.shape)}; "
            "for a single trace pass signals[None]"
        )
    if array.shape[2] != len(names):
        raise SchemaError(
            f"signals have {array.shape[2]} features (shape {list(array.shape)}) but "
            f"{len(names)} names were given: {', '.join(names)}"
        )
    if array.shape[1] == 0:
        raise SchemaError(f"signals have no time steps (shape {list(array.shape)})")
    columns = {name: index for index, name in enumerate(names)}
    unknown = sorted(formula.signals() - columns.keys())
    if unknown:
        known = ", ".join(names) if names else "(none)"
        plural = "s" if len(unknown) > 1 else ""
        raise SignalError(f"unknown signal{plural} {', '.join(unknown)}; the signals are: {known}")
    return array.astype(np.float64, copy=False), columns


def _report_non_finite(
    window: np.ndarray, columns: dict[str, int], name: str, first_step: int, first_trace: int
) -> None:
    """Raise SchemaError for the first NaN/inf of signal ``name`` in ``window``.

    ``window`` is ``signals[first_trace:..., first_step:...]``; the message gives absolute indices.
    """
    column = window[:, :, columns[name]]
    trace_index, step = (int(i) for i in np.argwhere(~np.isfinite(column))[0])
    value = column[trace_index, step]
    raise SchemaError(
        f"signal {name!r} is {value} in trace {first_trace + trace_index} at step {first_step + step}; "
        "signals must be finite"
    )


# --------------------------------------------------------------------------------------------
# Needed ranges: which steps of each subformula the result depends on


def _label(node: Formula) -> str:
    """The subformula as written (ascii), for error messages: ``G[3,5] (x > 0)``."""
    from stlgan.formula.printer import to_string  # imported on the error path only

    return to_string(node, "ascii")


def _plan(
    node: Formula, lo: int, hi: int, last: int, reads: dict[str, tuple[int, int]], *, strict: bool
) -> None:
    """Check that ``node`` on steps ``lo..hi`` is defined and record the steps each signal is read.

    With ``strict=False`` nothing is raised: the steps whose window starts past the end are left out
    (they evaluate to NaN).

    The ranges are exact: a temporal operator needed on ``[lo, hi]`` needs its child on every step of
    ``[lo+a, min(hi+b, T)]`` (Until: the right child there, the left child on
    ``[lo, min(hi+b, T) − 1]``). ``reads`` accumulates, per signal name, the union ``(first, last)``
    of the steps predicates read.

    Raises:
        EvaluationError: ``strict`` and a needed window starts past the end (``t + a > T``).
    """
    match node:
        case Const():
            return
        case Predicate():
            for name in node.names:
                first, final = reads.get(name, (lo, hi))
                reads[name] = (min(first, lo), max(final, hi))
        case Not(child=child):
            _plan(child, lo, hi, last, reads, strict=strict)
        case And(operands=operands) | Or(operands=operands):
            for operand in operands:
                _plan(operand, lo, hi, last, reads, strict=strict)
        case Implies(left=left, right=right):
            _plan(left, lo, hi, last, reads, strict=strict)
            _plan(right, lo, hi, last, reads, strict=strict)
        case Always(child=child, interval=interval) | Eventually(child=child, interval=interval):
            start, end = _bounds(interval, lo, last)
            if strict:
                _raise_if_past_end(node, start, hi, last)
            hi = min(hi, last - start)  # the steps whose window has samples
            if hi < lo:
                return
            _plan(child, lo + start, min(hi + end, last), last, reads, strict=strict)
        case Until(left=left, right=right, interval=interval):
            start, end = _bounds(interval, lo, last)
            if strict:
                _raise_if_past_end(node, start, hi, last)
            hi = min(hi, last - start)  # the steps whose window has samples
            if hi < lo:
                return
            right_end = min(hi + end, last)
            _plan(right, lo + start, right_end, last, reads, strict=strict)
            if right_end - 1 >= lo:
                _plan(left, lo, right_end - 1, last, reads, strict=strict)
        case _:
            raise TypeError(f"unknown formula node {type(node).__name__}")


def _raise_if_past_end(node: Formula, start: int, hi: int, last: int) -> None:
    if hi + start <= last:
        return
    where = "at step 0" if hi == 0 else f"the formula needs its value up to step {hi}, where"
    raise EvaluationError(
        f"{_label(node)}: {where} its window starts at step {hi + start}, past the end of the signal "
        f"({last + 1} samples, steps 0..{last}); use longer traces or a window that starts earlier"
    )


def _bounds(interval: Interval | None, lo: int, last: int) -> tuple[int, int]:
    """``(a, b)`` of a window; unbounded = ``[0, T − lo]``, which reaches the end from every step."""
    if interval is None:
        return 0, last - lo
    # Every window from a step >= lo ends by T, so a longer one reads nothing more: clip it here,
    # before any array is sized from it (G[0,10^18] needs no more memory than G[0,T]).
    return interval.start, max(min(interval.end, last - lo), interval.start)


# --------------------------------------------------------------------------------------------
# Scratch buffers kept between chunks and calls

#: Traces evaluated together at most: small enough that the temporaries of a chunk of short traces
#: stay in cache, large enough that the per-node Python overhead is shared by many traces.
CHUNK = 2048

#: Samples (steps × traces) per chunk at most, so that long traces are cut into chunks of fewer
#: traces: every temporary array of a chunk then holds at most ``CHUNK_ELEMENTS`` values (8 MiB),
#: and the memory used beside the input stays bounded whatever the trace length.
CHUNK_ELEMENTS = 1 << 20

#: Bytes of free scratch buffers kept per thread after a call, for the next chunk or call.
POOL_BYTES = 32 << 20


class _Pool:
    """Free float64 buffers, by capacity, reused from one chunk and one call to the next.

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
            if self.kept + buffer.nbytes > self.limit:
                continue  # dropped: freed as usual
            self.free.setdefault(buffer.size, []).append(buffer)
            self.kept += buffer.nbytes


#: Arrays of fewer elements than this are not pooled (the pool's bookkeeping would cost more).
_POOLED_SIZE = 1 << 12

_POOLS = threading.local()


def _pool() -> _Pool:
    pool = getattr(_POOLS, "pool", None)
    if pool is None:
        pool = _POOLS.pool = _Pool(POOL_BYTES)
    return pool


# --------------------------------------------------------------------------------------------
# Evaluation


class _Evaluator:
    """Evaluates subformulas on step ranges, time-major ``[steps, B]``, with memoisation.

    Every array it creates comes from the thread's :class:`_Pool` and goes back there in
    :meth:`release`, once the chunk's result has been copied out.

    Attributes:
        series: signal name → ``(first_step, values [steps, B])``: each signal gathered once, over
            the union of the steps the formula reads (contiguous, so later slices are cheap).
        last: T, the last step.
        batch: B.
        boolean: predicates give ±1 (Boolean semantics) instead of their robustness.
        keys: node → small integer, equal for structurally equal nodes (the memo's key, hashed
            in O(1) whatever the size of the subformula).
    """

    def __init__(self, last: int, batch: int, boolean: bool, keys: dict[int, int], pool: _Pool) -> None:
        self.series: dict[str, tuple[int, np.ndarray]] = {}
        self.last = last
        self.batch = batch
        self.boolean = boolean
        self.keys = keys
        self.pool = pool
        self.owned: list[np.ndarray] = []
        self.cache: dict[tuple, np.ndarray] = {}

    # --- buffers ------------------------------------------------------------------------------

    def new(self, rows: int) -> np.ndarray:
        """An uninitialised ``[rows, B]`` float64 array (from the pool unless it is small)."""
        size = rows * self.batch
        if size < _POOLED_SIZE:  # numpy's allocator keeps small blocks: no page faults to save
            return np.empty((rows, self.batch))
        buffer = self.pool.take(size)
        self.owned.append(buffer)
        return buffer[:size].reshape(rows, self.batch)

    def full(self, rows: int, value: float) -> np.ndarray:
        out = self.new(rows)
        out.fill(value)
        return out

    def release(self) -> None:
        """Give every buffer back to the pool (the evaluator is not used afterwards)."""
        self.cache.clear()
        self.series.clear()
        self.pool.give_back(self.owned)
        self.owned = []

    def gather(self, chunk: np.ndarray, column: int, first: int, final: int) -> np.ndarray:
        """``chunk[:, first:final+1, column]`` as a contiguous time-major ``[steps, B]`` block."""
        out = self.new(final - first + 1)
        np.copyto(out, chunk[:, first : final + 1, column].T)
        return out

    # --- nodes --------------------------------------------------------------------------------

    def values(self, node: Formula, lo: int, hi: int) -> np.ndarray:
        """``r(node, t)`` for ``t = lo..hi`` as ``[hi − lo + 1, B]`` (NaN where undefined).

        The returned array may be shared through the cache (or be a view of a signal): callers
        never write into it.
        """
        key = (self.keys[id(node)], lo, hi)
        cached = self.cache.get(key)
        if cached is None:
            cached = self._compute(node, lo, hi)
            self.cache[key] = cached
        return cached

    def _compute(self, node: Formula, lo: int, hi: int) -> np.ndarray:
        steps = hi - lo + 1
        match node:
            case Const(value=value):
                return self.full(steps, _INF if value else -_INF)
            case Predicate():
                return self._predicate(node, lo, hi)
            case Not(child=child):
                return np.negative(self.values(child, lo, hi), out=self.new(steps))
            case And(operands=operands) | Or(operands=operands):
                combine = np.minimum if isinstance(node, And) else np.maximum
                out = combine(
                    self.values(operands[0], lo, hi), self.values(operands[1], lo, hi), out=self.new(steps)
                )
                for operand in operands[2:]:
                    combine(out, self.values(operand, lo, hi), out=out)
                return out
            case Implies(left=left, right=right):
                out = np.negative(self.values(left, lo, hi), out=self.new(steps))
                return np.maximum(out, self.values(right, lo, hi), out=out)
            case Always() | Eventually():
                return self._temporal(node, lo, hi)
            case Until(left=left, right=right, interval=interval):
                return self._until(left, right, interval, lo, hi)
            case _:
                raise TypeError(f"unknown formula node {type(node).__name__}")

    def _column(self, name: str, lo: int, hi: int) -> np.ndarray:
        """Signal ``name`` on steps ``lo..hi``: a view ``[steps, B]`` of the gathered series."""
        first, values = self.series[name]
        return values[lo - first : hi - first + 1]

    def _linear(self, terms: tuple[tuple[float, str], ...], lo: int, hi: int) -> np.ndarray:
        """``aᵀy(t)`` for ``t = lo..hi``, shared by every predicate with the same terms.

        Summed term by term in the order written (``c₁y₁ + c₂y₂ + …``, each product rounded),
        exactly as the definition reads, so verdicts at exactly 0 do not depend on a library's
        summation order; a coefficient of ±1 adds or subtracts the signal without a product.
        A single term ``1·y`` is a view of the signal itself.
        """
        key = ("linear", terms, lo, hi)
        cached = self.cache.get(key)
        if cached is not None:
            return cached
        steps = hi - lo + 1
        total: np.ndarray | None = None
        fresh = False  # whether `total` is this method's own array (else a view of a signal)
        for coef, name in terms:
            column = self._column(name, lo, hi)
            if total is None:
                fresh = coef != 1.0
                total = np.multiply(column, coef, out=self.new(steps)) if fresh else column
                continue
            out = total if fresh else self.new(steps)
            fresh = True
            if coef == 1.0:
                np.add(total, column, out=out)
            elif coef == -1.0:
                np.subtract(total, column, out=out)
            else:
                product = np.multiply(column, coef, out=self.new(steps))
                np.add(total, product, out=out)
            total = out
        assert total is not None  # the AST requires at least one term
        self.cache[key] = total
        return total

    def _predicate(self, node: Predicate, lo: int, hi: int) -> np.ndarray:
        """``aᵀy(t) − b`` (``>``, ``>=``) or ``b − aᵀy(t)`` (``<``, ``<=``); ±1 in Boolean mode."""
        return self._compare(node, self._linear(node.terms, lo, hi), nan_possible=False)

    def _compare(self, node: Predicate, total: np.ndarray, *, nan_possible: bool) -> np.ndarray:
        """The predicate's robustness (or ±1 in Boolean mode) from ``aᵀy`` (``total``, not written)."""
        out = self.new(len(total))
        if self.boolean:
            compare = {"<": np.less, "<=": np.less_equal, ">": np.greater, ">=": np.greater_equal}[node.op]
            holds = compare(total, node.bound)
            np.multiply(holds, 2.0, out=out)
            out -= 1.0
            if nan_possible:
                np.copyto(out, np.nan, where=np.isnan(total))  # undefined stays undefined
            return out
        if node.is_greater:
            return np.subtract(total, node.bound, out=out)
        return np.subtract(node.bound, total, out=out)

    # --- G and F ------------------------------------------------------------------------------

    def _temporal(self, node: Always | Eventually, lo: int, hi: int) -> np.ndarray:
        """``G``/``F``: min/max of the child over ``[t+a, min(t+b, T)]`` for ``t = lo..hi``.

        A chain of ``G``/``F`` over a one-signal predicate ``g(y) = c·y − b`` is windowed on the raw
        signal and mapped once at the end: ``g`` is monotone (rounding included) and min/max
        commute with monotone maps — ``G (c·y > b) = g(min y)`` for ``c > 0``, ``g(max y)`` for
        ``c < 0`` — which saves a full pass and a copy per level, and lets ``G[20,57] (v > 1)`` and
        ``F[20,57] (v < 0)`` share one window minimum.
        """
        source = _monotone_source(node)
        if source is None:
            combine, identity = (np.minimum, _INF) if isinstance(node, Always) else (np.maximum, -_INF)
            child_lo, child_hi = self._child_range(node, lo, hi)
            values = self.values(node.child, child_lo, child_hi) if child_lo <= child_hi else None
            return self._window(node, combine, identity, values, lo, hi)
        predicate, increasing = source
        raw = self._raw(node, lo, hi, increasing)
        coef = predicate.terms[0][0]
        if coef != 1.0:
            raw = np.multiply(raw, coef, out=self.new(len(raw)))
        return self._compare(predicate, raw, nan_possible=True)

    def _raw(self, node: Formula, lo: int, hi: int, increasing: bool) -> np.ndarray:
        """A ``G``/``F`` chain evaluated on the raw signal of its predicate (see :meth:`_temporal`).

        Memoised by the chain's windows and min/max kinds (not its bound), so chains that differ
        only in the predicate's bound or direction share their windows.
        """
        if isinstance(node, Predicate):
            return self._column(node.terms[0][1], lo, hi)
        assert isinstance(node, Always | Eventually)  # guaranteed by _monotone_source
        takes_min = isinstance(node, Always) == increasing  # a decreasing g swaps min and max
        key = ("raw", _chain_key(node, increasing), lo, hi)
        cached = self.cache.get(key)
        if cached is not None:
            return cached
        combine, identity = (np.minimum, _INF) if takes_min else (np.maximum, -_INF)
        child_lo, child_hi = self._child_range(node, lo, hi)
        values = self._raw(node.child, child_lo, child_hi, increasing) if child_lo <= child_hi else None
        result = self._window(node, combine, identity, values, lo, hi)
        self.cache[key] = result
        return result

    def _child_range(self, node: Always | Eventually, lo: int, hi: int) -> tuple[int, int]:
        """The steps ``[lo+a, min(hi+b, T)]`` of the child that ``node`` needs on ``lo..hi``."""
        start, end = _bounds(node.interval, lo, self.last)
        return lo + start, min(hi + end, self.last)

    def _window(
        self,
        node: Always | Eventually,
        combine: np.ufunc,
        identity: float,
        values: np.ndarray | None,
        lo: int,
        hi: int,
    ) -> np.ndarray:
        """``combine`` of ``values`` (the child on :meth:`_child_range`) over each step's window.

        Returns ``[hi − lo + 1, B]``, NaN at steps whose window starts past the end.
        """
        start, end = _bounds(node.interval, lo, self.last)
        steps = hi - lo + 1
        defined = min(hi, self.last - start) - lo + 1  # steps whose window has samples
        if defined <= 0 or values is None:
            return self.full(steps, np.nan)
        if defined == 1:  # one window: all of `values`
            result = combine.reduce(values, axis=0, keepdims=True, out=self.new(1))
        elif lo + end >= self.last:  # every window reaches the end: a suffix min/max
            result = self.new(len(values))
            combine.accumulate(values[::-1], axis=0, out=result[::-1])
            result = result[:defined]
        else:
            result = self._sliding(combine, identity, values, end - start + 1, defined)
        return self._pad_undefined(result, steps)

    def _sliding(
        self, combine: np.ufunc, identity: float, values: np.ndarray, width: int, count: int
    ) -> np.ndarray:
        """``out[i] = combine(values[i .. i+width−1])`` for ``i < count``, entries past the end = identity.

        Doubling (sparse table): ``O(log width)`` passes over ``[steps, B]`` arrays, alternating two
        buffers (writing a level over the one it is read from would make numpy copy the input).
        """
        needed = count - 1 + width
        if len(values) < needed:
            padded = self.new(needed)
            padded[: len(values)] = values
            padded[len(values) :] = identity
            values = padded
        if width == 1:
            out = self.new(count)
            out[...] = values[:count]
            return out
        length = needed - 1
        level = combine(values[:length], values[1 : length + 1], out=self.new(length))
        spare = self.new(length) if width >= 4 else level
        block = 2
        while block * 2 <= width:
            length -= block
            combine(level[:length], level[block : block + length], out=spare[:length])
            level, spare = spare, level
            block *= 2
        return combine(level[:count], level[width - block : width - block + count], out=self.new(count))

    # --- until --------------------------------------------------------------------------------

    def _until(
        self, left: Formula, right: Formula, interval: Interval | None, lo: int, hi: int
    ) -> np.ndarray:
        """``max_{t' ∈ [t+a, min(t+b,T)]} min(r(ψ,t'), min_{t ≤ t'' < t'} r(φ,t''))`` for ``t = lo..hi``.

        Three algorithms, all linear in memory (a few arrays the size of the operands):

        - one step (the value at ``t = 0``): a running minimum of ``φ`` and one pass over ``ψ``;
        - windows that all reach the end of the signal (unbounded until, or ``lo + b ≥ T``): the
          backward recurrence ``ρ(t) = max(ψ(t), min(φ(t), ρ(t+1)))``, ``ρ(T) = ψ(T)``, run by
          blocks (:func:`_recurrence_to_end`);
        - other bounded windows: doubling on pairs ``(U, L)``, folding each block of the binary
          expansion of the width into the result as soon as its level is built
          (:meth:`_until_windows`).
        """
        start, end = _bounds(interval, lo, self.last)
        steps = hi - lo + 1
        defined = min(hi, self.last - start) - lo + 1
        if defined <= 0:
            return self.full(steps, np.nan)
        right_hi = min(hi + end, self.last)
        rights = self.values(right, lo + start, right_hi)  # ψ on [lo+a, right_hi]
        # φ on [lo, right_hi − 1]: it is never needed at right_hi itself.
        lefts = self.values(left, lo, right_hi - 1) if right_hi - 1 >= lo else None
        if defined == 1:
            result = self._until_once(lefts, rights, start)
        elif lo + end >= self.last:
            result = self._until_to_end(lefts, rights, start, defined)
        else:
            result = self._until_windows(lefts, rights, start, end - start + 1, defined)
        return self._pad_undefined(result, steps)

    def _until_once(self, lefts: np.ndarray | None, rights: np.ndarray, start: int) -> np.ndarray:
        """The until at the single step ``lo`` (``[1, B]``): ``max_k min(ψ_k, P(a+k−1))``.

        ``P(j) = min(φ(lo..lo+j))`` is a running minimum (``P(−1) = +inf``); ``rights[k]`` is
        ``ψ(lo+a+k)``. Linear time, one extra array.
        """
        count = len(rights)
        out = self.new(1)
        if lefts is None or len(lefts) == 0:  # a = 0 and a single witness: ψ(lo)
            out[...] = rights[:1]
            return out
        prefix = np.minimum.accumulate(lefts, axis=0, out=self.new(len(lefts)))
        if start == 0:
            out[...] = rights[:1]  # witness t' = lo: no left condition
            if count > 1:
                candidates = np.minimum(rights[1:], prefix[: count - 1], out=prefix[: count - 1])
                np.maximum(out[0], np.maximum.reduce(candidates, axis=0), out=out[0])
            return out
        candidates = np.minimum(
            rights, prefix[start - 1 : start - 1 + count], out=prefix[start - 1 : start - 1 + count]
        )
        return np.maximum.reduce(candidates, axis=0, keepdims=True, out=out)

    def _until_to_end(
        self, lefts: np.ndarray | None, rights: np.ndarray, start: int, count: int
    ) -> np.ndarray:
        """Until on ``count`` steps whose windows all reach the end: ``[count, B]``.

        With ``s = lo + a``, ``V(t') = max_{t'' ∈ [t', T]} min(ψ(t''), min φ[t', t''))`` obeys
        ``V(T) = ψ(T)``, ``V(t') = max(ψ(t'), min(φ(t'), V(t'+1)))``; the until at ``t`` is
        ``min(min φ[t, t+a), V(t+a))``.
        """
        values = _recurrence_to_end(self, rights, lefts[start:] if lefts is not None else None)
        result = values[:count]
        if start > 0:
            assert lefts is not None  # a > 0 and the window has samples: φ is read on [lo, lo+a)
            before = self._sliding(np.minimum, _INF, lefts, start, count)
            np.minimum(result, before, out=before)
            return before
        return result

    def _until_windows(
        self, lefts: np.ndarray | None, rights: np.ndarray, start: int, width: int, count: int
    ) -> np.ndarray:
        """Bounded until on ``count`` steps whose windows of ``width`` entries need not reach the end.

        ``out[i] = max_{k < width} min(ψ[i+k], min_{j < k} φ[i+j])`` over the window from ``t+a``
        (positions past the end: ``ψ = −inf``, no witness), then ``min`` with ``min φ[t, t+a)``.
        Level ``m`` holds, for blocks of ``2^m`` steps, the until value ``U`` and the left minimum
        ``L``; blocks compose as ``U_AB = max(U_A, min(L_A, U_B))``, ``L_AB = min(L_A, L_B)``. The
        window is the blocks of the binary expansion of ``width``, smallest first, each folded into
        the result as soon as its level exists, so only two levels are alive at a time.
        """
        needed = count - 1 + width
        if len(rights) < needed:  # windows cut at the end: no witness past it
            padded = self.new(needed)
            padded[: len(rights)] = rights
            padded[len(rights) :] = -_INF
            rights = padded
        # φ on [lo, lo + a + needed), +inf past the end (it is always at least one row short).
        all_lefts = self.new(start + needed)
        known = 0 if lefts is None else min(len(lefts), start + needed)
        if known:
            all_lefts[:known] = lefts[:known]
        all_lefts[known:] = _INF
        before = self._sliding(np.minimum, _INF, all_lefts, start, count) if start > 0 else None
        u, low = rights[:needed], all_lefts[start : start + needed]
        buffers = (
            [(self.new(needed - 1), self.new(needed - 1)), (self.new(needed - 1), self.new(needed - 1))]
            if width > 1
            else []
        )
        result_u = self.new(count)
        result_low = self.new(count) if width & (width - 1) else None  # needed only with 2+ blocks
        scratch = self.new(count) if result_low is not None else None
        first = True
        offset = 0
        block = 1
        level = 0
        while True:
            if width & block:
                u_part, low_part = u[offset : offset + count], low[offset : offset + count]
                if first:
                    result_u[...] = u_part
                    if result_low is not None:
                        result_low[...] = low_part
                    first = False
                else:
                    assert result_low is not None and scratch is not None
                    np.minimum(result_low, u_part, out=scratch)
                    np.maximum(result_u, scratch, out=result_u)
                    np.minimum(result_low, low_part, out=result_low)
                offset += block
            if block * 2 > width:
                break
            length = len(u) - block
            next_u, next_low = buffers[level % 2]
            next_u, next_low = next_u[:length], next_low[:length]
            np.minimum(low[:length], u[block : block + length], out=next_u)
            np.maximum(u[:length], next_u, out=next_u)
            np.minimum(low[:length], low[block : block + length], out=next_low)
            u, low = next_u, next_low
            block *= 2
            level += 1
        if before is not None:
            np.minimum(result_u, before, out=result_u)
        return result_u

    def _pad_undefined(self, values: np.ndarray, steps: int) -> np.ndarray:
        """``values`` for the first steps, then NaN rows (undefined: windows past the end) up to ``steps``."""
        if len(values) == steps:
            return values
        out = self.new(steps)
        out[: len(values)] = values
        out[len(values) :] = np.nan
        return out


def _recurrence_to_end(evaluator: _Evaluator, rights: np.ndarray, lefts: np.ndarray | None) -> np.ndarray:
    """``V(r) = max(ψ(r), min(φ(r), V(r+1)))``, ``V(n−1) = ψ(n−1)``, for ``r < n = len(rights)``.

    ``rights`` is ``ψ`` ``[n, B]``, ``lefts`` holds ``φ`` on at least the first ``n − 1`` rows.
    A row-by-row loop would cost one Python step per time step; instead the rows are cut into
    ``nb`` blocks of ``K ≈ √n`` rows and the recurrence runs on all blocks at once:

    1. each block's summary, the recurrence inside it entered with ``−inf`` (``U``) and its left
       minimum (``L``), loops over the ``K`` rows of every block together;
    2. the value entering each block, ``V(start of block j+1)``, from the last block back:
       ``V(start_j) = max(U_j, min(L_j, V(start_{j+1})))`` (``nb`` steps of one row each);
    3. the recurrence inside every block again, entered with that value, writing ``V``.

    Min and max only select values, so the result is exactly the row-by-row recurrence's
    (NaN propagates to every earlier row, as there). About ``5n`` elementwise operations and
    ``4√n`` Python steps; one output array and two ``[nb, B]`` rows of extra memory.
    """
    n = len(rights)
    out = evaluator.new(n)
    out[n - 1] = rights[n - 1]
    if n == 1:
        return out
    assert lefts is not None and len(lefts) >= n - 1
    size = max(int(math.isqrt(n - 1)), 1)
    blocks = (n - 1) // size  # full blocks on rows [0, blocks·size); the rest is the tail
    tail_start = blocks * size
    for row in range(n - 2, tail_start - 1, -1):  # the tail, entered with V(n−1)
        np.minimum(lefts[row], out[row + 1], out=out[row])
        np.maximum(rights[row], out[row], out=out[row])
    if blocks == 0:
        return out
    batch = rights.shape[1]
    psi = rights[:tail_start].reshape(blocks, size, batch)
    phi = lefts[:tail_start].reshape(blocks, size, batch)
    result = out[:tail_start].reshape(blocks, size, batch)
    summary = evaluator.new(blocks)  # U_j
    summary[...] = psi[:, size - 1]
    for k in range(size - 2, -1, -1):
        np.minimum(phi[:, k], summary, out=summary)
        np.maximum(psi[:, k], summary, out=summary)
    low = np.minimum.reduce(phi, axis=1, out=evaluator.new(blocks))  # L_j
    entering = evaluator.new(blocks)  # V at the first row after block j
    entering[blocks - 1] = out[tail_start]
    for j in range(blocks - 1, 0, -1):
        np.minimum(low[j], entering[j], out=entering[j - 1])
        np.maximum(summary[j], entering[j - 1], out=entering[j - 1])
    np.minimum(phi[:, size - 1], entering, out=result[:, size - 1])
    np.maximum(psi[:, size - 1], result[:, size - 1], out=result[:, size - 1])
    for k in range(size - 2, -1, -1):
        np.minimum(phi[:, k], result[:, k + 1], out=result[:, k])
        np.maximum(psi[:, k], result[:, k], out=result[:, k])
    return out


def _monotone_source(node: Formula) -> tuple[Predicate, bool] | None:
    """For a chain of ``G``/``F`` ending in a one-signal predicate: the predicate and whether its map
    ``g`` (signal → robustness) is increasing; None for anything else."""
    while isinstance(node, Always | Eventually):
        node = node.child
    if isinstance(node, Predicate) and len(node.terms) == 1:
        return node, (node.terms[0][0] >= 0) == node.is_greater
    return None


def _chain_key(node: Formula, increasing: bool) -> tuple:
    """What a raw ``G``/``F`` chain computes: its windows, min-or-max kinds and signal."""
    parts: list[object] = []
    while isinstance(node, Always | Eventually):
        parts.append((isinstance(node, Always) == increasing, node.interval))
        node = node.child
    assert isinstance(node, Predicate)
    parts.append(node.terms[0][1])
    return tuple(parts)


def _node_keys(formula: Formula) -> dict[int, int]:
    """``id(node)`` → an integer equal for structurally equal subformulas, for every node.

    Built bottom-up from each node's own fields and its children's integers, so each node is
    hashed once in O(its own size) — hashing the frozen dataclasses themselves re-hashes whole
    subtrees at every level.
    """
    ids: dict[int, int] = {}
    classes: dict[tuple, int] = {}
    stack: list[tuple[Formula, bool]] = [(formula, False)]
    while stack:
        node, expanded = stack.pop()
        if id(node) in ids:
            continue
        children = node.children()
        if not expanded and children:
            stack.append((node, True))
            stack.extend((child, False) for child in children if id(child) not in ids)
            continue
        match node:
            case Predicate(terms=terms, op=op, bound=bound):
                own: tuple = ("p", terms, op, bound)
            case Const(value=value):
                own = ("c", value)
            case Always(interval=interval) | Eventually(interval=interval) | Until(interval=interval):
                own = (type(node).__name__, interval)
            case _:
                own = (type(node).__name__,)
        signature = (own, tuple(ids[id(child)] for child in children))
        ids[id(node)] = classes.setdefault(signature, len(classes))
    return ids


def _evaluate(
    formula: Formula, signals: np.ndarray, names: Sequence[str], *, trace: bool, boolean: bool
) -> np.ndarray:
    array, columns = _checked_inputs(formula, signals, names)
    batch, last = array.shape[0], array.shape[1] - 1
    reads: dict[str, tuple[int, int]] = {}
    _plan(formula, 0, 0, last, reads, strict=True)
    if trace:
        reads = {}
        _plan(formula, 0, last, last, reads, strict=False)
    result = np.empty((batch, last + 1) if trace else (batch,))
    keys = _node_keys(formula)
    longest = max((final - first + 1 for first, final in reads.values()), default=1)
    per_chunk = max(1, min(CHUNK, CHUNK_ELEMENTS // max(longest, last + 1 if trace else 1)))
    pool = _pool()
    for chunk_start in range(0, batch, per_chunk):
        chunk = array[chunk_start : chunk_start + per_chunk]
        evaluator = _Evaluator(last, chunk.shape[0], boolean, keys, pool)
        try:
            for name, (first, final) in reads.items():
                # One strided gather per signal into a contiguous time-major block.
                values = evaluator.gather(chunk, columns[name], first, final)
                if not np.isfinite(values).all():
                    _report_non_finite(chunk[:, first : final + 1], columns, name, first, chunk_start)
                evaluator.series[name] = (first, values)
            stop = chunk_start + chunk.shape[0]
            if trace:
                result[chunk_start:stop] = evaluator.values(formula, 0, last).T
            else:
                result[chunk_start:stop] = evaluator.values(formula, 0, 0)[0]
        finally:
            evaluator.release()
    return result


class _CallableModule(types.ModuleType):
    """This module, callable as :func:`robustness`.

    ``stlgan.formula`` re-exports the function ``robustness``, but once this submodule is imported
    the import system binds the *module* to the package attribute of the same name. Making the
    module callable keeps ``from stlgan.formula import robustness; robustness(f, x, names)`` right
    whichever of the two it resolves to.
    """

    def __call__(
        self, formula: Formula, signals: np.ndarray, names: Sequence[str], *, trace: bool = False
    ) -> np.ndarray:
        return robustness(formula, signals, names, trace=trace)


sys.modules[__name__].__class__ = _CallableModule
