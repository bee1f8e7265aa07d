"""Option aliases and checks shared by every command, so an option means one thing everywhere.

``--device`` is a :class:`Device` choice checked once (:func:`check_device`) and ``--style`` a
:class:`Style` choice; ``-c/--config`` and ``--set KEY=VALUE`` feed
:func:`stlgan.config.load_config`; ``--steps``/``--epochs`` are documented shortcuts for the
matching ``--set`` override (:func:`overrides`).
"""

from __future__ import annotations

from enum import Enum, StrEnum
from pathlib import Path
from typing import Annotated, Any

import typer

from stlgan.errors import ConfigError


class Device(StrEnum):
    """Where tensors live: the CPU (default, always works) or the CUDA GPU."""

    cpu = "cpu"
    cuda = "cuda"


class Style(str, Enum):  # noqa: UP042 - typer's choices need a str-valued Enum
    """The printer styles (stlgan.formula.printer.STYLES)."""

    ascii = "ascii"
    unicode = "unicode"
    latex = "latex"
    rtamt = "rtamt"
    english = "english"


def style_option(**settings: Any) -> Any:
    """The ``-s, --style`` option of every command that prints formulas, its choices shown."""
    return typer.Option(
        "--style",
        "-s",
        case_sensitive=False,
        metavar="|".join(style.value for style in Style),
        help="Output style (ascii is canonical).",
        **settings,
    )


StyleOpt = Annotated[Style, style_option()]
EnvOpt = Annotated[str, typer.Option("--env", metavar="SYSTEM", help="System name (see `stlgan envs`).")]
DemosEnvOpt = Annotated[
    str | None,
    typer.Option(
        "--env",
        metavar="SYSTEM",
        help="System name (see `stlgan envs`).",
        show_default="the system the demonstrations file names",
    ),
]
SeedOpt = Annotated[
    int, typer.Option("--seed", metavar="SEED", help="Random seed (same seed → same result on the CPU).")
]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print the result as one JSON object on stdout.")]
DeviceOpt = Annotated[
    Device,
    typer.Option(
        "--device",
        metavar="cpu|cuda",
        case_sensitive=False,
        help="Where every network (TLINet and the policy) trains.",
    ),
]
ConfigOpt = Annotated[Path | None, typer.Option("-c", "--config", metavar="PATH", help="YAML config file.")]
SetOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        metavar="KEY=VALUE",
        help="Override one config setting; dotted keys reach into sections (policy.steps=300), "
        "the value is read as YAML. Repeatable; unknown keys are refused.",
    ),
]
StepsOpt = Annotated[
    int | None,
    typer.Option(
        "--steps",
        metavar="N",
        help="Policy training steps (same as --set steps=N).",
        show_default="the config's",
    ),
]
EpochsOpt = Annotated[
    int | None,
    typer.Option(
        "--epochs", metavar="N", help="Training epochs (same as --set epochs=N).", show_default="the config's"
    ),
]
FormulaOpt = Annotated[
    list[Path] | None,
    typer.Option("--formula", metavar="FILE", help="Formula file to satisfy (repeatable; conjoined)."),
]
AddOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--add",
        metavar="FORMULA",
        help="A rule conjoined on the spot (repeatable): a requirement, weighted by policy.rule_weight "
        "(10 unless the config sets it) in the hinge against the learned or --formula conjuncts.",
    ),
]
DemosArg = Annotated[Path, typer.Argument(metavar="DEMOS", help="Demonstrations file (.npz).")]


def overrides(sets: list[str] | None, **shortcuts: Any) -> list[str | tuple[str, Any]]:
    """``--set`` values, then the shortcuts given (``steps=--steps``): a shortcut wins over ``--set``."""
    return [*(sets or []), *((key, value) for key, value in shortcuts.items() if value is not None)]


def one_thread() -> None:
    """Apply the torch thread policy (one thread unless ``STLGAN_TORCH_THREADS``; stlgan.nn.threads)."""
    from stlgan.nn.threads import apply_thread_policy

    apply_thread_policy()


def check_device(device: Device | str) -> str:
    """The device name, after the one availability check (and the thread setting)."""
    import torch

    one_thread()
    name = Device(device).value
    if name == "cuda" and not torch.cuda.is_available():
        raise ConfigError("--device cuda: no CUDA device is available here")
    return name
