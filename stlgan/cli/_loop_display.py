"""The adversarial loop's progress and result on the terminal (``adversarial`` and ``demo``).

A line per finished iteration (after a one-time legend of the scores) and per learned-dynamics
phase; on a terminal, a bar over the whole run with its ETA below those lines. The result: JSON
on stdout, or the run's summary on stderr and the best formula on stdout.
"""

from __future__ import annotations

import contextlib
import json
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from stlgan.cli._progress import note


def print_run(output: Path, result: dict[str, Any], as_json: bool) -> None:
    """The adversarial result: JSON on stdout, or the summary on stderr and the formula on stdout."""
    if as_json:
        print(json.dumps(result, sort_keys=True))
        return
    if result["best_restored"]:
        note(f"note: best/ was damaged ({result['best_restored']}); restored from its iteration")
    note(_run_summary(output, result))
    if result["best"] is not None:
        print(result["best"]["formula"])


#: what each selection means, for the last log line
SELECTED_BY = {
    "last": "the last iteration (selection: last, the default; not chosen by score)",
    "dtw": "the iteration with the highest dtw score (selection: dtw)",
    "simulator": "the iteration closest to the demonstrations in the real simulator (learned dynamics)",
}
#: printed once, before the first iteration's line
LOOP_LEGEND = (
    "dtw score: minus the DTW distance from the policy's rollouts to the demonstrations "
    "(higher is closer, 0 is identical) | success: share of those rollouts satisfying the system's "
    "true formula | mcr: TLINet's misclassification rate on its training sample (rising as the "
    "policy's rollouts look more like the expert's: the loop working) | conjuncts: the formula's, "
    "after the minimisation"
)
#: progress labels of the learned-dynamics phases
DRIVER_PHASES = {"dynamics": "fitting the dynamics", "selection": "choosing best/ in the simulator"}
#: where each phase of an iteration starts, and its share of the iteration, for the bar's ETA
PHASE_SPAN = {"negatives": (0.0, 0.0), "inference": (0.0, 0.4), "policy": (0.4, 0.55), "score": (0.95, 0.05)}


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def _iteration_label(k: int, n: int) -> str:
    """Iteration ``k`` as the run folder numbers it (``iter_000`` is 0), and its place in the run."""
    return f"iteration {k} ({k + 1} of {n})"


def _run_summary(output: Path, result: dict[str, Any]) -> str:
    text = f"run folder {output}: {_plural(result['iterations'], 'iteration')}"
    if result["best_iteration"] is None:
        return text
    why = SELECTED_BY.get(result.get("selected_by", ""), "the selected iteration")
    return f"{text}; best/ holds iteration {result['best_iteration']}, {why}"


def _iteration_line(record: Any, n: int) -> str:
    return (
        f"{_iteration_label(record.iteration, n)}: dtw score {record.dtw_score:.1f}"
        + (f", success {record.success_rate:.1%}" if record.success_rate is not None else "")
        + (f", mcr {record.train_mcr:.3f}" if record.train_mcr is not None else "")
        + _conjuncts(record)
        + f" ({record.seconds:.0f} s)"
    )


def _conjuncts(record: Any) -> str:
    """``, 6 conjuncts (10 before minimising)`` for an iteration that minimised its formula."""
    summary = record.minimization
    if not summary:
        return ""
    after, before = summary["size_after"]["conjuncts"], summary["size_before"]["conjuncts"]
    return f", {_plural(after, 'conjunct')} ({before} before minimising)"


class _LoopPrinter:
    """The loop's events as log lines (``log``) and, on a terminal, a bar over the whole run (``update``)."""

    def __init__(self, log: Any, update: Any) -> None:
        self.log, self.update, self.legend_shown = log, update, False

    def __call__(self, event: Any) -> None:
        n, k = event.iterations or 1, event.iteration or 0
        if event.phase == "done":
            if not self.legend_shown:
                self.log(LOOP_LEGEND)
                self.legend_shown = True
            self.log(_iteration_line(event.record, n))
        elif event.phase in DRIVER_PHASES:
            self.log(DRIVER_PHASES[event.phase])
        if self.update is None:
            return
        label = DRIVER_PHASES.get(event.phase, f"{_iteration_label(k, n)}: {event.phase}")
        start, share = PHASE_SPAN.get(event.phase, (1.0, 0.0))
        fraction = event.done / event.total if event.total else 0.0
        info = f"{event.done}/{event.total}" if event.phase in ("inference", "policy") else ""
        self.update(completed=k + start + share * fraction, total=n, description=label, info=info)


@contextlib.contextmanager
def loop_display() -> Iterator[Any]:
    """The loop's progress on stderr: a line per finished iteration and per learned-dynamics phase.

    On a terminal, a bar over the whole run with its ETA sits below those lines (they are printed
    above it, so they stay when it goes); in pipes and files, only the lines.
    """
    if not sys.stderr.isatty():
        yield _LoopPrinter(note, None)
        return
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.percentage:>3.0f}%"),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        TextColumn("{task.fields[info]}"),
        console=Console(stderr=True),
        transient=True,
    ) as bar:
        task = bar.add_task("adversarial", total=None, info="")

        def log(text: str) -> None:  # above the bar, taken literally (no rich markup)
            bar.console.print(text, markup=False, highlight=False)

        yield _LoopPrinter(log, lambda **fields: bar.update(task, **fields))
