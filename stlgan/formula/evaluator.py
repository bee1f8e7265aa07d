"""The exact monitor's evaluator: subformulas on step ranges, time-major ``[steps, B]``, memoised.

Internal to :mod:`stlgan.formula.semantics`, which documents the semantics, plans which steps of
each subformula are needed (:class:`Needs`) and cuts the batch into chunks; this module evaluates
them chunk by chunk.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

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
from stlgan.formula.scratch import Arena, Call, replay
from stlgan.formula.scratch import pool as _pool
from stlgan.formula.windows import bounds, sliding, until_once, until_to_end, until_windows

_INF = np.inf

#: The terms ``((c₁, y₁), (c₂, y₂), …)`` of a linear form ``aᵀy``.
Terms = tuple[tuple[float, str], ...]


@dataclass
class Needs:
    """What a formula reads, each as the union ``(first, last)`` of the steps it is needed on.

    Attributes:
        reads: every signal a predicate reads (the values checked for NaN/inf).
        direct: the signals one-term predicates read: gathered per chunk.
        forms: the linear forms of two or more terms: computed per chunk, once, on all of them.
    """

    reads: dict[str, tuple[int, int]] = field(default_factory=dict)
    direct: dict[str, tuple[int, int]] = field(default_factory=dict)
    forms: dict[Terms, tuple[int, int]] = field(default_factory=dict)


def widen(ranges: dict[Any, tuple[int, int]], key: object, lo: int, hi: int) -> None:
    """``ranges[key]`` := its union with ``(lo, hi)``."""
    first, final = ranges.get(key, (lo, hi))
    ranges[key] = (min(first, lo), max(final, hi))


class Evaluator:
    """Evaluates a formula chunk by chunk: :meth:`load` a chunk, then :meth:`evaluate`.

    Within a chunk, subformulas are evaluated on step ranges and memoised (:meth:`values`). The
    first chunk's numpy calls are recorded and every later chunk of the same size replays them
    (see :mod:`stlgan.formula.scratch`): so :meth:`load` is the only code that reads the chunk,
    and every array lives in the :class:`~stlgan.formula.scratch.Arena`.

    Attributes:
        series: signal name → ``(first_step, values [steps, B])``: the signals one-term
            predicates read, gathered once per chunk over the steps they are read.
        forms: terms → ``(first_step, values [steps, B])``: the chunk's linear forms.
        checked: the gathered signals and the forms. A NaN/inf among the values the formula
            reads is in one of them, or makes a form NaN/inf (``c·inf``, ``inf − inf``, ``NaN``).
        last: T, the last step.
        boolean: predicates give ±1 (Boolean semantics) instead of their robustness.
        keys: node → small integer, equal for structurally equal nodes (the memo's key, hashed
            in O(1) whatever the size of the subformula).
    """

    def __init__(self, last: int, boolean: bool, keys: dict[int, int], needs: Needs) -> None:
        self.last = last
        self.boolean = boolean
        self.keys = keys
        self.needs = needs
        self.products = _product_ranges(needs.forms)
        self.arena = Arena(_pool())
        self.run = self.arena.run
        self.new = self.arena.new
        self.series: dict[str, tuple[int, np.ndarray]] = {}
        self.forms: dict[Terms, tuple[int, np.ndarray]] = {}
        self.checked: list[np.ndarray] = []
        self.cache: dict[tuple[object, ...], np.ndarray] = {}
        self.replays: dict[tuple[int, int, int], tuple[list[Call], np.ndarray]] = {}

    def release(self) -> None:
        """Give every buffer back to the thread's pool (the evaluator is not used afterwards)."""
        self.cache.clear()
        self.series.clear()
        self.checked = []
        self.replays.clear()
        self.arena.release()

    # --- chunks -------------------------------------------------------------------------------

    def load(self, chunk: np.ndarray, columns: dict[str, int]) -> None:
        """Start the chunk ``chunk`` ``[B, T+1, D]``: gather its signals, compute its forms.

        Each signal a one-term predicate reads is gathered into a time-major block, by numpy's
        transposing copy run in the input's order (reads sequential, writes strided). The linear
        forms are computed here, reading each term from its gathered block where it has one,
        else straight from the chunk (the transposing read fused with the form's first
        operation): a signal read only through forms is never gathered.
        """
        self.arena.reset(chunk.shape[0])
        self.cache.clear()
        self.series.clear()
        self.forms.clear()
        self.checked = []
        for name, (lo, hi) in self.needs.direct.items():
            out = self.new(hi - lo + 1)
            np.copyto(out.T, chunk[:, lo : hi + 1, columns[name]])
            self.checked.append(out)
            self.series[name] = (lo, out)
        products: dict[tuple[float, str], tuple[int, np.ndarray]] = {}
        for (coef, name), (lo, hi) in self.products.items():
            source = self._source(chunk, columns, name, lo, hi)
            products[(coef, name)] = (lo, np.multiply(source, coef, out=self.new(hi - lo + 1)))
        for terms, (lo, hi) in self.needs.forms.items():
            total = self.new(hi - lo + 1)
            current: np.ndarray | None = None
            for index, (coef, name) in enumerate(terms):
                if coef == 1.0 or (index > 0 and coef == -1.0):
                    value = self._source(chunk, columns, name, lo, hi)
                else:
                    first, product = products[(coef, name)]
                    value = product[lo - first : hi - first + 1]
                if current is None:
                    current = value
                elif coef == -1.0:
                    current = np.subtract(current, value, out=total)
                else:
                    current = np.add(current, value, out=total)
            self.forms[terms] = (lo, total)
            self.checked.append(total)

    def _source(self, chunk: np.ndarray, columns: dict[str, int], name: str, lo: int, hi: int) -> np.ndarray:
        """Signal ``name`` on steps ``lo..hi``, ``[steps, B]``: from its gathered block where it
        has one, else a (transposed, strided) view of the chunk."""
        gathered = self.series.get(name)
        if gathered is not None and gathered[0] <= lo and hi < gathered[0] + len(gathered[1]):
            return gathered[1][lo - gathered[0] : hi - gathered[0] + 1]
        return chunk[:, lo : hi + 1, columns[name]].T

    def evaluate(self, node: Formula, lo: int, hi: int) -> np.ndarray:
        """``r(node, t)`` for ``t = lo..hi`` on the loaded chunk, ``[hi − lo + 1, B]``.

        The first chunk of each size records its numpy calls; later ones replay them. The result
        is the arena's: copy it out before the next :meth:`load`.
        """
        key = (self.arena.batch, lo, hi)
        recorded = self.replays.get(key)
        if recorded is not None:
            calls, result = recorded
            replay(calls)
            return result
        self.replays.clear()  # the arrays of other chunk sizes are handed out again
        self.arena.record()
        try:
            result = self.values(node, lo, hi)
        finally:
            calls = self.arena.stop()
        self.replays[key] = (calls, result)
        return result

    # --- nodes --------------------------------------------------------------------------------

    def full(self, rows: int, value: float) -> np.ndarray:
        out = self.new(rows)
        self.arena.copy(out, value)
        return out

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
        run = self.run
        match node:
            case Const(value=value):
                return self.full(steps, _INF if value else -_INF)
            case Predicate():
                return self._compare(node, self._linear(node.terms, lo, hi), nan_possible=False)
            case Not(child=child):
                return run(np.negative, self.values(child, lo, hi), out=self.new(steps))
            case And(operands=operands) | Or(operands=operands):
                combine = np.minimum if isinstance(node, And) else np.maximum
                out = run(
                    combine,
                    self.values(operands[0], lo, hi),
                    self.values(operands[1], lo, hi),
                    out=self.new(steps),
                )
                for operand in operands[2:]:
                    run(combine, out, self.values(operand, lo, hi), out=out)
                return out
            case Implies(left=left, right=right):
                out = run(np.negative, self.values(left, lo, hi), out=self.new(steps))
                return run(np.maximum, out, self.values(right, lo, hi), out=out)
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

    def _linear(self, terms: Terms, lo: int, hi: int) -> np.ndarray:
        """``aᵀy(t)`` for ``t = lo..hi``: a view of the chunk's form (two or more terms, see
        :meth:`load`), a view of the signal (``1·y``), or the product ``c·y`` (rounded)."""
        if len(terms) > 1:
            first, values = self.forms[terms]  # loaded on every step a predicate needs it
            return values[lo - first : hi - first + 1]
        coef, name = terms[0]
        if coef == 1.0:
            return self._column(name, lo, hi)
        key = ("product", coef, name, lo, hi)
        product = self.cache.get(key)
        if product is None:
            product = self.run(np.multiply, self._column(name, lo, hi), coef, out=self.new(hi - lo + 1))
            self.cache[key] = product
        return product

    def _compare(self, node: Predicate, total: np.ndarray, *, nan_possible: bool) -> np.ndarray:
        """The predicate's robustness (or ±1 in Boolean mode) from ``aᵀy`` (``total``, not written)."""
        run = self.run
        out = self.new(len(total))
        if self.boolean:
            compare = {"<": np.less, "<=": np.less_equal, ">": np.greater, ">=": np.greater_equal}[node.op]
            run(compare, total, node.bound, out=out)  # 1.0 where it holds, 0.0 where not
            run(np.multiply, out, 2.0, out=out)
            run(np.subtract, out, 1.0, out=out)
            if nan_possible:
                undefined = self.arena.new_mask(len(total))
                run(np.isnan, total, out=undefined)
                self.arena.copy(out, np.nan, where=undefined)  # undefined stays undefined
            return out
        if node.is_greater:
            return run(np.subtract, total, node.bound, out=out)
        return run(np.subtract, node.bound, total, out=out)

    def _temporal(self, node: Always | Eventually, lo: int, hi: int) -> np.ndarray:
        """``G``/``F``: min/max of the child over ``[t+a, min(t+b, T)]`` for ``t = lo..hi``.

        A chain of ``G``/``F`` over a predicate is windowed on its source and mapped once at the
        end: for one term ``g(y) = c·y − b`` on the raw signal, for more the form ``L = aᵀy``
        with ``g(L) = L − b`` (or ``b − L``). ``g`` is monotone (rounding included) and min/max
        commute with monotone maps — ``G (c·y > b) = g(min y)`` for ``c > 0``, ``g(max y)`` for
        ``c < 0`` — which saves a full pass and a copy per level, and lets ``G[20,57] (v > 1)`` and
        ``F[20,57] (v < 0)`` share one window minimum.
        """
        source = monotone_source(node)
        if source is None:
            combine, identity = (np.minimum, _INF) if isinstance(node, Always) else (np.maximum, -_INF)
            child_lo, child_hi = self._child_range(node, lo, hi)
            values = self.values(node.child, child_lo, child_hi) if child_lo <= child_hi else None
            return self._window(node, combine, identity, values, lo, hi)
        predicate, increasing = source
        raw = self._raw(node, lo, hi, increasing)
        if len(predicate.terms) == 1 and predicate.terms[0][0] != 1.0:
            raw = self.run(np.multiply, raw, predicate.terms[0][0], out=self.new(len(raw)))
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
            result = self.run(combine.reduce, values, axis=0, keepdims=True, out=self.new(1))
        elif lo + end >= self.last:  # every window reaches the end: a suffix min/max
            result = self.new(len(values))
            self.run(combine.accumulate, values[::-1], axis=0, out=result[::-1])
            result = result[:defined]
        else:
            result = sliding(self.arena, combine, identity, values, end - start + 1, defined)
        return self._pad_undefined(result, steps)

    # --- until --------------------------------------------------------------------------------

    def _until(
        self, left: Formula, right: Formula, interval: Interval | None, lo: int, hi: int
    ) -> np.ndarray:
        """``max_{t' ∈ [t+a, min(t+b,T)]} min(r(ψ,t'), min_{t ≤ t'' < t'} r(φ,t''))`` for ``t = lo..hi``.

        Three algorithms, all linear in memory (a few arrays the size of the operands):

        - one step (the value at ``t = 0``): a balanced reduction over blocks of witnesses
          (:func:`~stlgan.formula.windows.until_once`);
        - windows that all reach the end of the signal (unbounded until, or ``lo + b ≥ T``): the
          backward recurrence ``ρ(t) = max(ψ(t), min(φ(t), ρ(t+1)))``, ``ρ(T) = ψ(T)``, run by
          blocks (:func:`~stlgan.formula.windows.recurrence_to_end`);
        - other bounded windows: doubling on pairs ``(U, L)``, folding each block of the binary
          expansion of the width into the result as soon as its level is built
          (:func:`~stlgan.formula.windows.until_windows`).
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
            result = until_once(self.arena, lefts, rights, start)
        elif lo + end >= self.last:
            result = until_to_end(self.arena, lefts, rights, start, defined)
        else:
            result = until_windows(self.arena, lefts, rights, start, end - start + 1, defined)
        return self._pad_undefined(result, steps)

    def _pad_undefined(self, values: np.ndarray, steps: int) -> np.ndarray:
        """``values`` for the first steps, then NaN rows (undefined: windows past the end) up to ``steps``."""
        if len(values) == steps:
            return values
        out = self.new(steps)
        self.arena.copy(out[: len(values)], values)
        self.arena.copy(out[len(values) :], np.nan)
        return out


def monotone_source(node: Formula) -> tuple[Predicate, bool] | None:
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


def _chain_key(node: Formula, increasing: bool) -> tuple[object, ...]:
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
    forms: dict[Terms, tuple[int, int]],
) -> dict[tuple[float, str], tuple[int, int]]:
    """``(c, y)`` → the union of the steps of the forms that multiply ``y`` by ``c``.

    A form's first term is a product unless ``c = 1``; a later one unless ``c = ±1`` (added or
    subtracted as it is), as :meth:`Evaluator.load` computes them.
    """
    products: dict[tuple[float, str], tuple[int, int]] = {}
    for terms, (first, final) in forms.items():
        for index, (coef, name) in enumerate(terms):
            if coef == 1.0 or (index > 0 and coef == -1.0):
                continue
            lo, hi = products.get((coef, name), (first, final))
            products[(coef, name)] = (min(lo, first), max(hi, final))
    return products
