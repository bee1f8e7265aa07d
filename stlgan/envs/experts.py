"""Optimisation experts: each episode's control sequence climbs the formula's smooth robustness.

The expert of a system with known dynamics and a known formula needs no training: for a batch of
episodes (initial agent states and environment trajectories) it optimises the controls directly,
through the differentiable dynamics and features, with Adam:

    u = low + (high − low) · sigmoid(z)                     (controls stay inside the box)
    loss(z) = −mean_b min(r̃_b(h(x(u))), margin)             (robust, not just barely satisfying)
              + smoothness · mean_t ‖(u(t+1) − u(t)) / (high − low)‖²
              + effort · mean_t ‖u(t) / (high − low)‖²

``r̃`` is the compiled formula's sound smooth robustness (:func:`stlgan.nn.compile.compile_formula`).
Capping at ``margin`` stops episodes that are already robust from pulling the batch, and the small
smoothness and effort terms make the control sequences consistent (behaviour cloning learns from them).
The controls start from a heuristic (way-point steering for navigation); the best controls per
episode by *exact* robustness are kept, and episodes still below the target after the first round
are restarted from perturbed controls with more steps.

Runs single-threaded inside (and restores the thread count), so a seed gives the same bytes on any
machine.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from stlgan.envs.base import System, simulate
from stlgan.formula.semantics import robustness, satisfied
from stlgan.nn.compile import compile_formula
from stlgan.progress import Progress, report


@dataclass(frozen=True)
class ExpertSettings:
    """Optimiser settings of the optimisation expert.

    Attributes:
        steps: Adam steps of the first round.
        lr: Adam learning rate on the unconstrained controls ``z``.
        margin: robustness above which an episode stops pulling (the hinge ``min(r̃, margin)``).
        target: exact robustness an episode must reach to count as done (``0 < target ≤ margin``).
        smoothness: weight of the control-smoothness penalty.
        effort: weight of the control-effort penalty (no needless motion, e.g. spinning at rest).
        restarts: extra rounds for the episodes below ``target``.
        restart_steps: Adam steps of each extra round.
        restart_noise: std of the noise added to ``z`` at a restart.
        check_every: steps between exact-robustness checks (best controls kept).
        batch_size: episodes optimised together in the first round.
    """

    steps: int = 120
    lr: float = 0.08
    margin: float = 0.35
    target: float = 0.1
    smoothness: float = 0.02
    effort: float = 0.01
    restarts: int = 4
    restart_steps: int = 150
    restart_noise: float = 0.5
    check_every: int = 10
    batch_size: int = 250

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass
class ExpertResult:
    """What :func:`optimise_controls` returns (numpy, float64).

    Attributes:
        states: agent trajectories ``[B, T+1, n_a]``.
        controls: controls ``[B, T, m]``.
        robustness: exact robustness of the formula ``[B]``.
        success: ``robustness > 0`` (Boolean semantics) ``[B]``.
        settings: the settings used, JSON-ready.
    """

    states: np.ndarray
    controls: np.ndarray
    robustness: np.ndarray
    success: np.ndarray
    settings: dict[str, Any] = field(default_factory=dict)


@contextlib.contextmanager
def _single_thread() -> Iterator[None]:
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


def _logit(p: torch.Tensor) -> torch.Tensor:
    p = p.clamp(1e-3, 1 - 1e-3)
    return torch.log(p) - torch.log1p(-p)


def optimise_controls(
    system: System,
    x_ag0: np.ndarray,
    env_traj: np.ndarray,
    *,
    initial_controls: np.ndarray | None = None,
    objective: Callable[[torch.Tensor], torch.Tensor] | None = None,
    settings: ExpertSettings | None = None,
    seed: int = 0,
    progress: Progress | None = None,
) -> ExpertResult:
    """Optimise each episode's controls against ``system.true_formula`` (see the module docstring).

    Args:
        system: a system with a ``true_formula``.
        x_ag0: initial agent states ``[B, n_a]``.
        env_traj: environment trajectories ``[B, T+1, n_e]``.
        initial_controls: ``[B, T, m]`` starting controls; the system's heuristic
            (``system.heuristic_controls``) or the box centre if None.
        objective: ``features [B, T+1, D] -> [B]`` smooth robustness; the compiled true formula if None.
        settings: optimiser settings (defaults: :class:`ExpertSettings`).
        seed: seeds the restart noise.
        progress: ``"expert"`` events (episodes done of all) as episodes finish their first round.

    Returns:
        An :class:`ExpertResult`; ``success`` tells which episodes satisfy the formula.
    """
    settings = settings or ExpertSettings()
    formula = system.true_formula
    if formula is None:
        raise ValueError(f"system {system.name!r} has no true formula to optimise against")
    if objective is None:
        objective = compile_formula(formula, system.feature_names, dtype=torch.float64)
    if initial_controls is None:
        initial_controls = system.heuristic_controls(x_ag0, env_traj)
        if initial_controls is None:
            centre = (system.control_low + system.control_high) / 2
            initial_controls = np.broadcast_to(centre, (x_ag0.shape[0], system.horizon, system.n_controls))
    with _single_thread():
        optimiser = _ControlOptimiser(system, formula, objective, x_ag0, env_traj, initial_controls, settings)
        batch = x_ag0.shape[0]
        # first round in chunks (bounded memory, a moving progress bar); Adam's per-parameter
        # normalisation makes each episode's steps independent of the chunk it is in
        for first in range(0, batch, settings.batch_size):
            rows = torch.arange(first, min(first + settings.batch_size, batch))
            optimiser.run(rows, optimiser.best_z[rows], settings.steps)
            report(progress, "expert", int(rows[-1]) + 1, batch)
        generator = torch.Generator().manual_seed(seed)
        for _ in range(settings.restarts):
            todo = np.flatnonzero(optimiser.best_r < settings.target)
            if todo.size == 0:
                break
            rows = torch.as_tensor(todo)
            start = optimiser.best_z[rows]
            noise = torch.randn(start.shape, generator=generator, dtype=torch.float64)
            optimiser.run(rows, start + settings.restart_noise * noise, settings.restart_steps)
        return optimiser.result({**settings.as_dict(), "seed": seed})


class _ControlOptimiser:
    """Holds the batch, the best controls found per episode and the Adam loop."""

    def __init__(self, system, formula, objective, x_ag0, env_traj, initial_controls, settings) -> None:
        self.system, self.formula, self.objective, self.settings = system, formula, objective, settings
        self.low = torch.as_tensor(system.control_low, dtype=torch.float64)
        self.span = torch.as_tensor(system.control_high - system.control_low, dtype=torch.float64)
        self.x0 = torch.as_tensor(x_ag0, dtype=torch.float64)
        self.env = torch.as_tensor(env_traj, dtype=torch.float64)
        start = torch.tensor(np.array(initial_controls), dtype=torch.float64)
        self.best_z = _logit((start - self.low) / self.span)
        self.best_r = np.full(self.x0.shape[0], -np.inf)

    def controls(self, z: torch.Tensor) -> torch.Tensor:
        return self.low + self.span * torch.sigmoid(z)

    def features(self, z: torch.Tensor, rows: torch.Tensor) -> torch.Tensor:
        return self.system.features(simulate(self.system, self.x0[rows], self.controls(z)), self.env[rows])

    def keep_best(self, z: torch.Tensor, rows: torch.Tensor) -> None:
        """Record ``z`` for the episodes where it is at least as good as the best so far.

        Robustness above the margin counts as equally good, and ties go to the later (smoother)
        controls.
        """
        with torch.no_grad():
            r = robustness(self.formula, self.features(z, rows).numpy(), self.system.feature_names)
        margin = self.settings.margin
        better = np.minimum(r, margin) >= np.minimum(self.best_r[rows.numpy()], margin)
        self.best_z[rows[torch.as_tensor(better)]] = z[torch.as_tensor(better)]
        self.best_r[rows.numpy()[better]] = r[better]

    def run(self, rows: torch.Tensor, z_start: torch.Tensor, steps: int) -> None:
        """``steps`` Adam steps on the episodes ``rows`` from ``z_start``, keeping the best controls."""
        settings = self.settings
        z = z_start.clone().requires_grad_(True)
        adam = torch.optim.Adam([z], lr=settings.lr)
        for step in range(steps):
            if step % settings.check_every == 0:
                self.keep_best(z.detach(), rows)
            u = self.controls(z)
            smooth = self.objective(self.features(z, rows))
            jerk = (((u[:, 1:] - u[:, :-1]) / self.span) ** 2).sum(-1).mean()
            effort = ((u / self.span) ** 2).sum(-1).mean()
            loss = -torch.clamp(smooth, max=settings.margin).mean()
            loss = loss + settings.smoothness * jerk + settings.effort * effort
            adam.zero_grad()
            loss.backward()
            adam.step()
        self.keep_best(z.detach(), rows)

    def result(self, settings: dict[str, Any]) -> ExpertResult:
        every = torch.arange(self.x0.shape[0])
        with torch.no_grad():
            controls = self.controls(self.best_z)
            states = simulate(self.system, self.x0, controls)
            feats = self.features(self.best_z, every).numpy()
        names = self.system.feature_names
        return ExpertResult(
            states=states.numpy(),
            controls=controls.numpy(),
            robustness=robustness(self.formula, feats, names),
            success=satisfied(self.formula, feats, names),
            settings=settings,
        )
