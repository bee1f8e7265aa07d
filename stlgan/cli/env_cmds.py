"""Commands: generate, envs and plot.

``generate`` writes a demonstrations file of a registered system (experts and negatives), ``envs``
lists the registered systems, ``plot`` draws demonstrations (and a policy's rollouts from the same
starts, through :func:`stlgan.pipelines.figures.plot_file`). Heavy imports (torch, matplotlib)
happen inside the functions.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from stlgan.cli._progress import note, progress_log
from stlgan.cli.app import app

SystemArg = Annotated[str, typer.Argument(metavar="SYSTEM", help="System name (see `stlgan envs`).")]
DemosOutputOpt = Annotated[
    Path, typer.Option("-o", "--output", metavar="PATH", help="Demonstrations file to write (.npz).")
]
SizeOpt = Annotated[
    int | None,
    typer.Option(
        "-n",
        metavar="N",
        help="Expert demonstrations (driving: the total, split in quarters).",
        show_default="the paper's size (navigation 1000, driving 800, MuJoCo 1000)",
    ),
]
NegativesOpt = Annotated[
    int, typer.Option("--negatives", metavar="N", help="Also add N negatives (labelled -1).")
]
FileSeedOpt = Annotated[
    int,
    typer.Option("--seed", metavar="SEED", min=0, max=2**63 - 1, help="Random seed: same seed → same file."),
]
CacheOpt = Annotated[
    Path | None,
    typer.Option(
        "--cache",
        metavar="DIR",
        help="MuJoCo systems: PPO expert cache folder.",
        show_default="~/.cache/stlgan/experts",
    ),
]
RetrainOpt = Annotated[
    bool, typer.Option("--retrain", help="MuJoCo systems: train a new PPO expert, replacing the cached one.")
]
TrainMoreOpt = Annotated[
    int | None,
    typer.Option(
        "--train-more",
        metavar="STEPS",
        help="MuJoCo systems: continue training the cached PPO expert for STEPS more steps "
        "(its weights and observation statistics), replacing it in the cache.",
    ),
]


@app.command("generate")
def generate(
    env: SystemArg, output: DemosOutputOpt, n: SizeOpt = None, negatives: NegativesOpt = 0,
    seed: FileSeedOpt = 0, cache: CacheOpt = None, retrain: RetrainOpt = False,
    train_more: TrainMoreOpt = None,
) -> None:  # fmt: skip
    """Generate demonstrations of a case-study system (reproducible; written atomically)."""
    from stlgan.envs import get_system
    from stlgan.envs.generate import configure_expert, generate_file
    from stlgan.nn.threads import apply_thread_policy

    apply_thread_policy()  # experts (optimisation, PPO) run torch: one thread policy for all
    system = get_system(env)
    configure_expert(system, cache=cache, retrain=retrain, train_more=train_more)
    with progress_log(f"generating {system.name}") as update:
        demos = generate_file(
            system, output, n, negatives=negatives, seed=seed, progress=lambda e: update(e.done, e.total)
        )
    positives = int((demos.labels == 1).sum())
    note(
        f"wrote {output}: {demos.labels.shape[0]} episodes of {system.name} "
        f"({positives} positive, {demos.labels.shape[0] - positives} negative), T={demos.horizon}"
    )


@app.command("envs")
def envs(
    as_json: Annotated[bool, typer.Option("--json", help="Print the systems as one JSON object.")] = False,
) -> None:
    """List the registered systems: name, description, horizon and features."""
    from stlgan.envs import describe_systems

    systems = describe_systems()
    if as_json:
        print(json.dumps({"systems": systems}))
        return
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    table = Table(title="stlgan systems")
    for column in ("name", "description", "T", "dt", "features", "controls"):
        table.add_column(column, overflow="fold")
    for info in systems:
        table.add_row(
            escape(info["name"]),
            escape(info["description"]),
            str(info["horizon"]),
            f"{info['dt']:g}",
            ", ".join(info["features"]),
            ", ".join(info["controls"]),
        )
    Console().print(table)


PlotSourceArg = Annotated[
    Path,
    typer.Argument(
        metavar="DEMOS|RUN_DIR",
        help="Demonstrations file (.npz), or an adversarial run folder: its per-iteration curves.",
    ),
]
FigureOpt = Annotated[
    Path, typer.Option("-o", "--output", metavar="PATH", help="Figure to write (.png, .pdf or .svg).")
]
PlotPolicyOpt = Annotated[
    Path | None,
    typer.Option(
        "--policy",
        metavar="POLICY",
        help="Also draw this policy's rollouts from the same starts (a policy file or run folder).",
    ),
]
DrawnOpt = Annotated[
    int, typer.Option("-n", metavar="N", help="Episodes to draw (per situation for driving).")
]
WhichOpt = Annotated[
    str, typer.Option("--episodes", metavar="positive|negative|all", help="Which episodes to draw.")
]
TitleOpt = Annotated[str | None, typer.Option("--title", metavar="TEXT", help="Figure title.")]
PlotEnvOpt = Annotated[
    str | None,
    typer.Option(
        "--env",
        metavar="SYSTEM",
        help="The system to draw in and roll --policy out in, for a file that names none or "
        "another variant of the same states (see `stlgan envs`). The regions are the file's "
        "own: for navigation-ood's layout, plot a file generated for it.",
        show_default="the system the file names",
    ),
]


@app.command("plot")
def plot(
    demos_path: PlotSourceArg, output: FigureOpt, policy: PlotPolicyOpt = None, n: DrawnOpt = 4,
    which: WhichOpt = "positive", title: TitleOpt = None, env: PlotEnvOpt = None,
) -> None:  # fmt: skip
    """Draw demonstrations (and a policy's rollouts), or an adversarial run's per-iteration curves.

    With a policy, its rollouts from the same starts are drawn too, with the formula it was
    trained for under the panels (and, for driving, that formula's speed limits).
    """
    from stlgan.pipelines.figures import plot_file

    path = plot_file(demos_path, output, policy=policy, n=n, which=which, title=title, env=env)
    note(f"wrote {path}")
