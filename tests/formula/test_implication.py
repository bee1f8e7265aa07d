"""Data-free redundancy removal: the rules, and a property test against the exact monitor."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlgan.errors import EvaluationError
from stlgan.formula.ast import Always, And, Eventually, Formula, Interval, Not, Or, Predicate
from stlgan.formula.implication import dominates, drop_implied
from stlgan.formula.parser import parse
from stlgan.formula.semantics import robustness, satisfied
from tests.strategies import SIGNALS, formulas


@pytest.mark.parametrize(
    ("strong", "weak"),
    [
        ("G[0,24] (p_x < 6.13)", "G[0,14] (p_x < 6.17)"),  # the demo's pair
        ("G[0,10] (x < 1)", "G[2,5] (x <= 1)"),  # strict implies non-strict at one bound
        ("G[0,10] (x > 1)", "G[3,4] (x > 0.5)"),
        ("F[2,3] (x > 1)", "F[0,9] (x > 1)"),
        ("G[0,5] (x > 1)", "F[4,8] (x > 0)"),  # G implies F over an overlapping window
        ("G[0,5] (x > 1)", "x > 1"),  # the window contains t
        ("x > 1", "F[0,3] (x > 1)"),
        ("-x > -2", "x < 2"),  # mirror image
        ("G[0,9] (x < 1 & y > 2)", "G[1,2] (y > 2)"),
        ("G (x < 1)", "G[5,100] (x < 2)"),  # unbounded contains every window
        ("!F[0,9] (x > 1)", "!F[2,3] (x > 1)"),
        ("G[0,4] (x < 1)", "G[0,4] (x < 1) | F[0,2] (y > 0)"),
        ("x + 2*y < 1", "x + 2*y < 3"),
    ],
)
def test_dominates(strong: str, weak: str) -> None:
    assert dominates(parse(strong), parse(weak))


@pytest.mark.parametrize(
    ("strong", "weak"),
    [
        ("G[0,10] (x <= 1)", "G[0,10] (x < 1)"),  # at x = 1 the first holds, the second not
        ("G[0,5] (x < 1)", "G[0,6] (x < 1)"),  # a wider window is not implied
        ("F[0,9] (x > 1)", "F[2,3] (x > 1)"),
        ("G[0,2] (x > 1)", "F[4,8] (x > 0)"),  # disjoint windows
        ("x < 1", "x > 0"),
        ("x < 1", "y < 1"),
        ("x + 2*y < 1", "2*y + x < 3"),  # same sum, other order: not compared
        ("G[1,5] (x > 1)", "x > 1"),  # the window does not contain t
        ("x > 1 | y > 1", "x > 0"),
    ],
)
def test_does_not_dominate(strong: str, weak: str) -> None:
    assert not dominates(parse(strong), parse(weak))


def test_drop_implied_keeps_the_strongest_conjunct_and_weakest_disjunct() -> None:
    formula = parse("G[0,14] (p_x < 6.17) & G[0,24] (p_x < 6.13) & F[3,9] (p_y > 0)")
    assert drop_implied(formula) == parse("G[0,24] (p_x < 6.13) & F[3,9] (p_y > 0)")
    disjunction = parse("F[0,3] (x > 2) | F[0,9] (x > 1) | y < 0")
    assert drop_implied(disjunction) == parse("F[0,9] (x > 1) | y < 0")


def test_drop_implied_keeps_the_first_of_equivalent_operands() -> None:
    formula = parse("x < 2 & -x > -2 & y > 1")
    assert drop_implied(formula) == parse("x < 2 & y > 1")


def test_drop_implied_works_below_other_operators() -> None:
    formula = parse("F[0,3] (G[0,2] (x > 1) & G[0,1] (x > 0)) -> !(y < 1 | y < 2)")
    assert drop_implied(formula) == parse("F[0,3] G[0,2] (x > 1) -> !(y < 2)")


# ------------------------------------------------------------------------------------------
# Property: identical verdict and identical robustness (hence sign) on every trace.

_EXPRESSIONS = (((1.0, "x"),), ((-1.0, "x"),), ((1.0, "y"),), ((1.0, "x"), (2.0, "y")))


@st.composite
def comparable_clauses(draw) -> Formula:
    """A temporal operator over a predicate on one of a few shared expressions: many implications."""
    terms = draw(st.sampled_from(_EXPRESSIONS))
    predicate = Predicate(
        terms, draw(st.sampled_from(["<", "<=", ">", ">="])), float(draw(st.integers(-2, 2)))
    )
    start = draw(st.integers(0, 4))
    interval = draw(st.one_of(st.none(), st.integers(start, 8).map(lambda end: Interval(start, end))))
    kind = draw(st.sampled_from(["G", "F", "pred", "notF"]))
    if kind == "pred":
        return predicate
    if kind == "notF":
        return Not(Eventually(predicate, interval))
    return (Always if kind == "G" else Eventually)(predicate, interval)


@st.composite
def redundant_formulas(draw) -> Formula:
    def clauses(n_min: int) -> tuple[Formula, ...]:
        return tuple(draw(st.lists(comparable_clauses(), min_size=n_min, max_size=5)))

    shape = draw(st.sampled_from(["and", "or", "dnf", "cnf", "random"]))
    if shape == "random":
        return draw(formulas(signals=SIGNALS, max_depth=3, max_horizon=8))
    if shape in ("and", "or"):
        return (And if shape == "and" else Or)(clauses(2))
    inner, outer = (And, Or) if shape == "dnf" else (Or, And)
    groups = tuple(inner(clauses(2)) for _ in range(draw(st.integers(2, 3))))
    return outer(groups)


@settings(max_examples=400, deadline=None)
@given(formula=redundant_formulas(), seed=st.integers(0, 2**32 - 1))
def test_drop_implied_preserves_verdict_and_robustness(formula: Formula, seed: int) -> None:
    rng = np.random.default_rng(seed)
    # Small integers make robustness exactly 0 common, where strictness decides the verdict.
    signals = rng.integers(-3, 4, size=(64, 10, len(SIGNALS))).astype(np.float64)
    simplified = drop_implied(formula)
    try:
        expected_r = robustness(formula, signals, SIGNALS)
        expected_v = satisfied(formula, signals, SIGNALS)
    except EvaluationError:
        return  # the original is undefined on these traces; nothing to preserve
    np.testing.assert_array_equal(satisfied(simplified, signals, SIGNALS), expected_v)
    np.testing.assert_array_equal(np.sign(robustness(simplified, signals, SIGNALS)), np.sign(expected_r))
    np.testing.assert_array_equal(robustness(simplified, signals, SIGNALS), expected_r)
