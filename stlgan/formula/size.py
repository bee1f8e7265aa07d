"""How big a formula is: the measures a person reading it cares about.

A learned specification is only useful if someone can read it, so its size is reported next to
every formula stlgan prints as a result (``--json`` of ``infer``, ``extract-formula``,
``adversarial``, ``evaluate``, ``demo``; ``stlgan fmt --stats``).

The walk is iterative, so formulas of any depth that the parser accepts are measured without
recursion.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from stlgan.formula.ast import Always, Eventually, Formula, Predicate, Until
from stlgan.formula.edit import top_level_conjuncts
from stlgan.formula.printer import to_string

__all__ = ["FormulaSize", "formula_size"]


@dataclass(frozen=True)
class FormulaSize:
    """The size of one formula.

    Attributes:
        predicates: predicate occurrences (``G[0,5](x < 1) & F[2,3](x < 1)`` has 2).
        conjuncts: top-level conjuncts (:func:`~stlgan.formula.edit.top_level_conjuncts`: the
            operands of a top-level ``&``, nested ones flattened), else 1.
        nodes: AST nodes (every operator, predicate and constant).
        temporal_depth: the deepest nesting of ``G``/``F``/``U`` (0 for a Boolean formula).
        characters: length of the canonical one-line ascii text.
    """

    predicates: int
    conjuncts: int
    nodes: int
    temporal_depth: int
    characters: int

    def as_dict(self) -> dict[str, int]:
        """The measures as a JSON-ready mapping (the ``size`` object of every ``--json``)."""
        return asdict(self)

    def summary(self) -> str:
        """One human line: ``5 conjuncts, 6 predicates, 14 nodes, temporal depth 1, 112 characters``."""
        return (
            f"{_count(self.conjuncts, 'conjunct')}, {_count(self.predicates, 'predicate')}, "
            f"{_count(self.nodes, 'node')}, temporal depth {self.temporal_depth}, "
            f"{_count(self.characters, 'character')}"
        )


def formula_size(formula: Formula) -> FormulaSize:
    """Measure ``formula`` (see :class:`FormulaSize`); linear in the number of nodes."""
    predicates = nodes = deepest = 0
    stack: list[tuple[Formula, int]] = [(formula, 0)]
    while stack:
        node, depth = stack.pop()
        nodes += 1
        if isinstance(node, Predicate):
            predicates += 1
        if isinstance(node, Always | Eventually | Until):
            depth += 1
        deepest = max(deepest, depth)
        stack.extend((child, depth) for child in node.children())
    return FormulaSize(
        predicates=predicates,
        conjuncts=len(top_level_conjuncts(formula)),
        nodes=nodes,
        temporal_depth=deepest,
        characters=len(to_string(formula, "ascii")),
    )


def _count(number: int, noun: str) -> str:
    return f"{number} {noun}{'' if number == 1 else 's'}"
