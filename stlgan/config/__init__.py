"""The typed configuration layer: frozen models, one loader, dotted overrides, documented limits.

Every command's settings are one model here, with nested sections typed too. Use
:func:`load_config` to read a YAML file (or validate a mapping) with ``--set``-style overrides;
every problem is reported as ``where: section.key: what was expected``.
"""

from stlgan.config._base import ConfigModel, apply_overrides, load_config, parse_override, read_yaml_mapping
from stlgan.config.tlinet import (
    BooleanLayerConfig,
    TemporalLayerConfig,
    TLINetConfig,
    TLINetSettings,
    TLINetTraining,
    default_boolean,
)
from stlgan.config.training import AdversarialConfig, BCConfig, LearnedDynamicsConfig, PolicyConfig

__all__ = [
    "AdversarialConfig",
    "BCConfig",
    "BooleanLayerConfig",
    "ConfigModel",
    "LearnedDynamicsConfig",
    "PolicyConfig",
    "TLINetConfig",
    "TLINetSettings",
    "TLINetTraining",
    "TemporalLayerConfig",
    "apply_overrides",
    "default_boolean",
    "load_config",
    "parse_override",
    "read_yaml_mapping",
]
