"""TLINet's configs: the architecture (saved with every model bundle) and the training settings.

A network is a stack, bottom-up::

    predicate layer (P modules)  →  temporal layers (P modules each; all but the last slide over
    time, the last is evaluated at t = 0)  →  Boolean layers (widths w_1, ..., w_k = 1)

Every temporal layer has one module per predicate (branch ``i`` of a temporal layer reads branch
``i`` of the layer below), so with two temporal layers branch ``i`` reads ``O2_[a2,b2] O1_[a1,b1] π_i``.

Three models:

- :class:`TLINetConfig`: the architecture, with the data's sizes. It defines the network and is
  stored in a model bundle, so a bundle can be rebuilt from it.
- :class:`TLINetTraining`: how the network is trained (optimiser, epochs, loss weights,
  checkpointing). It belongs to a run, not to the model.
- :class:`TLINetSettings`: the YAML form (``stlgan infer -c``, an adversarial config's
  ``inference:`` section): every key of both, flat as in ``examples/configs/tlinet.yaml``; the data
  sizes, the Boolean layers and the patience may be left out, to come from the data and the loop. Its
  :meth:`~TLINetSettings.architecture` and :meth:`~TLINetSettings.training` split it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, Literal

from pydantic import BeforeValidator, Field, field_validator, model_validator

from stlgan.config._base import ConfigModel, as_tuple, load_config
from stlgan.config.limits import MAX_BOOLEAN_LAYERS, MAX_EPOCHS, MAX_PREDICATES, MAX_TLINET_BATCH, MAX_WIDTH
from stlgan.errors import ConfigError


class TemporalLayerConfig(ConfigModel):
    """One temporal layer (one module per branch). ``TemporalLayerConfig(type, tau)`` positionally.

    Attributes:
        type: ``learned`` (κ ∈ [0,1] mixes ``κ·F + (1−κ)·G``, decoded F if κ > 0.5), ``F`` or ``G``.
        tau: slope width of the soft trapezoid window (time steps), in (0, 2]. The default 2 (the
            reference uses 1) gives every window edge two ramp samples, hence gradients from twice
            as many traces; it made planted-formula recovery markedly more reliable.
    """

    type: Literal["learned", "F", "G"] = "learned"
    tau: float = Field(2.0, gt=0, le=2)

    _positional: ClassVar[tuple[str, ...]] = ("type", "tau")
    if TYPE_CHECKING:  # the positional form, for type checkers (the metaclass implements it)

        def __init__(self, type: str = "learned", tau: float = 2.0) -> None: ...


class BooleanLayerConfig(ConfigModel):
    """One Boolean layer of ``width`` modules, each over all outputs of the layer below.

    ``BooleanLayerConfig(width, type)`` positionally.

    Attributes:
        width: number of modules; the last Boolean layer must have width 1.
        type: ``learned`` (κ > 0.5 decodes to ∨), ``and`` or ``or``.
    """

    width: int = Field(1, ge=1, le=MAX_WIDTH)
    type: Literal["learned", "and", "or"] = "learned"

    _positional: ClassVar[tuple[str, ...]] = ("width", "type")
    if TYPE_CHECKING:  # the positional form, for type checkers (the metaclass implements it)

        def __init__(self, width: int = 1, type: str = "learned") -> None: ...


TemporalLayers = Annotated[
    tuple[TemporalLayerConfig, ...], BeforeValidator(as_tuple), Field(min_length=1, max_length=2)
]
BooleanLayers = Annotated[
    tuple[BooleanLayerConfig, ...],
    BeforeValidator(as_tuple),
    Field(min_length=1, max_length=MAX_BOOLEAN_LAYERS),
]
Coords = Annotated[
    tuple[Annotated[int, Field(ge=0)], ...],
    BeforeValidator(as_tuple),
    Field(min_length=1, max_length=MAX_PREDICATES),
]


class _Structure(ConfigModel):
    """The architecture keys that do not depend on the data (shared by the config and the settings).

    Attributes:
        predicate: ``coordinate`` (``a·y_c − b``, one feature per module) or ``linear`` (``aᵀy − b``).
        n_predicates: number of predicate modules (and temporal branches); default ``2·n_features``.
        coords: feature index of each coordinate predicate; default: each feature twice, once
            initialised as ``y_c > θ`` (a > 0) and once as ``y_c < θ`` (a < 0).
        temporal: one or two temporal layers, innermost first; the last is evaluated at t = 0, an
            inner one slides over time (``O2_[a2,b2] O1_[a1,b1] π``). Two levels cover TLINet's
            structures; deeper nesting would make the network's cut-at-the-end windows
            time-dependent, which no fixed STL interval expresses.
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
            serves as a conjunct on the training data (:func:`stlgan.nn.tlinet_init.search_init`);
            ``random``: random windows and data-quantile thresholds only.
        dtype: ``float64`` (default) or ``float32``; every parameter and buffer uses it.
    """

    predicate: Literal["coordinate", "linear"] = "coordinate"
    n_predicates: int | None = Field(None, ge=1, le=MAX_PREDICATES)
    coords: Coords | None = None
    temporal: TemporalLayers = (TemporalLayerConfig(),)
    beta: float = Field(2.5, gt=0)
    h: float = Field(1.0, gt=0)
    normalize: bool = True
    straight_through: bool = True
    init: Literal["search", "random"] = "search"
    dtype: Literal["float64", "float32"] = "float64"


class TLINetConfig(_Structure):
    """The TLINet architecture: everything that defines the network (saved with a model bundle).

    Attributes:
        n_features: D, the number of feature columns of the signals.
        horizon: T; signals have T + 1 samples and windows live in ``[0, T]``.
        boolean: Boolean layers, bottom-up; the last has width 1.
        (the other keys: see :class:`_Structure`)
    """

    n_features: int = Field(ge=1)
    horizon: int = Field(ge=1)
    boolean: BooleanLayers = (BooleanLayerConfig(),)

    @field_validator("boolean")
    @classmethod
    def _last_has_width_one(cls, layers: tuple[BooleanLayerConfig, ...]) -> tuple[BooleanLayerConfig, ...]:
        if layers[-1].width != 1:
            raise ValueError(f"the last Boolean layer must have width 1, got {layers[-1].width}")
        return layers

    @model_validator(mode="after")
    def _coords_fit(self) -> TLINetConfig:
        if self.coords is not None:
            bad = [c for c in self.coords if c >= self.n_features]
            if bad:
                raise ValueError(
                    f"coords must be feature indices in [0, {self.n_features - 1}], got {bad[0]}"
                )
            if self.n_predicates is not None and self.n_predicates != len(self.coords):
                raise ValueError(
                    f"n_predicates ({self.n_predicates}) must equal len(coords) ({len(self.coords)})"
                )
        return self

    @property
    def predicate_count(self) -> int:
        """The number of predicate modules (``len(coords)``, ``n_predicates`` or ``2·n_features``)."""
        if self.coords is not None:
            return len(self.coords)
        return self.n_predicates if self.n_predicates is not None else 2 * self.n_features

    @property
    def predicate_coords(self) -> list[int]:
        """The feature index of each coordinate predicate."""
        if self.coords is not None:
            return list(self.coords)
        return [(i // 2) % self.n_features for i in range(self.predicate_count)]

    def validate(self) -> None:  # type: ignore[override]
        """Nothing to do: a config is validated when it is built (kept for the network's callers)."""

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None, where: str | None = "TLINet config") -> TLINetConfig:
        """Build from a mapping. Bundles written before the architecture/training split also stored
        the training keys (``lr``, ``epochs``, ...); those are dropped, everything else is checked."""
        if isinstance(data, Mapping):
            data = {k: v for k, v in data.items() if k not in TLINetTraining.model_fields}
        return load_config(data, cls, where=where)


class TLINetTraining(ConfigModel):
    """How TLINet is trained (saved with the run, not with the model).

    Attributes:
        lr, epochs, batch_size: Adam learning rate, epochs (0: keep the initialisation), mini-batch size.
        type_lr_scale: the learned operator types κ use ``type_lr_scale · lr`` (a type flips a
            whole operator; at the full rate it oscillates).
        margin_weight: β1, the weight of the margin reward ``−β1·ε``.
        bimodal_weight: β2, the weight of the bimodal regulariser ``Σ θ(1−θ)`` on κ's and p's.
        l2_weight: weight of the l2 penalty on the Boolean activations p.
        eval_every: evaluate the decoded formula every this many epochs (checkpoint selection).
        val_split: fraction of the data held out for validation, in [0, 1).
        patience: early stopping: stop once this many epochs have passed (counted at the
            checkpoints) since the decoded formula last improved its validation MCR or, at an
            equal validation MCR, its margin on the training data (docs/inference.md); 0 trains
            every epoch. The adversarial loop uses 0 unless its ``inference:`` section sets it.
    """

    lr: float = Field(0.1, gt=0)
    type_lr_scale: float = Field(0.1, gt=0)
    epochs: int = Field(200, ge=0, le=MAX_EPOCHS)
    batch_size: int = Field(64, ge=1, le=MAX_TLINET_BATCH)
    margin_weight: float = Field(1e-3, ge=0)
    bimodal_weight: float = Field(0.1, ge=0)
    l2_weight: float = Field(0.0, ge=0)
    eval_every: int = Field(10, ge=1)
    val_split: float = Field(0.2, ge=0, lt=1)
    patience: int = Field(40, ge=0, le=MAX_EPOCHS)


def default_boolean(boolean_layers: int) -> tuple[BooleanLayerConfig, ...]:
    """The paper's Boolean layers: one learned module, or (driving) a layer of 2 then 1."""
    if boolean_layers not in (1, 2) or isinstance(boolean_layers, bool):
        raise ConfigError(f"boolean_layers must be 1 or 2, got {boolean_layers!r}")
    if boolean_layers == 1:
        return (BooleanLayerConfig(1),)
    return (BooleanLayerConfig(2), BooleanLayerConfig(1))


class TLINetSettings(TLINetTraining, _Structure):
    """The flat YAML form: architecture keys and training keys side by side.

    ``n_features``/``horizon`` left out (null) come from the data, ``boolean`` left out comes from
    the caller's default (``--boolean-layers``, the loop's ``boolean_layers``).
    """

    n_features: int | None = Field(None, ge=1)
    horizon: int | None = Field(None, ge=1)
    boolean: BooleanLayers | None = None
    patience: int | None = Field(None, ge=0, le=MAX_EPOCHS)  # type: ignore[assignment]

    def architecture(
        self, n_features: int, horizon: int, boolean_layers: int = 1, *, where: str | None = None
    ) -> TLINetConfig:
        """The :class:`TLINetConfig` for data of ``n_features`` features and horizon ``horizon``
        (the file's own sizes, when it gives them, win: a mismatch is reported by the trainer)."""
        values = {k: v for k, v in self.to_dict().items() if k in TLINetConfig.model_fields}
        values["n_features"] = n_features if self.n_features is None else self.n_features
        values["horizon"] = horizon if self.horizon is None else self.horizon
        if self.boolean is None:
            values["boolean"] = default_boolean(boolean_layers)
        return load_config(values, TLINetConfig, where=where)

    def training(self, default_patience: int = 40) -> TLINetTraining:
        """The training keys alone; ``patience`` left out is the caller's default (``infer``: 40,
        the adversarial loop: 0, which trains every epoch as the loop always has)."""
        values = {k: getattr(self, k) for k in TLINetTraining.model_fields}
        if values["patience"] is None:
            values["patience"] = default_patience
        return TLINetTraining(**values)
