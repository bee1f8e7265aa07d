"""Figures of demonstrations and policy rollouts, drawn the way the system asks (:attr:`System.figure
<stlgan.envs.base.System.figure>`):

- ``"plane"`` (the navigation systems): episodes in the plane, one panel each, goals and obstacle
  drawn to scale (paper figs. 3 and 6): the expert's path and, when given, the policy's from the
  same start;
- ``"road"`` (driving): positions and speeds over time of the ego and the other vehicle, one row for
  the episodes with a pedestrian and one for those without (paper figs. 4b and 7); the speed panels
  draw the upper bounds on ``v_eg`` that a given formula imposes (an edited speed limit);
- ``"features"`` (any other system): every feature over time.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from stlgan.errors import StlganError
from stlgan.formula import to_string
from stlgan.formula.ast import Always, And, Formula, Predicate
from stlgan.plots.figure import (
    EXPERT_COLOUR,
    NEGATIVE_COLOUR,
    OTHER_COLOUR,
    POLICY_COLOUR,
    check_figure_path,
    finish,
    grid_shape,
    pyplot,
    save,
)

if TYPE_CHECKING:  # types only: drawing needs neither torch nor the systems
    from stlgan.data import Demonstrations
    from stlgan.envs.base import System

__all__ = [
    "LABEL_CHOICES",
    "demonstrations_figure",
    "plot_demonstrations",
    "select_episodes",
    "upper_bounds",
]

#: Which episodes ``select_episodes`` draws from.
LABEL_CHOICES = ("positive", "negative", "all")


def select_episodes(
    demos: Demonstrations, n: int, situations: dict[str, np.ndarray] | None = None, which: str = "positive"
) -> dict[str, np.ndarray]:
    """Row indices to plot: the first ``n`` episodes of kind ``which`` per situation.

    ``which`` is ``"positive"`` (falls back to every episode when there is no positive),
    ``"negative"`` or ``"all"``: both classes, ``ceil(n/2)`` positives and the rest negatives
    (per situation), the other class filling in where one has too few.
    """
    if which not in LABEL_CHOICES:
        raise StlganError(f"unknown episode kind {which!r}; expected one of {', '.join(LABEL_CHOICES)}")
    if which == "all":
        labels = np.asarray(demos.labels)
        masks = situations if situations is not None else {"all": np.ones(labels.shape[0], dtype=bool)}
        return {name: _both_classes(labels, np.asarray(mask, dtype=bool), n) for name, mask in masks.items()}
    else:
        pool = np.flatnonzero(demos.labels == (1 if which == "positive" else -1))
        if pool.size == 0 and which == "positive":
            pool = np.arange(demos.labels.shape[0])
        elif pool.size == 0:
            raise StlganError("the demonstrations have no negative episodes to draw")
    if situations is None:
        return {"all": pool[:n]}
    return {name: pool[mask[pool]][:n] for name, mask in situations.items()}


def _both_classes(labels: np.ndarray, mask: np.ndarray, n: int) -> np.ndarray:
    """Up to ``n`` rows of ``mask``: half positives (rounded up), half negatives, positives first."""
    positives = np.flatnonzero(mask & (labels == 1))
    negatives = np.flatnonzero(mask & (labels == -1))
    n_pos = min(positives.size, max(n - negatives.size, (n + 1) // 2))
    n_neg = min(negatives.size, n - n_pos)
    return np.concatenate([positives[:n_pos], negatives[:n_neg]])


def upper_bounds(formula: Formula, signal: str) -> list[tuple[int, int, float, str]]:
    """The upper bounds on ``signal`` that ``formula`` imposes at every step of a window.

    Conjuncts reached from the top through ``&`` only (a bound inside ``|``, ``->`` or ``!`` does
    not always apply) of the form ``G[a,b] (c·signal <= u)`` (or ``<``, ``c > 0``), also inside a
    conjunction under the ``G``, give ``(a, b, u / c, text)``. An unbounded ``G`` gives
    ``b = -1``: to the end of the episode.
    """

    def conjuncts(node: Any) -> list[Any]:
        if isinstance(node, And):
            return [part for operand in node.operands for part in conjuncts(operand)]
        return [node]

    bounds: list[tuple[int, int, float, str]] = []
    for part in conjuncts(formula):
        if not isinstance(part, Always):
            continue
        start, end = (part.interval.start, part.interval.end) if part.interval is not None else (0, -1)
        for atom in conjuncts(part.child):
            if (
                isinstance(atom, Predicate)
                and atom.names == (signal,)
                and not atom.is_greater
                and atom.terms[0][0] > 0
            ):
                bound = atom.bound / atom.terms[0][0]
                bounds.append((start, end, bound, to_string(atom, "unicode")))
    return bounds


def plot_demonstrations(
    demos: Demonstrations,
    system: System | None,
    path: str | os.PathLike[str],
    *,
    n: int = 4,
    policy_states: np.ndarray | None = None,
    rows: dict[str, np.ndarray] | None = None,
    title: str | None = None,
    summary: str | None = None,
    formula: Formula | None = None,
    formula_label: str = "formula",
) -> Path:
    """Draw :func:`demonstrations_figure` and save it atomically to ``path`` (``.png``, ``.pdf``, ``.svg``).

    Returns:
        The path written.
    """
    target = check_figure_path(path)
    fig = demonstrations_figure(
        demos,
        system,
        n=n,
        policy_states=policy_states,
        rows=rows,
        title=title,
        summary=summary,
        formula=formula,
        formula_label=formula_label,
    )
    return save(fig, target)


def demonstrations_figure(
    demos: Demonstrations,
    system: System | None,
    *,
    n: int = 4,
    policy_states: np.ndarray | None = None,
    rows: dict[str, np.ndarray] | None = None,
    title: str | None = None,
    summary: str | None = None,
    formula: Formula | None = None,
    formula_label: str = "formula",
) -> Any:
    """The matplotlib figure of episodes of ``demos`` (and optionally a policy's rollouts).

    Args:
        demos: a :class:`stlgan.data.Demonstrations` with states of ``system``.
        system: the :class:`stlgan.envs.base.System` the demonstrations come from (or None).
        n: episodes per panel group (navigation: panels; driving: curves per situation).
        policy_states: agent trajectories ``[N, T+1, n_a]`` of a policy from the same starts as the
            rows in ``rows`` (aligned with ``demos``' rows), or None.
        rows: which rows to draw per situation (default :func:`select_episodes`).
        title: figure title.
        summary: a line under the title (e.g. success rates).
        formula: a :class:`stlgan.formula.Formula` the figure is about: written under the panels
            (wrapped between its conjuncts) and, for driving, its upper bounds on ``v_eg``
            (:func:`upper_bounds`) drawn in the speed panels.
        formula_label: what to call it under the panels (e.g. "learned formula").
    """
    plt = pyplot()
    if rows is None:
        situations = system.situations(system.env_from_demos(demos)) if system is not None else None
        rows = select_episodes(demos, n, situations)
    if system is not None and system.figure == "plane":
        fig = _plane_figure(plt, demos, system, rows, policy_states)
    elif system is not None and system.figure == "road":
        fig = _road_figure(plt, demos, system, rows, policy_states, formula)
    else:
        fig = _features_figure(plt, demos, rows)
    finish(fig, title, summary, formula, formula_label)
    return fig


def _plane_figure(
    plt: Any, demos: Demonstrations, system: System, rows: dict[str, np.ndarray], policy_states: Any
) -> Any:
    """One panel per episode: the agent's path among the goal and obstacle discs (x, y columns of
    the agent state; regions ``(goal, goal, obstacle)`` centres from the environment state)."""
    from matplotlib.patches import Circle  # the optional plot extra

    radius = system.params()["radius"]
    index = np.concatenate(list(rows.values()))
    lines, cols = grid_shape(len(index))
    fig, axes = plt.subplots(lines, cols, figsize=(4.2 * cols, 3.5 * lines), squeeze=False)
    env = system.env_from_demos(demos)
    x_ag = system.states_from_demos(demos)[:, :, : system.n_agent]
    for ax in axes.flat[len(index) :]:
        ax.set_visible(False)
    for ax, row in zip(axes.flat, index, strict=False):
        regions = env[row, 0]
        g1_first = np.hypot(*(regions[0:2] - x_ag[row, 0, :2])) <= np.hypot(
            *(regions[2:4] - x_ag[row, 0, :2])
        )
        goals = [(regions[0:2], "g1" if g1_first else "g2"), (regions[2:4], "g2" if g1_first else "g1")]
        for centre, label in goals:
            ax.add_patch(Circle(centre, radius, color="tab:green", alpha=0.25))
            ax.annotate(label, centre, ha="center", va="center", fontsize=9)
        ax.add_patch(Circle(regions[4:6], radius, color="tab:red", alpha=0.35))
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
        ax.set_title(f"episode {row}" + ("" if demos.labels[row] == 1 else " (negative)"), fontsize=9)
    # axis names on the outer panels only, so a label never runs into the title below it
    for k, ax in enumerate(axes.flat[: len(index)]):
        if k + cols >= len(index):
            ax.set_xlabel("p_x")
        if k % cols == 0:
            ax.set_ylabel("p_y")
    entries: dict[str, Any] = {}
    for ax in axes.flat[: len(index)]:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            entries.setdefault(label, handle)
    axes.flat[0].legend(list(entries.values()), list(entries), loc="upper left", fontsize=8)
    return fig


def _curve(
    ax: Any, time: np.ndarray, labelled: set[str], values: Any, colour: str, label: str, **style: Any
) -> None:
    """Plot one curve, named in the legend unless its label is in ``labelled`` (named already)."""
    ax.plot(time, values, color=colour, label=None if label in labelled else label, **style)


def _road_figure(
    plt: Any,
    demos: Demonstrations,
    system: System,
    rows: dict[str, np.ndarray],
    policy_states: Any,
    formula: Formula | None = None,
) -> Any:
    """One row per situation: positions (left) and speeds (right) over time."""
    crosswalk = system.params()["crosswalk"]
    fig, axes = plt.subplots(len(rows), 2, figsize=(11.0, 3.0 * len(rows)), squeeze=False, sharex=True)
    time = np.arange(system.horizon + 1) * system.dt
    states = system.states_from_demos(demos)
    limits = upper_bounds(formula, "v_eg") if formula is not None else []
    for (pos_ax, vel_ax), (situation, index) in zip(axes, rows.items(), strict=True):
        labelled: set[str] = set()  # one legend entry per kind of curve
        for row in index:
            positive = demos.labels[row] == 1
            label, colour = (
                ("ego (expert)", EXPERT_COLOUR) if positive else ("ego (negative)", NEGATIVE_COLOUR)
            )
            for ax, column in ((pos_ax, 0), (vel_ax, 1)):
                # the position panel's legend names the curves; the speed panel's, the limits
                names = labelled if ax is pos_ax else {"other vehicle", label, "ego (policy)"}
                _curve(ax, time, names, states[row, :, column + 2], OTHER_COLOUR, "other vehicle", lw=1)
                _curve(ax, time, names, states[row, :, column], colour, label)
                if policy_states is not None:
                    _curve(ax, time, names, policy_states[row, :, column], POLICY_COLOUR, "ego (policy)")
            labelled.update({"other vehicle", label, "ego (policy)"})
        pos_ax.axhline(crosswalk, color="grey", ls="--", lw=1, label="crosswalk")
        top = max(pos_ax.get_ylim()[1], crosswalk + 4.0)  # keep the crosswalk line off the frame
        pos_ax.set_ylim(top=top)
        for start, end, bound, text in limits:
            stop = system.horizon if end < 0 else min(end, system.horizon)
            vel_ax.hlines(
                bound,
                start * system.dt,
                stop * system.dt,
                colors="tab:red",
                linestyles="--",
                lw=1.5,
                label=f"{text} on [{start},{stop}] (formula)",
            )
        if limits:  # keep the limits in view, with room above the highest
            vel_ax.set_ylim(top=max(vel_ax.get_ylim()[1], max(b for _, _, b, _ in limits) * 1.15))
        where = "pedestrian" if situation == "pedestrian" else "no pedestrian"
        pos_ax.set_title(f"{where}: positions", fontsize=10)
        vel_ax.set_title(f"{where}: speeds", fontsize=10)
        pos_ax.set_ylabel("position (m)")
        vel_ax.set_ylabel("speed (m/s)")
        pos_ax.legend(loc="upper left", fontsize=8)
        if limits:
            vel_ax.legend(loc="upper right", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    return fig


def _features_figure(plt: Any, demos: Demonstrations, rows: dict[str, np.ndarray]) -> Any:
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
