"""Per-system defaults: the settings each system needs, shipped with stlgan as package data.

``stlgan/config/defaults/<system>.yaml`` holds, for one registered system, one section per
command whose settings it changes::

    adversarial:        # AdversarialConfig keys (stlgan adversarial)
      iterations: 10
      inference: {n_predicates: 20}
    finetune:           # PolicyConfig keys (stlgan finetune)
      steps: 400
    train-policy: {...} # PolicyConfig keys (stlgan train-policy)
    train-bc: {...}     # BCConfig keys (stlgan train-bc)
    learned-dynamics:   # the learned-dynamics options of stlgan adversarial (mujoco-*)
      refit_every: 1

They are the *base layer* of a command's config: ``system defaults < -c FILE < --set KEY=VALUE
< explicit flags`` (``--iterations``, ``--steps`` ...). Layers merge key by key, nested sections
too (a file's ``policy: {steps: 50}`` keeps the defaults' other ``policy`` keys); a list or a
plain value replaces the one below it whole. A system without a file, or a command without a
section, starts from the models' own defaults. The run records the effective config
(``run.json``), so a run never depends on which defaults were shipped when it is resumed.
"""

from __future__ import annotations

import copy
import functools
import os
import re
from collections.abc import Iterable, Mapping
from importlib import resources
from typing import Any

from pydantic import Field

from stlgan.config._base import ConfigModel, Model, Override, load_config, read_yaml_mapping
from stlgan.config.limits import MAX_EPOCHS, MAX_ITERATIONS, MAX_ROLLOUTS
from stlgan.config.training import AdversarialConfig, BCConfig, PolicyConfig
from stlgan.errors import ConfigError

__all__ = [
    "COMMAND_SECTIONS",
    "DynamicsDefaults",
    "command_config",
    "deep_merge",
    "defaults_file",
    "system_defaults",
    "systems_with_defaults",
]


class DynamicsDefaults(ConfigModel):
    """The ``learned-dynamics`` section: defaults of ``stlgan adversarial``'s learned-dynamics flags.

    Attributes:
        refit_every: ``--refit-every``: refit the dynamics model every K iterations (None: once).
        real_rollouts, exploration_episodes, selection_episodes, dynamics_epochs: the flags of
            the same names (:class:`~stlgan.config.LearnedDynamicsConfig`).
    """

    refit_every: int | None = Field(None, ge=1, le=MAX_ITERATIONS)
    real_rollouts: int | None = Field(None, ge=1, le=MAX_ROLLOUTS)
    exploration_episodes: int | None = Field(None, ge=0, le=MAX_ROLLOUTS)
    selection_episodes: int | None = Field(None, ge=0, le=MAX_ROLLOUTS)
    dynamics_epochs: int | None = Field(None, ge=1, le=MAX_EPOCHS)


def _command_models() -> dict[str, type[ConfigModel]]:
    return {
        "adversarial": AdversarialConfig,
        "finetune": PolicyConfig,
        "train-policy": PolicyConfig,
        "train-bc": BCConfig,
        "learned-dynamics": DynamicsDefaults,
    }


#: the sections a defaults file may hold (the command whose config each one is the base of)
COMMAND_SECTIONS = ("adversarial", "finetune", "train-policy", "train-bc", "learned-dynamics")
_NAME = re.compile(r"[a-z0-9][a-z0-9-]*")


def defaults_file(system: str) -> Any:
    """The package resource ``defaults/<system>.yaml`` (it may not exist)."""
    return resources.files("stlgan.config").joinpath("defaults", f"{system}.yaml")


def systems_with_defaults() -> list[str]:
    """The system names that have a defaults file, sorted."""
    folder = resources.files("stlgan.config").joinpath("defaults")
    if not folder.is_dir():
        return []
    return sorted(p.name[: -len(".yaml")] for p in folder.iterdir() if p.name.endswith(".yaml"))


@functools.cache
def _read(system: str) -> dict[str, Any]:
    if not _NAME.fullmatch(system):  # a user's own system with an odd name has no shipped file
        return {}
    resource = defaults_file(system)
    if not resource.is_file():
        return {}
    with resources.as_file(resource) as path:
        data = read_yaml_mapping(path)
    where = f"the {system} system's defaults ({path.name})"
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping of command sections, got {type(data).__name__}")
    unknown = sorted(set(data) - set(COMMAND_SECTIONS))
    if unknown:
        raise ConfigError(
            f"{where}: unknown section(s) {', '.join(unknown)}; known: {', '.join(COMMAND_SECTIONS)}"
        )
    for section, value in data.items():
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: {section}: expected a mapping of settings, got {value!r}")
    return data


def system_defaults(system: str, command: str) -> dict[str, Any]:
    """The ``command`` section of ``system``'s defaults file (a copy; ``{}`` where there is none).

    Raises:
        ConfigError: an unknown command, or a shipped file that is not a mapping of sections.
    """
    if command not in COMMAND_SECTIONS:
        raise ConfigError(f"no defaults section {command!r}; known: {', '.join(COMMAND_SECTIONS)}")
    return copy.deepcopy(_read(system).get(command, {}))


def deep_merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """``over`` laid over ``base``: mappings merge key by key (recursively), anything else replaces.

    A key ``over`` sets to null replaces the base's value too (``conjunct_coverage: null`` turns
    a default off). Neither argument is changed.
    """
    result = copy.deepcopy(dict(base))
    for key, value in over.items():
        below = result.get(key)
        if isinstance(below, Mapping) and isinstance(value, Mapping):
            result[key] = deep_merge(below, value)
        else:
            result[key] = copy.deepcopy(value)
    return result


def command_config(
    command: str,
    system: str | None,
    source: str | os.PathLike[str] | Mapping[str, Any] | None,
    overrides: Iterable[Override] = (),
    *,
    model: type[Model] | None = None,
    where: str | None = None,
    section: str | None = None,
) -> Model:
    """A command's effective config: ``system`` defaults < ``source`` (-c) < ``overrides`` (--set, flags).

    Args:
        command: one of :data:`COMMAND_SECTIONS` (``"adversarial"``, ``"finetune"`` ...).
        system: the system's registered name (None: no system defaults).
        source: the ``-c`` file, a mapping, or None.
        overrides: dotted ``key=value`` settings, then the explicit flags (later ones win).
        model: the config model (default: the command's own).
        where: names the source in messages (default: the file's path).
        section: a file holding only this one section is read as that section (``policy:``).

    Raises:
        ConfigError: as :func:`~stlgan.config.load_config`.
    """
    chosen = model or _command_models()[command]
    base = system_defaults(system, command) if system is not None else {}
    if source is None:
        data: Mapping[str, Any] = {}
    elif isinstance(source, Mapping):
        data = source
    else:
        where = where or str(source)
        data = read_yaml_mapping(source)
        if not isinstance(data, dict):
            raise ConfigError(f"{where}: expected a mapping of settings, got {type(data).__name__}")
    if section is not None and set(data) == {section} and isinstance(data[section], dict):
        data = data[section]
    if where is None and not data and base:
        where = f"the {system} system's defaults"
    return load_config(deep_merge(base, data), chosen, overrides, where=where)  # type: ignore[return-value]
