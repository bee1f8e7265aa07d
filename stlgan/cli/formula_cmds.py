"""Commands: ``fmt`` (pretty-print or check a formula file) and ``edit`` (rewrite a formula).

Neither imports torch: they only need the parser and printer, so a pipeline such as
``stlgan edit learned.stl --add ... | stlgan fmt - --style latex`` starts fast.
"""

from __future__ import annotations

import sys
from enum import Enum
from typing import Annotated

import typer

from stlgan.cli.app import app, fail


class _TwoValueReplace(typer.core.TyperCommand):
    """``edit``'s command class: ``--replace`` takes two values per occurrence (``OLD NEW``).

    Typer cannot declare a repeatable option of pairs (``list[tuple[str, str]]``), so the option
    is declared as a repeatable string and turned here into one taking two values per occurrence,
    whose parsed pairs are passed through unchanged (typer's coercion would join each pair).
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        for param in self.params:
            if param.name == "replace":
                param.nargs = 2
                param.process_value = _pairs  # type: ignore[method-assign]


def _pairs(ctx, value) -> list[tuple[str, str]]:
    return [(str(old), str(new)) for old, new in value or ()]


class Style(str, Enum):  # noqa: UP042 - typer's choices need a str-valued Enum
    """The printer styles (stlgan.formula.printer.STYLES)."""

    ascii = "ascii"
    unicode = "unicode"
    latex = "latex"
    rtamt = "rtamt"
    english = "english"


FileArgument = Annotated[str, typer.Argument(metavar="FILE|-", help="Formula file (.stl); '-' reads stdin.")]
StyleOption = Annotated[
    Style, typer.Option("--style", "-s", case_sensitive=False, help="Output style (ascii is canonical).")
]


@app.command("fmt")
def fmt_command(
    file: FileArgument,
    style: StyleOption = Style.ascii,
    check: Annotated[
        bool,
        typer.Option(
            "--check",
            help="Print nothing; exit 1 if the file is not already in canonical form "
            "(what fmt would print in --style), 0 if it is.",
        ),
    ] = False,
) -> None:
    """Pretty-print a formula file, or check that it is in canonical form.

    The comment lines at the top of the file are kept (ascii and unicode styles); comments inside
    the formula are dropped. A formula longer than 100 characters is printed with each top-level
    & or | operand on its own line.
    """
    from stlgan.formula.parser import leading_comments, parse, read_formula_text
    from stlgan.formula.printer import file_text

    text, source = read_formula_text(file)
    formula = parse(text, source=source)
    canonical = file_text(formula, style.value, leading_comments(text))
    if not check:
        sys.stdout.write(canonical)
        return
    if text != canonical:
        raise fail(
            f"{source} is not in canonical {style.value} form: {_first_difference(text, canonical)}", 1
        )


def _first_difference(actual: str, expected: str) -> str:
    """Where two texts first differ, in words (line number and both versions of the line)."""
    actual_lines, expected_lines = actual.split("\n"), expected.split("\n")
    for number, (found, wanted) in enumerate(zip(actual_lines, expected_lines, strict=False), 1):
        if found != wanted:
            return f"line {number} is {found!r}, expected {wanted!r} (run `stlgan fmt` to rewrite it)"
    if len(actual_lines) > len(expected_lines):
        return "extra lines at the end (run `stlgan fmt` to rewrite it)"
    return "the file must end with one newline (run `stlgan fmt` to rewrite it)"


@app.command("edit", cls=_TwoValueReplace)
def edit_command(
    file: FileArgument,
    add: Annotated[
        list[str] | None,
        typer.Option("--add", metavar="F", help="Conjoin formula F at the top (repeatable)."),
    ] = None,
    replace: Annotated[
        list[str] | None,
        typer.Option(
            "--replace",
            metavar="OLD NEW",
            help="Replace every subformula equal to OLD (a predicate or any subtree) by NEW (repeatable).",
        ),
    ] = None,
    remove: Annotated[
        list[str] | None,
        typer.Option(
            "--remove", metavar="SUB", help="Drop the conjunct or disjunct SUB wherever it is (repeatable)."
        ),
    ] = None,
    simplify: Annotated[
        bool, typer.Option("--simplify", help="Flatten &/|, drop duplicates, absorb true/false.")
    ] = False,
    output: Annotated[
        str | None, typer.Option("--output", "-o", metavar="OUT", help="Write to OUT ('-': stdout).")
    ] = None,
    in_place: Annotated[bool, typer.Option("--in-place", "-i", help="Rewrite FILE (atomically).")] = False,
    style: StyleOption = Style.ascii,
) -> None:
    """Edit a formula: add conjuncts, replace or remove subformulas, simplify.

    The edits apply in this order whatever the order on the command line: every --add, then every
    --replace, then every --remove (each group in the order given), then --simplify. Output goes
    to stdout unless -o or --in-place; files are written atomically, and nothing is written when
    any edit fails. The comment lines at the top of FILE are kept.
    """
    from stlgan.artifacts import atomic_write_text
    from stlgan.formula import edit
    from stlgan.formula.parser import leading_comments, parse, read_formula_text
    from stlgan.formula.printer import file_text

    if output is not None and in_place:
        raise fail("use either -o/--output or --in-place, not both", 2)
    if in_place and file == "-":
        raise fail("--in-place needs a file; standard input cannot be rewritten", 2)

    text, source = read_formula_text(file)
    formula = parse(text, source=source)
    for new in add or ():
        formula = edit.add_conjunct(formula, parse(new, source="--add"))
    pairs: list[tuple[str, str]] = list(replace or ())  # type: ignore[arg-type]  # see _TwoValueReplace
    for old, new in pairs:
        formula = edit.replace(
            formula, parse(old, source="--replace OLD"), parse(new, source="--replace NEW")
        )
    for sub in remove or ():
        formula = edit.remove(formula, parse(sub, source="--remove"))
    if simplify:
        formula = edit.simplify(formula)

    result = file_text(formula, style.value, leading_comments(text))
    target = file if in_place else output
    if target is None or target == "-":
        sys.stdout.write(result)
    else:
        atomic_write_text(target, result)
