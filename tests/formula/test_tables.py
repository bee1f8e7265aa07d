"""The committed LALR tables (stlgan.formula._stl_tables) are current and parse as the grammar does."""

from __future__ import annotations

from pathlib import Path

import lark
import pytest
from hypothesis import given, settings

from stlgan.formula import _stl_tables, tables
from stlgan.formula.printer import to_string
from tests.strategies import formulas

ROOT = Path(__file__).resolve().parents[2]


def test_the_committed_tables_were_made_from_this_grammar_and_lark():
    assert (ROOT / "grammar" / "stl.lark").read_text(encoding="utf-8") == _stl_tables.GRAMMAR, (
        "grammar/stl.lark changed: regenerate the tables with `python -m stlgan.formula.tables`"
    )
    assert lark.__version__ == _stl_tables.LARK_VERSION, (
        f"the tables were made with lark {_stl_tables.LARK_VERSION}; regenerate them with "
        "`python -m stlgan.formula.tables` (stlgan builds the tables itself meanwhile)"
    )
    assert tables.tables_are_current()


def test_the_encoding_round_trips_lark_tables_exactly():
    from lark.grammar import Rule
    from lark.lexer import TerminalDef

    serialised = tables.build_from_grammar().memo_serialize([TerminalDef, Rule])
    assert tables.decode(tables.encode(serialised)) == serialised
    assert tables.decode(tables.encode(((1, "a"), {2: [3, (4,)]}, {"k": None}))) == (
        (1, "a"),
        {2: [3, (4,)]},
        {"k": None},
    )
    with pytest.raises(TypeError):
        tables.encode({1.5j})


_BUILT = tables.build_from_grammar()
_LOADED = tables.load_parser()
_SAMPLES = [
    *(path.read_text(encoding="utf-8") for path in sorted((ROOT / "examples" / "formulas").glob("*.stl"))),
    "□[0,3] (x ≥ 1) ∧ ◇ (y<2) ∨ ¬(a>0 → b>=2) U[2,3] true",
    "always[0, 3] (x - 2*y > 1) and eventually (not false)",
]
_BAD = [
    "G[0,5 (x > 1)",
    "x >",
    "(x > 1",
    "x > 1 &",
    "G[3,1] (x > 0)",
    "@",
    "F[0,2] G[0,1000000] (p_x > -100))",
]


@pytest.mark.parametrize("text", _SAMPLES)
def test_the_loaded_tables_parse_as_the_grammar_does(text):
    assert _LOADED.parse(text) == _BUILT.parse(text)


@pytest.mark.parametrize("text", _BAD)
def test_the_loaded_tables_fail_where_the_grammar_does(text):
    def failure(parser):
        try:
            parser.parse(text)
        except lark.exceptions.UnexpectedInput as exc:
            expected = getattr(exc, "expected", None) or getattr(exc, "allowed", None)
            return type(exc).__name__, exc.line, exc.column, sorted(expected or ())
        return None

    assert failure(_LOADED) == failure(_BUILT)


@settings(max_examples=200, derandomize=True, deadline=None)
@given(formula=formulas(max_depth=4, max_horizon=20))
def test_printed_formulas_parse_alike(formula):
    for style in ("ascii", "unicode"):
        text = to_string(formula, style)
        assert _LOADED.parse(text) == _BUILT.parse(text)
