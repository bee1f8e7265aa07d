"""Figures of demonstrations and policy rollouts (matplotlib, Agg backend: no display needed).

- episodes of a system (:mod:`stlgan.plots.episodes`), drawn as the system asks
  (:attr:`stlgan.envs.base.System.figure`): the navigation systems' paths in the plane with goals
  and obstacle to scale (paper figs. 3 and 6), driving's positions and speeds over time with the
  upper bounds on ``v_eg`` a formula imposes (paper figs. 4b and 7), any other system's features
  over time; the expert's episodes and, when given, a policy's from the same starts;
- an adversarial run folder's per-iteration curves (:func:`plot_run`): success rate, MCR,
  formula size and DTW score; a sweep's, mean ± std over its seeds (:mod:`stlgan.plots.curves`).

A figure can carry the formula it is about (wrapped under the panels) and a summary line (success
rates) under its title.

matplotlib is an optional dependency (``pip install stlgan[plot]``).
"""

from __future__ import annotations

from stlgan.plots.curves import (
    SELECTION_NOTES,
    SWEEP_CURVES,
    count_conjuncts,
    plot_run,
    plot_sweep_curves,
    run_figure,
)
from stlgan.plots.episodes import (
    LABEL_CHOICES,
    demonstrations_figure,
    plot_demonstrations,
    select_episodes,
    upper_bounds,
)
from stlgan.plots.figure import (
    EXPERT_COLOUR,
    FORMATS,
    MAX_FORMULA_LINES,
    NEGATIVE_COLOUR,
    OTHER_COLOUR,
    POLICY_COLOUR,
    check_figure_path,
    grid_shape,
)

__all__ = [
    "EXPERT_COLOUR",
    "FORMATS",
    "LABEL_CHOICES",
    "MAX_FORMULA_LINES",
    "NEGATIVE_COLOUR",
    "OTHER_COLOUR",
    "POLICY_COLOUR",
    "SELECTION_NOTES",
    "SWEEP_CURVES",
    "check_figure_path",
    "count_conjuncts",
    "demonstrations_figure",
    "grid_shape",
    "plot_demonstrations",
    "plot_run",
    "plot_sweep_curves",
    "run_figure",
    "select_episodes",
    "upper_bounds",
]
