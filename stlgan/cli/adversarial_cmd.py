"""Command: adversarial — the generative adversarial loop (and, on MuJoCo, the learned-dynamics method).

Parses the options, makes one library call (:func:`stlgan.train.commands.adversarial`) and prints
the run (:mod:`stlgan.cli._loop_display`). torch and the trainers load when the command runs.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from stlgan.cli._loop_display import loop_display, print_run
from stlgan.cli._options import (
    AddOpt,
    ConfigOpt,
    DemosArg,
    DemosEnvOpt,
    Device,
    DeviceOpt,
    JsonOpt,
    SeedOpt,
    SetOpt,
    check_device,
    overrides,
)
from stlgan.cli.app import app

RunDirOpt = Annotated[Path, typer.Option("-o", "--output", metavar="PATH", help="Run folder to write.")]
IterationsOpt = Annotated[
    int | None,
    typer.Option(
        "--iterations",
        metavar="N",
        help="Number of iterations (same as --set iterations=N).",
        show_default="the config's",
    ),
]
ResumeOpt = Annotated[bool, typer.Option("--resume", help="Continue the run in the folder.")]
RefitEveryOpt = Annotated[
    int | None,
    typer.Option(
        "--refit-every",
        metavar="N",
        help="Learned dynamics: refit the model on the policy's real rollouts every N iterations.",
        show_default="never",
    ),
]
RealRolloutsOpt = Annotated[
    int | None,
    typer.Option(
        "--real-rollouts", metavar="N", help="Learned dynamics: real episodes per refit.", show_default="100"
    ),
]
ExplorationOpt = Annotated[
    int | None,
    typer.Option(
        "--exploration-episodes",
        metavar="N",
        help="Learned dynamics: random-control episodes in every fit.",
        show_default="200",
    ),
]
SelectionEpisodesOpt = Annotated[
    int | None,
    typer.Option(
        "--selection-episodes",
        metavar="N",
        help="Learned dynamics: choose best/ by real-simulator DTW from N demonstrations' "
        "first states (0: on the learned model).",
        show_default="200",
    ),
]
DynamicsEpochsOpt = Annotated[
    int | None,
    typer.Option(
        "--dynamics-epochs", metavar="N", help="Learned dynamics: epochs of each fit.", show_default="30"
    ),
]


@app.command("adversarial")
def adversarial_cmd(
    demos_path: DemosArg, output: RunDirOpt, env: DemosEnvOpt = None, config: ConfigOpt = None,
    set_: SetOpt = None,
    iterations: IterationsOpt = None, add: AddOpt = None, seed: SeedOpt = 0, resume: ResumeOpt = False,
    refit_every: RefitEveryOpt = None, real_rollouts: RealRolloutsOpt = None,
    exploration_episodes: ExplorationOpt = None, selection_episodes: SelectionEpisodesOpt = None,
    dynamics_epochs: DynamicsEpochsOpt = None, device: DeviceOpt = Device.cpu, as_json: JsonOpt = False,
) -> None:  # fmt: skip
    """The generative adversarial loop: infer a formula, train a policy, repeat; best/ holds one iteration.

    On a system with learned dynamics (mujoco-*) it is the whole method: the model is fitted on
    the demonstrations and random-control episodes, refitted on the policy's real rollouts every
    --refit-every iterations, and best/ is chosen in the real simulator.
    """
    from stlgan.train.commands import DynamicsOptions, adversarial, adversarial_config, resolve_system

    system, target = resolve_system(env, demos_path), check_device(device)
    cfg = adversarial_config(
        config, overrides(set_, iterations=iterations), resume=resume, system=system.name
    )
    options = DynamicsOptions(
        refit_every, real_rollouts, exploration_episodes, selection_episodes, dynamics_epochs
    )
    with loop_display() as progress:
        result = adversarial(
            system, demos_path, output, config=cfg, iterations=iterations, add=add, seed=seed,
            resume=resume, dynamics=options, device=target, progress=progress,
        )  # fmt: skip
    print_run(output, result, as_json)
