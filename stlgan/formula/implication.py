"""Sound, data-free detection of redundant conjuncts and disjuncts.

``dominates(strong, weak)`` is a sufficient test for two facts at once, on every signal and at
every step where both formulas are defined:

1. *robustness*: ``r(weak, t) ≥ r(strong, t)``;
2. *Boolean*: if ``strong`` holds then ``weak`` holds (strictness honoured at exactly 0).

Then, in ``strong & weak & …`` the operand ``weak`` never decides the minimum or the verdict, and
in ``strong | weak | …`` the operand ``strong`` never decides the maximum or the verdict: dropping
it leaves robustness *exactly* unchanged. :func:`drop_implied` does that bottom-up.

The rules (``≼`` is "is dominated by", e.g. ``φ ≼ φ'`` means ``φ`` dominates ``φ'``):

- predicates on the same linear expression ``e``: ``e < c ≼ e < c'`` when ``c ≤ c'``, and
  ``e > c ≼ e > c'`` when ``c ≥ c'``; at ``c = c'`` a non-strict comparison does not dominate a
  strict one (``e <= c`` holds at ``e = c`` where ``e < c`` does not). A predicate is also
  compared with its mirror image (``-x > -2`` is ``x < 2``);
- ``G[a,b] φ ≼ G[a',b'] φ'`` when ``[a',b'] ⊆ [a,b]`` and ``φ ≼ φ'`` (a min over more steps is
  smaller); ``F[a,b] φ ≼ F[a',b'] φ'`` when ``[a,b] ⊆ [a',b']``; ``G[a,b] φ ≼ F[a',b'] φ'`` when
  the windows overlap; ``G[0,b] φ ≼ φ'`` and ``φ ≼ F[0,b] φ'`` (the window contains ``t``);
- ``φ1 & φ2 ≼ ψ`` if some ``φi ≼ ψ``; ``φ1 | φ2 ≼ ψ`` if every ``φi ≼ ψ``; ``φ ≼ ψ1 & ψ2`` if
  ``φ ≼`` every ``ψi``; ``φ ≼ ψ1 | ψ2`` if ``φ ≼`` some ``ψi``; ``!φ ≼ !ψ`` if ``ψ ≼ φ``.

Windows are cut at the end of the signal exactly as the monitor cuts them, and each rule holds for
the cut windows too whenever both operands are defined. Dropping an operand can only make a
formula defined where it was not (an operand whose window started past the end is gone), never the
reverse.

Exactness in floating point: a bound moves ``fl(c − e)`` monotonically, so the robustness order
holds bit for bit. Multi-signal expressions are compared only when their terms are written in the
same order, so that the same sum is computed the same way.
"""

from __future__ import annotations

import math
from functools import lru_cache

from stlgan.formula.ast import Always, And, Eventually, Formula, Interval, Not, Or, Predicate

__all__ = ["dominates", "drop_dominated", "drop_implied"]

_Window = tuple[int, float]  # (start, end); end = inf for an unbounded operator


def dominates(strong: Formula, weak: Formula) -> bool:
    """True when ``r(weak) ≥ r(strong)`` everywhere and ``strong`` implies ``weak`` (see module doc).

    A sufficient test: ``False`` means "not shown", not "does not imply".
    """
    return _dominates(strong, weak)


@lru_cache(maxsize=65536)
def _dominates(strong: Formula, weak: Formula) -> bool:
    if strong == weak:
        return True
    # Decompositions that must hold for every operand first, then those that need one.
    if isinstance(weak, And):
        return all(_dominates(strong, operand) for operand in weak.operands)
    if isinstance(strong, Or):
        return all(_dominates(operand, weak) for operand in strong.operands)
    if isinstance(strong, And) and any(_dominates(operand, weak) for operand in strong.operands):
        return True
    if isinstance(weak, Or) and any(_dominates(strong, operand) for operand in weak.operands):
        return True
    match strong, weak:
        case Predicate(), Predicate():
            return _predicate_dominates(strong, weak)
        case Not(child=strong_child), Not(child=weak_child):
            return _dominates(weak_child, strong_child)
        case Always(child=s_child, interval=s_window), Always(child=w_child, interval=w_window):
            return _contains(_window(s_window), _window(w_window)) and _dominates(s_child, w_child)
        case Eventually(child=s_child, interval=s_window), Eventually(child=w_child, interval=w_window):
            return _contains(_window(w_window), _window(s_window)) and _dominates(s_child, w_child)
        case Always(child=s_child, interval=s_window), Eventually(child=w_child, interval=w_window):
            return _overlap(_window(s_window), _window(w_window)) and _dominates(s_child, w_child)
    # A window that contains the current step relates an operator to its bare operand.
    if isinstance(strong, Always) and _window(strong.interval)[0] == 0 and _dominates(strong.child, weak):
        return True
    return isinstance(weak, Eventually) and _window(weak.interval)[0] == 0 and _dominates(strong, weak.child)


def _predicate_dominates(strong: Predicate, weak: Predicate) -> bool:
    """``r(weak) ≥ r(strong)`` and ``strong ⇒ weak`` for two predicates on one linear expression."""
    strong_terms, strong_bound = _greater_form(strong)
    weak_terms, weak_bound = _greater_form(weak)
    if strong_terms != weak_terms:
        return False
    # Both read r = e − bound now: a smaller bound is looser.
    if weak_bound < strong_bound:
        return True
    return weak_bound == strong_bound and (strong.is_strict or not weak.is_strict)


def _greater_form(predicate: Predicate) -> tuple[tuple[tuple[float, str], ...], float]:
    """``(terms, b)`` with robustness ``Σ terms − b``: ``e < c`` is written ``−e > −c``.

    Negation is exact in floating point and rounding is symmetric, so both forms compute the
    same robustness bit for bit when the terms keep their order.
    """
    if predicate.is_greater:
        return predicate.terms, predicate.bound
    return tuple((-coef, name) for coef, name in predicate.terms), -predicate.bound


def _window(interval: Interval | None) -> _Window:
    return (0, math.inf) if interval is None else (interval.start, interval.end)


def _contains(outer: _Window, inner: _Window) -> bool:
    return outer[0] <= inner[0] and inner[1] <= outer[1]


def _overlap(a: _Window, b: _Window) -> bool:
    return max(a[0], b[0]) <= min(a[1], b[1])


def drop_implied(formula: Formula) -> Formula:
    """Drop every conjunct that another conjunct dominates, and every disjunct that another dominates.

    Applied bottom-up to every ``&``/``|`` (the caller flattens them first, as
    :func:`stlgan.formula.edit.simplify` does). Of operands that dominate each other (equivalent),
    the first is kept. Robustness is unchanged exactly wherever the input is defined.
    """
    if isinstance(formula, And | Or):
        operands = [drop_implied(operand) for operand in formula.operands]
        kept = drop_dominated(operands, conjunction=isinstance(formula, And))
        return kept[0] if len(kept) == 1 else type(formula)(tuple(kept))
    children = formula.children()
    if not children:
        return formula
    return formula.with_children(tuple(drop_implied(child) for child in children))


#: Operands compared pairwise: all of them up to this many, else within each group of clauses on
#: one linear expression up to this many (larger groups are kept as they are), so simplifying a
#: formula of 100,000 conjuncts stays linear in its size.
PAIRWISE_LIMIT = 256


def drop_dominated(operands: list[Formula], *, conjunction: bool) -> list[Formula]:
    """The operands of one ``&`` (``conjunction``) or ``|`` without those another one makes redundant.

    Each is compared with the operands still kept (see :data:`PAIRWISE_LIMIT`); of equivalent
    operands the first stays.
    """
    if len(operands) <= PAIRWISE_LIMIT:
        return _drop_pairwise(operands, conjunction=conjunction)
    groups: dict[object, list[int]] = {}
    for index, operand in enumerate(operands):
        key = _expression_key(operand)
        if key is not None:
            groups.setdefault(key, []).append(index)
    dropped: set[int] = set()
    for indices in groups.values():
        if 1 < len(indices) <= PAIRWISE_LIMIT:
            kept = {id(f) for f in _drop_pairwise([operands[i] for i in indices], conjunction=conjunction)}
            dropped.update(i for i in indices if id(operands[i]) not in kept)
    return [operand for index, operand in enumerate(operands) if index not in dropped]


def _expression_key(formula: Formula) -> object | None:
    """The linear expression under a chain of ``G``/``F`` (both orientations alike), else None."""
    node = formula
    while isinstance(node, Always | Eventually):
        node = node.child
    if not isinstance(node, Predicate):
        return None
    terms, _ = _greater_form(node)
    mirrored = tuple((-coef, name) for coef, name in terms)
    return min(terms, mirrored)


def _drop_pairwise(operands: list[Formula], *, conjunction: bool) -> list[Formula]:
    kept = list(operands)
    index = len(kept) - 1
    while index >= 0 and len(kept) > 1:  # from the back, so of two equivalents the first stays
        candidate = kept[index]
        others = kept[:index] + kept[index + 1 :]
        if conjunction:
            redundant = any(dominates(other, candidate) for other in others)
        else:
            redundant = any(dominates(candidate, other) for other in others)
        if redundant:
            del kept[index]
        index -= 1
    return kept
