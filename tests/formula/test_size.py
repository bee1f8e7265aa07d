"""Formula size: the measures, iterative on deep formulas."""

from __future__ import annotations

from stlgan.formula.ast import MAX_DEPTH, Always, Interval, Predicate
from stlgan.formula.parser import parse
from stlgan.formula.size import formula_size


def test_measures_of_a_learned_style_formula() -> None:
    formula = parse("G[0,14] (p_x < 6.17) & G[0,24] (p_x < 6.13) & F[3,9] G[0,2] (p_y > 0 | p_x > 1)")
    size = formula_size(formula)
    assert (size.conjuncts, size.predicates, size.temporal_depth) == (3, 4, 2)
    assert size.nodes == 1 + 2 + 2 + 1 + 1 + 1 + 2  # and; G p; G p; F; G; or; p p
    assert size.characters == len(str(formula))
    assert size.as_dict()["conjuncts"] == 3
    assert size.summary().startswith("3 conjuncts, 4 predicates")


def test_a_single_clause_is_one_conjunct() -> None:
    size = formula_size(parse("x > 1"))
    assert (size.conjuncts, size.predicates, size.nodes, size.temporal_depth) == (1, 1, 1, 0)
    assert size.summary().startswith("1 conjunct, 1 predicate, 1 node")


def test_nested_temporal_depth_counts_every_level() -> None:
    formula = Predicate(((1.0, "x"),), ">", 0.0)
    for _ in range(MAX_DEPTH):  # the deepest formula there can be (ast.MAX_DEPTH)
        formula = Always(formula, Interval(0, 1))
    size = formula_size(formula)
    assert (size.temporal_depth, size.nodes, size.predicates, size.conjuncts) == (
        MAX_DEPTH,
        MAX_DEPTH + 1,
        1,
        1,
    )


def test_nested_top_level_conjunctions_count_each_conjunct() -> None:
    """``a & (b & c)`` has three conjuncts, as the policy objective splits it."""
    assert formula_size(parse("(x > 0) & ((y < 1) & (z > 3))")).conjuncts == 3
