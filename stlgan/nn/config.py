"""The TLINet network configuration: a typed dataclass that round-trips through YAML.

A network is a stack, bottom-up::

    predicate layer (P modules)  →  temporal layers (P modules each; all but the last slide over
    time, the last is evaluated at t = 0)  →  Boolean layers (widths w_1, ..., w_k = 1)

Every temporal layer has one module per predicate (branch ``i`` of a temporal layer reads branch
``i`` of the layer below), so with two temporal layers branch ``i`` reads ``O2_[a2,b2] O1_[a1,b1] π_i``.

The YAML file mirrors the dataclasses field by field (see ``examples/configs/``); an unknown key is
a :class:`~stlgan.errors.ConfigError` naming the key and the allowed ones, so a typo never goes
unnoticed. Files are read with ``yaml.safe_load`` only.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stlgan.errors import ConfigError

TEMPORAL_TYPES = ("learned", "F", "G")
BOOLEAN_TYPES = ("learned", "and", "or")
PREDICATE_KINDS = ("coordinate", "linear")
DTYPES = ("float64", "float32")


@dataclass
class TemporalLayerConfig:
    """One temporal layer (one module per branch).

    Attributes:
        type: ``learned`` (κ ∈ [0,1] mixes ``κ·F + (1−κ)·G``, decoded F if κ > 0.5), ``F`` or ``G``.
        tau: slope width of the soft trapezoid window (time steps). The default 2 (the reference
            uses 1) gives every window edge two ramp samples, hence gradients from twice as many
            traces; it made planted-formula recovery markedly more reliable.
    """

    type: str = "learned"
    tau: float = 2.0


@dataclass
class BooleanLayerConfig:
    """One Boolean layer of ``width`` modules, each over all outputs of the layer below.

    Attributes:
        width: number of modules; the last Boolean layer must have width 1.
        type: ``learned`` (κ > 0.5 decodes to ∨), ``and`` or ``or``.
    """

    width: int = 1
    type: str = "learned"


@dataclass
class TLINetConfig:
    """Everything that defines a TLINet network and how it is trained.

    Attributes:
        n_features: D, the number of feature columns of the signals.
        horizon: T; signals have T + 1 samples and windows live in ``[0, T]``.
        predicate: ``coordinate`` (``a·y_c − b``, one feature per module) or ``linear`` (``aᵀy − b``).
        n_predicates: number of predicate modules (and temporal branches); default ``2·n_features``.
        coords: feature index of each coordinate predicate; default: each feature twice, once
            initialised as ``y_c > θ`` (a > 0) and once as ``y_c < θ`` (a < 0).
        temporal: one or two temporal layers, innermost first; the last is evaluated at t = 0, an
            inner one slides over time (``O2_[a2,b2] O1_[a1,b1] π``).
        boolean: Boolean layers, bottom-up; the last has width 1.
        beta, h: sparse-softmax temperature and scale of the temporal modules (raised automatically
            to the soundness bound ``n ≤ 1 + βh·e^{1+βh}`` for windows of ``horizon + 1`` samples).
        normalize: scale features by a robust per-feature offset/scale learned from the training
            data (thresholds are mapped back to real units when decoding).
        straight_through: train with the decoded structure in the forward pass — binarised p and
            κ, hard windows — and the soft relaxation's gradients in the backward pass (straight-
            through estimator). The network's output then has the sign of the decoded formula's
            robustness (only the sparse softmax stays smooth), so the accuracy being optimised is
            the formula's. ``false``: the reference's fully soft forward pass.
        init: ``search`` (default): each branch starts at the window, type and threshold that best
            serves as a conjunct on the training data (:meth:`stlgan.nn.tlinet.TLINet.search_init`);
            ``random``: random windows and data-quantile thresholds only.
        dtype: ``float64`` (default) or ``float32``; every parameter and buffer uses it.
        lr, epochs, batch_size: Adam learning rate, epochs, mini-batch size.
        type_lr_scale: the learned operator types κ use ``type_lr_scale · lr`` (a type flips a
            whole operator; at the full rate it oscillates).
        margin_weight: β1, the weight of the margin reward ``−β1·ε``.
        bimodal_weight: β2, the weight of the bimodal regulariser ``Σ θ(1−θ)`` on κ's and p's.
        l2_weight: weight of the l2 penalty on the Boolean activations p.
        eval_every: evaluate the decoded formula every this many epochs (checkpoint selection).
        val_split: fraction of the data held out for validation.
        patience: early stopping: stop once this many epochs have passed (counted at the
            checkpoints) since the decoded formula last improved its validation MCR or, at an
            equal validation MCR, its margin on the training data (docs/inference.md); 0 trains
            every epoch. The adversarial loop sets 0 unless its ``inference:`` section sets it.
    """

    n_features: int
    horizon: int
    predicate: str = "coordinate"
    n_predicates: int | None = None
    coords: list[int] | None = None
    temporal: list[TemporalLayerConfig] = field(default_factory=lambda: [TemporalLayerConfig()])
    boolean: list[BooleanLayerConfig] = field(default_factory=lambda: [BooleanLayerConfig()])
    beta: float = 2.5
    h: float = 1.0
    normalize: bool = True
    straight_through: bool = True
    init: str = "search"
    dtype: str = "float64"
    lr: float = 0.1
    type_lr_scale: float = 0.1
    epochs: int = 200
    batch_size: int = 64
    margin_weight: float = 1e-3
    bimodal_weight: float = 0.1
    l2_weight: float = 0.0
    eval_every: int = 10
    val_split: float = 0.2
    patience: int = 40

    def __post_init__(self) -> None:
        self.validate()

    @property
    def predicate_count(self) -> int:
        """The number of predicate modules (``n_predicates`` or ``2·n_features``)."""
        if self.coords is not None:
            return len(self.coords)
        return self.n_predicates if self.n_predicates is not None else 2 * self.n_features

    @property
    def predicate_coords(self) -> list[int]:
        """The feature index of each coordinate predicate."""
        if self.coords is not None:
            return list(self.coords)
        return [(i // 2) % self.n_features for i in range(self.predicate_count)]

    def validate(self) -> None:
        """Check every field; raise :class:`ConfigError` naming the first bad one."""

        def need(ok: bool, what: str) -> None:
            if not ok:
                raise ConfigError(f"TLINet config: {what}")

        need(
            _is_int(self.n_features) and self.n_features >= 1,
            f"n_features must be ≥ 1, got {self.n_features}",
        )
        need(_is_int(self.horizon) and self.horizon >= 1, f"horizon must be ≥ 1, got {self.horizon}")
        need(
            self.predicate in PREDICATE_KINDS,
            f"predicate must be one of {PREDICATE_KINDS}, got {self.predicate!r}",
        )
        if self.n_predicates is not None:
            need(_is_int(self.n_predicates) and self.n_predicates >= 1, "n_predicates must be ≥ 1")
        if self.coords is not None:
            need(
                isinstance(self.coords, list)
                and len(self.coords) >= 1
                and all(_is_int(c) and 0 <= c < self.n_features for c in self.coords),
                f"coords must be a non-empty list of feature indices in [0, {self.n_features - 1}]",
            )
            if self.n_predicates is not None:
                need(self.n_predicates == len(self.coords), "n_predicates must equal len(coords)")
        # Two levels cover TLINet's structures (``O2 O1 π``); deeper nesting would make the
        # network's cut-at-the-end windows time-dependent, which no fixed STL interval expresses.
        need(1 <= len(self.temporal) <= 2, "one or two temporal layers are supported")
        for i, layer in enumerate(self.temporal):
            need(isinstance(layer, TemporalLayerConfig), f"temporal[{i}] must be a mapping")
            need(layer.type in TEMPORAL_TYPES, f"temporal[{i}].type must be one of {TEMPORAL_TYPES}")
            need(_is_num(layer.tau) and 0 < layer.tau <= 2, f"temporal[{i}].tau must be in (0, 2]")
        need(len(self.boolean) >= 1, "at least one Boolean layer is needed")
        for i, bool_layer in enumerate(self.boolean):
            need(isinstance(bool_layer, BooleanLayerConfig), f"boolean[{i}] must be a mapping")
            need(bool_layer.type in BOOLEAN_TYPES, f"boolean[{i}].type must be one of {BOOLEAN_TYPES}")
            need(_is_int(bool_layer.width) and bool_layer.width >= 1, f"boolean[{i}].width must be ≥ 1")
        need(self.boolean[-1].width == 1, "the last Boolean layer must have width 1")
        need(self.dtype in DTYPES, f"dtype must be one of {DTYPES}, got {self.dtype!r}")
        for name in ("beta", "h", "lr", "type_lr_scale"):
            need(_is_num(getattr(self, name)) and getattr(self, name) > 0, f"{name} must be > 0")
        for name in ("margin_weight", "bimodal_weight", "l2_weight"):
            need(_is_num(getattr(self, name)) and getattr(self, name) >= 0, f"{name} must be ≥ 0")
        need(_is_int(self.epochs) and self.epochs >= 0, "epochs must be an integer ≥ 0")
        for name in ("batch_size", "eval_every"):
            need(_is_int(getattr(self, name)) and getattr(self, name) >= 1, f"{name} must be an integer ≥ 1")
        need(_is_num(self.val_split) and 0 <= self.val_split < 1, "val_split must be in [0, 1)")
        need(_is_int(self.patience) and self.patience >= 0, "patience must be an integer ≥ 0 (0: off)")
        need(isinstance(self.normalize, bool), "normalize must be true or false")
        need(isinstance(self.straight_through, bool), "straight_through must be true or false")
        need(self.init in ("search", "random"), f"init must be search or random, got {self.init!r}")

    def to_dict(self) -> dict[str, Any]:
        """A plain, JSON/YAML-serialisable dict (inverse of :meth:`from_dict`)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Any, *, where: str = "TLINet config") -> TLINetConfig:
        """Build a config from a mapping, rejecting unknown keys.

        Raises:
            ConfigError: not a mapping, an unknown or missing key, or an invalid value.
        """
        values = _check_keys(data, cls, where)
        if "temporal" in values:
            values["temporal"] = [
                TemporalLayerConfig(**_check_keys(item, TemporalLayerConfig, f"{where}: temporal[{i}]"))
                for i, item in enumerate(_as_list(values["temporal"], f"{where}: temporal"))
            ]
        if "boolean" in values:
            values["boolean"] = [
                BooleanLayerConfig(**_check_keys(item, BooleanLayerConfig, f"{where}: boolean[{i}]"))
                for i, item in enumerate(_as_list(values["boolean"], f"{where}: boolean"))
            ]
        missing = [f.name for f in dataclasses.fields(cls) if f.name not in values and _required(f)]
        if missing:
            raise ConfigError(f"{where}: missing key(s) {', '.join(missing)}")
        try:
            return cls(**values)
        except TypeError as exc:  # a wrong type that validate() did not anticipate
            raise ConfigError(f"{where}: {exc}") from None

    def to_yaml(self) -> str:
        import yaml

        return yaml.safe_dump(self.to_dict(), sort_keys=False)

    def replace(self, **changes: Any) -> TLINetConfig:
        """A validated copy with some fields changed (e.g. CLI overrides)."""
        return dataclasses.replace(self, **changes)


def default_config(n_features: int, horizon: int, boolean_layers: int = 1, **overrides: Any) -> TLINetConfig:
    """The paper's default structure for ``n_features`` features.

    ``boolean_layers=1``: predicate 2·n_f → temporal 2·n_f (t = 0) → one learned Boolean module.
    ``boolean_layers=2`` (driving): … → Boolean layer of 2 modules → Boolean 1, so a disjunction of
    conjunctions ``(… ∧ …) ∨ (… ∧ …)`` is representable.
    """
    if boolean_layers not in (1, 2):
        raise ConfigError(f"boolean_layers must be 1 or 2, got {boolean_layers}")
    boolean = (
        [BooleanLayerConfig(1)] if boolean_layers == 1 else [BooleanLayerConfig(2), BooleanLayerConfig(1)]
    )
    return TLINetConfig(n_features=n_features, horizon=horizon, boolean=boolean, **overrides)


def load_config(path: str | os.PathLike[str], **defaults: Any) -> TLINetConfig:
    """Read a YAML config file (``yaml.safe_load``).

    ``defaults`` fill keys the file leaves out (the CLI passes ``n_features`` and ``horizon`` taken
    from the data), so a config file may describe only the structure and hyper-parameters.
    """
    import yaml

    source = Path(path)
    try:
        text = source.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{source}: cannot read config ({exc.strerror or exc})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{source}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected a mapping of config keys, got {type(data).__name__}")
    merged = {**defaults, **data}
    return TLINetConfig.from_dict(merged, where=str(source))


def _check_keys(data: Any, cls: type, where: str) -> dict[str, Any]:
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping, got {type(data).__name__}")
    allowed = [f.name for f in dataclasses.fields(cls)]
    for key in data:
        if key not in allowed:
            raise ConfigError(f"{where}: unknown key {key!r}; allowed keys: {', '.join(allowed)}")
    return dict(data)


def _as_list(value: Any, where: str) -> list:
    if not isinstance(value, list):
        raise ConfigError(f"{where}: expected a list of layers, got {type(value).__name__}")
    return value


def _required(f: dataclasses.Field) -> bool:
    return f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_num(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)
