"""Commands: monitor — exact robustness of a formula on a demonstrations file (a CI gate).

``stlgan monitor FORMULA_FILE DEMOS [--json] [--trace]`` evaluates the formula on every trajectory
of the file at t = 0, prints a summary (or one JSON object) and exits 1 when any trajectory
violates the formula, 0 when all satisfy it, 2 on bad input. It needs no neural network and never
imports torch.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated, Any

import typer

from stlgan.cli.app import app


def summarize(formula: Any, demos: Any, *, trace: bool) -> dict[str, Any]:
    """The monitor's verdicts and statistics as a JSON-ready dict (see :func:`monitor`)."""
    import numpy as np

    from stlgan.formula.printer import to_string
    from stlgan.formula.robustness import robustness, satisfied

    values = robustness(formula, demos.features, demos.feature_names)
    verdicts = satisfied(formula, demos.features, demos.feature_names)
    positive = demos.labels == 1
    both_classes = bool(positive.any() and (~positive).any())
    n_satisfied = int(verdicts.sum())
    result: dict[str, Any] = {
        "formula": to_string(formula, "ascii"),
        "n": len(demos),
        "horizon": demos.horizon,
        "satisfied": n_satisfied,
        "violated": len(demos) - n_satisfied,
        "n_positive": int(positive.sum()),
        "n_negative": int((~positive).sum()),
        "positives_satisfied": int((verdicts & positive).sum()),
        "negatives_violated": int((~verdicts & ~positive).sum()),
        # MCR: the fraction of trajectories whose verdict disagrees with their label.
        "mcr": float(np.mean(verdicts != positive)) if both_classes else None,
        "min": _number(values.min()),
        "mean": _number(values.mean()),
        "max": _number(values.max()),
        "robustness": [_number(v) for v in values.tolist()],
        "verdicts": verdicts.tolist(),
    }
    if trace:
        steps = robustness(formula, demos.features, demos.feature_names, trace=True)
        result["trace"] = [[_number(v) for v in row] for row in steps.tolist()]
    return result


def _number(value: float) -> float | str | None:
    """A JSON-safe number: NaN (undefined) → null, ±inf → the strings ``"inf"``/``"-inf"``."""
    value = float(value)
    if math.isnan(value):
        return None
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return value


@app.command("monitor")
def monitor(
    formula_file: Annotated[
        str, typer.Argument(metavar="FILE|-", help="Formula file (.stl); '-' reads standard input.")
    ],
    demos_path: Annotated[Path, typer.Argument(metavar="DEMOS", help="Demonstrations file (.npz).")],
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout.")] = False,
    trace: Annotated[
        bool,
        typer.Option(
            "--trace",
            help="Also give the robustness at every step (JSON: 'trace', one list per trajectory; "
            "null where the signal is too short to decide).",
        ),
    ] = False,
) -> int:
    """Check a formula on every trajectory of a demonstrations file (exact robustness at t=0).

    Exit code 0 when every trajectory satisfies the formula, 1 when any violates it, 2 on bad input.
    """
    from stlgan.data import load_demonstrations
    from stlgan.errors import SignalError
    from stlgan.formula.parser import parse_file

    formula = parse_file(formula_file)
    demos = load_demonstrations(demos_path)
    try:
        result = summarize(formula, demos, trace=trace)
    except SignalError as exc:
        raise SignalError(f"{demos_path}: {exc}") from None
    if as_json:
        print(json.dumps(result, allow_nan=False))
    else:
        _render(result, demos, trace=trace)
    return 1 if result["violated"] else 0


def _render(result: dict[str, Any], demos: Any, *, trace: bool) -> None:
    """A rich summary table on stdout; with ``trace``, one line of per-step robustness per trajectory."""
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
    console.print(f"formula: {escape(result['formula'])}", soft_wrap=True)
    console.print(table)
    if trace:
        console.print(f"robustness per step (trace, label, verdict, r(0) .. r({result['horizon']})):")
        for index, (label, verdict, row) in enumerate(
            zip(demos.labels.tolist(), result["verdicts"], result["trace"], strict=True)
        ):
            values = " ".join(fmt(v) if v is not None else "nan" for v in row)
            print(f"{index} {label:+d} {'sat' if verdict else 'viol'} {values}")
