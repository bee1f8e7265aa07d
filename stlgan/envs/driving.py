"""The self-driving scenario (paper §5.3), simulated: ego, another vehicle, maybe a pedestrian.

Both vehicles drive along the same road in adjacent lanes toward an unmarked crosswalk at position
``CROSSWALK = 40`` (m). The other vehicle starts 8–12 m ahead of the ego. When a pedestrian crosses,
the other vehicle brakes (constant deceleration) to a stop 1–3 m before the crosswalk and waits;
otherwise it drives on at its cruising speed (3–5 m/s) without slowing. Fog and the other vehicle
hide the pedestrian from the ego: the ego can only *see the other vehicle brake*.

Ego dynamics: a double integrator that never drives backwards (``dt = 0.2`` s, ``T = 57``),
control ``a ∈ [−5, 3]`` m/s²::

    v_eg(t+1) = max(v_eg + dt·a, 0)              (clamped: the ego never reverses)
    p_eg(t+1) = p_eg + dt·(v_eg + v_eg(t+1)) / 2  (trapezoid: consistent with the clamp)

State ``x = (p_eg, v_eg, p_ot, v_ot)`` = features (``h(x) = x``); agent ``(p_eg, v_eg)``,
environment ``(p_ot, v_ot)``.

Expert ego: accelerates from 2.5–3.5 m/s to a cruising speed of 4.2–5.4 m/s (so above 4, the
tightened limit of the paper's unseen scenario, and far below 10); when it sees the other vehicle
slow down by 0.3 m/s it reacts (after 1–4 steps) by braking smoothly to a full stop 2–5 m before the
crosswalk and waits; otherwise it drives through. Negatives are the plausible mistakes: driving
through while a pedestrian crosses, hesitating (slowing then going on), stopping too late (past the
crosswalk), stopping or hesitating for nothing, and speeding above 10.

The expert rules (:func:`driving_rules`) hold for every expert and each negative violates one::

    (F[0,57](v_ot < 2) -> (F[0,57](v_eg < 0.01) & G[0,57](p_eg < 40)))    pedestrian: full stop before it
    & (G[0,57](v_ot >= 2) -> G[0,57](v_eg > 1))                           no pedestrian: keep moving
    & G[0,57]((v_eg <= 10) & (v_eg > -1))                                 the speed limit
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from stlgan.data import Demonstrations
from stlgan.envs.base import System, check_count
from stlgan.errors import StlganError
from stlgan.formula.ast import Always, And, Eventually, Formula, Implies, Interval, Predicate
from stlgan.formula.semantics import satisfied
from stlgan.progress import Progress, report

CROSSWALK = 40.0
SPEED_LIMIT = 10.0
#: ``v_ot`` below this means the other vehicle stopped (for a pedestrian).
STOPPED_OTHER_SPEED = 2.0
#: The ego "sees" the other vehicle brake once its speed fell this far below its cruising speed.
BRAKE_SEEN_DROP = 0.3
#: The ego's cruise controller: ``a = gain · (v_target − v)`` clipped into the box.
CRUISE_GAIN = 1.5


def _pred(name: str, op: str, bound: float) -> Predicate:
    return Predicate(((1.0, name),), op, bound)  # type: ignore[arg-type]


def driving_rules(horizon: int = 57) -> Formula:
    """The expert rules of the driving scenario (see the module docstring)."""
    whole = Interval(0, horizon)
    pedestrian = Eventually(_pred("v_ot", "<", STOPPED_OTHER_SPEED), whole)
    no_pedestrian = Always(_pred("v_ot", ">=", STOPPED_OTHER_SPEED), whole)
    stop_before = And(
        (Eventually(_pred("v_eg", "<", 0.01), whole), Always(_pred("p_eg", "<", CROSSWALK), whole))
    )
    keep_moving = Always(_pred("v_eg", ">", 1.0), whole)
    speed_limit = Always(And((_pred("v_eg", "<=", SPEED_LIMIT), _pred("v_eg", ">", -1.0))), whole)
    return And((Implies(pedestrian, stop_before), Implies(no_pedestrian, keep_moving), speed_limit))


@dataclass
class EgoBehaviour:
    """Per-episode parameters of the scripted ego driver (arrays ``[B]``).

    Attributes:
        cruise: target cruising speed.
        reacts: whether it reacts to the other vehicle braking.
        delay: reaction delay in steps after it sees the braking.
        trigger: for episodes that do not react, the step at which the manoeuvre starts
            (``horizon + 1`` = never).
        manoeuvre: 0 stop at ``stop_at``, 1 hesitate (slow to ``slow_to`` for ``hold`` steps then
            resume), 2 nothing (keep cruising).
        stop_at: where a stop manoeuvre ends (m); ``inf``: about 2 s ahead of where it starts.
        slow_to, hold: the hesitation's speed and length (steps).
    """

    cruise: np.ndarray
    reacts: np.ndarray
    delay: np.ndarray
    trigger: np.ndarray
    manoeuvre: np.ndarray
    stop_at: np.ndarray
    slow_to: np.ndarray
    hold: np.ndarray


STOP, HESITATE, CRUISE = 0, 1, 2


class DrivingSystem(System):
    """The self-driving scenario: ego double integrator, other vehicle and pedestrian scripted."""

    name = "driving"
    description = "ego at a crosswalk: stop if the other vehicle brakes for a hidden pedestrian"
    agent_state_names = ("p_eg", "v_eg")
    env_state_names = ("p_ot", "v_ot")
    feature_names = ("p_eg", "v_eg", "p_ot", "v_ot")
    control_names = ("a_eg",)
    horizon = 57
    dt = 0.2
    figure = "road"

    def __init__(self) -> None:
        self.control_low = np.array([-5.0])
        self.control_high = np.array([3.0])

    def params(self) -> dict[str, Any]:
        return {
            **super().params(),
            "crosswalk": CROSSWALK,
            "speed_limit": SPEED_LIMIT,
            "stopped_other_speed": STOPPED_OTHER_SPEED,
        }

    # ---------------------------------------------------------------- dynamics and features
    def step(self, x_ag: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """Double integrator that never reverses: ``v' = max(v + dt·a, 0)``, ``p' = p + dt·(v + v')/2``.

        Args:
            x_ag: ``[B, 2]`` = ``(p_eg, v_eg)``.
            u: ``[B, 1]`` = ``a_eg``.
        """
        p, v = x_ag.unbind(-1)
        v_next = torch.clamp(v + self.dt * u[..., 0], min=0.0)
        return torch.stack((p + 0.5 * self.dt * (v + v_next), v_next), dim=-1)

    def features(self, x_ag_traj: torch.Tensor, x_env_traj: torch.Tensor) -> torch.Tensor:
        """``h(x) = x = (p_eg, v_eg, p_ot, v_ot)``: ``[B, T+1, 4]``."""
        return torch.cat((x_ag_traj, x_env_traj), dim=-1)

    # ---------------------------------------------------------------- samplers
    def sample_initial_agent(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``p_eg ∈ [0, 2]``, ``v_eg ∈ [2.5, 3.5]`` uniform: ``[n, 2]``.

        The start speed is below the road-works limit 4, so that limit is feasible from t = 0.
        """
        return np.stack((rng.uniform(0.0, 2.0, n), rng.uniform(2.5, 3.5, n)), axis=-1)

    def sample_environment(
        self, n: int, rng: np.random.Generator, pedestrian: np.ndarray | None = None
    ) -> np.ndarray:
        """Trajectories ``[n, T+1, 2]`` of the other vehicle ``(p_ot, v_ot)``.

        Args:
            n: number of trajectories.
            rng: the random generator.
            pedestrian: ``[n]`` bool, whether a pedestrian crosses; random (probability ½) if None.

        The other vehicle starts at ``p_ego_max + [8, 12]`` with speed ``[3, 5]``; with a
        pedestrian it brakes at constant deceleration over the last 10–16 m before a stop point
        1–3 m before the crosswalk, and stays stopped.
        """
        if pedestrian is None:
            pedestrian = rng.random(n) < 0.5
        pedestrian = np.asarray(pedestrian, dtype=bool)
        p0 = 2.0 + rng.uniform(8.0, 12.0, n)
        speed = rng.uniform(3.0, 5.0, n)
        stop_at = CROSSWALK - rng.uniform(1.0, 3.0, n)
        brake_length = rng.uniform(10.0, 16.0, n)
        decel = speed**2 / (2.0 * brake_length)
        brake_from = stop_at - brake_length
        p = np.empty((n, self.horizon + 1))
        v = np.empty((n, self.horizon + 1))
        p[:, 0], v[:, 0] = p0, speed
        for t in range(self.horizon):
            braking = pedestrian & (p[:, t] >= brake_from)
            v_next = np.where(braking, np.maximum(v[:, t] - self.dt * decel, 0.0), v[:, t])
            p_next = p[:, t] + 0.5 * self.dt * (v[:, t] + v_next)
            # never beyond the stop point (the last braking step may overshoot by a few cm)
            p[:, t + 1] = np.where(pedestrian, np.minimum(p_next, stop_at), p_next)
            v[:, t + 1] = np.where(pedestrian & (p[:, t + 1] >= stop_at), 0.0, v_next)
        return np.stack((p, v), axis=-1)

    @property
    def true_formula(self) -> Formula:
        """The expert rules (:func:`driving_rules`); the scenario has no other ground truth."""
        return driving_rules(self.horizon)

    def situations(self, env_traj: np.ndarray) -> dict[str, np.ndarray]:
        """``{"pedestrian": mask, "none": mask}``: a pedestrian is present when the other vehicle stops."""
        pedestrian = np.asarray(env_traj)[:, :, 1].min(axis=1) < STOPPED_OTHER_SPEED
        return {"pedestrian": pedestrian, "none": ~pedestrian}

    # ---------------------------------------------------------------- the scripted ego
    def drive(
        self, x0: np.ndarray, env: np.ndarray, behaviour: EgoBehaviour, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """Roll out the scripted ego driver (numpy loop over time, batched over episodes).

        Returns:
            ``(states [B, T+1, 2], controls [B, T, 1])``.
        """
        n = x0.shape[0]
        states = np.empty((n, self.horizon + 1, 2))
        controls = np.empty((n, self.horizon, 1))
        states[:, 0] = x0
        v_ot = env[:, :, 1]
        seen = v_ot < (v_ot[:, :1] - BRAKE_SEEN_DROP)
        seen_at = np.where(seen.any(axis=1), seen.argmax(axis=1), self.horizon + 1)
        start = np.where(behaviour.reacts, seen_at + behaviour.delay, behaviour.trigger)
        jitter = rng.normal(0.0, 0.05, size=(n, self.horizon))  # a human's uneven throttle
        stop_at = behaviour.stop_at.copy()
        for t in range(self.horizon):
            p, v = states[:, t, 0], states[:, t, 1]
            # a stop with no place planned (stopping for nothing) ends ~2 s of braking ahead
            unplanned = np.isinf(stop_at) & (t >= start)
            stop_at[unplanned] = np.minimum(p + v, CROSSWALK - 2.0)[unplanned]
            cruise = CRUISE_GAIN * (behaviour.cruise - v) + jitter[:, t]
            # braking to stop at `stop_at`: constant deceleration v²/(2·distance), exact stop at the end
            distance = np.maximum(stop_at - p, 0.05)
            brake = -(v**2) / (2.0 * distance)
            brake = np.where(v + self.dt * brake < 0.05, -v / self.dt, brake)
            hesitating = t < start + behaviour.hold
            slow = 2.0 * CRUISE_GAIN * (behaviour.slow_to - v)  # a hesitation is a clear slow-down
            manoeuvre = np.select(
                [behaviour.manoeuvre == STOP, (behaviour.manoeuvre == HESITATE) & hesitating],
                [brake, slow],
                cruise,
            )
            a = np.where(t >= start, manoeuvre, cruise)
            a = np.clip(a, self.control_low[0], self.control_high[0])
            controls[:, t, 0] = a
            with torch.no_grad():
                states[:, t + 1] = self.step(
                    torch.as_tensor(states[:, t]), torch.as_tensor(a[:, None])
                ).numpy()
        return states, controls

    def _behaviour(self, kind: np.ndarray, pedestrian: np.ndarray, rng: np.random.Generator) -> EgoBehaviour:
        """Ego parameters per episode for the behaviour ``kind`` (see :data:`BEHAVIOURS`)."""
        n = kind.shape[0]
        never = np.full(n, self.horizon + 1)
        b = EgoBehaviour(
            cruise=rng.uniform(4.2, 5.4, (n,)),
            reacts=np.zeros(n, dtype=bool),
            delay=rng.integers(1, 5, (n,)),
            trigger=never.copy(),
            manoeuvre=np.full(n, CRUISE),
            stop_at=CROSSWALK - rng.uniform(2.0, 5.0, (n,)),
            slow_to=rng.uniform(0.2, 0.8, (n,)),
            hold=rng.integers(6, 12, (n,)),
        )
        for code, name in enumerate(BEHAVIOURS):
            rows = kind == code
            if name == "expert":
                b.reacts[rows] = True
                b.manoeuvre[rows] = np.where(pedestrian[rows], STOP, CRUISE)
            elif name == "drives-through":
                pass  # cruises on whatever the other vehicle does
            elif name == "hesitates":
                # reacts to the braking (or to nothing, at a random moment) but only slows down
                b.reacts[rows] = pedestrian[rows]
                b.trigger[rows] = rng.integers(10, 40, rows.sum())
                b.manoeuvre[rows] = HESITATE
                b.slow_to[rows] = np.where(
                    pedestrian[rows], rng.uniform(0.8, 2.0, rows.sum()), b.slow_to[rows]
                )
            elif name == "stops-late":
                b.reacts[rows] = True
                b.manoeuvre[rows] = STOP
                b.stop_at[rows] = CROSSWALK + rng.uniform(1.0, 4.0, rows.sum())
            elif name == "stops-for-nothing":
                b.trigger[rows] = rng.integers(10, 35, rows.sum())
                b.manoeuvre[rows] = STOP
                b.stop_at[rows] = np.inf  # decided when it starts braking, see `drive`
            elif name == "speeding":
                b.cruise[rows] = rng.uniform(10.5, 12.0, rows.sum())
        return b

    def demonstrations(
        self, kinds: np.ndarray, pedestrian: np.ndarray, rng: np.random.Generator, max_tries: int = 20
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Episodes of the given behaviours, redrawn until each is labelled right by the expert rules.

        Experts must satisfy :func:`driving_rules`, every other behaviour must violate it (checked
        with the exact monitor). Returns ``(agent states, env trajectories, controls, labels)``.
        """
        n = kinds.shape[0]
        labels = np.where(kinds == BEHAVIOURS.index("expert"), 1, -1)
        x_ag = np.empty((n, self.horizon + 1, 2))
        env = np.empty((n, self.horizon + 1, 2))
        controls = np.empty((n, self.horizon, 1))
        todo = np.arange(n)
        rules = self.true_formula
        for _ in range(max_tries):
            x0 = self.sample_initial_agent(todo.size, rng)
            env_todo = self.sample_environment(todo.size, rng, pedestrian[todo])
            behaviour = self._behaviour(kinds[todo], pedestrian[todo], rng)
            states, acts = self.drive(x0, env_todo, behaviour, rng)
            feats = np.concatenate((states, env_todo), axis=-1)
            ok = satisfied(rules, feats, self.feature_names) == (labels[todo] == 1)
            situation_ok = self.situations(env_todo)["pedestrian"] == pedestrian[todo]
            keep = ok & situation_ok
            x_ag[todo[keep]], env[todo[keep]], controls[todo[keep]] = states[keep], env_todo[keep], acts[keep]
            todo = todo[~keep]
            if todo.size == 0:
                return x_ag, env, controls, labels
        raise StlganError(f"could not generate {todo.size} driving episodes that follow their behaviour")

    # ---------------------------------------------------------------- demonstrations
    def expert(self, n: int, rng: np.random.Generator, progress: Progress | None = None) -> Demonstrations:
        """``n`` expert episodes: the first half with a pedestrian, the rest without."""
        n = check_count(n)
        pedestrian = np.arange(n) < (n + 1) // 2
        kinds = np.full(n, BEHAVIOURS.index("expert"))
        demos = self._package(kinds, pedestrian, rng)
        report(progress, "expert", n, n)
        return demos

    def negatives(self, n: int, rng: np.random.Generator) -> Demonstrations:
        """``n`` negative episodes, half with a pedestrian, each violating the expert rules."""
        n = check_count(n, "number of negatives")
        pedestrian = np.arange(n) < (n + 1) // 2
        return self._package(self._negative_kinds(pedestrian), pedestrian, rng)

    def dataset(self, n: int, rng: np.random.Generator, progress: Progress | None = None) -> Demonstrations:
        """The paper's mixed data set: ``n`` episodes (a multiple of 4), a quarter each of
        {positive, negative} × {pedestrian, none}, in that order."""
        n = check_count(n)
        if n % 4:
            raise StlganError(
                f"the driving data set is split in quarters; -n must be a multiple of 4, got {n}"
            )
        q = n // 4
        positive = np.repeat([True, True, False, False], q)
        pedestrian = np.tile(np.repeat([True, False], q), 2)
        kinds = np.where(positive, BEHAVIOURS.index("expert"), self._negative_kinds(pedestrian))
        demos = self._package(kinds, pedestrian, rng)
        report(progress, "expert", n, n)
        return demos

    def _negative_kinds(self, pedestrian: np.ndarray) -> np.ndarray:
        """The mistakes in turn: with a pedestrian drive through / hesitate / stop late / speed;
        without one stop for nothing / hesitate / speed."""
        with_ped = [BEHAVIOURS.index(k) for k in ("drives-through", "hesitates", "stops-late", "speeding")]
        without = [BEHAVIOURS.index(k) for k in ("stops-for-nothing", "hesitates", "speeding")]
        index = np.arange(pedestrian.size)
        return np.where(pedestrian, np.take(with_ped, index % 4), np.take(without, index % 3))

    def _package(self, kinds: np.ndarray, pedestrian: np.ndarray, rng: np.random.Generator) -> Demonstrations:
        x_ag, env, controls, labels = self.demonstrations(kinds, pedestrian, rng)
        meta = {
            "kind": "driving",
            "pedestrian": [bool(p) for p in pedestrian],
            "behaviour": [BEHAVIOURS[k] for k in kinds],
        }
        return self.make_demonstrations(x_ag, env, controls, labels, meta)


#: Ego behaviours: the expert and the mistakes used as negatives.
BEHAVIOURS = ("expert", "drives-through", "hesitates", "stops-late", "stops-for-nothing", "speeding")
