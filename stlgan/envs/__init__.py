"""Case-study systems and the registry that names them.

``get_system(name)`` builds a registered system; ``list_systems()`` gives the names. Registered:
``navigation``, ``navigation-ood`` (random navigation with a unicycle, paper §5.1, and its
out-of-distribution layout), ``driving`` (the self-driving scenario, paper §5.3), and
``mujoco-pendulum``, ``mujoco-reacher`` (MuJoCo tasks with learned dynamics, paper §5.2;
simulating them needs the extra ``stlgan[mujoco]``).
A user's own system is a subclass of :class:`System`; :func:`register_system` adds it to the registry.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from stlgan.envs.base import System, simulate
from stlgan.envs.driving import DrivingSystem
from stlgan.envs.mujoco import PendulumSystem, ReacherSystem
from stlgan.envs.navigation import NavigationSystem
from stlgan.errors import StlganError


def _navigation() -> System:
    return NavigationSystem("navigation")


def _navigation_ood() -> System:
    return NavigationSystem(
        "navigation-ood",
        goal_a_x=4.75,
        obstacle_x=3.5,
        goal_b_x=6.0,
        description="navigation with the regions moved: obstacle x=3.5 first, goals x=4.75, 6 (OOD study)",
    )


def _driving() -> System:
    return DrivingSystem()


def _mujoco_pendulum() -> System:
    return PendulumSystem()


def _mujoco_reacher() -> System:
    return ReacherSystem()


#: Registered systems: name → factory building a fresh instance.
SYSTEMS: dict[str, Callable[[], System]] = {
    "navigation": _navigation,
    "navigation-ood": _navigation_ood,
    "driving": _driving,
    "mujoco-pendulum": _mujoco_pendulum,
    "mujoco-reacher": _mujoco_reacher,
}


def list_systems() -> list[str]:
    """The registered system names, in registration order."""
    return list(SYSTEMS)


def get_system(name: str) -> System:
    """A fresh instance of the system registered as ``name``.

    Raises:
        StlganError: no system has that name (the message lists the known ones).
    """
    factory = SYSTEMS.get(name)
    if factory is None:
        raise StlganError(f"unknown system {name!r}; known systems: {', '.join(SYSTEMS)}")
    return factory()


def describe_systems() -> list[dict[str, Any]]:
    """Name, description, horizon, dt, features, states and control box of every registered system."""
    out = []
    for name in SYSTEMS:
        system = get_system(name)
        out.append(
            {
                "name": name,
                "description": system.description,
                "horizon": system.horizon,
                "dt": system.dt,
                "features": list(system.feature_names),
                "agent_state": list(system.agent_state_names),
                "env_state": list(system.env_state_names),
                "controls": list(system.control_names),
                "control_low": [float(v) for v in system.control_low],
                "control_high": [float(v) for v in system.control_high],
            }
        )
    return out


def register_system(name: str, factory: Callable[[], System]) -> None:
    """Register a user-defined system under ``name`` (replacing any system of that name)."""
    SYSTEMS[name] = factory


__all__ = [
    "SYSTEMS",
    "System",
    "describe_systems",
    "get_system",
    "list_systems",
    "register_system",
    "simulate",
]
