"""The printer: golden files for every style, round trips (hypothesis), rtamt acceptance, layout."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings

from stlgan.errors import StlganError
from stlgan.formula import STYLES, parse, to_string
from stlgan.formula.ast import FALSE, TRUE, Always, And, Interval, Not, Or, Predicate, Until
from stlgan.formula.printer import format_number
from tests.strategies import formulas

GOLDEN = Path(__file__).parent / "golden"
EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "formulas"

#: name → formula text; the examples are read from examples/formulas/.
GOLDEN_FORMULAS = {
    "driving": (EXAMPLES / "driving.stl").read_text(),
    "navigation": (EXAMPLES / "navigation.stl").read_text(),
    "speed_limit": (EXAMPLES / "speed_limit.stl").read_text(),
    "operators": "G[0,10] F[2,4] !(theta_1 <= 0.41) | (p_x > 1) U[0,5] (d_g1 < 0.5) -> G (omega >= -1e-06)",
    "linear": "2*p_x - 0.5*p_y + v >= -1e+20 & -d_o < 3 & 0.001*speed_max > 0.25",
    "nesting": "((a > 1) & (b > 1)) & (c > 1 | (d > 1 | e > 1)) & ((a > 1) U (b > 1)) U[3,3] (c > 1)",
}


def golden_path(name: str, style: str) -> Path:
    return GOLDEN / f"{name}.{style}.txt"


@pytest.mark.parametrize("style", STYLES)
@pytest.mark.parametrize("name", sorted(GOLDEN_FORMULAS))
def test_golden(name, style):
    """Set STLGAN_UPDATE_GOLDEN=1 to rewrite the files after an intended change (review the diff)."""
    text = to_string(parse(GOLDEN_FORMULAS[name]), style) + "\n"
    path = golden_path(name, style)
    if os.environ.get("STLGAN_UPDATE_GOLDEN") == "1":
        path.parent.mkdir(exist_ok=True)
        path.write_text(text, encoding="utf-8")
    assert path.read_text(encoding="utf-8") == text


def test_golden_samples_read_as_intended():
    driving = golden_path("driving", "ascii").read_text().strip()
    assert driving.startswith("(G[45,47] (v_ot > 2.35) & G[20,57] (v_eg > 1.31)")
    assert ") | (F[42,55] (v_ot < 2.94)" in driving
    latex = golden_path("navigation", "latex").read_text()
    assert r"\square_{[0,24]} (p_{y} < 4) \land" in latex and r"\lozenge_{[0,8]} (d_{g1} < 0.5)" in latex
    english = golden_path("navigation", "english").read_text()
    assert english.startswith(
        "always between steps 0 and 24, p_y is below 4, and always between steps 0 and 24"
    )


# -- round trips -------------------------------------------------------------------------------

ROUND_TRIP = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@ROUND_TRIP
@given(formulas(max_depth=4))
def test_ascii_round_trip(formula):
    text = to_string(formula)
    assert parse(text) == formula
    assert to_string(parse(text)) == text


@ROUND_TRIP
@given(formulas(max_depth=4))
def test_unicode_round_trip(formula):
    text = to_string(formula, "unicode")
    assert parse(text) == formula
    assert to_string(parse(text), "unicode") == text


@ROUND_TRIP
@given(formulas(max_depth=4, constants=False))
def test_rtamt_round_trip(formula):
    text = to_string(formula, "rtamt")
    assert parse(text) == formula


@ROUND_TRIP
@given(formulas(max_depth=4))
def test_wrapped_layout_round_trip(formula):
    text = to_string(formula, width=30)
    assert parse(text) == formula
    assert to_string(parse(text), width=30) == text


def _rtamt_parses(text: str, names: list[str]) -> None:
    import rtamt

    spec = rtamt.StlDiscreteTimeSpecification()
    for name in names:
        spec.declare_var(name, "float")
    spec.spec = text
    spec.parse()


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(formulas(max_depth=3, constants=False))
def test_rtamt_accepts_the_rtamt_style(formula):
    _rtamt_parses(to_string(formula, "rtamt"), ["x", "y", "z"])


@pytest.mark.parametrize("name", ["driving", "navigation", "speed_limit", "operators", "linear"])
def test_rtamt_accepts_the_golden_formulas(name):
    formula = parse(GOLDEN_FORMULAS[name])
    _rtamt_parses(to_string(formula, "rtamt"), sorted(formula.signals()))


def test_rtamt_reads_the_same_tree_as_stlgan():
    """rtamt's own robustness of the rtamt print equals a hand computation (its grouping is ours)."""
    import rtamt

    formula = parse("x > 1 | y < 2 & !(x - 0.5*y >= 0)")  # grouping: x>1 | (y<2 & !(...))
    spec = rtamt.StlDiscreteTimeSpecification()
    spec.declare_var("x", "float")
    spec.declare_var("y", "float")
    spec.spec = to_string(formula, "rtamt")
    spec.parse()
    x, y = 0.5, 1.0
    result = spec.evaluate({"time": [0, 1], "x": [x, 0.0], "y": [y, 0.0]})
    expected = max(x - 1, min(2 - y, -(x - 0.5 * y)))
    assert result[0][1] == pytest.approx(expected)


def test_rtamt_style_refuses_constants():
    with pytest.raises(StlganError, match="rtamt has no Boolean constants"):
        to_string(And((Predicate(((1.0, "x"),), ">", 0.0), TRUE)), "rtamt")


# -- layout details ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("value", "text"),
    [(4.0, "4"), (0.41, "0.41"), (1e-06, "1e-06"), (-0.5, "-0.5"), (1e16, "1e+16"), (123456.0, "123456")],
)
def test_numbers_print_shortest(value, text):
    assert format_number(value) == text
    assert float(text) == value


def test_non_finite_numbers_are_refused():
    with pytest.raises(ValueError, match="non-finite"):
        to_string(Predicate(((1.0, "x"),), ">", float("inf")))


@pytest.mark.parametrize(
    ("text", "printed"),
    [
        ("x>1", "x > 1"),
        ("x>1&y<2", "(x > 1) & (y < 2)"),
        ("!x>1", "!(x > 1)"),
        ("!!true", "!!true"),
        ("G[0,5]!F x>1", "G[0,5] !F (x > 1)"),
        ("x>1 U[0,5] y<2", "(x > 1) U[0,5] (y < 2)"),
        ("(x>1 | y<2) & z>0", "((x > 1) | (y < 2)) & (z > 0)"),
        ("x>1 & y<2 | z>0", "((x > 1) & (y < 2)) | (z > 0)"),
        ("x>1 | y<2 -> z>0 -> x>1", "(x > 1) | (y < 2) -> (z > 0) -> (x > 1)"),
        ("G (x>1 U y<2)", "G ((x > 1) U (y < 2))"),
        ("x > 1 U y < 2 U z > 0", "(x > 1) U (y < 2) U (z > 0)"),
        ("1*x - 1*y > -0", "x - y > 0"),
        ("-1*x + 2*y < 1", "-x + 2*y < 1"),
    ],
)
def test_canonical_ascii_layout(text, printed):
    assert to_string(parse(text)) == printed


def test_unicode_and_latex_symbols():
    formula = Or((Always(Not(Predicate(((1.0, "v_eg"),), "<=", 4.0)), Interval(0, 57)), FALSE))
    assert to_string(formula, "unicode") == "□[0,57] ¬(v_eg ≤ 4) ∨ false"
    assert to_string(formula, "latex") == r"\square_{[0,57]} \neg (v_{eg} \leq 4) \lor \bot"
    until = Until(Predicate(((1.0, "theta"),), ">=", 1e-3), TRUE, Interval(2, 9))
    assert to_string(until, "latex") == r"(\theta \geq 0.001) \mathcal{U}_{[2,9]} \top"
    assert to_string(Predicate(((2.5, "speed"), (1.0, "d_g_1")), "<", 1e-7), "latex") == (
        r"2.5\,\mathit{speed} + d_{g_{1}} < 10^{-7}"
    )


def test_english_readings():
    formula = parse("G[0,24] (p_y < 4) & F (d_g1 <= 0.5) & !(x >= 1) -> (x > 0) U[2,2] (y < 1)")
    assert to_string(formula, "english") == (
        "if (always between steps 0 and 24, p_y is below 4, and at some step from now on, d_g1 is at "
        "most 0.5, and x is not at least 1), then (x is above 0, until y is below 1 at step 2)"
    )


def test_wrapping_puts_top_level_operands_on_lines():
    formula = parse(GOLDEN_FORMULAS["driving"])
    wrapped = to_string(formula, width=100)
    assert wrapped.split("\n") == [
        "(G[45,47] (v_ot > 2.35) & G[20,57] (v_eg > 1.31) & G[24,46] (v_eg < 5.55))",
        "  | (F[42,55] (v_ot < 2.94) & F[20,57] (v_eg < 0.01) & G[24,46] (v_eg < 5.55))",
    ]
    assert to_string(parse("x > 1"), width=1) == "x > 1"  # nothing to break


def test_unknown_style():
    with pytest.raises(ValueError, match="unknown style 'fancy'"):
        to_string(TRUE, "fancy")


def test_str_of_a_formula_is_the_ascii_print():
    assert str(parse("G[0,5] x>1")) == "G[0,5] (x > 1)"
