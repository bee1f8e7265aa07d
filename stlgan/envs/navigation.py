"""Random navigation (paper §5.1): a unicycle visits the closer goal, then the other, avoiding an obstacle.

Layout (all regions are discs of radius 0.5; their y-centres are uniform on ``[0.5, 3.5]``, their
x-centres fixed per variant)::

    navigation       goal A x = 3.5    obstacle x = 4.75   goal B x = 6.0
    navigation-ood   obstacle x = 3.5  goal A x = 4.75     goal B x = 6.0

The robot starts uniformly on ``[1.5, 2.5]² × [−0.01, 0.01]`` (facing +x). Why these numbers:

- the obstacle's x-centre is ≥ 1 from the start box, so no start lies inside (or touching) it;
- every goal's x-centre is 1.25 from the obstacle's, so goal and obstacle discs never overlap and
  each goal centre has clearance 0.75 from the obstacle (a robust target);
- with ``dt = 0.5`` and ``v ≤ 1.5`` the robot covers 0.75 per step: the farthest first goal is
  ≤ 3.8 − 0.5 away (≈ 5 steps, 8 allowed) and the second ≤ 3.9 − 0.5 from the first plus a detour
  round the obstacle (16 steps allowed), so every episode is feasible with room to spare;
- in both layouts goal A is always the closer one from every start (``d_A² ≤ d_x² + 4`` while
  ``d_B² ≥ d_x² + 7``), so ``g1`` is A and ``g2`` is B; :meth:`NavigationSystem.features` still picks
  the closer goal per episode from the initial position, so other layouts work unchanged.

Dynamics (forward Euler, ``dt = 0.5``), control ``u = (v, ω) ∈ [0, 1.5] × [−2, 2]``::

    p_x(t+1) = p_x + dt·v·cos θ,   p_y(t+1) = p_y + dt·v·sin θ,   θ(t+1) = θ + dt·ω

Features ``[p_x, p_y, d_g1, d_g2, d_o]``: position and Euclidean distances to the centres of the
closer goal, the other goal and the obstacle. Environment state (constant in time):
``(goal_a_x, goal_a_y, goal_b_x, goal_b_y, obs_x, obs_y)``.

Ground truth: ``G[0,24](p_y<4) & G[0,24](p_y>0) & F[0,8](d_g1<0.5) & F[8,24](d_g2<0.5) & G[0,24](d_o>0.5)``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

from stlgan.data import Demonstrations
from stlgan.envs.base import System, check_count, simulate
from stlgan.envs.experts import optimise_controls
from stlgan.errors import StlganError
from stlgan.formula.ast import Always, And, Eventually, Formula, Interval, Predicate
from stlgan.formula.semantics import satisfied
from stlgan.progress import Progress

#: Region radius (goals and obstacle).
RADIUS = 0.5
#: Range of the random y-centres of the regions.
CENTRE_Y_RANGE = (0.5, 3.5)
#: Initial agent state box: ``p_x, p_y ∈ [1.5, 2.5]``, ``θ ∈ [−0.01, 0.01]``.
INITIAL_LOW = np.array([1.5, 1.5, -0.01])
INITIAL_HIGH = np.array([2.5, 2.5, 0.01])
# Small constant inside the square root: keeps the distance's gradient finite at the centre
# (it changes distances by at most 1e-6).
_DIST_EPS = 1e-12


def navigation_formula(horizon: int = 24) -> Formula:
    """The ground-truth formula of the navigation task (paper appendix), built as an AST."""
    whole = Interval(0, horizon)

    def pred(name: str, op: str, bound: float) -> Predicate:
        return Predicate(((1.0, name),), op, bound)  # type: ignore[arg-type]

    return And(
        (
            Always(pred("p_y", "<", 4.0), whole),
            Always(pred("p_y", ">", 0.0), whole),
            Eventually(pred("d_g1", "<", RADIUS), Interval(0, 8)),
            Eventually(pred("d_g2", "<", RADIUS), Interval(8, horizon)),
            Always(pred("d_o", ">", RADIUS), whole),
        )
    )


class NavigationSystem(System):
    """The unicycle random-navigation task; ``goal_a_x``, ``goal_b_x``, ``obstacle_x`` set the layout."""

    agent_state_names = ("p_x", "p_y", "theta")
    env_state_names = ("goal_a_x", "goal_a_y", "goal_b_x", "goal_b_y", "obs_x", "obs_y")
    feature_names = ("p_x", "p_y", "d_g1", "d_g2", "d_o")
    control_names = ("v", "omega")
    horizon = 24
    dt = 0.5
    figure = "plane"

    def __init__(
        self,
        name: str = "navigation",
        *,
        goal_a_x: float = 3.5,
        obstacle_x: float = 4.75,
        goal_b_x: float = 6.0,
        description: str | None = None,
    ) -> None:
        self.name = name  # type: ignore[misc]
        self.goal_a_x = float(goal_a_x)
        self.goal_b_x = float(goal_b_x)
        self.obstacle_x = float(obstacle_x)
        self.description = description or (  # type: ignore[misc]
            f"unicycle: closer goal, then the other, avoiding an obstacle (goals x={self.goal_a_x:g}, "
            f"{self.goal_b_x:g}; obstacle x={self.obstacle_x:g})"
        )
        self.control_low = np.array([0.0, -2.0])
        self.control_high = np.array([1.5, 2.0])
        #: settings of the optimisation expert (:class:`stlgan.envs.experts.ExpertSettings`; None = defaults)
        self.expert_settings = None

    def params(self) -> dict[str, Any]:
        return {
            **super().params(),
            "goal_a_x": self.goal_a_x,
            "goal_b_x": self.goal_b_x,
            "obstacle_x": self.obstacle_x,
            "radius": RADIUS,
            "centre_y_range": list(CENTRE_Y_RANGE),
            "initial_low": INITIAL_LOW.tolist(),
            "initial_high": INITIAL_HIGH.tolist(),
        }

    # ---------------------------------------------------------------- dynamics and features
    def step(self, x_ag: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """Unicycle, forward Euler: ``(p_x + dt·v·cos θ, p_y + dt·v·sin θ, θ + dt·ω)``.

        Args:
            x_ag: ``[B, 3]`` = ``(p_x, p_y, θ)``.
            u: ``[B, 2]`` = ``(v, ω)``.
        """
        p_x, p_y, theta = x_ag.unbind(-1)
        v, omega = u.unbind(-1)
        step = self.dt * v
        next_state = (p_x + step * torch.cos(theta), p_y + step * torch.sin(theta), theta + self.dt * omega)
        return torch.stack(next_state, dim=-1)

    def features(self, x_ag_traj: torch.Tensor, x_env_traj: torch.Tensor) -> torch.Tensor:
        """``[p_x, p_y, d_g1, d_g2, d_o]`` ``[B, T+1, 5]``.

        ``g1`` is, per episode, the goal closer to the robot's *initial* position ``x_ag(0)``
        (ties go to goal A), ``g2`` the other; ``d_·`` are Euclidean distances to region centres.
        """
        pos = x_ag_traj[..., :2]
        goal_a, goal_b, obstacle = x_env_traj[..., 0:2], x_env_traj[..., 2:4], x_env_traj[..., 4:6]

        def dist(centre: torch.Tensor) -> torch.Tensor:
            return torch.sqrt(((pos - centre) ** 2).sum(-1) + _DIST_EPS)

        d_a, d_b, d_o = dist(goal_a), dist(goal_b), dist(obstacle)
        a_first = (d_a[:, :1] <= d_b[:, :1]).expand_as(d_a)  # decided at t = 0, per episode
        d_g1 = torch.where(a_first, d_a, d_b)
        d_g2 = torch.where(a_first, d_b, d_a)
        return torch.stack((pos[..., 0], pos[..., 1], d_g1, d_g2, d_o), dim=-1)

    # ---------------------------------------------------------------- samplers
    def sample_initial_agent(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Uniform on ``[1.5, 2.5]² × [−0.01, 0.01]``: ``[n, 3]``."""
        return rng.uniform(INITIAL_LOW, INITIAL_HIGH, size=(n, 3))

    def sample_environment(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Static regions with y-centres uniform on ``[0.5, 3.5]``, repeated over ``T+1`` steps."""
        ys = rng.uniform(*CENTRE_Y_RANGE, size=(n, 3))
        env = np.stack(
            (
                np.full(n, self.goal_a_x),
                ys[:, 0],
                np.full(n, self.goal_b_x),
                ys[:, 1],
                np.full(n, self.obstacle_x),
                ys[:, 2],
            ),
            axis=-1,
        )
        return np.repeat(env[:, None, :], self.horizon + 1, axis=1)

    @property
    def true_formula(self) -> Formula:
        return navigation_formula(self.horizon)

    # ---------------------------------------------------------------- demonstrations
    def heuristic_controls(self, x_ag0: np.ndarray, env_traj: np.ndarray) -> np.ndarray:
        """Way-point steering to g1's centre then g2's (``[B, T, 2]``): the expert's starting point."""
        g1, g2 = goal_order(x_ag0, env_traj)
        switch_by = np.full((x_ag0.shape[0], 1), 7)
        return steer_towards(self, x_ag0, np.stack((g1, g2), axis=1), switch_by=switch_by)[1]

    def expert(self, n: int, rng: np.random.Generator, progress: Progress | None = None) -> Demonstrations:
        """``n`` expert demonstrations: per-episode control optimisation (see :mod:`stlgan.envs.experts`)."""
        n = check_count(n)
        x0 = self.sample_initial_agent(n, rng)
        env = self.sample_environment(n, rng)
        seed = int(rng.integers(2**31))
        result = optimise_controls(self, x0, env, settings=self.expert_settings, seed=seed, progress=progress)
        if not result.success.all():
            failed = int((~result.success).sum())
            raise StlganError(f"the {self.name} expert failed on {failed} of {n} episodes")
        return self.make_demonstrations(
            result.states,
            env,
            result.controls,
            np.ones(n, dtype=np.int64),
            {"kind": "expert", "expert": result.settings, "behaviour": ["expert"] * n},
        )

    def negatives(self, n: int, rng: np.random.Generator) -> Demonstrations:
        """``n`` plausible failures, each verified to violate the ground truth by the exact monitor.

        Four kinds in turn (:data:`NEGATIVE_KINDS`): goals in the wrong order, the second goal
        missed, through the obstacle, random wandering. The first three are way-point steering
        with a random speed; wandering is a random walk of the controls. Episodes that happen to
        satisfy the formula are redrawn.
        """
        n = check_count(n, "number of negatives")
        kinds = np.arange(n) % len(NEGATIVE_KINDS)
        states = np.empty((n, self.horizon + 1, 3))
        controls = np.empty((n, self.horizon, 2))
        env = np.empty((n, self.horizon + 1, 6))
        todo = np.arange(n)
        for _ in range(50):
            x0 = self.sample_initial_agent(todo.size, rng)
            env_todo = self.sample_environment(todo.size, rng)
            traj, acts = self._failures(kinds[todo], x0, env_todo, rng)
            with torch.no_grad():
                feats = self.features(torch.as_tensor(traj), torch.as_tensor(env_todo)).numpy()
            bad = ~satisfied(self.true_formula, feats, self.feature_names)
            states[todo[bad]], controls[todo[bad]], env[todo[bad]] = traj[bad], acts[bad], env_todo[bad]
            todo = todo[~bad]
            if todo.size == 0:
                break
        else:
            raise StlganError(f"could not draw {todo.size} violating navigation episodes")
        meta = {"kind": "negatives", "behaviour": [NEGATIVE_KINDS[k] for k in kinds]}
        return self.make_demonstrations(states, env, controls, -np.ones(n, dtype=np.int64), meta)

    def _failures(
        self, kinds: np.ndarray, x0: np.ndarray, env: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """Trajectories ``[B, T+1, 3]`` and controls ``[B, T, 2]`` of the failure kinds ``[B]``."""
        batch = x0.shape[0]
        g1, g2 = goal_order(x0, env)
        obstacle = env[:, 0, 4:6]
        # a spot to wander to instead of the second goal: 1.5–2.5 away from it, inside the strip
        angle = rng.uniform(0, 2 * math.pi, (batch,))
        radius = rng.uniform(1.5, 2.5, (batch,))
        elsewhere = g2 + radius[:, None] * np.stack((np.cos(angle), np.sin(angle)), axis=-1)
        elsewhere[:, 1] = np.clip(elsewhere[:, 1], 0.3, 3.7)
        plans = {
            "wrong-order": (g2, g1, g1),
            "misses-second-goal": (g1, elsewhere, elsewhere),
            "hits-obstacle": (g1, obstacle, g2),
        }
        waypoints = np.empty((batch, 3, 2))
        for code, name in enumerate(NEGATIVE_KINDS):
            if name in plans:
                rows = kinds == code
                waypoints[rows] = np.stack([p[rows] for p in plans[name]], axis=1)
        switch_by = np.stack((rng.integers(6, 12, batch), rng.integers(14, 20, batch)), axis=-1)
        speed = rng.uniform(0.8, 1.5, batch)
        states, controls = steer_towards(self, x0, waypoints, switch_by=switch_by, reach=0.15, speed=speed)
        wander = kinds == NEGATIVE_KINDS.index("wandering")
        if wander.any():
            states[wander], controls[wander] = self._wander(x0[wander], rng)
        return states, controls

    def _wander(self, x0: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Random-walk controls (speed and turn rate drift within the box): ``(states, controls)``."""
        batch = x0.shape[0]
        span = self.control_high - self.control_low
        steps = rng.normal(0.0, 0.15, size=(batch, self.horizon, 2)) * span
        start = rng.uniform(self.control_low, self.control_high, size=(batch, 1, 2))
        controls = np.clip(start + np.cumsum(steps, axis=1), self.control_low, self.control_high)
        with torch.no_grad():
            states = simulate(self, torch.as_tensor(x0), torch.as_tensor(controls)).numpy()
        return states, controls


#: Kinds of navigation negatives, generated in turn.
NEGATIVE_KINDS = ("wrong-order", "misses-second-goal", "hits-obstacle", "wandering")


def steer_towards(
    system: NavigationSystem,
    x0: np.ndarray,
    waypoints: np.ndarray,
    *,
    switch_by: np.ndarray,
    reach: float = 0.2,
    speed: np.ndarray | float = 1.2,
) -> tuple[np.ndarray, np.ndarray]:
    """Drive unicycles through way-points with a proportional heading controller (numpy, batched).

    The target moves on to way-point ``k+1`` once the robot is within ``reach`` of way-point ``k``
    or at step ``switch_by[:, k]``, whichever comes first; the speed drops near the target so the
    robot stops on the last one. Controls, clipped into the box: ``ω = wrap(bearing − θ)/dt`` (0 once
    on the target), ``v = min(speed, dist/dt) · max(cos(heading error), 0.1)``.

    Args:
        system: the navigation system (dynamics, dt, control box).
        x0: initial states ``[B, 3]``.
        waypoints: ``[B, K, 2]`` targets visited in order.
        switch_by: ``[B, K-1]`` latest step at which each way-point but the last is left.
        reach: distance at which a way-point counts as reached.
        speed: cruising speed ``[B]`` or a scalar.

    Returns:
        ``(states [B, T+1, 3], controls [B, T, 2])``.
    """
    batch, count = waypoints.shape[:2]
    speed = np.broadcast_to(np.asarray(speed, dtype=np.float64), (batch,))
    rows = np.arange(batch)
    current = np.zeros(batch, dtype=np.int64)
    states = np.empty((batch, system.horizon + 1, 3))
    controls = np.empty((batch, system.horizon, 2))
    states[:, 0] = x0
    for t in range(system.horizon):
        for _ in range(count - 1):  # several way-points may be passed in one step
            not_last = current < count - 1
            near = np.hypot(*(waypoints[rows, current] - states[:, t, :2]).T) < reach
            late = t >= switch_by[rows, np.minimum(current, count - 2)]
            current = np.where(not_last & (near | late), current + 1, current)
        delta = waypoints[rows, current] - states[:, t, :2]
        bearing = np.arctan2(delta[:, 1], delta[:, 0])
        heading_error = (bearing - states[:, t, 2] + math.pi) % (2 * math.pi) - math.pi
        dist = np.hypot(delta[:, 0], delta[:, 1])
        v = np.minimum(speed, dist / system.dt) * np.clip(np.cos(heading_error), 0.1, 1.0)
        omega = np.where(dist < 0.05, 0.0, heading_error / system.dt)  # on the target: no spinning
        u = np.clip(np.stack((v, omega), axis=-1), system.control_low, system.control_high)
        controls[:, t] = u
        with torch.no_grad():
            states[:, t + 1] = system.step(torch.as_tensor(states[:, t]), torch.as_tensor(u)).numpy()
    return states, controls


def goal_order(x0: np.ndarray, env: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centres ``[B, 2]`` of the closer goal (g1) and the other (g2), judged from ``x0`` ``[B, ≥2]``."""
    goal_a, goal_b = env[:, 0, 0:2], env[:, 0, 2:4]
    a_first = np.hypot(*(goal_a - x0[:, :2]).T) <= np.hypot(*(goal_b - x0[:, :2]).T)
    return np.where(a_first[:, None], goal_a, goal_b), np.where(a_first[:, None], goal_b, goal_a)
