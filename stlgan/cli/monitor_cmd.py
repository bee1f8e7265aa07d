"""Commands: monitor — exact robustness of a formula on a demonstrations file (a CI gate).

``stlgan monitor FORMULA_FILE DEMOS [--expect labels|satisfied] [--json] [--trace]`` evaluates the
formula on every trajectory of the file at t = 0, prints a summary (or one JSON object) and exits
with the verdict:

- ``--expect labels`` (the default): every trace must be classified as its label says, a positive
  (+1) satisfying the formula and a negative (-1) violating it; exit 1 when any trace is
  misclassified. On unlabelled or all-positive data this is "exit 1 when any trace violates".
- ``--expect satisfied``: every trace must satisfy the formula, whatever its label.

Exit 0 when the expectation holds, 1 when it does not, 2 on bad input, and never 1 for anything
else: an unexpected failure while evaluating is reported as an error with exit 2, and a reader
that closes the pipe early (``| head``) leaves the verdict's exit code as it is. It needs no neural
network and never imports torch.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Iterator
from enum import Enum
from pathlib import Path
from typing import Annotated, Any

import typer

from stlgan.cli.app import app, debug_enabled


class Expect(str, Enum):  # noqa: UP042 - typer's choices need a str-valued Enum
    """What ``monitor`` demands of the traces (see the module docstring)."""

    labels = "labels"
    satisfied = "satisfied"


@contextlib.contextmanager
def _never_a_verdict() -> Iterator[None]:
    """Turn an unexpected failure into an error (exit 2): exit 1 is the verdict "violated", and a
    crash must never read as one. ``--debug`` shows the traceback instead."""
    from stlgan.errors import StlganError

    try:
        yield
    except (StlganError, KeyboardInterrupt):
        raise
    except MemoryError:
        if debug_enabled():
            raise
        raise StlganError(
            "monitor ran out of memory evaluating the formula (fewer or shorter traces, or smaller "
            "windows, need less)"
        ) from None
    except Exception as exc:
        if debug_enabled():
            raise
        raise StlganError(
            f"monitor failed unexpectedly ({type(exc).__name__}: {str(exc)[:200]}); no verdict was "
            "reached (rerun with --debug for the traceback)"
        ) from None


MonitorFileArg = Annotated[
    str, typer.Argument(metavar="FILE|-", help="Formula file (.stl); '-' reads standard input.")
]
MonitorDemosArg = Annotated[Path, typer.Argument(metavar="DEMOS", help="Demonstrations file (.npz).")]
ExpectOpt = Annotated[
    Expect,
    typer.Option(
        "--expect",
        case_sensitive=False,
        metavar="labels|satisfied",
        help="What passes: labels (positives satisfy and negatives violate; unlabelled data: "
        "every trace satisfies) or satisfied (every trace satisfies, whatever its label).",
    ),
]
MonitorJsonOpt = Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout.")]
TraceOpt = Annotated[
    bool,
    typer.Option(
        "--trace",
        help="Also give the robustness at every step (JSON: 'trace', one list per trajectory; "
        "null where the signal is too short to decide).",
    ),
]


@app.command("monitor")
def monitor(
    formula_file: MonitorFileArg, demos_path: MonitorDemosArg, expect: ExpectOpt = Expect.labels,
    as_json: MonitorJsonOpt = False, trace: TraceOpt = False,
) -> None:  # fmt: skip
    """Check a formula on every trajectory of a demonstrations file (exact robustness at t=0).

    Exit code 0 when every trace is as expected (--expect labels: positives satisfy, negatives
    violate; --expect satisfied: all satisfy), 1 when any is not, 2 on bad input.
    """
    from stlgan.cli._pipes import write_stdout
    from stlgan.data import load_demonstrations
    from stlgan.errors import NegativeVerdict, SignalError
    from stlgan.evaluate import monitor_summary
    from stlgan.formula.parser import parse_file

    with _never_a_verdict():
        formula = parse_file(formula_file)
        demos = load_demonstrations(demos_path)
        try:
            result = monitor_summary(formula, demos, trace=trace, expect=expect.value)
        except SignalError as exc:
            raise SignalError(f"{demos_path}: {exc}") from None
        text = json.dumps(result, allow_nan=False) + "\n" if as_json else _render(result, demos, trace=trace)
    write_stdout(text)  # a reader that stops early (`| head`) does not change the verdict
    if not result["passed"]:
        raise NegativeVerdict()  # the report above is the verdict's message


def _render(result: dict[str, Any], demos: Any, *, trace: bool) -> str:
    """A rich summary table; with ``trace``, one line of per-step robustness per trajectory."""
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    def fmt(value: float | str | None) -> str:
        if value is None:
            return "undefined"
        return value if isinstance(value, str) else f"{value:.6g}"

    n = result["n"]
    table = Table(show_header=False)
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_row("traces", f"{n} (T = {result['horizon']})")
    table.add_row("satisfied", f"{result['satisfied']} ({result['satisfied'] / n:.1%})")
    table.add_row("violated", f"{result['violated']} ({result['violated'] / n:.1%})")
    table.add_row("robustness min", fmt(result["min"]))
    table.add_row("robustness mean", fmt(result["mean"]))
    table.add_row("robustness max", fmt(result["max"]))
    if result["mcr"] is not None:
        table.add_row("positives satisfied", f"{result['positives_satisfied']} / {result['n_positive']}")
        table.add_row("negatives violated", f"{result['negatives_violated']} / {result['n_negative']}")
        table.add_row("MCR (vs labels)", f"{result['mcr']:.4f}")
    console = Console(highlight=False)
    with console.capture() as captured:  # rendered to text first: a closed pipe is handled in one place
        console.print(f"formula: {escape(result['formula'])}", soft_wrap=True)
        console.print(table)
        console.print(_verdict_line(result), soft_wrap=True)
    lines = [captured.get()]
    if trace:
        lines.append(f"robustness per step (trace, label, verdict, r(0) .. r({result['horizon']})):\n")
        for index, (label, verdict, row) in enumerate(
            zip(demos.labels.tolist(), result["verdicts"], result["trace"], strict=True)
        ):
            values = " ".join(fmt(v) if v is not None else "nan" for v in row)
            lines.append(f"{index} {label:+d} {'sat' if verdict else 'viol'} {values}\n")
    return "".join(lines)


def _verdict_line(result: dict[str, Any]) -> str:
    """``verdict: pass (...)`` or ``verdict: FAIL (...)``, saying what was expected."""

    def count(number: int, noun: str, verb: str) -> str:
        return f"{number} {noun}{'s' if number != 1 else ''} {verb}{'' if number != 1 else 's'} it"

    if result["expect"] == "satisfied" or not result["n_negative"]:
        wanted = "every trace satisfies the formula"
        wrong = [count(result["violated"], "trace", "violate")]
    else:
        wanted = "positives satisfy the formula and negatives violate it"
        bad_positives = result["n_positive"] - result["positives_satisfied"]
        bad_negatives = result["n_negative"] - result["negatives_violated"]
        wrong = [count(bad_positives, "positive", "violate")] if bad_positives else []
        wrong += [count(bad_negatives, "negative", "satisfy")] if bad_negatives else []
    if result["passed"]:
        return f"verdict: pass ({wanted})"
    return f"verdict: FAIL ({', '.join(wrong)}; expected: {wanted})"
