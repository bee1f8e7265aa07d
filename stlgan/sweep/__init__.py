"""Sweeps: one stlgan command over a grid of settings and several seeds, scheduled by Ray.

A sweep file (YAML) names a command (``adversarial``, ``infer``, ``train-policy``, ``finetune``),
its data and system, a base config, a grid over dotted config keys and the seeds::

    command: adversarial
    data: ../../demos.npz                     # paths are relative to the sweep file
    env: navigation
    config: ../configs/adversarial_navigation.yaml
    seeds: 6                                   # 0..5; or [0, 3, 7]; or "0-5"
    grid:                                      # the Cartesian product is the list of settings
      policy.steps: [200, 300]
      conjunct_coverage: [null, 0.98]
    set: {iterations: 4}                       # dotted overrides shared by every setting
    options: {device: cpu}                     # extra command-line options
    after:                                     # follow-up commands per trial, --json recorded
      ood: [finetune, "{run}", --env, navigation-ood, -o, "{run}/ood", --json]

**Trials are ordinary runs.** Trial ``<id>`` (``<setting>-seed<S>``) is the folder
``SWEEP_DIR/<id>/``: the run folder of ``adversarial``/``finetune``, or the folder holding
``model.pt`` (``infer``) or ``policy.pt`` (``train-policy``). Every other stlgan command accepts
it. The trial's exact config is ``SWEEP_DIR/trials/<id>.yaml`` and its outcome
``SWEEP_DIR/trials/<id>.json``. Each trial runs the command as a separate process, exactly the
command line recorded there, with one torch thread: its result is the result of that command
started alone.

**Re-running the same sweep** skips finished trials (no training at all), resumes interrupted
``adversarial`` trials through the run folder's own ``--resume`` (so no iteration is trained
twice), and restarts the others. A trial that crashes is retried once (Ray's task retry); a trial
that fails again is reported, and the sweep goes on.

**Ray** is an optional extra (``pip install 'stlgan[ray]'``). By default the sweep starts an
embedded local Ray (no server, ``--cpus`` caps it); ``address="auto"`` or ``"ray://HOST:PORT"``
joins an existing cluster, whose workers must all reach the sweep folder and the data.
Scheduling, placement and retries are Ray's; stlgan only says what each task runs.
"""

from stlgan.sweep.engine import SweepEvent, run_sweep
from stlgan.sweep.spec import COMMANDS, SweepError, SweepSpec, Trial, load_sweep, parse_seeds, plan_trials
from stlgan.sweep.summary import (
    SettingSummary,
    TrialMetrics,
    final_metrics,
    iteration_curves,
    markdown_table,
    per_seed_table,
    select_metrics,
    summarise,
    summary_json,
    trial_metrics,
)

__all__ = [
    "COMMANDS",
    "SettingSummary",
    "SweepError",
    "SweepEvent",
    "SweepSpec",
    "Trial",
    "TrialMetrics",
    "final_metrics",
    "iteration_curves",
    "load_sweep",
    "markdown_table",
    "parse_seeds",
    "per_seed_table",
    "plan_trials",
    "run_sweep",
    "select_metrics",
    "summarise",
    "summary_json",
    "trial_metrics",
]
