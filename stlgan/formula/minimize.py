"""Minimise a formula against labelled data: drop what rejects nothing, then tighten what stays.

A learned specification accumulates clauses that no trace needs: a conjunct every negative
already fails elsewhere, a bound looser than any demonstration. :func:`minimize` removes them
greedily while the misclassification rate (MCR) on the labelled data rises by at most
``tolerance``, then moves each remaining threshold as close to the positives as it can without
rejecting a positive that the formula accepts.

**What can be removed.** The formula's *Boolean skeleton* is the part reachable from the root
through ``&`` and ``|`` only; its *leaves* are the maximal subformulas that are neither (usually
``G[a,b] (x < c)``-like clauses). Any operand of a skeleton ``&``/``|`` may be removed. The
verdict of every leaf on every trace is computed once with the exact monitor, so trying a removal
costs a few boolean array reductions, not a new evaluation.

**Tightening.** A leaf that is a chain of ``G``/``F`` over one predicate shifts its robustness by
exactly ``δ`` when its bound moves by ``δ``. Each such leaf's bound moves towards the data by up
to the smallest robustness it has on the accepted positives that need it (those the formula
would reject without it), to a short decimal that keeps every one of them accepted. Leaves are
tightened one at a time and the verdicts recomputed in between, so their effects compose.

**A size budget.** With ``max_conjuncts``, once nothing more can be removed within the
tolerance, top-level conjuncts go on being removed — each time the one whose removal raises the
MCR least — until at most that many remain (before tightening). This is how the adversarial
loop keeps its accumulated formula readable whatever the data say (``max_conjuncts`` in its
config): a conjunct removed for the budget rejects negatives the others do not, so the loop's
next iteration sees them again as counterexamples and may find one conjunct that does the work
of two.

Numpy only (the exact monitor); MCR counts ``satisfied`` as the prediction of label +1.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from stlgan.errors import SchemaError
from stlgan.formula.ast import Always, And, Eventually, Formula, Or, Predicate
from stlgan.formula.implication import drop_implied
from stlgan.formula.semantics import robustness, satisfied
from stlgan.formula.size import FormulaSize, formula_size

__all__ = ["MinimizeResult", "minimize", "misclassification_rate"]


@dataclass(frozen=True)
class MinimizeResult:
    """What :func:`minimize` did.

    Attributes:
        formula: the minimised formula.
        original: the formula given.
        removed: the operands removed within the tolerance, in the order they were removed.
        over_budget: the top-level conjuncts removed after those to meet ``max_conjuncts``.
        tightened: ``(before, after)`` pairs of leaves whose threshold moved.
        size_before / size_after: :class:`~stlgan.formula.size.FormulaSize` of each.
        mcr_before / mcr_after: misclassification rate on the data, before and after.
    """

    formula: Formula
    original: Formula
    removed: tuple[Formula, ...]
    tightened: tuple[tuple[Formula, Formula], ...]
    size_before: FormulaSize
    size_after: FormulaSize
    mcr_before: float
    mcr_after: float
    over_budget: tuple[Formula, ...] = ()

    def as_dict(self) -> dict[str, object]:
        """JSON-ready summary (formulas as ascii text)."""
        return {
            "formula": str(self.formula),
            "removed": [str(f) for f in self.removed],
            "over_budget": [str(f) for f in self.over_budget],
            "tightened": [{"before": str(a), "after": str(b)} for a, b in self.tightened],
            "size_before": self.size_before.as_dict(),
            "size_after": self.size_after.as_dict(),
            "mcr_before": self.mcr_before,
            "mcr_after": self.mcr_after,
        }


def misclassification_rate(
    formula: Formula, signals: np.ndarray, names: Sequence[str], labels: np.ndarray
) -> float:
    """Share of traces whose verdict disagrees with its label (+1 satisfied, −1 violated)."""
    verdicts = satisfied(formula, signals, names)
    return _mcr(verdicts, _checked_labels(labels, len(verdicts)))


def minimize(
    formula: Formula,
    signals: np.ndarray,
    names: Sequence[str],
    labels: np.ndarray,
    *,
    tolerance: float = 0.0,
    tighten: bool = True,
    max_conjuncts: int | None = None,
) -> MinimizeResult:
    """Greedily remove skeleton operands, then tighten the remaining thresholds (module doc).

    Args:
        formula: the formula to minimise.
        signals: ``[N, T+1, D]`` labelled traces; column ``d`` is ``names[d]``.
        names: the D feature names.
        labels: ``[N]`` in {+1, −1}; both classes must be present (with positives only, every
            clause would be removable).
        tolerance: the MCR may rise by at most this much over the original's (0: no trace may
            be classified worse overall).
        tighten: move the remaining thresholds towards the positives.
        max_conjuncts: keep at most this many top-level conjuncts (≥ 1), removing the least
            useful ones past the tolerance (module doc); None: no budget.

    Returns:
        a :class:`MinimizeResult`; its ``mcr_after`` is measured on the final formula with the
        exact monitor.

    Raises:
        SchemaError: labels of the wrong shape or values, only one class, or a bad tolerance.
        SignalError, EvaluationError: as :func:`stlgan.formula.satisfied`.
    """
    labels = _checked_labels(labels, np.asarray(signals).shape[0] if np.ndim(signals) == 3 else -1)
    if not (np.any(labels == 1) and np.any(labels == -1)):
        raise SchemaError(
            "minimising needs labelled data of both classes (label 1 and -1); with positives only "
            "every clause could be removed (add negatives, e.g. `stlgan generate ... --negatives K`)"
        )
    if not (math.isfinite(tolerance) and 0.0 <= tolerance <= 1.0):
        raise SchemaError(f"tolerance must be a number in [0, 1], got {tolerance}")
    if max_conjuncts is not None and (isinstance(max_conjuncts, bool) or max_conjuncts < 1):
        raise SchemaError(f"max_conjuncts must be an integer ≥ 1, got {max_conjuncts}")
    original = formula
    tree = _Skeleton.build(drop_implied(formula))
    verdicts = {leaf: satisfied(leaf, signals, names) for leaf in tree.leaves()}
    mcr_before = _mcr(satisfied(original, signals, names), labels)
    limit = mcr_before + tolerance + 1e-12
    removed: list[Formula] = []
    while True:
        path = _cheapest_removal(tree, tree.removable(), verdicts, labels, limit)
        if path is None:
            break
        removed.append(tree.formula_at(path))
        tree = tree.without(path)
    over_budget: list[Formula] = []
    while max_conjuncts is not None and tree.kind is And and len(tree.children) > max_conjuncts:
        path = _cheapest_removal(tree, [(i,) for i in range(len(tree.children))], verdicts, labels, math.inf)
        if path is None:  # unreachable: with no limit every conjunct is a candidate
            break
        over_budget.append(tree.formula_at(path))
        tree = tree.without(path)
    tightened: list[tuple[Formula, Formula]] = []
    if tighten:
        tree = _tighten(tree, verdicts, signals, names, labels, tightened)
    result = drop_implied(tree.formula())
    return MinimizeResult(
        formula=result,
        original=original,
        removed=tuple(removed),
        tightened=tuple(tightened),
        size_before=formula_size(original),
        size_after=formula_size(result),
        mcr_before=mcr_before,
        mcr_after=_mcr(satisfied(result, signals, names), labels),
        over_budget=tuple(over_budget),
    )


def _cheapest_removal(
    tree: _Skeleton,
    paths: Sequence[tuple[int, ...]],
    verdicts: dict[Formula, np.ndarray],
    labels: np.ndarray,
    limit: float,
) -> tuple[int, ...] | None:
    """Of ``paths``, the operand whose removal leaves the lowest MCR (at most ``limit``).

    Ties go to the removal that changes the fewest verdicts, then to the largest operand, then
    to the first; None when every removal exceeds ``limit``.
    """
    best: tuple[float, int, int] | None = None
    chosen: tuple[int, ...] | None = None
    current = tree.verdict(verdicts)
    for path in paths:
        predicted = tree.without(path).verdict(verdicts)
        mcr = _mcr(predicted, labels)
        if mcr <= limit:
            key = (mcr, int(np.count_nonzero(predicted != current)), -tree.node(path).size)
            if best is None or key < best:
                best, chosen = key, path
    return chosen


# --------------------------------------------------------------------------------------------
# The Boolean skeleton


@dataclass(frozen=True)
class _Skeleton:
    """An ``&``/``|`` tree over leaves; immutable, so a removal returns a new tree."""

    kind: type[And] | type[Or] | None  # None: a leaf
    leaf: Formula | None = None
    children: tuple[_Skeleton, ...] = field(default=())

    @staticmethod
    def build(formula: Formula) -> _Skeleton:
        if isinstance(formula, And | Or):
            return _Skeleton(type(formula), None, tuple(_Skeleton.build(op) for op in formula.operands))
        return _Skeleton(None, formula)

    @property
    def size(self) -> int:
        return 1 + sum(child.size for child in self.children)

    def leaves(self) -> list[Formula]:
        if self.kind is None:
            return [self.leaf]  # type: ignore[list-item]
        return [leaf for child in self.children for leaf in child.leaves()]

    def verdict(self, verdicts: dict[Formula, np.ndarray]) -> np.ndarray:
        if self.kind is None:
            return verdicts[self.leaf]  # type: ignore[index]
        rows = np.stack([child.verdict(verdicts) for child in self.children])
        combined: np.ndarray = np.all(rows, axis=0) if self.kind is And else np.any(rows, axis=0)
        return combined

    def removable(self, prefix: tuple[int, ...] = ()) -> list[tuple[int, ...]]:
        """Paths of the operands that can be removed (every child of an ``&``/``|``)."""
        paths: list[tuple[int, ...]] = []
        for index, child in enumerate(self.children):
            paths.append((*prefix, index))
            paths.extend(child.removable((*prefix, index)))
        return paths

    def node(self, path: tuple[int, ...]) -> _Skeleton:
        node = self
        for index in path:
            node = node.children[index]
        return node

    def without(self, path: tuple[int, ...]) -> _Skeleton:
        """The tree with the operand at ``path`` removed; a one-operand ``&``/``|`` collapses."""
        head, *rest = path
        if not rest:
            kept = self.children[:head] + self.children[head + 1 :]
        else:
            kept = (
                self.children[:head] + (self.children[head].without(tuple(rest)),) + self.children[head + 1 :]
            )
        return kept[0] if len(kept) == 1 else _Skeleton(self.kind, None, kept)

    def replace_leaf(self, old: Formula, new: Formula) -> _Skeleton:
        if self.kind is None:
            return _Skeleton(None, new) if self.leaf == old else self
        return _Skeleton(self.kind, None, tuple(child.replace_leaf(old, new) for child in self.children))

    def formula_at(self, path: tuple[int, ...]) -> Formula:
        return self.node(path).formula()

    def formula(self) -> Formula:
        if self.kind is None:
            return self.leaf  # type: ignore[return-value]
        return self.kind(tuple(child.formula() for child in self.children))


# --------------------------------------------------------------------------------------------
# Tightening


def _tighten(
    tree: _Skeleton,
    verdicts: dict[Formula, np.ndarray],
    signals: np.ndarray,
    names: Sequence[str],
    labels: np.ndarray,
    tightened: list[tuple[Formula, Formula]],
) -> _Skeleton:
    positives = labels == 1
    for leaf in tree.leaves():
        predicate = _single_predicate(leaf)
        if predicate is None:
            continue
        accepted = tree.verdict(verdicts) & positives
        without_leaf = tree.verdict({**verdicts, leaf: np.zeros_like(verdicts[leaf])})
        needs_leaf = accepted & ~without_leaf
        if not needs_leaf.any():
            continue
        slack = float(robustness(leaf, signals[needs_leaf], names).min())
        if not (math.isfinite(slack) and slack > 0):
            continue
        new_bound = _tightened_bound(predicate, slack)
        if new_bound is None:
            continue
        new_leaf = _with_bound(leaf, Predicate(predicate.terms, predicate.op, new_bound))
        new_verdict = satisfied(new_leaf, signals, names)
        candidate = tree.replace_leaf(leaf, new_leaf)
        trial = {**verdicts, new_leaf: new_verdict}
        if np.any(accepted & ~candidate.verdict(trial)):
            continue  # rounding cost a positive: keep the old bound
        verdicts[new_leaf] = new_verdict
        tree = candidate
        tightened.append((leaf, new_leaf))
    return tree


def _single_predicate(leaf: Formula) -> Predicate | None:
    """The predicate under a chain of ``G``/``F`` (or the leaf itself), else None."""
    node = leaf
    while isinstance(node, Always | Eventually):
        node = node.child
    return node if isinstance(node, Predicate) else None


def _with_bound(leaf: Formula, predicate: Predicate) -> Formula:
    if isinstance(leaf, Always | Eventually):
        return type(leaf)(_with_bound(leaf.child, predicate), leaf.interval)
    return predicate


def _tightened_bound(predicate: Predicate, slack: float) -> float | None:
    """A short decimal bound moved towards the data by less than ``slack`` (robustness units).

    ``e > b`` tightens by raising ``b``, ``e < b`` by lowering it; robustness falls by exactly
    the move. The fewest decimals that capture 90 % of the possible move are used, but never more
    than a 3-significant-digit bound needs (or the old bound has): a person reads ``d_g2 < 0.515``,
    not ``d_g2 < 0.515087``; within that, the largest move is taken (None: no move at all).
    """
    sign = 1.0 if predicate.is_greater else -1.0
    limit = predicate.bound + sign * slack  # the bound at which the tightest positive hits 0
    best: float | None = None
    for decimals in range(0, _readable_decimals(limit, predicate.bound) + 1):
        scale = 10.0**decimals
        # Round towards the old bound (never reaching the limit), so every needed positive keeps r > 0.
        value = math.floor(limit * scale) / scale if sign > 0 else math.ceil(limit * scale) / scale
        if value == limit:
            value -= sign / scale
        moved = sign * (value - predicate.bound)
        if moved > 0 and (best is None or moved > sign * (best - predicate.bound)):
            best = value
        if moved >= 0.9 * slack:
            break
    return best


def _readable_decimals(limit: float, old: float) -> int:
    """Decimals of a 3-significant-digit number near ``limit``, or as many as ``old`` shows (≤ 8)."""
    digits = 3 if limit == 0 else 2 - math.floor(math.log10(abs(limit)))
    text = repr(float(old))
    shown = len(text.split(".")[1]) if "." in text and "e" not in text else 0
    return max(0, min(8, max(digits, shown)))


def _checked_labels(labels: np.ndarray, count: int) -> np.ndarray:
    array = np.asarray(labels)
    if array.ndim != 1 or (count >= 0 and array.shape[0] != count):
        raise SchemaError(f"labels must have shape [{count}], got shape {list(array.shape)}")
    if not np.isin(array, (1, -1)).all():
        raise SchemaError("labels must be 1 (satisfies) or -1 (violates)")
    return array


def _mcr(verdicts: np.ndarray, labels: np.ndarray) -> float:
    predicted = np.where(verdicts, 1, -1)
    return float(np.mean(predicted != labels))
