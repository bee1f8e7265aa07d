"""The formula grammar ``stl.lark``: where it is found, its LALR parser, and its rule for names.

:func:`lark_parser` is the parser every formula is read with (made once per process, from the
committed tables of :mod:`stlgan.formula.tables` when they are current). :func:`signal_name_problem`
checks a signal name against the grammar's own ``NAME`` terminal and keywords, so the data loader
and the parser cannot disagree about which names a formula can use.
"""

from __future__ import annotations

import functools
import re
from importlib import resources
from pathlib import Path

from lark import Lark

from stlgan.errors import StlganError
from stlgan.formula.syntax_errors import shorten
from stlgan.formula.tables import load_parser

__all__ = ["grammar_text", "lark_parser", "signal_name_problem"]

_GRAMMAR_FILE = "stl.lark"


def grammar_text() -> str:
    """The text of the grammar ``stl.lark``, wherever this copy of stlgan keeps it.

    Looked for beside the imported ``stlgan`` package, so the grammar always matches the code:

    1. ``stlgan/grammar/stl.lark``: a wheel (non-editable install), where ``grammar/`` is
       installed as the data package ``stlgan.grammar`` (pyproject.toml);
    2. ``grammar/stl.lark`` beside the ``stlgan/`` folder: the source tree, an editable install,
       or a checkout that shadows an installed wheel (``python -m stlgan`` run from the
       repository root imports the source folder, which has no ``stlgan/grammar``);
    3. the ``stlgan.grammar`` package through importlib.resources (zipped installs).

    Raises:
        StlganError: none of them holds the grammar (a broken installation).
    """
    package_dir = Path(__file__).resolve().parent.parent
    for candidate in (
        package_dir / "grammar" / _GRAMMAR_FILE,
        package_dir.parent / "grammar" / _GRAMMAR_FILE,
    ):
        if candidate.is_file():
            return candidate.read_text(encoding="utf-8")
    try:
        return (resources.files("stlgan.grammar") / _GRAMMAR_FILE).read_text(encoding="utf-8")
    except (ModuleNotFoundError, OSError):
        raise StlganError(
            f"cannot find the formula grammar {_GRAMMAR_FILE}: not in {package_dir / 'grammar'}, "
            f"{package_dir.parent / 'grammar'} or the stlgan.grammar package; reinstall stlgan"
        ) from None


@functools.cache
def lark_parser() -> Lark:
    """The LALR parser of the grammar (:func:`grammar_text`), made once per process.

    Its tables come pre-built from :mod:`stlgan.formula.tables` (committed, a few milliseconds to
    load) when they match the grammar and the installed lark; otherwise lark builds them from the
    grammar.
    """
    return load_parser(grammar_text())


def signal_name_problem(name: object) -> str | None:
    """Why ``name`` cannot be a signal name in a formula, in words; None when it can.

    The rule is the grammar's own: ``name`` must match its ``NAME`` terminal and must not be one of
    its keywords (``and``, ``G``, ``true``, ... : the string terminals that ``NAME`` would match).
    Both are read from the loaded grammar, so this check and the parser cannot disagree.
    """
    pattern, keywords = _identifier_rule()
    if not isinstance(name, str):
        return f"{name!r} is not a string"
    if name in keywords:
        return f"'{name}' is a keyword of the formula language ({', '.join(sorted(keywords))})"
    if not pattern.fullmatch(name):
        shown = shorten(name) if name.isprintable() else ascii(shorten(name))[1:-1]
        return f"'{shown}' is not a name a formula can use (names match {pattern.pattern})"
    return None


@functools.cache
def _identifier_rule() -> tuple[re.Pattern[str], frozenset[str]]:
    """The grammar's ``NAME`` pattern and its keywords: the string terminals ``NAME`` would match."""
    terminals = {terminal.name: terminal.pattern for terminal in lark_parser().terminals}
    name = re.compile(terminals["NAME"].to_regexp())
    keywords = frozenset(
        pattern.value
        for pattern in terminals.values()
        if pattern.type == "str" and name.fullmatch(pattern.value)
    )
    return name, keywords
