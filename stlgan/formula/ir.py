"""The lowered form of a formula: a small IR with constants absorbed and predicates bound to rows.

:func:`stlgan.nn.compile.compile_formula` lowers a formula (in negation normal form) with
:class:`Builder` and evaluates the IR in torch. The lowering is torch-free:

- every predicate ``Σ aᵢ·yᵢ ~ b`` becomes a row ``(a, c)`` of one predicate matrix, with
  robustness ``r = a·y − c`` (``≤`` predicates negated into that form; equal rows shared);
- ``∧``/``∨``/``→`` become n-ary :class:`Reduce` nodes, nested ones of the same kind flattened;
- ``G``/``F`` become :class:`Window` and ``U`` :class:`Until` (start, end; ``end = None`` reads to
  the end of the signal);
- constants are folded away (``φ ∧ true = φ``, ``F true = true``, ``φ U false = false``, ...),
  so a :class:`Const` is left only as the root of a formula that is constant altogether;
- ``¬`` is left only where it has no dual (:class:`Neg`, above an until).

Nodes are frozen dataclasses, hashable, so an evaluator can memoise values per node.
"""

from __future__ import annotations

from dataclasses import dataclass

from stlgan.formula import ast

__all__ = [
    "FALSE",
    "TRUE",
    "Builder",
    "Const",
    "Neg",
    "Node",
    "Pred",
    "Reduce",
    "Until",
    "Window",
    "horizon_steps",
    "longest_operands",
    "negate",
    "reduce",
    "until",
]


@dataclass(frozen=True)
class Const:
    value: bool


@dataclass(frozen=True)
class Pred:
    index: int  # row of the predicate matrix: r = A[index]·y − c[index]


@dataclass(frozen=True)
class Neg:
    child: Node


@dataclass(frozen=True)
class Reduce:
    is_max: bool  # True: ∨ (max), False: ∧ (min)
    operands: tuple[Node, ...]


@dataclass(frozen=True)
class Window:
    is_max: bool  # True: F, False: G
    child: Node
    start: int
    end: int | None  # None: to the end of the signal


@dataclass(frozen=True)
class Until:
    left: Node
    right: Node
    start: int
    end: int | None


Node = Const | Pred | Neg | Reduce | Window | Until
TRUE, FALSE = Const(True), Const(False)


class Builder:
    """Formula → IR: binds predicates to rows ``(a, c)`` with ``r = a·y − c`` and folds constants."""

    def __init__(self, columns: dict[str, int]):
        self.columns = columns
        self.rows: dict[tuple[tuple[float, ...], float], int] = {}

    def predicate(self, node: ast.Predicate) -> Node:
        coefficients = [0.0] * len(self.columns)
        sign = 1.0 if node.is_greater else -1.0  # b − aᵀy = (−a)ᵀy − (−b)
        for coef, name in node.terms:
            coefficients[self.columns[name]] = sign * float(coef)
        key = (tuple(coefficients), sign * float(node.bound))
        return Pred(self.rows.setdefault(key, len(self.rows)))

    def build(self, node: ast.Formula) -> Node:
        match node:
            case ast.Const(value=value):
                return Const(bool(value))
            case ast.Predicate():
                return self.predicate(node)
            case ast.Not(child=child):
                return negate(self.build(child))
            case ast.And(operands=operands):
                return reduce(False, [self.build(o) for o in operands])
            case ast.Or(operands=operands):
                return reduce(True, [self.build(o) for o in operands])
            case ast.Implies(left=left, right=right):
                return reduce(True, [negate(self.build(left)), self.build(right)])
            case ast.Always(child=child, interval=interval) | ast.Eventually(child=child, interval=interval):
                inner = self.build(child)
                if isinstance(inner, Const):  # G/F of a constant is that constant
                    return inner
                start, end = (0, None) if interval is None else (interval.start, interval.end)
                return Window(isinstance(node, ast.Eventually), inner, start, end)
            case ast.Until(left=left, right=right, interval=interval):
                start, end = (0, None) if interval is None else (interval.start, interval.end)
                return until(self.build(left), self.build(right), start, end)
            case _:
                raise TypeError(f"unknown formula node {type(node).__name__}")


def negate(node: Node) -> Node:
    if isinstance(node, Const):
        return Const(not node.value)
    if isinstance(node, Neg):
        return node.child
    return Neg(node)


def reduce(is_max: bool, operands: list[Node]) -> Node:
    """n-ary ∧/∨ with constants folded and nested operators of the same kind flattened."""
    absorbing, neutral = Const(is_max), Const(not is_max)  # ∨: true absorbs; ∧: false absorbs
    flat: list[Node] = []
    for operand in operands:
        if operand == absorbing:
            return absorbing
        if operand == neutral:
            continue
        if isinstance(operand, Reduce) and operand.is_max == is_max:
            flat.extend(operand.operands)
        else:
            flat.append(operand)
    if not flat:
        return neutral
    if len(flat) == 1:
        return flat[0]
    return Reduce(is_max, tuple(flat))


def until(left: Node, right: Node, start: int, end: int | None) -> Node:
    """``left U[start,end] right`` with constant operands folded (from the exact rule).

    ``φ U false = false``; ``true U ψ = F ψ``; ``false U[0,b] ψ = ψ`` (only t' = t has an empty
    prefix) and ``false`` when a > 0; ``φ U[0,b] true = true`` and ``φ U[a,b] true = G[0,a−1] φ``
    (the running minimum is largest at the first witness step t + a).
    """
    if right == FALSE:
        return FALSE
    if left == TRUE:
        return Window(True, right, start, end) if not isinstance(right, Const) else right
    if left == FALSE:
        return right if start == 0 else FALSE
    if right == TRUE:
        if start == 0:
            return TRUE
        return Window(False, left, 0, start - 1) if not isinstance(left, Const) else left
    return Until(left, right, start, end)


def horizon_steps(node: ast.Formula) -> int:
    """Steps after t that ``node`` reads at most, counting unbounded operators as 0."""
    own = 0
    if isinstance(node, ast.Always | ast.Eventually | ast.Until) and node.interval is not None:
        own = node.interval.end
    return own + max((horizon_steps(child) for child in node.children()), default=0)


def longest_operands(node: Node, length: int) -> int:
    """The most operands any one smooth min/max of ``node`` reduces over, on ``length`` samples."""
    match node:
        case Const() | Pred():
            own = 1
        case Neg(child=child):
            return longest_operands(child, length)
        case Reduce(operands=operands):
            own = len(operands)
        case Window(start=start, end=end) | Until(start=start, end=end):
            own = min(length, (length - start) if end is None else (end - start + 1))
    children = [getattr(node, name) for name in ("child", "left", "right") if hasattr(node, name)]
    children += list(getattr(node, "operands", ()))
    return max([own, *(longest_operands(c, length) for c in children)])
