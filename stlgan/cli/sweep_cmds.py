"""Commands: sweep — many runs over settings and seeds on Ray; sweep summarise — their table.

``stlgan sweep SWEEP.yaml -o DIR`` (or ``stlgan sweep run …``) runs every trial that is not
finished yet; ``stlgan sweep summarise DIR`` prints mean ± std per setting. See
:mod:`stlgan.sweep` and docs/sweeps.md.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from stlgan.cli._progress import progress_bar
from stlgan.cli.app import StlganTyper, app
from stlgan.cli.help_format import StlganHelpGroup
from stlgan.errors import NegativeVerdict


class _RunByDefault(StlganHelpGroup):
    """``stlgan sweep FILE …`` means ``stlgan sweep run FILE …``."""

    def resolve_command(self, ctx, args):  # type: ignore[no-untyped-def]
        if args and args[0] not in self.commands and not args[0].startswith("-"):
            args = ["run", *args]
        return super().resolve_command(ctx, args)


sweep_app = StlganTyper(
    cls=_RunByDefault,
    help="Run one command over a grid of settings and seeds on Ray (needs `pip install 'stlgan[ray]'`).",
    no_args_is_help=True,
)
app.add_typer(sweep_app, name="sweep")


SweepFileArg = Annotated[Path, typer.Argument(metavar="SWEEP", help="Sweep file (YAML), see docs/sweeps.md.")]
SweepDirOpt = Annotated[
    Path, typer.Option("-o", "--output", metavar="DIR", help="Sweep folder (trials go inside).")
]
SeedsOpt = Annotated[
    str | None,
    typer.Option("--seeds", metavar="SEEDS", help="Seeds: a count (6), a range (0-5) or a list (0,2)."),
]
TrialSetOpt = Annotated[
    list[str] | None,
    typer.Option("--set", metavar="KEY=VALUE", help="Dotted config override for every trial (repeatable)."),
]
CpusOpt = Annotated[
    int | None,
    typer.Option("--cpus", metavar="N", help="Cap the embedded local Ray at N CPUs.", show_default="all"),
]
AddressOpt = Annotated[
    str | None,
    typer.Option("--address", metavar="ADDRESS", help="Join a Ray cluster: auto, or ray://HOST:PORT."),
]
RecordsJsonOpt = Annotated[bool, typer.Option("--json", help="Print the trial records as one JSON object.")]


@sweep_app.command("run")
def run_cmd(
    sweep_file: SweepFileArg, output: SweepDirOpt, seeds: SeedsOpt = None, overrides: TrialSetOpt = None,
    cpus: CpusOpt = None, address: AddressOpt = None, as_json: RecordsJsonOpt = False,
) -> None:  # fmt: skip
    """Run every unfinished trial; finished ones are skipped, interrupted ones resumed."""
    from stlgan.sweep import load_sweep, run_sweep

    spec = load_sweep(sweep_file, seeds=seeds, overrides=overrides or ())
    with progress_bar("sweep") as update:
        records = run_sweep(spec, output, cpus=cpus, address=address, on_event=_trial_reporter(update))
    failed = [r.get("id") for r in records if r.get("status") != "ok"]
    if as_json:
        print(json.dumps({"sweep_dir": str(output), "trials": records}, sort_keys=True))
    print(
        f"{len(records) - len(failed)}/{len(records)} trials finished in {output}"
        + (f"; failed: {', '.join(map(str, failed))}" if failed else "")
        + f" (table: stlgan sweep summarise {output})",
        file=sys.stderr,
    )
    if failed:
        raise NegativeVerdict()  # the summary above says which trials failed


def _trial_reporter(update: Any) -> Any:
    """A line on stderr per trial event (``[3/8] ID: finished in 12 s``), and the bar moved on."""

    def report(event: Any) -> None:
        took = f" in {event.seconds:.0f} s" if event.seconds is not None else ""
        line = f"[{event.done}/{event.total}] {event.trial.id}: {event.kind}{took}"
        shown = event.kind == "failed" or (event.kind == "finished" and event.message)
        print(line + (f" ({event.message})" if shown else ""), file=sys.stderr)
        update(event.done, event.total, event.trial.id)

    return report


SweepDirArg = Annotated[Path, typer.Argument(metavar="DIR", help="A sweep folder.")]
SummaryJsonOpt = Annotated[
    bool, typer.Option("--json", help="Print the summary as JSON instead of markdown.")
]
CurvesOpt = Annotated[
    Path | None,
    typer.Option("--plot", metavar="PNG", help="Also draw per-iteration curves (needs matplotlib)."),
]
MetricOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--metric",
        metavar="NAME",
        help="Show this metric (a name or a wildcard like 'limit4_*.success_rate'; repeatable).",
        show_default="every metric",
    ),
]
PerSeedOpt = Annotated[bool, typer.Option("--per-seed", help="Also print one row per trial (markdown).")]


@sweep_app.command("summarise")
def summarise_cmd(
    sweep_dir: SweepDirArg, as_json: SummaryJsonOpt = False, plot: CurvesOpt = None,
    metrics: MetricOpt = None, per_seed: PerSeedOpt = False,
) -> None:  # fmt: skip
    """Mean ± std over seeds of every final metric, one row per setting."""
    from stlgan.sweep import markdown_table, per_seed_table, summarise, summary_json, trial_metrics

    summaries, chosen = summarise(sweep_dir), metrics or []
    if as_json:
        settings = summary_json(summaries, chosen)
        print(json.dumps({"sweep_dir": str(sweep_dir), "settings": settings}, sort_keys=True))
    else:
        print(markdown_table(summaries, chosen), end="")
        if per_seed:
            print()
            print(per_seed_table(trial_metrics(sweep_dir), chosen), end="")
    if plot is not None:
        from stlgan.plots import plot_sweep_curves
        from stlgan.sweep import iteration_curves

        plot_sweep_curves(iteration_curves(sweep_dir), plot)
        print(f"wrote {plot}", file=sys.stderr)
