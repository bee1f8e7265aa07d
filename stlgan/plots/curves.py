"""Curves over the iterations: an adversarial run folder's (:func:`plot_run`) and a sweep's
(:func:`plot_sweep_curves`, mean ± std over seeds per setting)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from stlgan import runs
from stlgan.errors import ArtifactError, StlganError
from stlgan.formula import parse
from stlgan.formula.size import formula_size
from stlgan.plots.figure import EXPERT_COLOUR, POLICY_COLOUR, check_figure_path, finish, pyplot, save

__all__ = [
    "SELECTION_NOTES",
    "SWEEP_CURVES",
    "count_conjuncts",
    "plot_run",
    "plot_sweep_curves",
    "run_figure",
]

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
    plt = pyplot()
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
    return save(fig, target)


def count_conjuncts(text: str) -> int:
    """Top-level conjuncts of a formula written as text (:func:`stlgan.formula.size.formula_size`)."""
    return formula_size(parse(text)).conjuncts


def plot_run(
    run_dir: str | os.PathLike[str], path: str | os.PathLike[str], *, title: str | None = None
) -> Path:
    """Draw :func:`run_figure` and save it atomically to ``path`` (``.png``, ``.pdf`` or ``.svg``)."""
    target = check_figure_path(path)
    return save(run_figure(run_dir, title=title), target)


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
    plt = pyplot()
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
    finish(fig, heading, summary, None)
    return fig


#: How each ``selection`` of the adversarial config chooses ``best/`` (the run-curves summary line).
SELECTION_NOTES = {
    "last": "best/ holds the last iteration (selection: last, the tightest specification)",
    "dtw": "best/ holds the iteration with the highest DTW score (selection: dtw, the paper's)",
}


def _best_iteration(run_dir: Path) -> int | None:
    """The iteration ``best/`` holds, from ``best/best.json`` (None when absent or unreadable)."""

    try:
        value = json.loads((run_dir / runs.BEST_DIR / runs.BEST_FILE).read_text(encoding="utf-8"))[
            "iteration"
        ]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return value if isinstance(value, int) and not isinstance(value, bool) else None
