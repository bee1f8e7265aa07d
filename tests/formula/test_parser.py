"""The parser: every form of the language, precedence, predicate normalisation and worded errors."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stlgan.errors import StlganError, StlSyntaxError
from stlgan.formula import parse, parse_file, to_string
from stlgan.formula.ast import (
    FALSE,
    MAX_DEPTH,
    TRUE,
    Always,
    And,
    Eventually,
    FormulaDepthError,
    Implies,
    Interval,
    Not,
    Or,
    Predicate,
    Until,
)
from tests.strategies import formulas


def pred(name: str, op: str, bound: float, coef: float = 1.0) -> Predicate:
    return Predicate(((coef, name),), op, bound)  # type: ignore[arg-type]


X = pred("x", ">", 1)
Y = pred("y", "<", 2)
Z = pred("z", ">=", 0)


# -- the language ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("true", TRUE),
        ("false", FALSE),
        ("v_eg <= 4", pred("v_eg", "<=", 4)),
        ("2*p_x - 0.5*p_y > 1", Predicate(((2.0, "p_x"), (-0.5, "p_y")), ">", 1.0)),
        ("-d_o >= -0.5", pred("d_o", ">=", -0.5, coef=-1.0)),
        ("1e-3*x < 2", pred("x", "<", 2, coef=0.001)),
        ("2 * x + y - z > .5", Predicate(((2.0, "x"), (1.0, "y"), (-1.0, "z")), ">", 0.5)),
        ("x + -0.5*y > 1", Predicate(((1.0, "x"), (-0.5, "y")), ">", 1.0)),
        ("x > 1E+3", pred("x", ">", 1000.0)),
        ("x ≤ 4", pred("x", "<=", 4)),
        ("x ≥ 4", pred("x", ">=", 4)),
    ],
)
def test_atoms_and_predicates(text, expected):
    assert parse(text) == expected


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        # constants on the left move right, signals on the right move left
        ("x - 2 > 0", pred("x", ">", 2)),
        ("x > y", Predicate(((1.0, "x"), (-1.0, "y")), ">", 0.0)),
        ("x + 1 <= 2*y - 3", Predicate(((1.0, "x"), (-2.0, "y")), "<=", -4.0)),
        # a left side without signals: the sides swap and the comparison mirrors
        ("1 < x", pred("x", ">", 1)),
        ("-2 >= 3*y", pred("y", "<=", -2, coef=3.0)),
        # the same signal twice: coefficients add up
        ("x + x > 1", pred("x", ">", 1, coef=2.0)),
        ("x + y - 0.5*x < 1", Predicate(((0.5, "x"), (1.0, "y")), "<", 1.0)),
        # no signal at all: decided at parse time
        ("0 < 1", TRUE),
        ("2 >= 3", FALSE),
    ],
)
def test_predicate_normalisation(text, expected):
    assert parse(text) == expected


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("!(x > 1)", Not(X)),
        ("!x > 1", Not(X)),
        ("x > 1 & y < 2", And((X, Y))),
        ("x > 1 | y < 2", Or((X, Y))),
        ("x > 1 -> y < 2", Implies(X, Y)),
        ("G[0,24] (x > 1)", Always(X, Interval(0, 24))),
        ("G[0:24] x > 1", Always(X, Interval(0, 24))),
        ("F[3,8] (x > 1)", Eventually(X, Interval(3, 8))),
        ("G (x > 1)", Always(X)),
        ("F x > 1", Eventually(X)),
        ("(x > 1) U[0,5] (y < 2)", Until(X, Y, Interval(0, 5))),
        ("x > 1 U y < 2", Until(X, Y)),
        ("G[0,5] F[1,2] x > 1", Always(Eventually(X, Interval(1, 2)), Interval(0, 5))),
        ("!!x > 1", Not(Not(X))),
        ("G true", Always(TRUE)),
    ],
)
def test_operators(text, expected):
    assert parse(text) == expected


def test_word_and_unicode_forms_mean_the_same():
    ascii_form = parse("G[0,24] (x > 1) & F[0,8] !(y < 2) | (x > 1) U[1,3] (z >= 0) -> !(x > 1)")
    words = parse(
        "always[0:24] (x > 1) and eventually[0:8] not (y < 2)"
        " or (x > 1) until[1:3] (z >= 0) implies not (x > 1)"
    )
    symbols = parse("□[0,24] (x > 1) ∧ ◇[0,8] ¬(y < 2) ∨ (x > 1) U[1,3] (z ≥ 0) → ¬(x > 1)")
    assert ascii_form == words == symbols


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        # ! and G/F bind tighter than U, U tighter than &, & tighter than |, | tighter than ->
        ("!x > 1 & y < 2", And((Not(X), Y))),
        ("G x > 1 & y < 2", And((Always(X), Y))),
        ("x > 1 U y < 2 & z >= 0", And((Until(X, Y), Z))),
        ("G x > 1 U y < 2", Until(Always(X), Y)),
        ("x > 1 & y < 2 | z >= 0", Or((And((X, Y)), Z))),
        ("x > 1 | y < 2 & z >= 0", Or((X, And((Y, Z))))),
        ("x > 1 | y < 2 -> z >= 0", Implies(Or((X, Y)), Z)),
        # -> and U are right-associative
        ("x > 1 -> y < 2 -> z >= 0", Implies(X, Implies(Y, Z))),
        ("x > 1 U y < 2 U z >= 0", Until(X, Until(Y, Z))),
        ("(x > 1 -> y < 2) -> z >= 0", Implies(Implies(X, Y), Z)),
    ],
)
def test_precedence(text, expected):
    assert parse(text) == expected


def test_chains_are_nary_and_parentheses_keep_nesting():
    assert parse("x > 1 & y < 2 & z >= 0") == And((X, Y, Z))
    assert parse("(x > 1 & y < 2) & z >= 0") == And((And((X, Y)), Z))
    assert parse("x > 1 & (y < 2 & z >= 0)") == And((X, And((Y, Z))))
    assert parse("x > 1 | y < 2 | z >= 0") == Or((X, Y, Z))
    assert parse("(x > 1 | y < 2) | z >= 0") == Or((Or((X, Y)), Z))
    assert parse("((x > 1))") == X


def test_comments_and_several_lines():
    text = """# the speed rule
    G[0,57] (          # every step
        (v_eg <= 10)   # not too fast
      & (v_eg > -1)
    )
    """
    assert parse(text) == Always(And((pred("v_eg", "<=", 10), pred("v_eg", ">", -1))), Interval(0, 57))


def test_keywords_are_not_signal_names_but_may_start_one():
    assert parse("Gx > 1 & andy < 2 & F_1 > 0 & until_ > 0").signals() == {"Gx", "andy", "F_1", "until_"}
    with pytest.raises(StlSyntaxError):
        parse("G > 1")


def test_example_files_parse(tmp_path):
    from pathlib import Path

    root = Path(__file__).resolve().parents[2] / "examples" / "formulas"
    formulas = {path.name: parse_file(path) for path in root.glob("*.stl")}
    assert {"driving.stl", "navigation.stl", "speed_limit.stl"} <= set(formulas)
    assert formulas["navigation.stl"].signals() == {"p_y", "d_g1", "d_g2", "d_o"}
    assert isinstance(formulas["driving.stl"], Or)


def test_parse_file_errors(tmp_path):
    with pytest.raises(StlganError, match="not found"):
        parse_file(tmp_path / "missing.stl")
    with pytest.raises(StlganError, match="folder"):
        parse_file(tmp_path)
    binary = tmp_path / "binary.stl"
    binary.write_bytes(b"\xff\xfe\x00x > 1")
    with pytest.raises(StlganError, match="not UTF-8"):
        parse_file(binary)
    broken = tmp_path / "broken.stl"
    broken.write_text("# header\nG[0,5 (x > 1)\n")
    with pytest.raises(StlSyntaxError, match="broken.stl") as info:
        parse_file(broken)
    assert (info.value.line, info.value.column) == (2, 7)


def test_parse_file_ignores_a_byte_order_mark(tmp_path):
    path = tmp_path / "bom.stl"
    path.write_bytes("\ufeffG (x > 1)\n".encode())
    assert parse_file(path) == Always(X)


def test_parse_file_reads_stdin(monkeypatch):
    import io

    monkeypatch.setattr("sys.stdin", io.StringIO("G (x > 1)\n"))
    assert parse_file("-") == Always(X)


# -- errors ------------------------------------------------------------------------------------

MALFORMED = [
    # (text, line, column, words the message must contain)
    ("", 1, 1, "empty input; expected a formula"),
    ("   # only a comment\n", 1, 1, "empty input"),
    ("G[0,5 (x > 1)", 1, 7, "expected ']' to close the interval"),
    ("G[0 5] (x > 1)", 1, 5, "expected ',' or ':' between the interval bounds"),
    ("G[5,2] (x > 1)", 1, 2, "empty interval [5,2]"),
    ("G[1.5,3] (x > 1)", 1, 3, "interval bound 1.5 is not a whole number"),
    ("F[-1,3] (x > 1)", 1, 3, "interval bound -1 is negative"),
    ("G[a,b] (x > 1)", 1, 3, "interval bound 'a' is not a number of steps"),
    ("G[0,] (x > 1)", 1, 5, "expected a whole number of steps"),
    ("x > 1 &", 1, 8, "expected a formula"),
    ("x > 1 & & y < 2", 1, 9, "found '&' after '&'; expected a formula"),
    ("x > 1)", 1, 6, "unbalanced ')'"),
    ("(x > 1", 1, 7, "expected ')' to close the '(' opened at line 1, column 1"),
    ("x $ 1", 1, 3, "unknown character '$'"),
    ("x = 1", 1, 3, "'=' is not a comparison"),
    ("2x > 1", 1, 2, "expected '*' between the coefficient and the signal"),
    ("x", 1, 2, "expected a comparison (<, <=, >, >=)"),
    ("x >", 1, 4, "expected a signal or a number"),
    ("x * 2 > 1", 1, 3, "write the coefficient before the signal"),
    ("& x > 1", 1, 1, "found '&' at the start; expected a formula"),
    ("true false", 1, 6, "after a complete formula; expected an operator"),
    ("(x > 1 y < 2)", 1, 8, "expected '*' (as in 2*x) or an operator"),
    ("[0,2] (x > 1)", 1, 1, "found '[' at the start; expected a formula"),
    ("x > 1 U[0,2]", 1, 13, "found the end of the formula after ']'; expected a formula"),
    ("x > 1e400", 1, 5, "the number 1e400 is too large"),
    ("1e308*x + 1e308*x > 1", 1, 19, "add up to more than a float can hold"),
    ("x > 1\n  & (y < 2\n  | z)", 3, 6, "expected a comparison"),
    ("G[0,5]] (x > 1)", 1, 7, "found ']'"),
    ("x > 1 ; y < 2", 1, 7, "unknown character ';'"),
]


@pytest.mark.parametrize(("text", "line", "column", "words"), MALFORMED)
def test_malformed_formulas(text, line, column, words):
    with pytest.raises(StlSyntaxError) as info:
        parse(text)
    error = info.value
    assert (error.line, error.column) == (line, column)
    assert words in str(error)
    assert str(error).startswith(f"line {line}, column {column}: ")
    # the excerpt shows the offending line with a caret under the column
    source_line, caret_line = error.excerpt.split("\n")
    lines = text.splitlines() or [""]
    assert source_line == "  " + lines[line - 1]
    assert caret_line == "  " + " " * (column - 1) + "^"


def test_error_names_the_source():
    with pytest.raises(StlSyntaxError, match=r"^line 1, column 3: rules.stl: unknown character"):
        parse("x @ 1", source="rules.stl")


def test_error_carries_what_was_expected():
    with pytest.raises(StlSyntaxError) as info:
        parse("G[0,5 x > 1")
    assert info.value.expected == "']' to close the interval"


def test_nesting_beyond_the_limit_is_one_syntax_error_pointing_where_it_starts():
    with pytest.raises(StlSyntaxError, match="operators nested more than 100 deep") as info:
        parse("!" * 5000 + "(x > 1)")
    assert (info.value.line, info.value.column) == (1, 5000 - MAX_DEPTH)  # the 101st '!' from the inside
    assert len(info.value.excerpt) < 250  # cut around the caret, not the whole 5000-character line
    deep = parse("!" * MAX_DEPTH + "(x > 1)")
    assert sum(isinstance(node, Not) for node in deep.walk()) == MAX_DEPTH
    assert deep.depth == MAX_DEPTH


@pytest.mark.parametrize(
    "text",
    [
        "G[0,1] " * 350 + "(x > 1)",  # the hostile cases of issue 18: prefixes, parentheses, arrows
        "(" * 250 + "x > 1" + "".join(f" & (y{i} < 2))" for i in range(250)),
        " -> ".join(f"(x{i} > 1)" for i in range(500)),
        " U ".join(f"(x{i} > 1)" for i in range(300)),
    ],
)
def test_deep_formulas_of_every_shape_are_refused_without_recursion(text):
    with pytest.raises(StlSyntaxError, match="nested more than 100 deep"):
        parse(text)


def test_deep_but_allowed_formulas_parse_and_round_trip():
    text = " -> ".join(f"(x{i} > 1)" for i in range(MAX_DEPTH + 1))  # 100 arrows: depth 100
    formula = parse(text)
    assert formula.depth == MAX_DEPTH
    assert parse(to_string(formula)) == formula


def test_wide_formulas_have_depth_one():
    formula = parse(" & ".join(f"(x{i % 7} > {i})" for i in range(5000)))
    assert isinstance(formula, And) and len(formula.operands) == 5000 and formula.depth == 1


def test_an_ast_built_in_code_is_bounded_too():
    node = X
    for _ in range(MAX_DEPTH):
        node = Not(node)
    with pytest.raises(FormulaDepthError, match="nested 101 operators deep"):
        Always(node)


# -- fuzzing: any text either parses or raises StlSyntaxError ---------------------------------

_TOKENS = [
    "x",
    "y_1",
    "G",
    "F",
    "U",
    "[",
    "]",
    ",",
    ":",
    "(",
    ")",
    "!",
    "&",
    "|",
    "->",
    "<",
    "<=",
    ">",
    ">=",
    "*",
    "+",
    "-",
    "0",
    "1",
    "2.5",
    "e",
    "#",
    "\n",
    "true",
    "false",
    "and",
    "□",
    "∧",
    "≤",
    "$",
    "=",
]
_FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _parse_or_syntax_error(text: str) -> None:
    try:
        parsed = parse(text)
    except StlSyntaxError as error:
        lines = text.splitlines() or [""]
        assert 1 <= error.line <= len(lines) and error.column >= 1
        assert error.excerpt.count("^") == 1
    else:
        assert parse(to_string(parsed)) == parsed


@_FUZZ
@given(st.lists(st.sampled_from([*_TOKENS, " "]), max_size=30).map("".join))
def test_fuzzed_token_soup_never_raises_anything_else(text):
    _parse_or_syntax_error(text)


@_FUZZ
@given(formulas(max_depth=3), st.data())
def test_mutated_prints_never_raise_anything_else(formula, data):
    text = to_string(formula)
    position = data.draw(st.integers(0, len(text)))
    insert = data.draw(st.sampled_from(["", "(", ")", "[", "]", "&", "G", "1", ",", "!", "x"]))
    cut = data.draw(st.integers(0, 2))
    _parse_or_syntax_error(text[:position] + insert + text[position + cut :])


@pytest.mark.parametrize("text", ["0 < true", "x < false", "1 > 2*G", "x + and < 1"])
def test_a_keyword_is_never_read_as_a_signal(text):
    with pytest.raises(StlSyntaxError, match="keyword"):
        parse(text)
