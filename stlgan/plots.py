"""Figures of demonstrations and policy rollouts (matplotlib, Agg backend: no display needed).

- navigation systems: episodes in the plane, one panel each, goals and obstacle drawn to scale
  (paper figs. 3 and 6): the expert's path and, when given, the policy's from the same start;
- driving: positions over time of the ego and the other vehicle, one panel for the episodes with
  a pedestrian and one for those without (paper figs. 4b and 7);
- any other system: every feature over time.

matplotlib is an optional dependency (``pip install stlgan[plot]``).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from stlgan.artifacts import atomic_open
from stlgan.errors import StlganError

FORMATS = (".png", ".pdf", ".svg")
EXPERT_COLOUR = "tab:green"
POLICY_COLOUR = "tab:blue"
OTHER_COLOUR = "tab:orange"
NEGATIVE_COLOUR = "tab:purple"


def _pyplot() -> Any:
    try:
        import matplotlib
    except ImportError as exc:
        raise StlganError("plotting needs matplotlib: pip install stlgan[plot]") from exc
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def check_figure_path(path: str | os.PathLike[str]) -> Path:
    """``path`` if it ends in a supported figure format, else a clear :class:`StlganError`."""
    target = Path(path)
    if target.suffix.lower() not in FORMATS:
        raise StlganError(
            f"{target}: unsupported figure format {target.suffix!r}; use one of {', '.join(FORMATS)}"
        )
    return target


#: Which episodes ``select_episodes`` draws from.
LABEL_CHOICES = ("positive", "negative", "all")


def select_episodes(
    demos: Any, n: int, situations: dict[str, np.ndarray] | None = None, which: str = "positive"
) -> dict[str, np.ndarray]:
    """Row indices to plot: the first ``n`` episodes of kind ``which`` per situation.

    ``which`` is ``"positive"`` (falls back to every episode when there is no positive),
    ``"negative"`` or ``"all"``.
    """
    if which not in LABEL_CHOICES:
        raise StlganError(f"unknown episode kind {which!r}; expected one of {', '.join(LABEL_CHOICES)}")
    if which == "all":
        pool = np.arange(demos.labels.shape[0])
    else:
        pool = np.flatnonzero(demos.labels == (1 if which == "positive" else -1))
        if pool.size == 0 and which == "positive":
            pool = np.arange(demos.labels.shape[0])
        elif pool.size == 0:
            raise StlganError("the demonstrations have no negative episodes to draw")
    if situations is None:
        return {"all": pool[:n]}
    return {name: pool[mask[pool]][:n] for name, mask in situations.items()}


def plot_demonstrations(
    demos: Any,
    system: Any,
    path: str | os.PathLike[str],
    *,
    n: int = 4,
    policy_states: np.ndarray | None = None,
    rows: dict[str, np.ndarray] | None = None,
    title: str | None = None,
) -> Path:
    """Draw episodes of ``demos`` (and optionally policy rollouts) and save the figure atomically.

    Args:
        demos: a :class:`stlgan.data.Demonstrations` with states of ``system``.
        system: the :class:`stlgan.envs.base.System` the demonstrations come from (or None).
        path: output file, ``.png``, ``.pdf`` or ``.svg``.
        n: episodes per panel group (navigation: panels; driving: curves per situation).
        policy_states: agent trajectories ``[N, T+1, n_a]`` of a policy from the same starts as the
            rows in ``rows`` (aligned with ``demos``' rows), or None.
        rows: which rows to draw per situation (default :func:`select_episodes`).
        title: figure title.

    Returns:
        The path written.
    """
    target = check_figure_path(path)
    plt = _pyplot()
    name = getattr(system, "name", "")
    if rows is None:
        situations = system.situations(system.env_from_demos(demos)) if system is not None else None
        rows = select_episodes(demos, n, situations)
    if system is not None and name.startswith("navigation"):
        fig = _navigation_figure(plt, demos, system, rows, policy_states)
    elif system is not None and name == "driving":
        fig = _driving_figure(plt, demos, system, rows, policy_states)
    else:
        fig = _features_figure(plt, demos, rows)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    with atomic_open(target, "wb") as handle:
        fig.savefig(handle, format=target.suffix.lower().lstrip("."), dpi=150)
    plt.close(fig)
    return target


def _navigation_figure(
    plt: Any, demos: Any, system: Any, rows: dict[str, np.ndarray], policy_states: Any
) -> Any:
    from matplotlib.patches import Circle

    from stlgan.envs.navigation import RADIUS

    index = np.concatenate(list(rows.values()))
    cols = min(len(index), 3) or 1
    lines = max(math.ceil(len(index) / cols), 1)
    fig, axes = plt.subplots(lines, cols, figsize=(4.2 * cols, 3.0 * lines), squeeze=False)
    env = system.env_from_demos(demos)
    x_ag = demos.states[:, :, : system.n_agent]
    for ax in axes.flat[len(index) :]:
        ax.set_visible(False)
    for ax, row in zip(axes.flat, index, strict=False):
        regions = env[row, 0]
        g1_first = np.hypot(*(regions[0:2] - x_ag[row, 0, :2])) <= np.hypot(
            *(regions[2:4] - x_ag[row, 0, :2])
        )
        goals = [(regions[0:2], "g1" if g1_first else "g2"), (regions[2:4], "g2" if g1_first else "g1")]
        for centre, label in goals:
            ax.add_patch(Circle(centre, RADIUS, color="tab:green", alpha=0.25))
            ax.annotate(label, centre, ha="center", va="center", fontsize=9)
        ax.add_patch(Circle(regions[4:6], RADIUS, color="tab:red", alpha=0.35))
        ax.annotate("obs", regions[4:6], ha="center", va="center", fontsize=9)
        ax.axhspan(-0.5, 0.0, color="grey", alpha=0.2)
        ax.axhspan(4.0, 4.5, color="grey", alpha=0.2)
        label, colour = ("expert", EXPERT_COLOUR) if demos.labels[row] == 1 else ("negative", NEGATIVE_COLOUR)
        ax.plot(x_ag[row, :, 0], x_ag[row, :, 1], "o-", ms=2.5, color=colour, label=label)
        if policy_states is not None:
            ax.plot(
                policy_states[row, :, 0],
                policy_states[row, :, 1],
                "o-",
                ms=2.5,
                color=POLICY_COLOUR,
                label="policy",
            )
        ax.plot(*x_ag[row, 0, :2], "k^", ms=6)
        paths = [x_ag[row, :, :2]] + ([] if policy_states is None else [policy_states[row, :, :2]])
        points = np.concatenate(paths)
        # the workspace, grown to show paths that leave it
        ax.set_xlim(min(0.5, points[:, 0].min() - 0.2), max(7.0, points[:, 0].max() + 0.2))
        ax.set_ylim(min(-0.5, points[:, 1].min() - 0.2), max(4.5, points[:, 1].max() + 0.2))
        ax.set_aspect("equal")
        ax.set_title(f"episode {row}", fontsize=9)
        ax.set_xlabel("p_x")
        ax.set_ylabel("p_y")
    axes.flat[0].legend(loc="upper left", fontsize=8)
    return fig


def _driving_figure(
    plt: Any, demos: Any, system: Any, rows: dict[str, np.ndarray], policy_states: Any
) -> Any:
    from stlgan.envs.driving import CROSSWALK

    fig, axes = plt.subplots(len(rows), 1, figsize=(7.0, 3.0 * len(rows)), squeeze=False, sharex=True)
    time = np.arange(system.horizon + 1) * system.dt
    for ax, (situation, index) in zip(axes[:, 0], rows.items(), strict=True):
        labelled: set[str] = set()  # one legend entry per kind of curve
        for k, row in enumerate(index):
            first = k == 0
            ax.plot(
                time, demos.states[row, :, 2], color=OTHER_COLOUR, label="other vehicle" if first else None
            )
            positive = demos.labels[row] == 1
            label, colour = (
                ("ego (expert)", EXPERT_COLOUR) if positive else ("ego (negative)", NEGATIVE_COLOUR)
            )
            ax.plot(time, demos.states[row, :, 0], color=colour, label=None if label in labelled else label)
            labelled.add(label)
            if policy_states is not None:
                ax.plot(
                    time,
                    policy_states[row, :, 0],
                    color=POLICY_COLOUR,
                    label="ego (policy)" if first else None,
                )
        ax.axhline(CROSSWALK, color="grey", ls="--", lw=1, label="crosswalk")
        top = max(ax.get_ylim()[1], CROSSWALK + 4.0)  # keep the crosswalk line off the frame
        ax.set_ylim(top=top)
        ax.set_title("pedestrian" if situation == "pedestrian" else "no pedestrian", fontsize=10)
        ax.set_ylabel("position (m)")
        ax.legend(loc="upper left", fontsize=8)
    axes[-1, 0].set_xlabel("time (s)")
    return fig


def _features_figure(plt: Any, demos: Any, rows: dict[str, np.ndarray]) -> Any:
    index = np.concatenate(list(rows.values()))
    names = demos.feature_names
    fig, axes = plt.subplots(len(names), 1, figsize=(7.0, 1.8 * len(names)), squeeze=False, sharex=True)
    for ax, (d, feature) in zip(axes[:, 0], enumerate(names), strict=True):
        for row in index:
            ax.plot(
                demos.features[row, :, d], color=EXPERT_COLOUR if demos.labels[row] == 1 else "tab:red", lw=1
            )
        ax.set_ylabel(feature)
    axes[-1, 0].set_xlabel("step")
    return fig


#: The per-iteration curves of a sweep, in panel order, with their axis labels.
SWEEP_CURVES = (
    ("success_rate", "success rate"),
    ("val_mcr", "validation MCR"),
    ("conjuncts", "conjuncts in the formula"),
    ("dtw_score", "DTW score (higher: closer to the expert)"),
)


def plot_sweep_curves(curves: dict[str, dict[str, list[list[float]]]], path: str | os.PathLike[str]) -> Path:
    """Per-iteration curves of a sweep: one panel per metric, one line (mean ± std band) per setting.

    Args:
        curves: ``{setting label: {metric: [per-seed list of per-iteration values]}}``, as
            :func:`stlgan.sweep.iteration_curves` returns; seeds of unequal length are cut to
            the shortest.
        path: output file, ``.png``, ``.pdf`` or ``.svg``.

    Returns:
        The path written.
    """
    target = check_figure_path(path)
    if not curves:
        raise StlganError("no per-iteration metrics to draw (the sweep has no finished adversarial trial)")
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(SWEEP_CURVES), figsize=(4.2 * len(SWEEP_CURVES), 3.4))
    for axis, (metric, ylabel) in zip(axes, SWEEP_CURVES, strict=True):
        for label, series in curves.items():
            runs = [values for values in series.get(metric, []) if values]
            if not runs:
                continue
            length = min(len(values) for values in runs)
            table = np.array([values[:length] for values in runs], dtype=float)
            mean, std = np.nanmean(table, axis=0), np.nanstd(table, axis=0)
            steps = np.arange(1, length + 1)
            axis.plot(steps, mean, marker="o", markersize=3, label=f"{label} ({len(runs)} seeds)")
            axis.fill_between(steps, mean - std, mean + std, alpha=0.2)
        axis.set_xlabel("iteration")
        axis.set_ylabel(ylabel)
        axis.grid(alpha=0.3)
    axes[0].legend(fontsize="small")
    fig.tight_layout()
    with atomic_open(target, "wb") as handle:
        fig.savefig(handle, format=target.suffix.lower().lstrip("."), dpi=150)
    plt.close(fig)
    return target
