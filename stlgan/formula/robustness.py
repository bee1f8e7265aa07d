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

import sys
import types
from collections.abc import Sequence
from dataclasses import dataclass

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

__all__ = ["robustness", "satisfied"]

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
    return interval.start, interval.end


# --------------------------------------------------------------------------------------------
# Evaluation


@dataclass
class _Evaluator:
    """Evaluates subformulas on step ranges, time-major ``[steps, B]``, with memoisation.

    Attributes:
        series: signal name → ``(first_step, values [steps, B])``: each signal gathered once, over
            the union of the steps the formula reads (contiguous, so later slices are cheap).
        last: T, the last step.
        batch: B.
        boolean: predicates give ±1 (Boolean semantics) instead of their robustness.
    """

    series: dict[str, tuple[int, np.ndarray]]
    last: int
    batch: int
    boolean: bool

    def __post_init__(self) -> None:
        self.cache: dict[tuple[Formula, int, int], np.ndarray] = {}

    def values(self, node: Formula, lo: int, hi: int) -> np.ndarray:
        """``r(node, t)`` for ``t = lo..hi`` as ``[hi − lo + 1, B]`` (NaN where undefined).

        The returned array may be shared through the cache: callers never write into it.
        """
        key = (node, lo, hi)
        cached = self.cache.get(key)
        if cached is None:
            cached = self._compute(node, lo, hi)
            self.cache[key] = cached
        return cached

    def _compute(self, node: Formula, lo: int, hi: int) -> np.ndarray:
        steps = hi - lo + 1
        match node:
            case Const(value=value):
                return np.full((steps, self.batch), _INF if value else -_INF)
            case Predicate():
                return self._predicate(node, lo, hi)
            case Not(child=child):
                return np.negative(self.values(child, lo, hi))
            case And(operands=operands):
                return _reduce(np.minimum, [self.values(o, lo, hi) for o in operands])
            case Or(operands=operands):
                return _reduce(np.maximum, [self.values(o, lo, hi) for o in operands])
            case Implies(left=left, right=right):
                return np.maximum(np.negative(self.values(left, lo, hi)), self.values(right, lo, hi))
            case Always() | Eventually():
                return self._temporal(node, lo, hi)
            case Until(left=left, right=right, interval=interval):
                return self._until(left, right, interval, lo, hi)
            case _:
                raise TypeError(f"unknown formula node {type(node).__name__}")

    def _predicate(self, node: Predicate, lo: int, hi: int) -> np.ndarray:
        """``aᵀy(t) − b`` (``>``, ``>=``) or ``b − aᵀy(t)`` (``<``, ``<=``); ±1 in Boolean mode."""
        total: np.ndarray | None = None
        for coef, name in node.terms:
            column = self._column(name, lo, hi)
            if total is None:
                total = column * coef if coef != 1.0 else column.copy()
            else:
                total += column * coef
        if total is None:  # unreachable: the AST requires at least one term
            raise TypeError("a predicate without terms")
        return self._compare(node, total)

    def _column(self, name: str, lo: int, hi: int) -> np.ndarray:
        """Signal ``name`` on steps ``lo..hi``: a view ``[steps, B]`` of the gathered series."""
        first, values = self.series[name]
        return values[lo - first : hi - first + 1]

    def _compare(self, node: Predicate, total: np.ndarray) -> np.ndarray:
        """Map ``aᵀy`` (``total``, overwritten) to the predicate's robustness, or ±1 in Boolean mode."""
        if self.boolean:
            compare = {"<": np.less, "<=": np.less_equal, ">": np.greater, ">=": np.greater_equal}[node.op]
            verdict = np.where(compare(total, node.bound), 1.0, -1.0)
            verdict[np.isnan(total)] = np.nan  # undefined stays undefined
            return verdict
        if node.is_greater:
            total -= node.bound
            return total
        return np.subtract(node.bound, total, out=total)

    def _temporal(self, node: Always | Eventually, lo: int, hi: int) -> np.ndarray:
        """``G``/``F``: min/max of the child over ``[t+a, min(t+b, T)]`` for ``t = lo..hi``.

        A chain of ``G``/``F`` over a one-signal predicate ``g(y) = c·y − b`` is windowed on the raw
        signal and mapped once at the end: ``g`` is monotone (rounding included) and min/max
        commute with monotone maps — ``G (c·y > b) = g(min y)`` for ``c > 0``, ``g(max y)`` for
        ``c < 0`` — which saves a full pass and a copy per level.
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
        return self._compare(predicate, raw * coef if coef != 1.0 else raw)

    def _raw(self, node: Formula, lo: int, hi: int, increasing: bool) -> np.ndarray:
        """A ``G``/``F`` chain evaluated on the raw signal of its predicate (see :meth:`_temporal`).

        Returns a fresh array, except for the predicate itself (a view of the series).
        """
        if isinstance(node, Predicate):
            return self._column(node.terms[0][1], lo, hi)
        assert isinstance(node, Always | Eventually)  # guaranteed by _monotone_source
        takes_min = isinstance(node, Always) == increasing  # a decreasing g swaps min and max
        combine, identity = (np.minimum, _INF) if takes_min else (np.maximum, -_INF)
        child_lo, child_hi = self._child_range(node, lo, hi)
        values = self._raw(node.child, child_lo, child_hi, increasing) if child_lo <= child_hi else None
        return self._window(node, combine, identity, values, lo, hi)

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
            return np.full((steps, self.batch), np.nan)
        if defined == 1:  # one window: all of `values`
            result = combine.reduce(values, axis=0, keepdims=True)
        elif node.interval is None:  # suffix min/max: the window of every step reaches the end
            result = combine.accumulate(values[::-1], axis=0)[::-1][:defined]
        else:
            result = _sliding(combine, identity, values, end - start + 1, defined)
        return _pad_undefined(result, steps)

    def _until(
        self, left: Formula, right: Formula, interval: Interval | None, lo: int, hi: int
    ) -> np.ndarray:
        """``max_{t' ∈ [t+a, min(t+b,T)]} min(r(ψ,t'), min_{t ≤ t'' < t'} r(φ,t''))`` for ``t = lo..hi``."""
        start, end = _bounds(interval, lo, self.last)
        steps = hi - lo + 1
        defined = min(hi, self.last - start) - lo + 1
        if defined <= 0:
            return np.full((steps, self.batch), np.nan)
        right_hi = min(hi + end, self.last)
        width = end - start + 1
        # Right child on [lo+a, right_hi], padded with −inf (no witness past the end) so that every
        # defined step has a full window of `width` entries.
        padded_length = defined - 1 + width
        rights = np.full((padded_length, self.batch), -_INF)
        right_values = self.values(right, lo + start, right_hi)
        rights[: len(right_values)] = right_values
        # Left child on [lo, right_hi − 1] (never needed at right_hi), padded with +inf.
        lefts_all = np.full((start + padded_length, self.batch), _INF)
        if right_hi - 1 >= lo:
            left_values = self.values(left, lo, right_hi - 1)
            lefts_all[: len(left_values)] = left_values
        # U over the window [t+a, t+b] from step t+a on, then the left child must hold on [t, t+a).
        result = _sliding_until(rights, lefts_all[start:], width, defined)
        if start > 0:
            np.minimum(result, _sliding(np.minimum, _INF, lefts_all, start, defined), out=result)
        return _pad_undefined(result, steps)


def _monotone_source(node: Formula) -> tuple[Predicate, bool] | None:
    """For a chain of ``G``/``F`` ending in a one-signal predicate: the predicate and whether its map
    ``g`` (signal → robustness) is increasing; None for anything else."""
    while isinstance(node, Always | Eventually):
        node = node.child
    if isinstance(node, Predicate) and len(node.terms) == 1:
        return node, (node.terms[0][0] >= 0) == node.is_greater
    return None


def _pad_undefined(values: np.ndarray, steps: int) -> np.ndarray:
    """``values`` for the first steps, then NaN rows (undefined: windows past the end) up to ``steps``."""
    if len(values) == steps:
        return values
    out = np.full((steps, values.shape[1]), np.nan)
    out[: len(values)] = values
    return out


def _reduce(combine: np.ufunc, arrays: list[np.ndarray]) -> np.ndarray:
    result = combine(arrays[0], arrays[1])
    for array in arrays[2:]:
        combine(result, array, out=result)
    return result


def _sliding(combine: np.ufunc, identity: float, values: np.ndarray, width: int, count: int) -> np.ndarray:
    """``out[i] = combine(values[i .. i+width−1])`` for ``i < count``, entries past the end = identity.

    Doubling (sparse table): ``O(log width)`` passes over ``[steps, B]`` arrays.
    """
    needed = count - 1 + width
    if len(values) < needed:
        padded = np.full((needed, values.shape[1]), identity)
        padded[: len(values)] = values
        values = padded
    else:
        values = values[:needed]
    if width == 1:
        return np.array(values[:count])
    # level[i] = combine over values[i .. i+block−1]. Two buffers used in turn: writing a level
    # over the one it is read from would make numpy copy the overlapping input first.
    length = needed - 1
    level = combine(values[:length], values[1 : length + 1])
    spare = np.empty_like(level) if width >= 4 else level
    block = 2
    while block * 2 <= width:
        length -= block
        combine(level[:length], level[block : block + length], out=spare[:length])
        level, spare = spare, level
        block *= 2
    return combine(level[:count], level[width - block : width - block + count])


def _sliding_until(rights: np.ndarray, lefts: np.ndarray, width: int, count: int) -> np.ndarray:
    """``out[i] = max_{k < width} min(rights[i+k], min_{j < k} lefts[i+j])`` for ``i < count``.

    ``rights``/``lefts`` have at least ``count − 1 + width`` rows. Doubling over blocks of
    ``2^m`` steps keeps ``(U_m, L_m)``: the until value and the left minimum over the block;
    the window is then composed left to right from the blocks of the binary expansion of
    ``width``.
    """
    levels = [(rights, lefts)]
    block = 1
    while block * 2 <= width:
        u, low = levels[-1]
        u_next = np.maximum(u[:-block], np.minimum(low[:-block], u[block:]))
        low_next = np.minimum(low[:-block], low[block:])
        levels.append((u_next, low_next))
        block *= 2
    result_u: np.ndarray | None = None
    result_low: np.ndarray | None = None
    offset = 0
    for m in range(len(levels) - 1, -1, -1):
        size = 1 << m
        if not width & size:
            continue
        u, low = levels[m]
        u_part, low_part = u[offset : offset + count], low[offset : offset + count]
        if result_u is None or result_low is None:
            result_u, result_low = np.array(u_part), np.array(low_part)
        else:
            np.maximum(result_u, np.minimum(result_low, u_part), out=result_u)
            np.minimum(result_low, low_part, out=result_low)
        offset += size
    assert result_u is not None  # width >= 1 has at least one bit set
    return result_u


#: Traces evaluated together: small enough that the temporaries of one chunk stay in cache and
#: are reused from chunk to chunk (fresh multi-megabyte arrays cost more in page faults than in
#: arithmetic), large enough that the per-node Python overhead is shared by many traces.
CHUNK = 2048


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
    for chunk_start in range(0, batch, CHUNK):
        chunk = array[chunk_start : chunk_start + CHUNK]
        series = {}
        for name, (first, final) in reads.items():
            # One strided gather per signal into a contiguous time-major block.
            values = np.array(chunk[:, first : final + 1, columns[name]].T, order="C")
            if not np.isfinite(values).all():
                _report_non_finite(chunk[:, first : final + 1], columns, name, first, chunk_start)
            series[name] = (first, values)
        evaluator = _Evaluator(series, last, chunk.shape[0], boolean)
        stop = chunk_start + chunk.shape[0]
        if trace:
            result[chunk_start:stop] = evaluator.values(formula, 0, last).T
        else:
            result[chunk_start:stop] = evaluator.values(formula, 0, 0)[0]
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
