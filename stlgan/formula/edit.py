"""Pure rewrites of formulas: each function returns a new tree and never changes its input.

These back ``stlgan edit`` and the human-in-the-loop step of the method (paper §4): conjoin a
known rule (``add_conjunct``), tighten a threshold (``replace``), drop a learned clause
(``remove``), tidy the result (``simplify``), and push negations down to the predicates
(``negation_normal_form``, which the compiler and the robustness tests use). :func:`apply` runs
a sequence of these in order, as ``stlgan edit`` gives them.

When the subformula to replace or remove is not in the formula, :class:`~stlgan.errors.EditError`
names the closest subformulas that are there: first those that read the same signals, then by
edit distance between the printed forms.
"""

from __future__ import annotations

import bisect
from collections.abc import Iterable, Sequence
from typing import Any

from stlgan.errors import EditError
from stlgan.formula.ast import (
    FALSE,
    TRUE,
    Always,
    And,
    Const,
    Eventually,
    Formula,
    FormulaDepthError,
    Implies,
    Interval,
    Not,
    Or,
    Predicate,
    Until,
)
from stlgan.formula.implication import drop_dominated
from stlgan.formula.printer import to_string

__all__ = [
    "add_conjunct",
    "apply",
    "closest_subformulas",
    "conjoin",
    "disjoin",
    "negation_normal_form",
    "remove",
    "replace",
    "simplify",
    "top_level_conjuncts",
]

_NEGATED_COMPARISON = {"<": ">=", "<=": ">", ">": "<=", ">=": "<"}


def top_level_conjuncts(formula: Formula) -> tuple[Formula, ...]:
    """``a & (b & c)`` → ``(a, b, c)``: the conjuncts of ``formula``'s top-level ``And``s, nested
    ones flattened; any other formula → ``(formula,)``."""
    if isinstance(formula, And):
        return tuple(part for operand in formula.operands for part in top_level_conjuncts(operand))
    return (formula,)


def conjoin(operands: Sequence[Formula]) -> Formula:
    """``∧`` of the operands, flattened, with duplicates and ``true`` dropped (``false`` absorbs)."""
    return _nary(And, operands, unit=TRUE, zero=FALSE)


def disjoin(operands: Sequence[Formula]) -> Formula:
    """``∨`` of the operands, flattened, with duplicates and ``false`` dropped (``true`` absorbs)."""
    return _nary(Or, operands, unit=FALSE, zero=TRUE)


def _nary(cls: type[And] | type[Or], operands: Sequence[Formula], *, unit: Const, zero: Const) -> Formula:
    flat: list[Formula] = []
    for operand in operands:
        parts: tuple[Formula, ...] = operand.children() if isinstance(operand, cls) else (operand,)
        for part in parts:
            if part == zero:
                return zero
            if part != unit and part not in flat:
                flat.append(part)
    if not flat:
        return unit
    return flat[0] if len(flat) == 1 else cls(tuple(flat))


def apply(formula: Formula, steps: Iterable[tuple[str, Any]]) -> Formula:
    """Apply edit steps one after the other, in their order.

    Each step is ``("add", conjunct)``, ``("replace", (old, new))``, ``("remove", sub)`` or
    ``("simplify", None)``, as :func:`add_conjunct`, :func:`replace`, :func:`remove` and
    :func:`simplify` take them. ``steps`` may be a generator: a step is read only after the
    one before it has been applied.

    Raises:
        EditError: a step that cannot be applied, or one whose result nests deeper than the
            formula depth limit (the message names the step: ``--add: ...``).
    """
    for kind, operand in steps:
        try:
            if kind == "add":
                formula = add_conjunct(formula, operand)
            elif kind == "replace":
                formula = replace(formula, *operand)
            elif kind == "remove":
                formula = remove(formula, operand)
            elif kind == "simplify":
                formula = simplify(formula)
            else:
                raise EditError(f"unknown edit step {kind!r} (add, replace, remove or simplify)")
        except FormulaDepthError as exc:  # the edit itself went past the limit (docs/formulas.md)
            raise EditError(f"--{kind}: {exc}") from None
    return formula


def add_conjunct(formula: Formula, new: Formula) -> Formula:
    """``formula & new``, conjoined at the top.

    A top-level ``And`` of ``formula`` is extended rather than nested (``a & b`` plus ``c`` is
    ``a & b & c``), and so is a top-level ``And`` of ``new``.
    """
    left = formula.operands if isinstance(formula, And) else (formula,)
    right = new.operands if isinstance(new, And) else (new,)
    return And(left + right)


def replace(formula: Formula, old: Formula, new: Formula) -> Formula:
    """Replace every subformula structurally equal to ``old`` (a predicate or any subtree) by ``new``.

    Occurrences are found top-down and the replacement is not searched again, so ``new`` may
    contain ``old`` (``replace(f, p, p & q)`` terminates).

    Raises:
        EditError: ``old`` does not occur in ``formula``; the message names the closest
            subformulas present.
    """
    if not _occurs(formula, old):
        raise _absent("replace", formula, old)
    return _replace(formula, old, new)


def _replace(node: Formula, old: Formula, new: Formula) -> Formula:
    if node == old:
        return new
    children = node.children()
    if not children:
        return node
    return node.with_children(tuple(_replace(child, old, new) for child in children))


def remove(formula: Formula, sub: Formula) -> Formula:
    """Drop ``sub`` wherever it is an operand (a conjunct or a disjunct) of an ``And``/``Or``.

    An ``And``/``Or`` left with one operand becomes that operand (``(a & b) - b`` is ``a``).

    Raises:
        EditError: ``sub`` is the whole formula, it does not occur, it occurs only as the operand
            of another operator (``G``, ``!``, ``->``, ``U``), or removing it would leave an
            ``And``/``Or`` with no operand.
    """
    if formula == sub:
        raise EditError(f"cannot remove the whole formula {_quote(sub)}; nothing would be left")
    if not _occurs(formula, sub):
        raise _absent("remove", formula, sub)
    if not any(isinstance(node, And | Or) and sub in node.operands for node in formula.walk()):
        raise EditError(
            f"{_quote(sub)} is not a conjunct or disjunct of the formula (it appears only inside "
            "another operator), so it cannot be removed; use --replace to change that part"
        )
    return _remove(formula, sub)


def _remove(node: Formula, sub: Formula) -> Formula:
    if isinstance(node, And | Or):
        kept = tuple(_remove(child, sub) for child in node.operands if child != sub)
        if not kept:
            raise EditError(f"removing {_quote(sub)} would leave {_quote(node)} with no operand")
        return kept[0] if len(kept) == 1 else type(node)(kept)
    children = node.children()
    if not children:
        return node
    return node.with_children(tuple(_remove(child, sub) for child in children))


def simplify(formula: Formula) -> Formula:
    """Flatten nested ``&``/``|``, drop duplicate operands (first kept) and absorb constants.

    Rules (applied bottom-up, so the result is a fixed point: ``simplify(simplify(f)) ==
    simplify(f)``): ``φ & true`` → ``φ``, ``φ & false`` → ``false``, ``φ | false`` → ``φ``,
    ``φ | true`` → ``true``, ``!!φ`` → ``φ``, ``!true`` → ``false``, ``!false`` → ``true``,
    ``false -> φ`` and ``φ -> true`` → ``true``, ``true -> φ`` → ``φ``, ``φ -> false`` → ``!φ``,
    ``G``/``F`` of a constant → that constant, ``φ U false`` → ``false``, ``true U[a,b] ψ`` →
    ``F[a,b] ψ``, ``φ U[0,b] true`` → ``true``, ``φ U[a,b] true`` → ``G[0,a-1] φ`` (a > 0),
    ``false U[0,b] ψ`` → ``ψ``, ``false U[a,b] ψ`` → ``false`` (a > 0). A conjunct that another
    conjunct implies, and a disjunct that implies another disjunct, is dropped
    (:mod:`stlgan.formula.implication`: ``G[0,24] (x < 6.13) & G[0,14] (x < 6.17)`` keeps the first
    only). These keep robustness exactly wherever the original can be evaluated.

    Absorbing a constant under ``G``/``F``/``U`` drops that operator's window, so a simplified
    formula may look less far ahead than the original.
    """
    match formula:
        case Const() | Predicate():
            return formula
        case Not(child=child):
            return _negate_simplified(simplify(child))
        case And(operands=operands) | Or(operands=operands):
            return _simplify_nary(type(formula), tuple(simplify(child) for child in operands))
        case Implies(left=left, right=right):
            left, right = simplify(left), simplify(right)
            if left == FALSE or right == TRUE:
                return TRUE
            if left == TRUE:
                return right
            if right == FALSE:
                return _negate_simplified(left)
            return Implies(left, right)
        case Always(child=child, interval=interval) | Eventually(child=child, interval=interval):
            child = simplify(child)
            return child if isinstance(child, Const) else type(formula)(child, interval)
        case Until(left=left, right=right, interval=interval):
            return _simplify_until(simplify(left), simplify(right), interval)
        case _:
            raise TypeError(f"not a formula node: {type(formula).__name__}")


def _simplify_until(left: Formula, right: Formula, interval: Interval | None) -> Formula:
    """Absorb constants in ``left U[a,b] right`` (semantics of :mod:`stlgan.formula.ast`).

    ``r = max_{t' ∈ [t+a, t+b]} min(r(right, t'), min_{t ≤ t'' < t'} r(left, t''))``, so:
    a true left leaves ``F[a,b] right``; a true right makes the best witness the earliest,
    ``t' = t+a``, leaving ``G[0,a-1] left`` (``true`` when ``a = 0``); a false left leaves
    ``right`` when ``a = 0`` (witness ``t' = t``) and ``false`` otherwise.
    """
    starts_now = interval is None or interval.start == 0
    if right == FALSE:
        return FALSE
    if left == TRUE:
        return simplify(Eventually(right, interval))
    if right == TRUE:
        return TRUE if starts_now else simplify(Always(left, Interval(0, interval.start - 1)))  # type: ignore[union-attr]
    if left == FALSE:
        return right if starts_now else FALSE
    return Until(left, right, interval)


def _negate_simplified(child: Formula) -> Formula:
    if isinstance(child, Const):
        return FALSE if child.value else TRUE
    if isinstance(child, Not):
        return child.child
    return Not(child)


def _simplify_nary(kind: type[And] | type[Or], operands: tuple[Formula, ...]) -> Formula:
    absorbing, neutral = (FALSE, TRUE) if kind is And else (TRUE, FALSE)
    flat: dict[Formula, None] = {}  # insertion-ordered set: first copy kept, linear in the operands
    for child in operands:
        for item in child.operands if isinstance(child, kind) else (child,):
            if item == absorbing:
                return absorbing
            if item != neutral:
                flat.setdefault(item)
    if not flat:
        return neutral
    kept = drop_dominated(list(flat), conjunction=kind is And)
    return kept[0] if len(kept) == 1 else kind(tuple(kept))


def negation_normal_form(formula: Formula) -> Formula:
    """An equivalent formula with ``->`` eliminated and ``!`` pushed down to the predicates.

    ``!`` flips a predicate's comparison (``!(x <= 4)`` → ``x > 4``: same robustness, same
    Boolean verdict), swaps ``&``/``|`` and ``G``/``F`` (same window), turns constants over
    (``!true`` → ``false``), and stays only directly above an ``Until`` (whose dual, release, the
    language does not have). ``φ -> ψ`` becomes ``!φ | ψ``. Robustness is unchanged exactly:
    ``−min(a, b) = max(−a, −b)`` in floating point.
    """
    return _nnf(formula, negate=False)


def _nnf(node: Formula, *, negate: bool) -> Formula:
    match node:
        case Const(value=value):
            return Const(not value) if negate else node
        case Predicate(terms=terms, op=op, bound=bound):
            return Predicate(terms, _NEGATED_COMPARISON[op], bound) if negate else node  # type: ignore[arg-type]
        case Not(child=child):
            return _nnf(child, negate=not negate)
        case And(operands=operands):
            children = tuple(_nnf(child, negate=negate) for child in operands)
            return Or(children) if negate else And(children)
        case Or(operands=operands):
            children = tuple(_nnf(child, negate=negate) for child in operands)
            return And(children) if negate else Or(children)
        case Implies(left=left, right=right):
            if negate:  # !(a -> b) = a & !b
                return And((_nnf(left, negate=False), _nnf(right, negate=True)))
            return Or((_nnf(left, negate=True), _nnf(right, negate=False)))
        case Always(child=child, interval=interval):
            return (Eventually if negate else Always)(_nnf(child, negate=negate), interval)
        case Eventually(child=child, interval=interval):
            return (Always if negate else Eventually)(_nnf(child, negate=negate), interval)
        case Until(left=left, right=right, interval=interval):
            until = Until(_nnf(left, negate=False), _nnf(right, negate=False), interval)
            return Not(until) if negate else until
        case _:
            raise TypeError(f"not a formula node: {type(node).__name__}")


# --------------------------------------------------------------------------------------------
# "Did you mean": the closest subformulas


def closest_subformulas(formula: Formula, target: Formula, limit: int = 3) -> list[Formula]:
    """The subformulas of ``formula`` most like ``target``, best first.

    Those that read a signal ``target`` reads come first; then those of the same operator; then
    by edit distance between the printed (ascii) forms (ties: the first in pre-order). The length
    difference of two texts bounds their edit distance from below, so candidates are tried in
    that order and the search stops once no untried one can beat the ``limit``-th best: on a wide
    formula only a few of its many subformulas pay for an exact distance.
    """
    target_text = to_string(target)
    target_signals = target.signals()
    bounded: list[tuple[tuple[int, int, int], int, Formula, str]] = []
    seen: set[Formula] = set()
    for index, node in enumerate(formula.walk()):
        if node in seen:
            continue
        seen.add(node)
        text = to_string(node)
        shares_signal = bool(node.signals() & target_signals)
        same_kind = type(node) is type(target)
        lower = (0 if shares_signal else 1, 0 if same_kind else 1, abs(len(text) - len(target_text)))
        bounded.append((lower, index, node, text))
    bounded.sort(key=lambda item: (item[0], item[1]))
    best: list[tuple[tuple[int, int, int], int, Formula]] = []  # sorted, at most `limit` long
    for lower, index, node, text in bounded:
        if len(best) >= limit and lower > best[-1][0]:
            break  # every later candidate is at least this far
        cutoff = best[-1][0][2] if len(best) >= limit and lower[:2] == best[-1][0][:2] else None
        key = ((lower[0], lower[1], _edit_distance(text, target_text, cutoff)), index, node)
        if len(best) < limit or key[:2] < best[-1][:2]:
            bisect.insort(best, key, key=lambda item: item[:2])
            del best[limit:]
    return [node for _, _, node in best]


def _edit_distance(a: str, b: str, cutoff: int | None = None) -> int:
    """Levenshtein distance (insertions, deletions, substitutions), O(len(a)·len(b)).

    With ``cutoff``, stops as soon as the distance must exceed it and returns ``cutoff + 1``
    (the minimum of a row of the table never decreases further down).
    """
    if len(a) < len(b):
        a, b = b, a
    previous = list(range(len(b) + 1))
    for i, char_a in enumerate(a, 1):
        current = [i]
        for j, char_b in enumerate(b, 1):
            current.append(min(previous[j] + 1, current[j - 1] + 1, previous[j - 1] + (char_a != char_b)))
        previous = current
        if cutoff is not None and min(previous) > cutoff:
            return cutoff + 1
    return previous[-1]


def _occurs(formula: Formula, sub: Formula) -> bool:
    return any(node == sub for node in formula.walk())


def _quote(formula: Formula, limit: int = 200) -> str:
    """The formula's ascii text in quotes, cut to ``limit`` characters (``…`` marks the cut)."""
    text = to_string(formula)
    return f"'{text if len(text) <= limit else text[: limit - 1] + '…'}'"


def _absent(verb: str, formula: Formula, sub: Formula) -> EditError:
    closest = ", ".join(_quote(node) for node in closest_subformulas(formula, sub))
    return EditError(
        f"cannot {verb} {_quote(sub)}: it is not in the formula; closest subformulas present: {closest}"
    )
