"""The formula parser, built from LALR tables generated once and committed with the code.

Building the LALR(1) tables of ``grammar/stl.lark`` takes lark 80–200 ms, once per process, which
was a third of the start-up of ``stlgan fmt``. The tables are therefore generated ahead of time
into the module :mod:`stlgan.formula._stl_tables` — one JSON string (dicts, lists, strings,
numbers; tuples and integer-keyed dicts marked so that they come back exactly), read by the
ordinary import system from the package itself, never from a cache file in a shared temporary
folder (a pickle there could be planted by another local user) — and loaded with lark's own
deserialiser in a few milliseconds. JSON rather than a Python literal: a 100 kB literal costs
~80 ms to compile wherever no bytecode is cached, about what it saves.

The module records the grammar text and the lark version it was made from. When either differs
from what is installed (the grammar was edited, or another lark is installed), the tables are not
used and the parser is built from the grammar as before: slower, never wrong.
``tests/formula/test_tables.py`` fails while the committed tables are out of date; regenerate
them with::

    python -m stlgan.formula.tables
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any

import lark
from lark import Lark
from lark.grammar import Rule
from lark.lexer import TerminalDef

#: The options the parser is built with (the tables depend on them).
OPTIONS = {"parser": "lalr", "propagate_positions": True, "maybe_placeholders": True}

TABLES_MODULE = Path(__file__).with_name("_stl_tables.py")


def grammar_text() -> str:
    """The grammar shipped as package data (``grammar/stl.lark``)."""
    return (resources.files("stlgan.grammar") / "stl.lark").read_text(encoding="utf-8")


def build_from_grammar(grammar: str | None = None) -> Lark:
    """The parser built by lark from the grammar text (computes the LALR tables)."""
    return Lark(grammar_text() if grammar is None else grammar, **OPTIONS)


def tables_are_current(grammar: str | None = None) -> bool:
    """Whether the committed tables were made from this grammar with the installed lark."""
    try:  # the generated tables module may be missing (and is large): loaded only when asked
        from stlgan.formula import _stl_tables as tables
    except ImportError:
        return False
    grammar = grammar_text() if grammar is None else grammar
    return lark.__version__ == tables.LARK_VERSION and grammar == tables.GRAMMAR


def load_parser(grammar: str | None = None) -> Lark:
    """The parser of ``grammar`` (default: the shipped one): from the committed tables when they
    were made from this grammar text with the installed lark, else built from the grammar."""
    grammar = grammar_text() if grammar is None else grammar
    if tables_are_current(grammar):
        from stlgan.formula import _stl_tables as tables  # generated; checked current just above

        data, memo = decode(tables.TABLES)
        parser: Lark = Lark._load_from_dict(data, memo)  # type: ignore[no-untyped-call]  # lark leaves it untyped
        return parser
    return build_from_grammar(grammar)


_TUPLE, _DICT = "\u0001tuple", "\u0001dict"  # markers no key of lark's tables starts with


def encode(value: Any) -> str:
    """JSON text of lark's serialised tables, keeping tuples and non-string dict keys."""

    def plain(item: Any) -> Any:
        if isinstance(item, tuple):
            return {_TUPLE: [plain(x) for x in item]}
        if isinstance(item, list):
            return [plain(x) for x in item]
        if isinstance(item, dict):
            if all(isinstance(key, str) and not key.startswith("\u0001") for key in item):
                return {key: plain(x) for key, x in item.items()}
            return {_DICT: [[plain(key), plain(x)] for key, x in item.items()]}
        if item is None or isinstance(item, bool | int | float | str):
            return item
        raise TypeError(f"cannot encode {type(item).__name__} in the parser tables")

    return json.dumps(plain(value), separators=(",", ":"), sort_keys=True, ensure_ascii=True)


def decode(text: str) -> Any:
    """The inverse of :func:`encode`."""

    def restore(obj: dict[str, Any]) -> Any:
        if len(obj) == 1:
            if _TUPLE in obj:
                return tuple(obj[_TUPLE])
            if _DICT in obj:
                return {key: value for key, value in obj[_DICT]}
        return obj

    return json.loads(text, object_hook=restore)


def tables_source(grammar: str | None = None) -> str:
    """The source of :mod:`stlgan.formula._stl_tables` for ``grammar`` and the installed lark."""
    grammar = grammar_text() if grammar is None else grammar
    data, memo = build_from_grammar(grammar).memo_serialize([TerminalDef, Rule])
    return "\n".join(
        [
            "# ruff: noqa",
            "# fmt: off",
            '"""LALR tables of grammar/stl.lark, generated by ``python -m stlgan.formula.tables``.',
            "",
            "Do not edit: regenerate after changing the grammar (see :mod:`stlgan.formula.tables`).",
            '"""',
            "",
            f"LARK_VERSION = {lark.__version__!r}",
            "",
            f"GRAMMAR = {grammar!r}",
            "",
            f"TABLES = {encode((data, memo))!r}",
            "",
        ]
    )


def main() -> None:
    """Regenerate :mod:`stlgan.formula._stl_tables` from the grammar, with the installed lark."""
    TABLES_MODULE.write_text(tables_source(), encoding="utf-8")
    print(f"wrote {TABLES_MODULE} (lark {lark.__version__})")


if __name__ == "__main__":
    main()
