"""Command: demo — navigation end to end (:func:`stlgan.pipelines.demo.run_demo`), printed.

The pipeline announces its four stages; this module shows each stage's line and its progress
(the expert generation's bar or lines, then the adversarial loop's display) and prints the
result.
"""

from __future__ import annotations

import contextlib
import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from stlgan.cli._loop_display import loop_display
from stlgan.cli._options import JsonOpt, SeedOpt, SetOpt, one_thread, overrides
from stlgan.cli._progress import note, progress_log
from stlgan.cli.app import app

if TYPE_CHECKING:
    from stlgan.pipelines.demo import DemoResult

DemoOutputOpt = Annotated[
    Path, typer.Option("-o", "--output", metavar="PATH", help="Folder for the data, run and figure.")
]
FullOpt = Annotated[
    bool, typer.Option("--full", help="The paper's sizes: 1000 demonstrations, 10 iterations (much longer).")
]


@app.command("demo")
def demo_cmd(
    output: DemoOutputOpt = Path("stlgan-demo"), full: FullOpt = False, set_: SetOpt = None,
    seed: SeedOpt = 0, as_json: JsonOpt = False,
) -> None:  # fmt: skip
    """Navigation end to end: expert data → adversarial training → learned formula, success rates, figure."""
    from stlgan.pipelines.demo import run_demo

    one_thread()
    with _DemoDisplay() as display:
        result = run_demo(
            output, full=full, overrides=overrides(set_), seed=seed, on_stage=display.stage, progress=display
        )
    print(json.dumps(result.as_dict(), sort_keys=True) if as_json else _demo_text(result))


class _DemoDisplay(contextlib.ExitStack):
    """The demo's stages on stderr: ``[k/4] what``, then that stage's progress display.

    Stage 1 (expert demonstrations) shows :func:`progress_log`, stage 2 (the adversarial loop)
    :func:`loop_display`; a stage's display ends when the next stage starts.
    """

    def __init__(self) -> None:
        super().__init__()
        self.show: Any = None

    def stage(self, number: int, total: int, text: str) -> None:
        self.close()  # the previous stage's display
        note(f"[{number}/{total}] {text}")
        self.show = None
        if number == 1:
            update = self.enter_context(progress_log("expert demonstrations"))
            self.show = lambda event: update(event.done, event.total)
        elif number == 2:
            self.show = self.enter_context(loop_display())

    def __call__(self, event: Any) -> None:
        if self.show is not None:
            self.show(event)


def _demo_text(result: DemoResult) -> str:
    """The demo's report: both formulas (ascii and in words) with their sizes, the rates, the files."""
    from stlgan.formula import to_string

    d = result.as_dict()
    return "\n".join([
        f"learned formula (iteration {result.best_iteration}): {result.learned_size.summary()}",
        f"  ascii:    {d['formula']}",
        f"  in words: {d['formula_english']}",
        f"ground truth of {result.system}: {result.true_size.summary()}",
        f"  ascii:    {d['true_formula']}",
        f"  in words: {to_string(result.truth, 'english')}",
        f"the learned formula accepts {result.expert_acceptance:.1%} of {result.expert_episodes} fresh "
        "expert trajectories",
        f"success rate against the true formula: learned policy {result.policy_success_rate:.1%} "
        f"({result.policy_episodes} episodes), expert {result.expert_success_rate:.1%} "
        f"({result.expert_episodes} episodes)",
        f"figure: {result.figure}   run folder: {result.run_dir}   ({result.seconds / 60:.1f} min)",
    ])  # fmt: skip
