"""Commands: ``fmt`` (pretty-print or check a formula file) and ``edit`` (rewrite a formula).

Neither imports torch: they only need the parser and printer, so a pipeline such as
``stlgan edit learned.stl --add ... | stlgan fmt - --style latex`` starts fast.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated, Any

import typer

from stlgan.cli._options import Style, StyleOpt
from stlgan.cli.app import app
from stlgan.cli.help_format import StlganCommand
from stlgan.errors import NegativeVerdict, UsageError

_EDIT_STEPS = "stlgan.edit.steps"  # ctx.meta key: the edits in command-line order


class _EditCommand(StlganCommand):
    """``edit``'s command class: ``--replace OLD NEW`` takes two values, and edits keep their order.

    Typer cannot declare a repeatable option of pairs (``list[tuple[str, str]]``), so ``--replace``
    is declared as a repeatable string and given two values per occurrence here (the pairs pass
    through typer's coercion unchanged). Typer also hands each repeatable option over as its own
    list, which loses how ``--add``/``--replace``/``--remove``/``--simplify`` interleave; click's
    option parser records every occurrence in order, so the arguments are parsed once more with it
    and the ordered steps are left in ``ctx.meta`` for the command.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        for param in self.params:
            if param.name == "replace":
                param.nargs = 2
                param.process_value = _pairs  # type: ignore[method-assign]

    def parse_args(self, ctx, args):
        opts, _, order = self.make_parser(ctx).parse_args(args=list(args))
        values = {name: iter(opts.get(name) or ()) for name in ("add", "replace", "remove")}
        steps: list[tuple[str, object]] = []
        for param in order:
            if param.name in values:
                steps.append((param.name, next(values[param.name])))
            elif param.name == "simplify":
                steps.append(("simplify", None))
        ctx.meta[_EDIT_STEPS] = steps
        return super().parse_args(ctx, args)


def _pairs(ctx, value) -> list[tuple[str, str]]:
    return [(str(old), str(new)) for old, new in value or ()]


FileArgument = Annotated[str, typer.Argument(metavar="FILE|-", help="Formula file (.stl); '-' reads stdin.")]


CheckOpt = Annotated[
    bool,
    typer.Option(
        "--check",
        help="Print nothing on stdout; exit 1 if the file is not already in canonical form "
        "(what fmt would print in --style, byte for byte: LF line ends, no byte-order mark), "
        "showing how it differs; 0 if it is.",
    ),
]
StatsOpt = Annotated[
    bool,
    typer.Option(
        "--stats",
        help="Print the formula's size instead (conjuncts, predicates, AST nodes, temporal depth, "
        "characters).",
    ),
]


@app.command("fmt")
def fmt_command(
    file: FileArgument, style: StyleOpt = Style.ascii, check: CheckOpt = False, stats: StatsOpt = False
) -> None:
    """Pretty-print a formula file, or check that it is in canonical form.

    The comment lines at the top of the file are kept (ascii and unicode styles); comments inside
    the formula are dropped. A formula longer than 100 characters is printed with each top-level
    & or | operand on its own line. Files stlgan writes (edit, extract-formula -o, run folders'
    formula.stl) are in this form.
    """
    from stlgan.cli._pipes import write_stdout
    from stlgan.formula.parser import leading_comments, parse, read_formula_text
    from stlgan.formula.printer import file_text

    text, source = read_formula_text(file)
    formula = parse(text, source=source)
    if stats:
        from stlgan.formula.size import formula_size

        write_stdout(formula_size(formula).summary() + "\n")
        return
    canonical = file_text(formula, style.value, leading_comments(text))
    if not check:
        write_stdout(canonical)
        return
    if text != canonical:
        raise NegativeVerdict(
            f"{source} is not in canonical {style.value} form{_differences(text, canonical, source)}"
        )


#: The most diff lines ``fmt --check`` prints, and the longest line it shows in full.
_DIFF_LINES, _DIFF_WIDTH = 60, 200


def _differences(actual: str, expected: str, source: str) -> str:
    """How a file differs from its canonical text: first what a diff cannot show (a byte-order
    mark, CR LF line ends, a missing final newline), then a unified diff, cut to a screenful."""
    import difflib

    notes = []
    if actual.startswith("\ufeff"):
        notes.append("it starts with a byte-order mark (U+FEFF), which canonical files do not have")
        actual = actual[1:]
    if "\r\n" in actual:
        notes.append("its lines end with CR LF (Windows); canonical files end lines with LF alone")
        actual = actual.replace("\r\n", "\n")
    if actual and not actual.endswith("\n"):
        notes.append("its last line has no line end")
    text = "".join(f"; {note}" for note in notes) + f" (run `stlgan fmt {source}` to see it)"
    diff = list(
        difflib.unified_diff(
            _lines(actual), _lines(expected), f"{source}", f"{source} (canonical)", lineterm=""
        )
    )
    if not diff:
        return text
    shown = [
        line if len(line) <= _DIFF_WIDTH else line[: _DIFF_WIDTH - 1] + "…" for line in diff[:_DIFF_LINES]
    ]
    if len(diff) > _DIFF_LINES:
        shown.append(f"… {len(diff) - _DIFF_LINES} more diff lines")
    return text + ":\n" + "\n".join(shown)


def _lines(text: str) -> list[str]:
    """The lines of ``text`` as ``\n`` ends them (a final newline does not start an empty line)."""
    lines = text.split("\n")
    return lines[:-1] if lines[-1] == "" else lines


AddConjunctOpt = Annotated[
    list[str] | None,
    typer.Option("--add", metavar="FORMULA", help="Conjoin FORMULA at the top (repeatable)."),
]
ReplaceOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--replace",
        metavar="OLD NEW",
        help="Replace every subformula equal to OLD (a predicate or any subtree) by NEW (repeatable).",
    ),
]
RemoveOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--remove", metavar="SUB", help="Drop the conjunct or disjunct SUB wherever it is (repeatable)."
    ),
]
SimplifyOpt = Annotated[
    bool,
    typer.Option(
        "--simplify",
        help="Flatten &/|, drop duplicates and operands that another implies, absorb true/false.",
    ),
]
MinimizeOpt = Annotated[
    str | None,
    typer.Option(
        "--minimize",
        metavar="DEMOS",
        help="After the other edits, drop the conjuncts and disjuncts whose removal misclassifies no "
        "more labelled traces of DEMOS (.npz, both labels), then tighten the thresholds left.",
    ),
]
ToleranceOpt = Annotated[
    float,
    typer.Option("--tolerance", metavar="T", help="With --minimize: let the MCR rise by at most T (0 to 1)."),
]
ReportOpt = Annotated[
    bool,
    typer.Option(
        "--json",
        help="With --minimize: print its report (sizes and MCR before and after, what was removed "
        "and tightened) as one JSON object; the formula then goes only to -o or --in-place.",
    ),
]
EditOutputOpt = Annotated[
    str | None, typer.Option("--output", "-o", metavar="PATH", help="Write to PATH ('-': stdout).")
]
InPlaceOpt = Annotated[bool, typer.Option("--in-place", "-i", help="Rewrite FILE (atomically).")]


@app.command("edit", cls=_EditCommand)
def edit_command(
    ctx: typer.Context, file: FileArgument, add: AddConjunctOpt = None, replace: ReplaceOpt = None,
    remove: RemoveOpt = None, simplify: SimplifyOpt = False, minimize: MinimizeOpt = None,
    tolerance: ToleranceOpt = 0.0, as_json: ReportOpt = False, output: EditOutputOpt = None,
    in_place: InPlaceOpt = False, style: StyleOpt = Style.ascii,
) -> None:  # fmt: skip
    """Edit a formula: add conjuncts, replace or remove subformulas, simplify, minimise against data.

    The edits apply one after the other in their command-line order (--simplify included, where
    it stands); --minimize comes last. Output goes to stdout unless -o or --in-place; files are
    written atomically, and nothing is written when any edit fails. The comment lines at the top
    of FILE are kept.
    """
    from stlgan.formula import edit
    from stlgan.formula.parser import leading_comments, parse, read_formula_text
    from stlgan.formula.printer import file_text

    if output is not None and in_place:
        raise UsageError("use either -o/--output or --in-place, not both")
    if in_place and file == "-":
        raise UsageError("--in-place needs a file; standard input cannot be rewritten")
    text, source = read_formula_text(file)
    formula = edit.apply(parse(text, source=source), _parsed_steps(ctx.meta[_EDIT_STEPS]))
    report = None
    if minimize is not None:
        formula, report = _minimized(formula, minimize, tolerance)
    elif as_json:
        raise UsageError("--json reports a minimisation: use it with --minimize DEMOS")
    _write_edited(
        file_text(formula, style.value, leading_comments(text)), file if in_place else output, report
    )


def _parsed_steps(steps: list[tuple[str, Any]]) -> Iterator[tuple[str, Any]]:
    """The edits in command-line order (see :class:`_EditCommand`), each parsed when it is reached,
    as :func:`stlgan.formula.edit.apply` takes them."""
    from stlgan.formula.parser import parse

    for kind, value in steps:
        if kind == "add":
            yield kind, parse(str(value), source="--add")
        elif kind == "replace":
            old, new = value
            yield kind, (parse(old, source="--replace OLD"), parse(new, source="--replace NEW"))
        elif kind == "remove":
            yield kind, parse(str(value), source="--remove")
        else:
            yield kind, None


def _write_edited(text: str, target: str | None, report: dict[str, Any] | None) -> None:
    """The edited formula to ``target`` (a file; None or '-': stdout); with a report (``--json``),
    the report to stdout and the formula only to a file."""
    import json

    from stlgan.artifacts import atomic_write_text
    from stlgan.cli._pipes import write_stdout

    if report is not None:
        write_stdout(json.dumps(report, sort_keys=True) + "\n")
        if target is not None and target != "-":
            atomic_write_text(target, text)
    elif target is None or target == "-":
        write_stdout(text)
    else:
        atomic_write_text(target, text)


def _minimized(formula: Any, demos_path: str, tolerance: float) -> tuple[Any, dict[str, Any]]:
    """``edit --minimize``: the minimised formula and the report (one line on stderr too)."""
    import sys

    from stlgan.data import load_demonstrations
    from stlgan.formula.minimize import minimize

    demos = load_demonstrations(demos_path)
    result = minimize(formula, demos.features, demos.feature_names, demos.labels, tolerance=tolerance)
    before, after = result.size_before, result.size_after
    print(
        f"minimised on {demos_path} ({len(demos.labels)} traces): {before.conjuncts} → {after.conjuncts} "
        f"conjuncts, {before.predicates} → {after.predicates} predicates, MCR {result.mcr_before:.4f} → "
        f"{result.mcr_after:.4f}; {len(result.removed)} removed, {len(result.tightened)} tightened",
        file=sys.stderr,
    )
    return result.formula, {"data": demos_path, "tolerance": tolerance, **result.as_dict()}
