"""The abstract syntax of STL formulas: frozen, hashable dataclasses, one class per operator.

Equality is structural (dataclass equality), so two formulas are equal exactly when they have the
same tree. Temporal operators keep their interval explicitly (no expansion into per-step
conjunctions), and ``interval=None`` means *unbounded*: from the current step to the end of the
signal.

Robustness conventions (discrete time, see :mod:`stlgan.formula.semantics`):

- ``Predicate``: ``aᵀy ≥ b`` has robustness ``aᵀy − b``, ``aᵀy ≤ b`` has ``b − aᵀy``; the strict
  forms have the same robustness and differ only in the Boolean verdict at exactly 0.
- ``And``/``Or``: min/max over the operands; ``Not``: negation; ``Implies(a, b)`` = ``!a | b``.
- ``Always``/``Eventually`` over ``[a, b]``: min/max over steps ``t+a .. min(t+b, T)``.
- ``Until(l, r, [a, b])``: max over ``t' ∈ [t+a, min(t+b, T)]`` of
  ``min(r(t'), min_{t ≤ t'' < t'} l(t''))`` (rtamt's discrete-time until: the left operand must hold
  from ``t`` itself up to, not including, the witness ``t'``).

Windows that run past the last step ``T`` are cut to the samples that exist; a window that starts
past the end (``t + a > T``) has no samples, and evaluating it at ``t = 0`` is an error.

Nesting is bounded: a node's :attr:`Formula.depth` (operators on the longest path down to a
predicate or constant) is at most :data:`MAX_DEPTH`, checked once when the node is built
(:class:`FormulaDepthError` otherwise). Every recursive walk over a formula (printer, edits, the
exact monitor, the compiler) therefore stays far below Python's recursion limit. Width is not
bounded: ``a & b & c & ...`` with any number of operands has depth 1.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Literal, TypeAlias

from stlgan.errors import StlganError

#: The deepest nesting a formula may have: operators on the longest path from the whole formula down
#: to a predicate or constant (``G[0,5] (x > 1)`` has depth 1, ``!G[0,5] (x > 1) & (y < 2)`` depth 3).
#: Real formulas stay below 20; the bound keeps every recursive walk safe (docs/formulas.md, "Limits").
MAX_DEPTH = 100

Comparison: TypeAlias = Literal["<", "<=", ">", ">="]
COMPARISONS: tuple[Comparison, ...] = ("<", "<=", ">", ">=")


@dataclass(frozen=True)
class Interval:
    """A closed, integer window ``[start, end]`` of time steps, ``0 <= start <= end``."""

    start: int
    end: int

    def __post_init__(self) -> None:
        if not (isinstance(self.start, int) and isinstance(self.end, int)):
            raise ValueError(f"interval bounds must be integers, got [{self.start}, {self.end}]")
        if self.start < 0 or self.end < self.start:
            raise ValueError(f"interval [{self.start}, {self.end}] must satisfy 0 <= start <= end")


class FormulaDepthError(StlganError):
    """A formula nested more than :data:`MAX_DEPTH` operators deep (built in code or by an edit)."""


@dataclass(frozen=True)
class Formula:
    """Base class of every node. Use the subclasses; this one is never instantiated directly."""

    def __post_init__(self) -> None:
        depth = 1 + max((child.depth for child in self.children()), default=-1)
        if depth > MAX_DEPTH:
            raise FormulaDepthError(
                f"the formula is nested {depth} operators deep; at most {MAX_DEPTH} are allowed"
            )
        object.__setattr__(self, "_depth", depth)  # not a field: equality and hashing ignore it

    @property
    def depth(self) -> int:
        """Operators on the longest path down to a predicate or constant (0 for those), at most
        :data:`MAX_DEPTH`."""
        depth: int = self._depth  # type: ignore[attr-defined]  # set in __post_init__, not a field
        return depth

    def children(self) -> tuple[Formula, ...]:
        """The direct subformulas, left to right."""
        return ()

    def with_children(self, children: tuple[Formula, ...]) -> Formula:
        """A copy of this node with its direct subformulas replaced (same arity)."""
        if children:
            raise ValueError(f"{type(self).__name__} has no children")
        return self

    def walk(self) -> Iterator[Formula]:
        """Every node of the tree, this one first (pre-order, children left to right).

        Iterative, so it costs O(size) however wide the formula is (a recursive generator would
        pay for every level of nesting at every node it yields).
        """
        stack: list[Formula] = [self]
        while stack:
            node = stack.pop()
            yield node
            stack.extend(reversed(node.children()))

    def signals(self) -> frozenset[str]:
        """The names of all signals the formula reads."""
        return frozenset(name for node in self.walk() if isinstance(node, Predicate) for name in node.names)

    def __str__(self) -> str:
        """The formula in the canonical ascii style (:func:`stlgan.formula.printer.to_string`)."""
        if _ascii_printer is None:
            raise RuntimeError("stlgan.formula.printer is not loaded, so formulas cannot print yet")
        return _ascii_printer(self)


#: What ``str(formula)`` calls. The printer needs this module's classes, so instead of this module
#: importing the printer back, :mod:`stlgan.formula.printer` installs its ``to_string`` here when it
#: loads (and :mod:`stlgan.formula`, run before any of its modules, loads it).
_ascii_printer: Callable[[Formula], str] | None = None


def install_printer(ascii_printer: Callable[[Formula], str]) -> None:
    """Make ``str(formula)`` print with ``ascii_printer`` (called once, by the printer module)."""
    global _ascii_printer
    _ascii_printer = ascii_printer


@dataclass(frozen=True)
class Const(Formula):
    """``true`` (robustness +inf) or ``false`` (robustness −inf)."""

    value: bool


TRUE = Const(True)
FALSE = Const(False)


@dataclass(frozen=True)
class Predicate(Formula):
    """A linear predicate ``Σ_i coef_i · name_i  op  bound``.

    Attributes:
        terms: ``((coef, signal_name), ...)`` in the order written; a signal appears once.
        op: one of ``<``, ``<=``, ``>``, ``>=``.
        bound: the right-hand side constant ``b``.
    """

    terms: tuple[tuple[float, str], ...]
    op: Comparison
    bound: float

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.terms:
            raise ValueError("a predicate needs at least one signal")
        if self.op not in COMPARISONS:
            raise ValueError(f"unknown comparison {self.op!r}; expected one of {COMPARISONS}")
        names = [name for _, name in self.terms]
        if len(set(names)) != len(names):
            raise ValueError(f"a signal appears twice in one predicate: {names}")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(name for _, name in self.terms)

    @property
    def is_greater(self) -> bool:
        """True for ``>``/``>=`` (robustness ``aᵀy − b``), False for ``<``/``<=`` (``b − aᵀy``)."""
        return self.op in (">", ">=")

    @property
    def is_strict(self) -> bool:
        return self.op in ("<", ">")


@dataclass(frozen=True)
class Not(Formula):
    """``!φ``: robustness ``−r(φ)``."""

    child: Formula

    def children(self) -> tuple[Formula, ...]:
        return (self.child,)

    def with_children(self, children: tuple[Formula, ...]) -> Formula:
        (child,) = children
        return Not(child)


@dataclass(frozen=True)
class _NAry(Formula):
    operands: tuple[Formula, ...] = field(default=())

    def __post_init__(self) -> None:
        if len(self.operands) < 2:
            raise ValueError(f"{type(self).__name__} needs at least two operands")
        super().__post_init__()

    def children(self) -> tuple[Formula, ...]:
        return self.operands

    def with_children(self, children: tuple[Formula, ...]) -> Formula:
        return type(self)(tuple(children))


@dataclass(frozen=True)
class And(_NAry):
    """``φ1 & φ2 & ...`` (n-ary, n ≥ 2): robustness ``min_i r(φ_i)``."""


@dataclass(frozen=True)
class Or(_NAry):
    """``φ1 | φ2 | ...`` (n-ary, n ≥ 2): robustness ``max_i r(φ_i)``."""


@dataclass(frozen=True)
class Implies(Formula):
    """``φ -> ψ``: robustness ``max(−r(φ), r(ψ))``."""

    left: Formula
    right: Formula

    def children(self) -> tuple[Formula, ...]:
        return (self.left, self.right)

    def with_children(self, children: tuple[Formula, ...]) -> Formula:
        left, right = children
        return Implies(left, right)


@dataclass(frozen=True)
class _Unary(Formula):
    child: Formula
    interval: Interval | None = None

    def children(self) -> tuple[Formula, ...]:
        return (self.child,)

    def with_children(self, children: tuple[Formula, ...]) -> Formula:
        (child,) = children
        return type(self)(child, self.interval)


@dataclass(frozen=True)
class Always(_Unary):
    """``G[a,b] φ``: robustness ``min_{t' ∈ [t+a, t+b]} r(φ, t')``; ``interval=None``: to the end."""


@dataclass(frozen=True)
class Eventually(_Unary):
    """``F[a,b] φ``: robustness ``max_{t' ∈ [t+a, t+b]} r(φ, t')``; ``interval=None``: to the end."""


@dataclass(frozen=True)
class Until(Formula):
    """``φ U[a,b] ψ``: ψ holds at some ``t' ∈ [t+a, t+b]`` and φ holds at every step of ``[t, t')``.

    Robustness (rtamt's discrete-time until, exactly)::

        r(φ U[a,b] ψ, t) = max_{t' ∈ [t+a, min(t+b, T)]} min(r(ψ, t'), min_{t ≤ t'' < t'} r(φ, t''))

    The left operand is required from ``t`` itself (even when ``a > 0``) up to, not including, the
    witness ``t'``; the inner min over an empty range (``t' = t``) is ``+inf``. ``interval=None``:
    ``t' ∈ [t, T]``.
    """

    left: Formula
    right: Formula
    interval: Interval | None = None

    def children(self) -> tuple[Formula, ...]:
        return (self.left, self.right)

    def with_children(self, children: tuple[Formula, ...]) -> Formula:
        left, right = children
        return Until(left, right, self.interval)


#: Every concrete node class. Each semantics is one exhaustive ``match`` over these, and a test
#: checks that every class is handled.
NODE_TYPES: tuple[type[Formula], ...] = (
    Const,
    Predicate,
    Not,
    And,
    Or,
    Implies,
    Always,
    Eventually,
    Until,
)
