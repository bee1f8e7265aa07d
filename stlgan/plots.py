"""Figures of demonstrations and policy rollouts (matplotlib, Agg backend: no display needed).

- navigation systems: episodes in the plane, one panel each, goals and obstacle drawn to scale
  (paper figs. 3 and 6): the expert's path and, when given, the policy's from the same start;
- driving: positions and speeds over time of the ego and the other vehicle, one row for the
  episodes with a pedestrian and one for those without (paper figs. 4b and 7); the speed panels
  draw the upper bounds on ``v_eg`` that a given formula imposes (an edited speed limit);
- any other system: every feature over time;
- an adversarial run folder: its per-iteration curves (:func:`plot_run`): success rate, MCR,
  formula size and DTW score.

A figure can carry the formula it is about (wrapped under the panels) and a summary line (success
rates) under its title.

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


def grid_shape(panels: int, max_cols: int = 4) -> tuple[int, int]:
    """``(rows, cols)`` for ``panels`` panels: the fewest empty cells, then the squarest grid.

    4 panels → 2 × 2, 6 → 2 × 3, 5 → 2 × 3, 3 → 1 × 3, 1 → 1 × 1.
    """
    panels = max(panels, 1)
    if panels <= 3:
        return 1, panels
    best: tuple[int, int, int] | None = None  # (empty cells, rows - cols spread, cols)
    for cols in range(2, max_cols + 1):
        rows = math.ceil(panels / cols)
        key = (rows * cols - panels, abs(rows - cols), -cols)
        if best is None or key < best:
            best = key
    assert best is not None
    cols = -best[2]
    return math.ceil(panels / cols), cols


def upper_bounds(formula: Any, signal: str) -> list[tuple[int, int, float, str]]:
    """The upper bounds on ``signal`` that ``formula`` imposes at every step of a window.

    Conjuncts reached from the top through ``&`` only (a bound inside ``|``, ``->`` or ``!`` does
    not always apply) of the form ``G[a,b] (c·signal <= u)`` (or ``<``, ``c > 0``), also inside a
    conjunction under the ``G``, give ``(a, b, u / c, text)``. An unbounded ``G`` gives
    ``b = -1``: to the end of the episode.
    """
    from stlgan.formula import to_string
    from stlgan.formula.ast import Always, And, Predicate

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


#: Formula lines drawn under a figure at most (the rest is summarised).
MAX_FORMULA_LINES = 8


def _formula_lines(formula: Any, width: int) -> list[str]:
    """The formula in unicode, wrapped between top-level conjuncts into lines of ~``width`` characters."""
    from stlgan.formula import to_string
    from stlgan.formula.ast import And

    parts = (
        [to_string(p, "unicode") for p in formula.operands]
        if isinstance(formula, And)
        else [to_string(formula, "unicode")]
    )
    lines: list[str] = []
    for k, part in enumerate(parts):
        piece = part if k == len(parts) - 1 else part + " ∧"
        if lines and len(lines[-1]) + 1 + len(piece) <= width:
            lines[-1] += " " + piece
        else:
            lines.append(piece)
    if len(lines) > MAX_FORMULA_LINES:
        shown = lines[: MAX_FORMULA_LINES - 1]
        rest = sum(line.count(" ∧") + (0 if line.endswith(" ∧") else 1) for line in lines[len(shown) :])
        shown.append(f"… and {rest} more conjuncts")
        lines = shown
    return lines


def _finish(
    fig: Any, title: str | None, summary: str | None, formula: Any, formula_label: str = "formula"
) -> None:
    """Title and summary above the panels, the wrapped formula below; panels laid out in between."""
    width_in, height_in = fig.get_size_inches()
    line_in = 0.19  # one line of 8–9 pt text with its leading
    header = [t for t in (title, summary) if t]
    footer = _formula_lines(formula, int(width_in * 15)) if formula is not None else []
    top_in = (0.35 if title else 0.0) + (0.25 if summary else 0.0) + (0.05 if header else 0.0)
    bottom_in = (len(footer) + 1) * line_in + 0.1 if footer else 0.0
    fig.set_size_inches(width_in, height_in + top_in + bottom_in)
    total = height_in + top_in + bottom_in
    y = 1.0 - 0.08 / total
    if title:
        fig.text(0.5, y, title, ha="center", va="top", fontsize=12)
        y -= 0.35 / total
    if summary:
        fig.text(0.5, y, summary, ha="center", va="top", fontsize=9.5)
    if footer:
        fig.text(
            0.01,
            (bottom_in - 0.05) / total,
            f"{formula_label}:",
            ha="left",
            va="top",
            fontsize=8.5,
            weight="bold",
        )
        fig.text(
            0.01,
            (bottom_in - 0.05 - line_in) / total,
            "\n".join(footer),
            ha="left",
            va="top",
            fontsize=8,
            linespacing=1.3,
        )
    # h_pad: room between rows, so a title never touches the tick labels of the panel above
    fig.tight_layout(rect=(0.0, bottom_in / total, 1.0, 1.0 - top_in / total), h_pad=3.0)


def plot_demonstrations(
    demos: Any,
    system: Any,
    path: str | os.PathLike[str],
    *,
    n: int = 4,
    policy_states: np.ndarray | None = None,
    rows: dict[str, np.ndarray] | None = None,
    title: str | None = None,
    summary: str | None = None,
    formula: Any = None,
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
    return _save(fig, target)


def demonstrations_figure(
    demos: Any,
    system: Any,
    *,
    n: int = 4,
    policy_states: np.ndarray | None = None,
    rows: dict[str, np.ndarray] | None = None,
    title: str | None = None,
    summary: str | None = None,
    formula: Any = None,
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
    plt = _pyplot()
    name = getattr(system, "name", "")
    if rows is None:
        situations = system.situations(system.env_from_demos(demos)) if system is not None else None
        rows = select_episodes(demos, n, situations)
    if system is not None and name.startswith("navigation"):
        fig = _navigation_figure(plt, demos, system, rows, policy_states)
    elif system is not None and name == "driving":
        fig = _driving_figure(plt, demos, system, rows, policy_states, formula)
    else:
        fig = _features_figure(plt, demos, rows)
    _finish(fig, title, summary, formula, formula_label)
    return fig


def _save(fig: Any, target: Path) -> Path:
    """Write ``fig`` atomically in the format of ``target``'s suffix, then free it."""
    with atomic_open(target, "wb") as handle:
        fig.savefig(handle, format=target.suffix.lower().lstrip("."), dpi=150)
    _pyplot().close(fig)
    return target


def _navigation_figure(
    plt: Any, demos: Any, system: Any, rows: dict[str, np.ndarray], policy_states: Any
) -> Any:
    from matplotlib.patches import Circle

    from stlgan.envs.navigation import RADIUS

    index = np.concatenate(list(rows.values()))
    lines, cols = grid_shape(len(index))
    fig, axes = plt.subplots(lines, cols, figsize=(4.2 * cols, 3.5 * lines), squeeze=False)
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


def _driving_figure(
    plt: Any,
    demos: Any,
    system: Any,
    rows: dict[str, np.ndarray],
    policy_states: Any,
    formula: Any = None,
) -> Any:
    """One row per situation: positions (left) and speeds (right) over time."""
    from stlgan.envs.driving import CROSSWALK

    fig, axes = plt.subplots(len(rows), 2, figsize=(11.0, 3.0 * len(rows)), squeeze=False, sharex=True)
    time = np.arange(system.horizon + 1) * system.dt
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
                _curve(ax, time, names, demos.states[row, :, column + 2], OTHER_COLOUR, "other vehicle", lw=1)
                _curve(ax, time, names, demos.states[row, :, column], colour, label)
                if policy_states is not None:
                    _curve(ax, time, names, policy_states[row, :, column], POLICY_COLOUR, "ego (policy)")
            labelled.update({"other vehicle", label, "ego (policy)"})
        pos_ax.axhline(CROSSWALK, color="grey", ls="--", lw=1, label="crosswalk")
        top = max(pos_ax.get_ylim()[1], CROSSWALK + 4.0)  # keep the crosswalk line off the frame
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
            steps = np.arange(length)  # numbered from 0, like the iter_XXX folders
            axis.plot(steps, mean, marker="o", markersize=3, label=f"{label} ({len(runs)} seeds)")
            axis.fill_between(steps, mean - std, mean + std, alpha=0.2)
        axis.set_xlabel("iteration")
        axis.set_ylabel(ylabel)
        axis.grid(alpha=0.3)
    axes[0].legend(fontsize="small")
    fig.tight_layout()
    return _save(fig, target)


def count_conjuncts(text: str) -> int:
    """Top-level conjuncts of a formula written as text (:func:`stlgan.formula.size.formula_size`)."""
    from stlgan.formula import parse
    from stlgan.formula.size import formula_size

    return formula_size(parse(text)).conjuncts


def plot_run(
    run_dir: str | os.PathLike[str], path: str | os.PathLike[str], *, title: str | None = None
) -> Path:
    """Draw :func:`run_figure` and save it atomically to ``path`` (``.png``, ``.pdf`` or ``.svg``)."""
    target = check_figure_path(path)
    return _save(run_figure(run_dir, title=title), target)


def run_figure(run_dir: str | os.PathLike[str], *, title: str | None = None) -> Any:
    """The matplotlib figure of an adversarial run's per-iteration curves, from its ``metrics.jsonl``.

    Four panels over the iterations (numbered from 0, as the run's ``iter_XXX`` folders):

    - success: the share of the policy's rollouts that satisfy the system's ground-truth formula
      (``success_rate``, when the system has one) and the share that satisfy the iteration's own
      formula (``policy_satisfaction``, smooth robustness > 0 on its validation batch);
    - MCR: TLINet's misclassification rate on its training and validation split — it *rises* as
      the policy's rollouts come closer to the expert's and become harder to tell apart;
    - formula size: top-level conjuncts of each iteration's formula (accumulated: it only grows
      with ``accumulate_formulas``) and of the part learned in that iteration;
    - DTW score: ``−Σ DTW`` between the policy's and the expert's trajectories (higher: closer).

    The iteration copied into ``best/`` is marked in every panel.

    Raises:
        ArtifactError: ``run_dir`` is not an adversarial run folder, or no iteration is complete.
    """
    from stlgan import runs
    from stlgan.errors import ArtifactError

    info = runs.read_run(run_dir)
    if info.get("kind") != "adversarial":
        raise ArtifactError(
            f"{run_dir}: a {info.get('kind')} folder has no per-iteration curves; "
            "plot draws those of an adversarial run folder"
        )
    records = runs.read_metrics(run_dir)
    if not records:
        raise ArtifactError(f"{run_dir}: no complete iteration yet (metrics.jsonl is empty)")
    best = _best_iteration(Path(run_dir))
    plt = _pyplot()
    iterations = np.array([int(r["iteration"]) for r in records])

    def series(key: str) -> np.ndarray | None:
        values = [r.get(key) for r in records]
        if all(v is None for v in values):
            return None
        return np.array([np.nan if v is None else float(v) for v in values])

    fig, axes = plt.subplots(2, 2, figsize=(10.0, 6.4), sharex=True)
    success_ax, mcr_ax, size_ax, dtw_ax = axes.flat
    style = {"marker": "o", "ms": 4}
    success = series("success_rate")
    if success is not None:
        success_ax.plot(iterations, 100 * success, color=POLICY_COLOUR, label="ground-truth formula", **style)
    satisfaction = series("policy_satisfaction")
    if satisfaction is not None:
        success_ax.plot(
            iterations, 100 * satisfaction, color="tab:grey", ls="--", label="its own formula", **style
        )
    success_ax.set_ylim(-3, 103)
    success_ax.set_ylabel("policy success (%)")
    success_ax.set_title("policy rollouts that satisfy a formula", fontsize=10)

    for key, label, colour in (("train_mcr", "train", "tab:purple"), ("val_mcr", "validation", "tab:orange")):
        values = series(key)
        if values is not None:
            mcr_ax.plot(iterations, values, color=colour, label=label, **style)
    mcr_ax.set_ylabel("MCR")
    mcr_ax.set_title("TLINet MCR (rises as the policy nears the expert)", fontsize=10)

    size_ax.plot(
        iterations,
        [count_conjuncts(r["formula"]) for r in records],
        color=EXPERT_COLOUR,
        label="the iteration's formula",
        **style,
    )
    if all("learned" in r for r in records):
        size_ax.plot(
            iterations,
            [count_conjuncts(r["learned"]) for r in records],
            color="tab:olive",
            ls="--",
            label="learned in that iteration",
            **style,
        )
    size_ax.set_ylabel("conjuncts")
    size_ax.set_title("formula size", fontsize=10)

    dtw = series("dtw_score")
    if dtw is not None:
        dtw_ax.plot(iterations, dtw, color="tab:brown", label="−Σ DTW to the expert", **style)
    dtw_ax.set_ylabel("DTW score")
    dtw_ax.set_title("closeness to the expert (higher is closer)", fontsize=10)

    for k, ax in enumerate(axes.flat):
        if best is not None:  # named in the first panel's legend only
            ax.axvline(
                best, color="black", ls=":", lw=1, label=f"best/ (iteration {best})" if k == 0 else None
            )
        ax.set_xticks(iterations)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8, loc="best")
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("iteration")
    selection = (info.get("config") or {}).get("selection")
    heading = title or (
        f"{run_dir}: adversarial run on {info.get('env')}, seed {info.get('seed')}, "
        f"{len(records)} iteration{'s' if len(records) != 1 else ''}"
    )
    summary = SELECTION_NOTES.get(selection, f"best/ chosen by {selection}") if selection else None
    _finish(fig, heading, summary, None)
    return fig


#: How each ``selection`` of the adversarial config chooses ``best/`` (the run-curves summary line).
SELECTION_NOTES = {
    "last": "best/ holds the last iteration (selection: last, the tightest specification)",
    "dtw": "best/ holds the iteration with the highest DTW score (selection: dtw, the paper's)",
}


def _best_iteration(run_dir: Path) -> int | None:
    """The iteration ``best/`` holds, from ``best/best.json`` (None when absent or unreadable)."""
    import json

    from stlgan import runs

    try:
        value = json.loads((run_dir / runs.BEST_DIR / runs.BEST_FILE).read_text(encoding="utf-8"))[
            "iteration"
        ]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return value if isinstance(value, int) and not isinstance(value, bool) else None
