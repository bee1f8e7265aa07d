"""The TLINet network's configuration, as the network code uses it.

The models live in the config layer (:mod:`stlgan.config.tlinet`): :class:`TLINetConfig` is the
architecture (saved with every model bundle), :class:`TLINetTraining` how it is trained (saved with
the run). This module re-exports them and builds the paper's default structure.
"""

from __future__ import annotations

from typing import Any

from stlgan.config import load_config
from stlgan.config.tlinet import (
    BooleanLayerConfig,
    TemporalLayerConfig,
    TLINetConfig,
    TLINetSettings,
    TLINetTraining,
    default_boolean,
)

__all__ = [
    "BooleanLayerConfig",
    "TLINetConfig",
    "TLINetSettings",
    "TLINetTraining",
    "TemporalLayerConfig",
    "default_config",
]


def default_config(n_features: int, horizon: int, boolean_layers: int = 1, **overrides: Any) -> TLINetConfig:
    """The paper's default structure for ``n_features`` features (``overrides``: architecture keys).

    ``boolean_layers=1``: predicate 2·n_f → temporal 2·n_f (t = 0) → one learned Boolean module.
    ``boolean_layers=2`` (driving): … → Boolean layer of 2 modules → Boolean 1, so a disjunction of
    conjunctions ``(… ∧ …) ∨ (… ∧ …)`` is representable.
    """
    values = {"n_features": n_features, "horizon": horizon, "boolean": default_boolean(boolean_layers)}
    return load_config({**values, **overrides}, TLINetConfig)
