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

Layout: this module holds the public functions, the input checks, the demand planner and the
chunking; :mod:`stlgan.formula.evaluator` evaluates one chunk node by node, and
:mod:`stlgan.formula.windows` holds the sliding-window and until kernels. The package re-exports
the functions: ``from stlgan.formula import robustness, satisfied``.
"""

from __future__ import annotations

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
    Not,
    Or,
    Predicate,
    Until,
)
from stlgan.formula.evaluator import Evaluator, Needs, widen
from stlgan.formula.printer import to_string
from stlgan.formula.windows import bounds

__all__ = ["check_defined", "robustness", "satisfied"]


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
    _plan(formula, 0, 0, length - 1, Needs(), strict=True)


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
    return to_string(node, "ascii")


def _plan(node: Formula, lo: int, hi: int, last: int, needs: Needs, *, strict: bool) -> None:
    """Check that ``node`` on steps ``lo..hi`` is defined and record the steps each input is needed on.

    With ``strict=False`` nothing is raised: the steps whose window starts past the end are left out
    (they evaluate to NaN).

    The ranges are exact: a temporal operator needed on ``[lo, hi]`` needs its child on every step of
    ``[lo+a, min(hi+b, T)]`` (Until: the right child there, the left child on
    ``[lo, min(hi+b, T) − 1]``). ``needs`` accumulates the union ``(first, last)`` of the steps
    predicates read, per signal and per linear form (:class:`~stlgan.formula.evaluator.Needs`).

    Raises:
        EvaluationError: ``strict`` and a needed window starts past the end (``t + a > T``).
    """
    match node:
        case Const():
            return
        case Predicate():
            for name in node.names:
                widen(needs.reads, name, lo, hi)
            if len(node.terms) > 1:
                widen(needs.forms, node.terms, lo, hi)
            else:
                widen(needs.direct, node.terms[0][1], lo, hi)
        case Not(child=child):
            _plan(child, lo, hi, last, needs, strict=strict)
        case And(operands=operands) | Or(operands=operands):
            for operand in operands:
                _plan(operand, lo, hi, last, needs, strict=strict)
        case Implies(left=left, right=right):
            _plan(left, lo, hi, last, needs, strict=strict)
            _plan(right, lo, hi, last, needs, strict=strict)
        case Always(child=child, interval=interval) | Eventually(child=child, interval=interval):
            start, end = bounds(interval, lo, last)
            if strict:
                _raise_if_past_end(node, start, hi, last)
            hi = min(hi, last - start)  # the steps whose window has samples
            if hi < lo:
                return
            _plan(child, lo + start, min(hi + end, last), last, needs, strict=strict)
        case Until(left=left, right=right, interval=interval):
            start, end = bounds(interval, lo, last)
            if strict:
                _raise_if_past_end(node, start, hi, last)
            hi = min(hi, last - start)  # the steps whose window has samples
            if hi < lo:
                return
            right_end = min(hi + end, last)
            _plan(right, lo + start, right_end, last, needs, strict=strict)
            if right_end - 1 >= lo:
                _plan(left, lo, right_end - 1, last, needs, strict=strict)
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


# --------------------------------------------------------------------------------------------
# Chunks


#: Traces evaluated together at most (the per-node Python work of a chunk is shared by its traces).
CHUNK = 2048

#: Samples (steps × traces) per signal and chunk that keep a chunk in a core's L2 cache: its
#: gathered signals and temporaries (``2^15`` samples, 256 KiB, each) are reused while they are
#: close, and numpy's transposing gather, which reads a cache line once per sample it holds, reads
#: it from L2 rather than from the L3 cache shared by the cores. Chunks of short traces are sized
#: by this (565 traces of 58 steps), long ones by :data:`MIN_CHUNK` and :data:`CHUNK_ELEMENTS`.
CACHE_ELEMENTS = 1 << 14

#: Traces per chunk at least, however long they are (unless :data:`CHUNK_ELEMENTS` allows fewer).
MIN_CHUNK = 16

#: Samples (steps × traces) per chunk at most, so that long traces are cut into chunks of fewer
#: traces: every temporary array of a chunk then holds at most ``CHUNK_ELEMENTS`` values (8 MiB),
#: and the memory used beside the input stays bounded whatever the trace length.
CHUNK_ELEMENTS = 1 << 20


def _node_keys(formula: Formula) -> dict[int, int]:
    """``id(node)`` → an integer equal for structurally equal subformulas, for every node.

    Built bottom-up from each node's own fields and its children's integers, so each node is
    hashed once in O(its own size) — hashing the frozen dataclasses themselves re-hashes whole
    subtrees at every level.
    """
    ids: dict[int, int] = {}
    classes: dict[tuple[object, ...], int] = {}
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
                own: tuple[object, ...] = ("p", terms, op, bound)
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
    needs = Needs()
    _plan(formula, 0, 0, last, needs, strict=True)
    if trace:
        needs = Needs()
        _plan(formula, 0, last, last, needs, strict=False)
    result = np.empty((batch, last + 1) if trace else (batch,))
    longest = max((final - first + 1 for first, final in needs.reads.values()), default=1)
    rows = max(longest, last + 1 if trace else 1)
    per_chunk = max(1, min(CHUNK, CHUNK_ELEMENTS // rows, max(MIN_CHUNK, CACHE_ELEMENTS // rows)))
    evaluator = Evaluator(last, boolean, _node_keys(formula), needs)
    try:
        for chunk_start in range(0, batch, per_chunk):
            chunk = array[chunk_start : chunk_start + per_chunk]
            evaluator.load(chunk, columns)
            if not _sums_are_finite(evaluator.checked):
                _check_finite(chunk, columns, needs.reads, chunk_start)
            stop = chunk_start + chunk.shape[0]
            if trace:
                result[chunk_start:stop] = evaluator.evaluate(formula, 0, last).T
            else:
                result[chunk_start:stop] = evaluator.evaluate(formula, 0, 0)[0]
    finally:
        evaluator.release()
    return result


@np.errstate(over="ignore", invalid="ignore")  # the sums are a test, not a result
def _sums_are_finite(arrays: list[np.ndarray]) -> bool:
    """Whether every array's sum is finite: true when all their values are, and cheaper to test.

    A NaN/inf value makes the sum NaN/inf; a false alarm (finite values whose sum overflows) only
    sends the chunk through the exact :func:`_check_finite`, which then finds nothing.
    """
    return all(np.isfinite(np.add.reduce(values, axis=None)) for values in arrays)


def _check_finite(
    chunk: np.ndarray, columns: dict[str, int], reads: dict[str, tuple[int, int]], first_trace: int
) -> None:
    """Raise SchemaError for the first NaN/inf of the first signal (in ``reads`` order) that has one
    on the steps it is read."""
    for name, (first, final) in reads.items():
        window = chunk[:, first : final + 1]
        if not np.isfinite(window[:, :, columns[name]]).all():
            _report_non_finite(window, columns, name, first, first_trace)
