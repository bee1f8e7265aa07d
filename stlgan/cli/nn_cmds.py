"""Commands: ``infer`` (train TLINet on demonstrations) and ``extract-formula`` (decode a model).

Both stay thin: parse options → one library call (:func:`stlgan.train.commands.infer_file`, an
:class:`~stlgan.nn.inference_model.InferenceModel` loaded) → render. torch and the trainer are
imported inside the functions, so other commands start without them.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from stlgan.cli._options import (
    Device,
    DeviceOpt,
    EpochsOpt,
    JsonOpt,
    SeedOpt,
    SetOpt,
    Style,
    check_device,
    overrides,
    style_option,
)
from stlgan.cli._progress import progress_log
from stlgan.cli.app import app
from stlgan.progress import ProgressEvent


def _epoch_reporter(update: Any) -> Any:
    """The shared bar fed by the trainer's ``"inference"`` progress events (one per epoch)."""

    def on_epoch(event: ProgressEvent) -> None:
        metrics = event.metrics
        info = f"loss {metrics.get('loss', float('nan')):.4f}"
        if "decoded_train_mcr" in metrics:
            info += f"  decoded MCR {100 * metrics['decoded_train_mcr']:.1f}%"
        update(event.done, event.total, info)

    return on_epoch


def model_file(path: Path) -> Path:
    """The one place where a MODEL argument becomes a model file (a file, or a run folder's best)."""
    from stlgan.input_guard import note_input
    from stlgan.runs import resolve_model_path

    resolved = resolve_model_path(path)
    note_input(resolved)  # an -o naming it is refused
    return resolved


def _style(requested: Style | None) -> str:
    """The style asked for, else unicode on a terminal and ascii in pipes and files."""
    if requested is None:
        return "unicode" if sys.stdout.isatty() else "ascii"
    return requested.value


def _percent(value: float | None) -> str:
    return "n/a" if value is None else f"{100 * value:.2f}%"


# ------------------------------------------------------------------------------------------ infer
InferDemosArg = Annotated[
    Path, typer.Argument(metavar="DEMOS", help="Demonstrations file (.npz) with positives and negatives.")
]
TLINetConfigOpt = Annotated[
    Path | None, typer.Option("-c", "--config", metavar="PATH", help="TLINet YAML config.")
]
ModelOutputOpt = Annotated[
    Path | None, typer.Option("-o", "--output", metavar="PATH", help="Write the model here (.pt).")
]
PatienceOpt = Annotated[
    int | None,
    typer.Option(
        "--patience",
        metavar="N",
        help="Stop after N epochs without a better validation MCR or margin (0 trains every epoch; "
        "same as --set patience=N).",
        show_default="the config's, 40",
    ),
]
ValSplitOpt = Annotated[
    float | None,
    typer.Option(
        "--val-split",
        metavar="FRACTION",
        help="Fraction held out for validation (same as --set val_split=F).",
        show_default="the config's",
    ),
]
BooleanLayersOpt = Annotated[
    int,
    typer.Option(
        "--boolean-layers", metavar="N", help="1 or 2 Boolean layers (where the config gives none)."
    ),
]
FrozenAddOpt = Annotated[
    list[str] | None,
    typer.Option("--add", metavar="FORMULA", help="A frozen rule conjoined with the network (repeatable)."),
]
RulesOpt = Annotated[
    list[Path] | None,
    typer.Option("--rules", metavar="FILE", help="A formula file of frozen rules (repeatable)."),
]


@app.command("infer")
def infer(
    demos: InferDemosArg, config: TLINetConfigOpt = None, set_: SetOpt = None, output: ModelOutputOpt = None,
    seed: SeedOpt = 0, epochs: EpochsOpt = None, patience: PatienceOpt = None, val_split: ValSplitOpt = None,
    boolean_layers: BooleanLayersOpt = 1, add: FrozenAddOpt = None, rules: RulesOpt = None,
    device: DeviceOpt = Device.cpu, as_json: JsonOpt = False,
) -> None:  # fmt: skip
    """Infer an STL formula that separates the positive from the negative trajectories."""
    from stlgan.config import TLINetSettings, load_config
    from stlgan.train.commands import infer_file

    target = check_device(device)  # with the thread policy every training command applies
    shortcuts = overrides(set_, epochs=epochs, patience=patience, val_split=val_split)
    settings = load_config(config, TLINetSettings, shortcuts)
    with progress_log("training TLINet") as update:
        formula, metrics = infer_file(
            demos, settings, config_path=config, boolean_layers=boolean_layers, rule_files=rules or [],
            rules=add or [], output=output, seed=seed, device=target, progress=_epoch_reporter(update),
        )  # fmt: skip
    print(_inference_json(formula, metrics, output) if as_json else _inference_text(formula, metrics, output))


def _inference_json(formula: Any, metrics: dict[str, Any], output: Path | None) -> str:
    from stlgan.formula import to_string
    from stlgan.formula.size import formula_size

    result = {
        "formula": to_string(formula, "ascii"),
        "size": formula_size(formula).as_dict(),
        **metrics,
        "model": str(output) if output else None,
    }
    return json.dumps(result, sort_keys=True)


def _inference_text(formula: Any, metrics: dict[str, Any], output: Path | None) -> str:
    """The metrics as a comment line, then the formula (unicode on a terminal, else ascii)."""
    from stlgan.formula import to_string

    margin = format(metrics["margin"], ".3g") if metrics["margin"] is not None else "n/a"
    return (
        f"# train MCR {_percent(metrics['train_mcr'])}, validation MCR {_percent(metrics['val_mcr'])}, "
        f"margin {margin}"
        + (f" (model: {output})" if output else "")
        + "\n"
        + to_string(formula, _style(None))
    )


# -------------------------------------------------------------------------------- extract-formula
ModelArg = Annotated[
    Path, typer.Argument(metavar="MODEL", help="A model file written by `stlgan infer` (or a run folder).")
]
ExtractStyleOpt = Annotated[Style | None, style_option(show_default="unicode on a terminal, else ascii")]
FormulaOutputOpt = Annotated[
    Path | None, typer.Option("-o", "--output", metavar="PATH", help="Write the formula here.")
]
FormulaJsonOpt = Annotated[
    bool, typer.Option("--json", help="Print the formula (ascii) and its size as one JSON object.")
]


@app.command("extract-formula")
def extract_formula(
    model: ModelArg, style: ExtractStyleOpt = None, output: FormulaOutputOpt = None,
    as_json: FormulaJsonOpt = False,
) -> None:  # fmt: skip
    """Print (or write) the formula a trained inference model decodes to."""
    from stlgan.artifacts import atomic_write_text
    from stlgan.formula import to_string
    from stlgan.formula.printer import file_text
    from stlgan.formula.size import formula_size
    from stlgan.nn.inference_model import InferenceModel

    chosen = _style(style) if output is None or style is not None else "ascii"
    formula = InferenceModel.load(model_file(model)).decode()
    if output is not None:
        atomic_write_text(output, file_text(formula, chosen))  # the form `fmt --check` expects
    if as_json:
        print(
            json.dumps(
                {"formula": to_string(formula), "size": formula_size(formula).as_dict()}, sort_keys=True
            )
        )
    elif output is None:
        print(to_string(formula, chosen))
