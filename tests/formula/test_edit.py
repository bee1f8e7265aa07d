"""Edits: add, replace, remove, simplify, negation normal form (robustness-preserving)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stlgan.errors import EditError
from stlgan.formula import parse, to_string
from stlgan.formula.ast import FALSE, TRUE, And, Implies, Not, Or, Predicate, Until
from stlgan.formula.edit import (
    add_conjunct,
    closest_subformulas,
    conjoin,
    disjoin,
    negation_normal_form,
    remove,
    replace,
    simplify,
    top_level_conjuncts,
)
from tests.strategies import SIGNALS, formulas

P = parse


def test_add_conjunct_conjoins_at_the_top_and_flattens():
    assert add_conjunct(P("x > 1"), P("y < 2")) == P("x > 1 & y < 2")
    assert add_conjunct(P("x > 1 & y < 2"), P("G[0,57] (v_eg <= 4)")) == P(
        "x > 1 & y < 2 & G[0,57] (v_eg <= 4)"
    )
    assert add_conjunct(P("x > 1 | y < 2"), P("z > 0")) == And((P("x > 1 | y < 2"), P("z > 0")))
    assert add_conjunct(P("x > 1"), P("y < 2 & z > 0")) == P("x > 1 & y < 2 & z > 0")


def test_replace_every_occurrence_of_a_predicate():
    formula = P("G[0,57] (v_eg <= 10) & F[0,5] (v_eg <= 10 | x > 1)")
    edited = replace(formula, P("v_eg <= 10"), P("v_eg <= 4"))
    assert edited == P("G[0,57] (v_eg <= 4) & F[0,5] (v_eg <= 4 | x > 1)")
    assert formula == P("G[0,57] (v_eg <= 10) & F[0,5] (v_eg <= 10 | x > 1)")  # pure


def test_replace_a_subtree_and_a_replacement_containing_the_original():
    formula = P("G[0,5] (x > 1) | y < 2")
    assert replace(formula, P("G[0,5] (x > 1)"), P("F[0,3] (x > 2)")) == P("F[0,3] (x > 2) | y < 2")
    grown = replace(formula, P("x > 1"), P("x > 1 & z > 0"))
    assert grown == P("G[0,5] (x > 1 & z > 0) | y < 2")


def test_replace_absent_names_the_closest():
    formula = P("G[0,57] ((v_eg <= 10) & (v_eg > -1)) & F[0,9] (d_o < 3)")
    with pytest.raises(EditError) as info:
        replace(formula, P("v_eg <= 11"), P("v_eg <= 4"))
    message = str(info.value)
    assert message.startswith(
        "cannot replace 'v_eg <= 11': it is not in the formula; closest subformulas present: "
    )
    assert message.split("present: ")[1].startswith("'v_eg <= 10', 'v_eg > -1'")


def test_closest_prefers_shared_signals_then_operator_then_text():
    formula = P("(a > 1) & (b > 1.5) & G[0,3] (b > 2)")
    assert closest_subformulas(formula, P("b > 1"), limit=3) == [
        P("b > 2"),
        P("b > 1.5"),
        P("G[0,3] (b > 2)"),
    ]


def test_remove_a_conjunct_or_disjunct_anywhere():
    assert remove(P("x > 1 & y < 2 & z > 0"), P("y < 2")) == P("x > 1 & z > 0")
    assert remove(P("x > 1 & y < 2"), P("y < 2")) == P("x > 1")
    assert remove(P("G[0,5] (x > 1 | y < 2) & z > 0"), P("y < 2")) == P("G[0,5] (x > 1) & z > 0")
    assert remove(P("(x > 1 & y < 2) | (z > 0 & y < 2)"), P("y < 2")) == P("x > 1 | z > 0")


@pytest.mark.parametrize(
    ("formula", "sub", "words"),
    [
        ("x > 1 & y < 2", "x > 1 & y < 2", "cannot remove the whole formula"),
        ("x > 1 & y < 2", "z > 0", "not in the formula; closest subformulas present"),
        ("G[0,5] (x > 1) & y < 2", "x > 1", "not a conjunct or disjunct"),
        ("G (x > 1 & x > 1) & y < 2", "x > 1", "with no operand"),
    ],
)
def test_remove_errors(formula, sub, words):
    with pytest.raises(EditError, match=words.replace("(", r"\(")):
        remove(P(formula), P(sub))


@pytest.mark.parametrize(
    ("before", "after"),
    [
        ("(x > 1 & y < 2) & (z > 0 & x > 1)", "x > 1 & y < 2 & z > 0"),
        ("(x > 1 | y < 2) | x > 1", "x > 1 | y < 2"),
        ("x > 1 & true", "x > 1"),
        ("x > 1 & false", "false"),
        ("x > 1 | true", "true"),
        ("x > 1 | false", "x > 1"),
        ("!!(x > 1)", "x > 1"),
        ("!true", "false"),
        ("!!!false", "true"),
        ("false -> x > 1", "true"),
        ("x > 1 -> true", "true"),
        ("true -> x > 1", "x > 1"),
        ("x > 1 -> false", "!(x > 1)"),
        ("G[0,5] (true & true)", "true"),
        ("F (x > 1 | true) & y < 2", "y < 2"),
        ("x > 1 U[0,3] (y < 2 & false)", "false"),
        ("true U[2,5] (x > 1)", "F[2,5] (x > 1)"),
        ("x > 1 U[0,5] true", "true"),
        ("x > 1 U[3,5] true", "G[0,2] (x > 1)"),
        ("false U (x > 1)", "x > 1"),
        ("false U[1,4] (x > 1)", "false"),
        ("G[0,5] ((x > 1 & y < 2) & x > 1) | (z > 0 | z > 0)", "G[0,5] (x > 1 & y < 2) | z > 0"),
    ],
)
def test_simplify(before, after):
    assert simplify(P(before)) == P(after)


SETTINGS = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@SETTINGS
@given(formulas(max_depth=4))
def test_simplify_is_idempotent_and_leaves_no_constants_inside(formula):
    once = simplify(formula)
    assert simplify(once) == once
    if once not in (TRUE, FALSE):
        assert TRUE not in once.walk() and FALSE not in once.walk()
    for node in once.walk():
        if isinstance(node, And | Or):
            assert not any(isinstance(child, type(node)) for child in node.operands)
            assert len(set(node.operands)) == len(node.operands)


@pytest.mark.parametrize(
    ("before", "after"),
    [
        ("!(x <= 4)", "x > 4"),
        ("!(x < 4)", "x >= 4"),
        ("!(x > 4)", "x <= 4"),
        ("!(2*x - y >= 4)", "2*x - y < 4"),
        ("!true", "false"),
        ("!G[0,5] (x > 1 & !(y < 2))", "F[0,5] (x <= 1 | y < 2)"),
        ("!F (x > 1 | y < 2)", "G (x <= 1 & y >= 2)"),
        ("x > 1 -> y < 2", "x <= 1 | y < 2"),
        ("!(x > 1 -> y < 2)", "x > 1 & y >= 2"),
        ("!((x > 1) U[0,3] !(y < 2))", "!((x > 1) U[0,3] (y >= 2))"),
    ],
)
def test_negation_normal_form(before, after):
    assert negation_normal_form(P(before)) == P(after)


def _nnf_shape_ok(formula) -> bool:
    for node in formula.walk():
        if isinstance(node, Implies):
            return False
        if isinstance(node, Not) and not isinstance(node.child, Until):
            return False
    return True


@SETTINGS
@given(formulas(max_depth=4), st.integers(0, 2**32 - 1))
def test_negation_normal_form_keeps_robustness_exactly(formula, seed):
    nnf = negation_normal_form(formula)
    assert _nnf_shape_ok(nnf)
    _assert_same_semantics(formula, nnf, seed)


@SETTINGS
@given(formulas(max_depth=4), st.integers(0, 2**32 - 1))
def test_simplify_keeps_robustness_where_defined(formula, seed):
    _assert_same_semantics(formula, simplify(formula), seed, exact_errors=False)


def _assert_same_semantics(original, rewritten, seed: int, *, exact_errors: bool = True) -> None:
    """Same robustness (bit for bit) and verdicts on random traces, at t=0 and, where defined, at every t.

    With ``exact_errors`` a window that starts past the end must fail (or be NaN in a trace) in
    both; otherwise (rewrites that may drop a window) only values the original defines are compared.
    """
    from stlgan.errors import EvaluationError
    from stlgan.formula.semantics import robustness, satisfied

    rng = np.random.default_rng(seed)
    signals = rng.normal(0.0, 2.0, size=(5, 13, len(SIGNALS)))
    signals[0] = np.round(signals[0])  # integer values hit comparisons at exactly 0
    for trace in (True, False):
        try:
            expected = robustness(original, signals, SIGNALS, trace=trace)
        except EvaluationError:
            if exact_errors:
                with pytest.raises(EvaluationError):
                    robustness(rewritten, signals, SIGNALS, trace=trace)
            continue
        actual = robustness(rewritten, signals, SIGNALS, trace=trace)
        if not exact_errors:  # steps where the original's window starts past the end are NaN
            defined = ~np.isnan(expected)
            expected, actual = expected[defined], actual[defined]
        np.testing.assert_array_equal(actual, expected)
        verdict = satisfied(original, signals, SIGNALS)
        np.testing.assert_array_equal(satisfied(rewritten, signals, SIGNALS), verdict)
        return


@SETTINGS
@given(formulas(max_depth=3), formulas(max_depth=2))
def test_edits_are_pure_and_print_back(formula, other):
    before = to_string(formula)
    for edited in (add_conjunct(formula, other), simplify(formula), negation_normal_form(formula)):
        assert parse(to_string(edited)) == edited
    assert to_string(formula) == before
    sub = next(iter(formula.walk()))
    assert replace(formula, sub, other) == other


def test_predicate_flip_keeps_terms():
    flipped = negation_normal_form(Not(Predicate(((2.0, "x"), (-1.0, "y")), "<", 3.0)))
    assert flipped == Predicate(((2.0, "x"), (-1.0, "y")), ">=", 3.0)
    assert negation_normal_form(Or((TRUE, Not(FALSE)))) == Or((TRUE, TRUE))


def test_conjoin_and_disjoin_flatten_and_absorb():
    a, b = Predicate(((1.0, "x"),), ">", 0.0), Predicate(((1.0, "y"),), "<", 1.0)
    assert conjoin([a, And((a, b)), TRUE]) == And((a, b))
    assert conjoin([a, FALSE]) == FALSE and conjoin([]) == TRUE
    assert disjoin([a, Or((b, a)), FALSE]) == Or((a, b))
    assert disjoin([a, TRUE]) == TRUE and disjoin([]) == FALSE


def test_top_level_conjuncts_flattens_nested_conjunctions_only_at_the_top():
    a, b, c = parse("x > 0"), parse("y < 1"), parse("F[0,2] ((x > 1) & (y > 2))")
    assert top_level_conjuncts(And((a, And((b, c))))) == (a, b, c)
    assert top_level_conjuncts(parse("(x > 0) & ((y < 1) & (z > 3))")) == (a, b, parse("z > 3"))
    assert top_level_conjuncts(c) == (c,)  # an & under a temporal operator is one conjunct
    assert top_level_conjuncts(Or((a, b))) == (Or((a, b)),)
