"""``stlgan demo``: navigation end to end, as one library call (:func:`run_demo`).

Four stages, each announced through ``on_stage``: expert demonstrations of navigation, the
adversarial loop (the navigation system's own defaults, :mod:`stlgan.config.defaults`, at the
demo's sizes), an evaluation of the learned policy and of the
expert on fresh episodes, and a figure of both. The result is a :class:`DemoResult`; the CLI
prints it (or its :meth:`DemoResult.as_dict` as JSON).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from stlgan import plots
from stlgan.config import AdversarialConfig
from stlgan.config.defaults import command_config
from stlgan.data import Demonstrations, save_demonstrations
from stlgan.envs import get_system
from stlgan.envs.base import System
from stlgan.envs.rollout import rollout, split_states
from stlgan.errors import UsageError
from stlgan.evaluate import evaluate_features, evaluate_policy
from stlgan.formula import Formula, parse_file, to_string
from stlgan.formula.semantics import satisfied
from stlgan.formula.size import FormulaSize, formula_size
from stlgan.nn.policy import LSTMPolicy, load_policy
from stlgan.progress import Progress
from stlgan.runs import resolve_policy_path
from stlgan.train.adversarial import run_adversarial

#: The demo's sizes over the navigation system's own defaults (stlgan/config/defaults/navigation.yaml,
#: the settings `stlgan adversarial --env navigation` runs): quick (≤ 10 minutes on 2 cores), and
#: the paper's (``--full``: 1000 demonstrations, the defaults' 10 iterations and sizes).
DEMO_QUICK: dict[str, Any] = {
    "demos": 300,
    "config": {"iterations": 6, "inference": {"epochs": 60}, "policy": {"steps": 200}},
}
DEMO_FULL: dict[str, Any] = {"demos": 1000, "config": {}}
#: Episodes the demo's figure draws (a 2 × 3 grid).
DEMO_FIGURE_EPISODES = 6
#: Fresh episodes the demo evaluates the learned policy and the expert on.
DEMO_EVAL_EPISODES = (500, 200)
#: The demo's system.
DEMO_SYSTEM = "navigation"
#: The stages, in order, as ``on_stage(number, STAGES, text)`` announces them.
STAGES = 4


@dataclass(frozen=True)
class DemoResult:
    """What the demo learned and measured, and where it wrote it.

    Attributes:
        system: the system's name (``navigation``).
        learned, truth: the learned formula (``best/formula.stl``) and the system's ground truth.
        learned_size, true_size: their sizes.
        expert_acceptance: share of the fresh expert trajectories the learned formula accepts.
        policy_success_rate, expert_success_rate: success against the ground truth, of the learned
            policy on ``policy_episodes`` fresh episodes and of the expert on ``expert_episodes``.
        best_iteration: the iteration ``best/`` holds.
        run_dir, figure: the run folder and the figure written.
        seconds: wall time from the first stage to the figure.
    """

    system: str
    learned: Formula
    truth: Formula
    learned_size: FormulaSize
    true_size: FormulaSize
    expert_acceptance: float
    policy_success_rate: float
    expert_success_rate: float
    policy_episodes: int
    expert_episodes: int
    best_iteration: int | None
    run_dir: Path
    figure: Path
    seconds: float

    def as_dict(self) -> dict[str, Any]:
        """The ``stlgan demo --json`` object."""
        return {
            "formula": to_string(self.learned),
            "formula_unicode": to_string(self.learned, "unicode"),
            "formula_english": to_string(self.learned, "english"),
            "size": self.learned_size.as_dict(),
            "true_formula": to_string(self.truth),
            "true_size": self.true_size.as_dict(),
            "expert_acceptance": self.expert_acceptance,
            "policy_success_rate": self.policy_success_rate,
            "expert_success_rate": self.expert_success_rate,
            "best_iteration": self.best_iteration,
            "run_dir": str(self.run_dir),
            "figure": str(self.figure),
            "seconds": round(self.seconds, 1),
        }


StageCallback = Callable[[int, int, str], None]


def demo_config(full: bool = False, overrides: Sequence[str | tuple[str, Any]] = ()) -> AdversarialConfig:
    """The loop's config of the demo: the navigation defaults < its sizes (quick or ``full``) <
    ``--set`` style ``overrides``.

    Raises:
        ConfigError: an override that is not a setting of the loop, or a bad value.
    """
    settings = DEMO_FULL if full else DEMO_QUICK
    return command_config(
        "adversarial", DEMO_SYSTEM, settings["config"], list(overrides), model=AdversarialConfig,
        where="the demo's settings",
    )  # fmt: skip


def run_demo(
    output: str | os.PathLike[str],
    *,
    full: bool = False,
    overrides: Sequence[str | tuple[str, Any]] = (),
    seed: int = 0,
    on_stage: StageCallback | None = None,
    progress: Progress | None = None,
) -> DemoResult:
    """Navigation end to end: expert data → adversarial training → learned formula, success, figure.

    Args:
        output: the folder for ``demos.npz``, ``run/`` (the run folder, which must be new or
            empty) and ``navigation.png``.
        full: the paper's sizes (1000 demonstrations, 10 iterations) instead of the quick ones.
        overrides: config overrides of the loop (``KEY=VALUE`` text or ``(key, value)`` pairs).
        seed: the seed of the whole demo (the loop's; fresh episodes use ``seed + 1`` and
            ``seed + 2``).
        on_stage: called as ``on_stage(number, STAGES, text)`` when each stage starts.
        progress: receives the ``"expert"`` generation events (stage 1) and the loop's events
            (stage 2).

    Raises:
        ConfigError: a bad override. UsageError: a run folder that is not empty.
    """
    settings = DEMO_FULL if full else DEMO_QUICK
    cfg = demo_config(full, overrides)
    out = Path(output)
    run_dir = out / "run"
    if run_dir.exists() and any(run_dir.iterdir()):
        raise UsageError(f"{run_dir}: already exists and is not empty; pick another -o folder")
    announce = on_stage or (lambda number, total, text: None)
    started = time.perf_counter()
    system = get_system(DEMO_SYSTEM)
    n_demos = int(settings["demos"])
    announce(1, STAGES, f"generating {n_demos} expert demonstrations of {DEMO_SYSTEM}")
    demos = system.expert(n_demos, np.random.default_rng(seed), progress=progress)
    demos_path = out / "demos.npz"
    save_demonstrations(demos_path, demos)
    announce(2, STAGES, f"adversarial training, {cfg.iterations} iterations → {run_dir}")
    result = run_adversarial(
        system, demos, run_dir, config=cfg, seed=seed, data_path=str(demos_path), progress=progress
    )
    announce(3, STAGES, "evaluating the learned policy and the expert on fresh episodes")
    policy, _ = load_policy(resolve_policy_path(run_dir))
    n_ours, n_expert = DEMO_EVAL_EPISODES
    ours = evaluate_policy(system, policy, n=n_ours, seed=seed + 1)
    expert_demos = system.expert(n_expert, np.random.default_rng(seed + 2))
    fresh = np.asarray(expert_demos.features, dtype=np.float64)
    truth = system.true_formula
    assert truth is not None  # the demo's system has a ground truth
    expert = evaluate_features(system, truth, fresh)
    learned = parse_file(str(run_dir / "best" / "formula.stl"))
    announce(4, STAGES, "drawing the figure")
    figure = out / f"{DEMO_SYSTEM}.png"
    _draw(system, demos, policy, figure, learned, seed=seed, iterations=cfg.iterations,
          rates=(ours["success_rate"], expert["success_rate"]), best=result["best_iteration"])  # fmt: skip
    seconds = time.perf_counter() - started
    return DemoResult(
        system=DEMO_SYSTEM,
        learned=learned,
        truth=truth,
        learned_size=formula_size(learned),
        true_size=formula_size(truth),
        expert_acceptance=float(satisfied(learned, fresh, expert_demos.feature_names).mean()),
        policy_success_rate=ours["success_rate"],
        expert_success_rate=expert["success_rate"],
        policy_episodes=n_ours,
        expert_episodes=n_expert,
        best_iteration=result["best_iteration"],
        run_dir=run_dir,
        figure=figure,
        seconds=seconds,
    )


def _draw(
    system: System,
    demos: Demonstrations,
    policy: LSTMPolicy,
    figure: Path,
    learned: Formula,
    *,
    seed: int,
    iterations: int,
    rates: tuple[float, float],
    best: int | None,
) -> None:
    """The demo's figure: the expert's episodes, the policy's rollouts from the same starts, the
    learned formula and both success rates (``rates``: the policy's, the expert's)."""
    x_ag, x_env = split_states(system, demos)
    with torch.no_grad():
        policy_states = rollout(system, policy, x_ag[:, 0], x_env)[0].double().numpy()
    n_ours, n_expert = DEMO_EVAL_EPISODES
    plots.plot_demonstrations(
        demos,
        system,
        figure,
        n=DEMO_FIGURE_EPISODES,
        policy_states=policy_states,
        title=(
            f"{system.name}: expert vs learned policy ({len(demos)} demonstrations, "
            f"{iterations} iteration{'s' if iterations != 1 else ''}, seed {seed})"
        ),
        summary=(
            f"success against the true formula: learned policy {rates[0]:.1%} "
            f"({n_ours} fresh episodes), expert {rates[1]:.1%} ({n_expert})"
        ),
        formula=learned,
        formula_label=f"learned formula (iteration {best})",
    )
