"""Commands: ``infer`` (train TLINet on demonstrations) and ``extract-formula`` (decode a model).

Both stay thin: parse options → one library call → render. torch and the trainer are imported
inside the functions, so other commands start without them.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from stlgan.cli._options import Device, DeviceOpt, SetOpt, Style, check_device, overrides, style_option
from stlgan.cli._progress import progress_log
from stlgan.cli.app import app
from stlgan.errors import ConfigError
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
    from stlgan.artifacts import note_input
    from stlgan.runs import resolve_model_path

    resolved = resolve_model_path(path)
    note_input(resolved)  # an -o naming it is refused
    return resolved


def _style(requested: str | None) -> str:
    from stlgan.formula import STYLES

    if requested is None:
        return "unicode" if sys.stdout.isatty() else "ascii"
    if requested not in STYLES:
        raise ConfigError(f"--style must be one of {', '.join(STYLES)}, got {requested!r}")
    return requested


def _percent(value: float | None) -> str:
    return "n/a" if value is None else f"{100 * value:.2f}%"


@app.command("infer")
def infer(
    demos: Annotated[
        Path,
        typer.Argument(metavar="DEMOS", help="Demonstrations file (.npz) with positives and negatives."),
    ],
    config: Annotated[
        Path | None, typer.Option("-c", "--config", metavar="PATH", help="TLINet YAML config.")
    ] = None,
    set_: SetOpt = None,
    output: Annotated[
        Path | None, typer.Option("-o", "--output", metavar="PATH", help="Write the model here (.pt).")
    ] = None,
    seed: Annotated[
        int, typer.Option("--seed", metavar="SEED", help="Random seed (same seed → same result on the CPU).")
    ] = 0,
    epochs: Annotated[
        int | None,
        typer.Option(
            "--epochs",
            metavar="N",
            help="Training epochs (same as --set epochs=N).",
            show_default="the config's",
        ),
    ] = None,
    patience: Annotated[
        int | None,
        typer.Option(
            "--patience",
            metavar="N",
            help="Stop after N epochs without a better validation MCR or margin (0 trains every epoch; "
            "same as --set patience=N).",
            show_default="the config's, 40",
        ),
    ] = None,
    val_split: Annotated[
        float | None,
        typer.Option(
            "--val-split",
            metavar="FRACTION",
            help="Fraction held out for validation (same as --set val_split=F).",
            show_default="the config's",
        ),
    ] = None,
    boolean_layers: Annotated[
        int,
        typer.Option(
            "--boolean-layers", metavar="N", help="1 or 2 Boolean layers (where the config gives none)."
        ),
    ] = 1,
    add: Annotated[
        list[str] | None,
        typer.Option(
            "--add", metavar="FORMULA", help="A frozen rule conjoined with the network (repeatable)."
        ),
    ] = None,
    rules: Annotated[
        list[Path] | None,
        typer.Option("--rules", metavar="FILE", help="A formula file of frozen rules (repeatable)."),
    ] = None,
    device: DeviceOpt = Device.cpu,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the result as one JSON object on stdout.")
    ] = False,
) -> None:
    """Infer an STL formula that separates the positive from the negative trajectories."""
    from stlgan.artifacts import check_output_target, note_input
    from stlgan.config import TLINetSettings, load_config
    from stlgan.data import load_demonstrations
    from stlgan.formula import parse, parse_file, to_string
    from stlgan.train.inference import train_inference

    target = check_device(device)  # with the thread policy every training command applies
    shortcuts = overrides(set_, epochs=epochs, patience=patience, val_split=val_split)
    settings = load_config(config, TLINetSettings, shortcuts)
    data = load_demonstrations(demos)
    note_input(demos)  # `infer d.npz -o d.npz` is refused
    if output is not None:
        check_output_target(output)  # before the training, not after it
    where = str(config) if config is not None else None
    net_config = settings.architecture(len(data.feature_names), data.horizon, boolean_layers, where=where)
    frozen = [parse_file(str(p)) for p in rules or []] + [parse(t, source="--add") for t in add or []]
    with progress_log("training TLINet") as update:
        model, metrics = train_inference(
            net_config,
            data.positives().features,
            data.negatives().features,
            data.feature_names,
            training=settings.training(),
            seed=seed,
            rules=frozen,
            device=target,
            progress=_epoch_reporter(update),
        )
    model.to("cpu")
    formula = model.decode()
    if output is not None:
        model.save(output, {"metrics": metrics, "source": str(demos), "seed": seed})
    if as_json:
        from stlgan.formula.size import formula_size

        result = {
            "formula": to_string(formula, "ascii"),
            "size": formula_size(formula).as_dict(),
            **metrics,
            "model": str(output) if output else None,
        }
        print(json.dumps(result, sort_keys=True))
        return
    print(
        f"# train MCR {_percent(metrics['train_mcr'])}, validation MCR {_percent(metrics['val_mcr'])}, "
        f"margin {format(metrics['margin'], '.3g') if metrics['margin'] is not None else 'n/a'}"
        + (f" (model: {output})" if output else "")
    )
    print(to_string(formula, _style(None)))


@app.command("extract-formula")
def extract_formula(
    model: Annotated[
        Path,
        typer.Argument(metavar="MODEL", help="A model file written by `stlgan infer` (or a run folder)."),
    ],
    style: Annotated[Style | None, style_option(show_default="unicode on a terminal, else ascii")] = None,
    output: Annotated[
        Path | None, typer.Option("-o", "--output", metavar="PATH", help="Write the formula here.")
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the formula (ascii) and its size as one JSON object.")
    ] = False,
) -> None:
    """Print (or write) the formula a trained inference model decodes to."""
    from stlgan.artifacts import atomic_write_text
    from stlgan.formula import to_string
    from stlgan.formula.printer import file_text
    from stlgan.nn.inference_model import InferenceModel

    requested = None if style is None else style.value
    chosen = _style(requested) if output is None or requested is not None else "ascii"
    loaded = InferenceModel.load(model_file(model))
    if output is not None:
        atomic_write_text(output, file_text(loaded.decode(), chosen))  # the form `fmt --check` expects
    if as_json:
        from stlgan.formula.size import formula_size

        formula = loaded.decode()
        print(
            json.dumps(
                {"formula": to_string(formula), "size": formula_size(formula).as_dict()}, sort_keys=True
            )
        )
    elif output is None:
        print(to_string(loaded.decode(), chosen))
