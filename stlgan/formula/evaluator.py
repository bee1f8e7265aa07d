"""The exact monitor's evaluator: subformulas on step ranges, time-major ``[steps, B]``, memoised.

Internal to :mod:`stlgan.formula.semantics`, which documents the semantics, plans which steps of
each subformula are needed and cuts the batch into chunks; this module evaluates one chunk.
"""

from __future__ import annotations

import threading

import numpy as np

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
from stlgan.formula.windows import bounds, sliding, until_once, until_to_end, until_windows

_INF = np.inf

# --------------------------------------------------------------------------------------------
# Scratch buffers kept between chunks and calls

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


def pool() -> _Pool:
    pool = getattr(_POOLS, "pool", None)
    if pool is None:
        pool = _POOLS.pool = _Pool(POOL_BYTES)
    return pool


# --------------------------------------------------------------------------------------------
# Evaluation


class Evaluator:
    """Evaluates subformulas on step ranges, time-major ``[steps, B]``, with memoisation.

    One evaluator serves every chunk of a call: :meth:`load` starts a chunk (it forgets the last
    chunk's values and gathers the signals), :meth:`values` evaluates, :meth:`release` ends the call.

    Its arrays come from an arena: the ``i``-th array a chunk asks for is the ``i``-th array of the
    previous chunk (every chunk of a call asks for the same shapes in the same order, the last one
    smaller), so after the first chunk nothing is allocated. The arena's large buffers come from
    the thread's :class:`_Pool` and go back there in :meth:`release`.

    Attributes:
        series: signal name → ``(first_step, values [steps, B])``: each signal gathered once per
            chunk, over the steps the formula reads (a view: later slices are cheap).
        gathered: the arrays the chunk's signals were copied into (their views are the series).
        last: T, the last step.
        batch: B, the traces of the current chunk.
        boolean: predicates give ±1 (Boolean semantics) instead of their robustness.
        keys: node → small integer, equal for structurally equal nodes (the memo's key, hashed
            in O(1) whatever the size of the subformula).
        forms: the terms of every linear form ``aᵀy`` with two or more terms → the steps
            ``(first, last)`` on which some predicate needs it (see :func:`plan_forms`): each form
            is computed once per chunk, on all of them.
    """

    def __init__(
        self,
        last: int,
        boolean: bool,
        keys: dict[int, int],
        forms: dict[tuple[tuple[float, str], ...], tuple[int, int]],
        pool: _Pool,
    ) -> None:
        self.series: dict[str, tuple[int, np.ndarray]] = {}
        self.last = last
        self.batch = 0
        self.boolean = boolean
        self.keys = keys
        self.forms = forms
        self.products = _product_ranges(forms)
        self.pool = pool
        self.arena: list[np.ndarray] = []
        self.used = 0
        self.cache: dict[tuple, np.ndarray] = {}
        self.gathered: list[np.ndarray] = []

    # --- buffers ------------------------------------------------------------------------------

    def new(self, rows: int) -> np.ndarray:
        """An uninitialised ``[rows, B]`` float64 array, live until the next :meth:`load`."""
        size = rows * self.batch
        index = self.used
        self.used += 1
        if index < len(self.arena):
            buffer = self.arena[index]
            if buffer.size >= size:
                return buffer[:size].reshape(rows, self.batch)
            self.pool.give_back([buffer])
            self.arena[index] = buffer = self._take(size)
        else:
            buffer = self._take(size)
            self.arena.append(buffer)
        return buffer[:size].reshape(rows, self.batch)

    def _take(self, size: int) -> np.ndarray:
        # numpy's allocator keeps small blocks: no page faults to save there
        return self.pool.take(size) if size >= _POOLED_SIZE else np.empty(size)

    def full(self, rows: int, value: float) -> np.ndarray:
        out = self.new(rows)
        out.fill(value)
        return out

    def release(self) -> None:
        """Give every buffer back to the pool (the evaluator is not used afterwards)."""
        self.cache.clear()
        self.series.clear()
        self.gathered = []
        self.pool.give_back([buffer for buffer in self.arena if buffer.size >= _POOLED_SIZE])
        self.arena = []

    def load(self, chunk: np.ndarray, columns: dict[str, int], reads: dict[str, tuple[int, int]]) -> None:
        """Start the chunk ``chunk`` ``[B, T+1, D]``: gather each signal's steps ``reads[name]``.

        The gather is numpy's transposing copy into time-major blocks. Where the formula reads
        every column, one copy of all of them over the union of the steps is cheaper than one per
        signal (the interleaved samples of a step share cache lines); otherwise each signal read
        is gathered alone.
        """
        self.batch = chunk.shape[0]
        self.used = 0
        self.cache.clear()
        self.series.clear()
        self.gathered = []
        if not reads:
            return
        width = chunk.shape[2]
        if len({columns[name] for name in reads}) == width:
            first = min(lo for lo, _ in reads.values())
            final = max(hi for _, hi in reads.values())
            rows = final - first + 1
            block = self.new(rows * width).reshape(rows, width, self.batch)
            np.copyto(block, chunk[:, first : final + 1, :].transpose(1, 2, 0))
            self.gathered.append(block)
            for name, (lo, hi) in reads.items():
                self.series[name] = (lo, block[lo - first : hi - first + 1, columns[name]])
            return
        for name, (lo, hi) in reads.items():
            out = self.new(hi - lo + 1)
            np.copyto(out, chunk[:, lo : hi + 1, columns[name]].T)
            self.series[name] = (lo, out)
            self.gathered.append(out)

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
        A single term ``1·y`` is a view of the signal itself. A form of two or more terms is
        computed once per chunk on every step any predicate needs it (:attr:`forms`), and each
        product ``c·y`` once for every form it is in; predicates take views.
        """
        if len(terms) == 1:
            coef, name = terms[0]
            if coef == 1.0:
                return self._column(name, lo, hi)
            return self._product(coef, name, lo, hi)
        first, final = self.forms.get(terms, (lo, hi))
        if first > lo or final < hi:  # not planned on these steps (not expected): on its own
            first, final = lo, hi
        key = ("form", terms, first, final)
        total = self.cache.get(key)
        if total is None:
            total = self.new(final - first + 1)
            coef, name = terms[0]
            current = (
                self._column(name, first, final) if coef == 1.0 else self._product(coef, name, first, final)
            )
            for coef, name in terms[1:]:
                if coef == 1.0:
                    np.add(current, self._column(name, first, final), out=total)
                elif coef == -1.0:
                    np.subtract(current, self._column(name, first, final), out=total)
                else:
                    np.add(current, self._product(coef, name, first, final), out=total)
                current = total
            self.cache[key] = total
        return total[lo - first : hi - first + 1]

    def _product(self, coef: float, name: str, lo: int, hi: int) -> np.ndarray:
        """``c·y(t)`` (rounded) for ``t = lo..hi``: computed once per chunk on the steps of every
        form that holds it (predicates of one term ask for their own steps)."""
        first, final = self.products.get((coef, name), (lo, hi))
        if first > lo or final < hi:  # a one-term predicate outside its forms' steps: on its own
            first, final = lo, hi
        key = ("product", coef, name, first, final)
        product = self.cache.get(key)
        if product is None:
            product = np.multiply(self._column(name, first, final), coef, out=self.new(final - first + 1))
            self.cache[key] = product
        return product[lo - first : hi - first + 1]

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

        A chain of ``G``/``F`` over a predicate is windowed on its source and mapped once at the
        end: for one term ``g(y) = c·y − b`` on the raw signal, for more the form ``L = aᵀy``
        with ``g(L) = L − b`` (or ``b − L``). ``g`` is monotone (rounding included) and min/max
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
        if len(predicate.terms) == 1 and predicate.terms[0][0] != 1.0:
            raw = np.multiply(raw, predicate.terms[0][0], out=self.new(len(raw)))
        return self._compare(predicate, raw, nan_possible=True)

    def _raw(self, node: Formula, lo: int, hi: int, increasing: bool) -> np.ndarray:
        """A ``G``/``F`` chain evaluated on the raw signal of its predicate (see :meth:`_temporal`).

        Memoised by the chain's windows and min/max kinds (not its bound), so chains that differ
        only in the predicate's bound or direction share their windows.
        """
        if isinstance(node, Predicate):
            if len(node.terms) == 1:
                return self._column(node.terms[0][1], lo, hi)
            return self._linear(node.terms, lo, hi)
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
        start, end = bounds(node.interval, lo, self.last)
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
        start, end = bounds(node.interval, lo, self.last)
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
            result = sliding(self.new, combine, identity, values, end - start + 1, defined)
        return self._pad_undefined(result, steps)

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
        start, end = bounds(interval, lo, self.last)
        steps = hi - lo + 1
        defined = min(hi, self.last - start) - lo + 1
        if defined <= 0:
            return self.full(steps, np.nan)
        right_hi = min(hi + end, self.last)
        rights = self.values(right, lo + start, right_hi)  # ψ on [lo+a, right_hi]
        # φ on [lo, right_hi − 1]: it is never needed at right_hi itself.
        lefts = self.values(left, lo, right_hi - 1) if right_hi - 1 >= lo else None
        if defined == 1:
            result = until_once(self.new, lefts, rights, start)
        elif lo + end >= self.last:
            result = until_to_end(self.new, lefts, rights, start, defined)
        else:
            result = until_windows(self.new, lefts, rights, start, end - start + 1, defined)
        return self._pad_undefined(result, steps)

    def _pad_undefined(self, values: np.ndarray, steps: int) -> np.ndarray:
        """``values`` for the first steps, then NaN rows (undefined: windows past the end) up to ``steps``."""
        if len(values) == steps:
            return values
        out = self.new(steps)
        out[: len(values)] = values
        out[len(values) :] = np.nan
        return out


def _monotone_source(node: Formula) -> tuple[Predicate, bool] | None:
    """For a chain of ``G``/``F`` ending in a predicate: the predicate and whether its map ``g``
    (source → robustness; the source is the signal for one term, ``aᵀy`` for more) is
    increasing; None for anything else."""
    while isinstance(node, Always | Eventually):
        node = node.child
    if not isinstance(node, Predicate):
        return None
    if len(node.terms) == 1:
        return node, (node.terms[0][0] >= 0) == node.is_greater
    return node, node.is_greater


def _chain_key(node: Formula, increasing: bool) -> tuple:
    """What a raw ``G``/``F`` chain computes: its windows, min-or-max kinds and source (the signal's
    name for one term, the terms for more)."""
    parts: list[object] = []
    while isinstance(node, Always | Eventually):
        parts.append((isinstance(node, Always) == increasing, node.interval))
        node = node.child
    assert isinstance(node, Predicate)
    parts.append(node.terms[0][1] if len(node.terms) == 1 else node.terms)
    return tuple(parts)


def _product_ranges(
    forms: dict[tuple[tuple[float, str], ...], tuple[int, int]],
) -> dict[tuple[float, str], tuple[int, int]]:
    """``(c, y)`` → the union of the steps of the forms that multiply ``y`` by ``c``.

    A form's first term is a product unless ``c = 1``; a later one unless ``c = ±1`` (added or
    subtracted as it is), as :meth:`Evaluator._linear` computes them.
    """
    products: dict[tuple[float, str], tuple[int, int]] = {}
    for terms, (first, final) in forms.items():
        for index, (coef, name) in enumerate(terms):
            if coef == 1.0 or (index > 0 and coef == -1.0):
                continue
            lo, hi = products.get((coef, name), (first, final))
            products[(coef, name)] = (min(lo, first), max(hi, final))
    return products
