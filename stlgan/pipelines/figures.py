"""``stlgan plot``: a demonstrations file (and a policy's rollouts), or a run folder's curves.

:func:`plot_file` reads what to draw, rolls a policy out from the same starts when one is given,
and saves the figure through :mod:`stlgan.plots`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from stlgan import plots
from stlgan.data import Demonstrations, load_demonstrations
from stlgan.envs import get_system
from stlgan.envs.rollout import load_policy_for, rollout
from stlgan.errors import UsageError
from stlgan.formula import Formula, parse
from stlgan.nn.policy import load_policy
from stlgan.nn.threads import apply_thread_policy
from stlgan.runs import is_run_dir, resolve_policy_path


def plot_file(
    source: str | os.PathLike[str],
    output: str | os.PathLike[str],
    *,
    policy: str | os.PathLike[str] | None = None,
    n: int = 4,
    which: str = "positive",
    title: str | None = None,
    env: str | None = None,
) -> Path:
    """Draw ``source`` into ``output`` (``.png``, ``.pdf`` or ``.svg``, written atomically).

    Args:
        source: a demonstrations file, or an adversarial run folder (its per-iteration curves).
        policy: also draw this policy's rollouts (a policy file or run folder) from the same
            starts, with the formula it was trained for under the panels.
        n: episodes to draw (per situation for driving).
        which: ``positive``, ``negative`` or ``all`` episodes.
        title: the figure's title.
        env: the system to draw in and roll the policy out in (default: the one the file names).

    Returns:
        The path written.

    Raises:
        UsageError: options that do not fit the source (``-n`` below 1, a policy over a run
            folder or over a file that names no system, a folder that is no run).
    """
    plots.check_figure_path(output)
    if Path(source).is_dir():
        return _plot_run(Path(source), output, title, policy)
    if n < 1:
        raise UsageError(f"-n must be a positive number of episodes, got {n}")
    demos = load_demonstrations(source)
    name = env or demos.env
    system = get_system(name) if name else None
    if system is None and policy is not None:
        raise UsageError(
            f"{source}: the file names no system, so a policy cannot be rolled out in it; pass --env SYSTEM"
        )
    situations = system.situations(system.env_from_demos(demos)) if system is not None else None
    rows = plots.select_episodes(demos, n, situations, which)
    return plots.plot_demonstrations(
        demos,
        system,
        output,
        n=n,
        policy_states=None if policy is None else policy_rollouts(system, policy, demos, rows),
        rows=rows,
        title=title,
        formula=None if policy is None else trained_formula(policy),
        formula_label="the policy's formula",
    )


def _plot_run(run_dir: Path, output: str | os.PathLike[str], title: str | None, policy: Any) -> Path:
    """``stlgan plot RUN_DIR``: the adversarial run's per-iteration curves."""
    if not is_run_dir(run_dir):
        raise UsageError(
            f"{run_dir}: a folder without run.json; plot takes a demonstrations file (.npz) "
            "or an adversarial run folder"
        )
    if policy is not None:
        raise UsageError("--policy draws rollouts over demonstrations; give a .npz file, not a run folder")
    return plots.plot_run(run_dir, output, title=title)


def trained_formula(policy_path: str | os.PathLike[str]) -> Formula | None:
    """The formula a policy was trained for, from its metadata (None when it records none).

    ``train-policy`` and ``finetune`` record their ``objective``, an adversarial iteration its
    ``formula``; a behavioural-cloning policy has neither.
    """
    meta = load_policy(resolve_policy_path(policy_path))[1]
    text = meta.get("formula") or meta.get("objective")
    return parse(text) if isinstance(text, str) else None


def policy_rollouts(
    system: Any, policy_path: str | os.PathLike[str], demos: Demonstrations, rows: dict[str, np.ndarray]
) -> np.ndarray:
    """The policy's agent trajectories ``[N, T+1, n_a]`` from the demos' initial states and
    environments, at the rows drawn (zeros elsewhere).

    Raises:
        ArtifactError: no policy there, or one that does not fit ``system``.
    """
    apply_thread_policy()
    policy, _, _ = load_policy_for(policy_path, system)
    index = np.concatenate(list(rows.values()))
    states = np.zeros(system.states_from_demos(demos).shape[:2] + (system.n_agent,))
    with torch.no_grad():
        x_ag, _, _ = rollout(
            system, policy, system.agent_initial_from_demos(demos)[index], system.env_from_demos(demos)[index]
        )
    states[index] = x_ag.numpy()
    return states
