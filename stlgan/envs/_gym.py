"""The MuJoCo extra's gymnasium side: the environment behind each system, and a guarded import.

Kept apart from :mod:`stlgan.envs.mujoco` (the systems) and :mod:`stlgan.envs.mujoco_expert` (the
PPO experts) because both need it and neither should import the other for it.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from stlgan.errors import StlganError

#: What to tell a user who lacks the extra.
MUJOCO_EXTRA_HINT = "install the MuJoCo extra: pip install 'stlgan[mujoco]'"

#: The gymnasium environment behind each system.
GYM_IDS = {"mujoco-pendulum": "InvertedPendulum-v4", "mujoco-reacher": "Reacher-v4"}


def require_extra(module: str, purpose: str = "the MuJoCo systems") -> ModuleType:
    """Import ``module`` from the MuJoCo extra, or raise a clear error naming the extra.

    Args:
        module: a module name such as ``"gymnasium"``, ``"stable_baselines3"`` or ``"imitation"``.
        purpose: what needs it, for the message.

    Raises:
        StlganError: the module (or one of its own dependencies, e.g. the ``mujoco`` bindings)
            cannot be imported.
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise StlganError(
            f"{purpose} need {module!r}, which is not importable ({exc}); {MUJOCO_EXTRA_HINT}"
        ) from None


def gym_id(system_name: str) -> str:
    """The gymnasium environment id of MuJoCo system ``system_name``.

    Raises:
        StlganError: ``system_name`` is not a MuJoCo system.
    """
    if system_name not in GYM_IDS:
        raise StlganError(f"no PPO expert for system {system_name!r}; MuJoCo systems: {sorted(GYM_IDS)}")
    return GYM_IDS[system_name]
