"""Commands: generate, envs and plot.

``generate`` writes a demonstrations file of a registered system (experts and negatives), ``envs``
lists the registered systems, ``plot`` draws demonstrations (and a policy's rollouts from the same
starts). Heavy imports (torch, matplotlib) happen inside the functions.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from stlgan.cli._progress import progress_log as _progress  # a bar on a terminal, a line per tenth in pipes
from stlgan.cli.app import app
from stlgan.errors import UsageError

#: Default sizes of ``stlgan generate`` (the paper's data sets).
DEFAULT_SIZES = {
    "navigation": 1000,
    "navigation-ood": 1000,
    "driving": 800,
    "mujoco-pendulum": 1000,
    "mujoco-reacher": 1000,
}


@app.command("generate")
def generate(
    env: Annotated[str, typer.Argument(metavar="SYSTEM", help="System name (see `stlgan envs`).")],
    output: Annotated[
        Path, typer.Option("-o", "--output", metavar="PATH", help="Demonstrations file to write (.npz).")
    ],
    n: Annotated[
        int | None,
        typer.Option(
            "-n",
            metavar="N",
            help="Expert demonstrations (driving: the total, split in quarters).",
            show_default="the paper's size (navigation 1000, driving 800, MuJoCo 1000)",
        ),
    ] = None,
    negatives: Annotated[
        int, typer.Option("--negatives", metavar="N", help="Also add N negatives (labelled -1).")
    ] = 0,
    seed: Annotated[
        int,
        typer.Option(
            "--seed", metavar="SEED", min=0, max=2**63 - 1, help="Random seed: same seed → same file."
        ),
    ] = 0,
    cache: Annotated[
        Path | None,
        typer.Option(
            "--cache",
            metavar="DIR",
            help="MuJoCo systems: PPO expert cache folder.",
            show_default="~/.cache/stlgan/experts",
        ),
    ] = None,
    retrain: Annotated[
        bool,
        typer.Option("--retrain", help="MuJoCo systems: train a new PPO expert, replacing the cached one."),
    ] = False,
    train_more: Annotated[
        int | None,
        typer.Option(
            "--train-more",
            metavar="STEPS",
            help="MuJoCo systems: continue training the cached PPO expert for STEPS more steps "
            "(its weights and observation statistics), replacing it in the cache.",
        ),
    ] = None,
) -> None:
    """Generate demonstrations of a case-study system (reproducible; written atomically)."""
    from stlgan.envs import get_system
    from stlgan.envs.generate import generate_demonstrations
    from stlgan.nn.threads import apply_thread_policy

    apply_thread_policy()  # experts (optimisation, PPO) run torch: one thread policy for all
    system = get_system(env)
    if hasattr(system, "cache_dir"):  # the MuJoCo systems' PPO expert cache (stlgan.envs.mujoco_expert_cache)
        system.cache_dir = None if cache is None else str(cache)
        system.retrain = retrain  # type: ignore[attr-defined]
        system.train_more = train_more  # type: ignore[attr-defined]
    elif cache is not None or retrain or train_more is not None:
        raise UsageError(
            f"--cache, --retrain and --train-more apply to the MuJoCo systems only, not {system.name}"
        )
    size = DEFAULT_SIZES.get(system.name, 100) if n is None else n
    with _progress(f"generating {system.name}") as update:
        update(0, size + negatives)  # the bar's total from the start (not 0/?)
        demos = generate_demonstrations(
            system, size, negatives=negatives, seed=seed, progress=lambda e: update(e.done, e.total)
        )
    from stlgan.data import save_demonstrations

    save_demonstrations(output, demos)
    positives = int((demos.labels == 1).sum())
    print(
        f"wrote {output}: {demos.labels.shape[0]} episodes of {system.name} "
        f"({positives} positive, {demos.labels.shape[0] - positives} negative), T={demos.horizon}",
        file=sys.stderr,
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


@app.command("plot")
def plot(
    demos_path: Annotated[
        Path,
        typer.Argument(
            metavar="DEMOS|RUN_DIR",
            help="Demonstrations file (.npz), or an adversarial run folder: its per-iteration curves.",
        ),
    ],
    output: Annotated[
        Path, typer.Option("-o", "--output", metavar="PATH", help="Figure to write (.png, .pdf or .svg).")
    ],
    policy: Annotated[
        Path | None,
        typer.Option(
            "--policy",
            metavar="POLICY",
            help="Also draw this policy's rollouts from the same starts (a policy file or run folder).",
        ),
    ] = None,
    n: Annotated[
        int,
        typer.Option("-n", metavar="N", help="Episodes to draw (per situation for driving)."),
    ] = 4,
    which: Annotated[
        str, typer.Option("--episodes", metavar="positive|negative|all", help="Which episodes to draw.")
    ] = "positive",
    title: Annotated[str | None, typer.Option("--title", metavar="TEXT", help="Figure title.")] = None,
    env: Annotated[
        str | None,
        typer.Option(
            "--env",
            metavar="SYSTEM",
            help="The system to draw in and roll --policy out in, for a file that names none or "
            "another variant of the same states (see `stlgan envs`). The regions are the file's "
            "own: for navigation-ood's layout, plot a file generated for it.",
            show_default="the system the file names",
        ),
    ] = None,
) -> None:
    """Draw demonstrations (and a policy's rollouts), or an adversarial run's per-iteration curves.

    With a policy, its rollouts from the same starts are drawn too, with the formula it was
    trained for under the panels (and, for driving, that formula's speed limits).
    """
    from stlgan.plots import check_figure_path

    check_figure_path(output)
    if demos_path.is_dir():
        _plot_run_dir(demos_path, output, title, policy)
        return
    if n < 1:
        raise UsageError(f"-n must be a positive number of episodes, got {n}")
    from stlgan.data import load_demonstrations
    from stlgan.envs import get_system
    from stlgan.plots import plot_demonstrations, select_episodes

    demos = load_demonstrations(demos_path)
    name = env or demos.env
    system = get_system(name) if name else None
    if system is None and policy is not None:
        raise UsageError(
            f"{demos_path}: the file names no system, so a policy cannot be rolled out in it; "
            "pass --env SYSTEM"
        )
    situations = system.situations(system.env_from_demos(demos)) if system is not None else None
    rows = select_episodes(demos, n, situations, which)
    policy_states = None
    if policy is not None:
        policy_states = _policy_rollouts(system, policy, demos, rows)
    path = plot_demonstrations(
        demos,
        system,
        output,
        n=n,
        policy_states=policy_states,
        rows=rows,
        title=title,
        formula=_policy_formula(policy) if policy is not None else None,
        formula_label="the policy's formula",
    )
    print(f"wrote {path}", file=sys.stderr)


def _plot_run_dir(run_dir: Path, output: Path, title: str | None, policy: Path | None) -> None:
    """``stlgan plot RUN_DIR``: the adversarial run's per-iteration curves."""
    from stlgan.plots import plot_run
    from stlgan.runs import is_run_dir

    if not is_run_dir(run_dir):
        raise UsageError(
            f"{run_dir}: a folder without run.json; plot takes a demonstrations file (.npz) "
            "or an adversarial run folder"
        )
    if policy is not None:
        raise UsageError("--policy draws rollouts over demonstrations; give a .npz file, not a run folder")
    path = plot_run(run_dir, output, title=title)
    print(f"wrote {path}", file=sys.stderr)


def _policy_formula(policy_path: Path) -> Any:
    """The formula a policy was trained for, from its metadata (None when it records none).

    ``train-policy`` and ``finetune`` record their ``objective``, an adversarial iteration its
    ``formula``; a behavioural-cloning policy has neither.
    """
    from stlgan.formula import parse
    from stlgan.nn.policy import load_policy
    from stlgan.runs import resolve_policy_path

    meta = load_policy(resolve_policy_path(policy_path))[1]
    text = meta.get("formula") or meta.get("objective")
    return parse(text) if isinstance(text, str) else None


def _policy_rollouts(system: Any, policy_path: Path, demos: Any, rows: dict[str, Any]) -> Any:
    """The policy's agent trajectories from the demos' initial states and environments (all rows)."""
    import numpy as np
    import torch

    from stlgan.envs.rollout import load_policy_for, rollout
    from stlgan.nn.threads import apply_thread_policy

    apply_thread_policy()
    policy, _, _ = load_policy_for(policy_path, system)  # an ArtifactError: exit 2 at the boundary
    index = np.concatenate(list(rows.values()))
    states = np.zeros(demos.states.shape[:2] + (system.n_agent,))
    with torch.no_grad():
        x_ag, _, _ = rollout(
            system, policy, system.agent_initial_from_demos(demos)[index], system.env_from_demos(demos)[index]
        )
    states[index] = x_ag.numpy()
    return states
