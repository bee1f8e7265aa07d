"""TLINet: a network of predicate, temporal and Boolean layers whose output is a smooth robustness.

The stack (see :mod:`stlgan.nn.config`) maps signals ``[B, T+1, D]`` to one value per trace::

    predicates  r_i(t)  = a_i·ŷ_{c_i}(t) − b_i          (or aᵢᵀŷ(t) − b_i; ŷ = normalised features)
    temporal    R_i     = κ_i·SSM_w(r_i) + (1−κ_i)·SSmin_w(r_i)   over the soft window w(t1_i, t2_i)
    Boolean     R'_j    = κ_j·AM_{p_j}(R) + (1−κ_j)·AMmin_{p_j}(R)   for each module j of a layer

An inner temporal layer slides over time (every start ``t``, windows cut at the signal end) and the
outer one is evaluated at t = 0. ``hard=True`` evaluates the network as the formula it decodes to
(:mod:`stlgan.nn.decode`): binarised p (≥ 0.5) and κ (> 0.5 → F / ∨), hard windows
``{k : w_k ≥ 0.5}``, exact min/max, predicates in real units (``sign(a)·(y_c − θ)``, which has the
sign of the soft predicate), an empty ∧ = +∞ (``true``) and an empty ∨ = −∞ (``false``). The hard
output equals :func:`stlgan.formula.robustness` of the decoded formula.

Windows and validity: an inner operator at time ``i`` reads ``r(i+k)`` for window offsets ``k`` with
``i + k ≤ T``; if none is left (its window starts past the end) the value at ``i`` is *undefined*
and the outer operator ignores it. Each layer therefore returns, with its values, a validity
``[P, T+1]`` (soft: ``min(1, Σ in-range weights)``; hard: 0/1), which multiplies the outer window.
The projection keeps ``a_outer + a_inner ≤ T`` so the outer window is never empty at t = 0.

Projections (:meth:`TLINet.project_`) run in ``no_grad`` and edit parameters in place
(``.data.copy_``; rebinding would detach them from the optimiser). The initialisation (random,
then from the data: normalisation, thresholds, the search placement of branches) is in
:mod:`stlgan.nn.tlinet_init`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn

from stlgan.errors import SignalError
from stlgan.nn import tlinet_init
from stlgan.nn.config import TLINetConfig
from stlgan.nn.smooth import (
    averaged_max,
    averaged_min,
    hard_window,
    minimum_beta_h,
    sliding_windows,
    sparse_softmax_max,
    sparse_softmax_min,
    time_window,
)

#: Smallest |a| of a coordinate predicate (its threshold b/a must stay finite).
MIN_GAIN = 1e-3
#: Floor of the learned margin ε.
MIN_EPSILON = 1e-5
_DTYPES = {"float64": torch.float64, "float32": torch.float32}


def torch_dtype(name: str) -> torch.dtype:
    """The torch dtype for a config's ``dtype`` string."""
    return _DTYPES[name]


class PredicateLayer(nn.Module):
    """``P`` predicate modules over normalised features ``ŷ = (y − offset) / scale``.

    Coordinate kind: ``r_i(t) = a_i·ŷ_{c_i}(t) − b_i``. Linear kind: ``r_i(t) = aᵢᵀŷ(t) − b_i``.

    Attributes:
        a: gains ``[P]`` (coordinate) or ``[P, D]`` (linear).
        b: offsets ``[P]``.
        coords: buffer ``[P]`` (long), the feature read by each coordinate module.
        offset, scale: buffers ``[D]``, the per-feature normalisation (0 and 1 when off).
    """

    coords: torch.Tensor
    offset: torch.Tensor
    scale: torch.Tensor

    def __init__(self, config: TLINetConfig, dtype: torch.dtype):
        super().__init__()
        self.kind = config.predicate
        n, d = config.predicate_count, config.n_features
        # A coordinate gain is a fixed sign (±1, see project_); only linear directions are learned.
        self.a = nn.Parameter(
            torch.ones(n if self.kind == "coordinate" else (n, d), dtype=dtype),
            requires_grad=self.kind == "linear",
        )
        self.b = nn.Parameter(torch.zeros(n, dtype=dtype))
        self.register_buffer("coords", torch.tensor(config.predicate_coords, dtype=torch.long))
        self.register_buffer("offset", torch.zeros(d, dtype=dtype))
        self.register_buffer("scale", torch.ones(d, dtype=dtype))

    @property
    def n_modules(self) -> int:
        return self.b.shape[0]

    def normalise(self, signals: torch.Tensor) -> torch.Tensor:
        return (signals - self.offset) / self.scale

    def real_units(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The predicates in the data's own units.

        Returns:
            Coordinate kind: ``(sign [P], θ [P])`` with robustness ``sign·(y_c − θ)``,
            ``θ = offset_c + scale_c·b/a``. Linear kind: ``(coef [P, D], bound [P])`` with robustness
            ``coefᵀy − bound``, ``coef = a/scale``, ``bound = b + coefᵀ·offset``.
        """
        if self.kind == "coordinate":
            c = self.coords
            theta = self.offset[c] + self.scale[c] * self.b / self.a
            return torch.sign(self.a), theta
        coef = self.a / self.scale
        return coef, self.b + coef @ self.offset

    def forward(self, signals: torch.Tensor, *, hard: bool = False) -> torch.Tensor:
        """Predicate traces ``[B, P, L]`` from signals ``[B, L, D]``."""
        if hard:  # the decoded predicates, evaluated in real units as the exact monitor does
            u, v = self.real_units()
            if self.kind == "coordinate":
                return u[:, None] * (signals[..., self.coords].transpose(1, 2) - v[:, None])
            return torch.einsum("pd,bld->bpl", u, signals) - v[:, None]
        y = self.normalise(signals)
        if self.kind == "coordinate":
            return self.a[:, None] * y[..., self.coords].transpose(1, 2) - self.b[:, None]
        return torch.einsum("pd,bld->bpl", self.a, y) - self.b[:, None]

    @torch.no_grad()
    def project_(self) -> None:
        """Pin the scale of the predicates: ``|a| = 1`` (coordinate, sign kept) or ``‖a‖ = 1`` (linear).

        Every later operator is positively homogeneous (SSM and AM commute with a positive scale),
        so without this the loss could shrink all robustness values towards 0 instead of
        separating the data; with it, ε and the hinge are measured in normalised feature units.
        """
        if self.kind == "coordinate":
            self.a.data.copy_(torch.where(self.a < 0, -torch.ones_like(self.a), torch.ones_like(self.a)))
        else:
            norm = self.a.norm(dim=1, keepdim=True)
            self.a.data.copy_(
                torch.where(norm > MIN_GAIN, self.a / norm.clamp_min(MIN_GAIN), torch.ones_like(self.a))
            )


class TemporalLayer(nn.Module):
    """One temporal module per branch: ``κ·F_w + (1−κ)·G_w`` over a soft window ``[t1, t2]``.

    Attributes:
        t1, t2: window bounds ``[P]`` (time steps, real-valued, kept in ``0 ≤ t1 ≤ t2 − 1 ≤ T − 1``).
        kappa: operator type ``[P]`` in [0, 1] (a parameter if learned, a buffer of 1 (F) / 0 (G)
            if fixed).
    """

    kappa: torch.Tensor

    def __init__(self, n_modules: int, horizon: int, kind: str, tau: float, dtype: torch.dtype):
        super().__init__()
        self.horizon = horizon
        self.tau = float(tau)
        self.kind = kind
        self.t1 = nn.Parameter(torch.zeros(n_modules, dtype=dtype))
        self.t2 = nn.Parameter(torch.full((n_modules,), float(horizon), dtype=dtype))
        if kind == "learned":
            self.kappa = nn.Parameter(torch.full((n_modules,), 0.5, dtype=dtype))
        else:
            self.register_buffer("kappa", torch.full((n_modules,), 1.0 if kind == "F" else 0.0, dtype=dtype))

    @property
    def learned_type(self) -> bool:
        return self.kind == "learned"

    def windows(self, *, hard: bool) -> torch.Tensor:
        """Window weights ``[P, T+1]``: the soft trapezoid, or the hard ``{k : w_k ≥ 0.5}``."""
        make = hard_window if hard else time_window
        return make(self.t1, self.t2, self.horizon + 1, self.tau)

    def support(self, length: int) -> tuple[int, int]:
        """The offsets ``[lo, hi]`` outside which every module's soft window weight is 0."""
        lo = math.floor(float(self.t1.detach().min()) - self.tau)
        hi = math.ceil(float(self.t2.detach().max()) + self.tau)
        return max(lo, 0), min(max(hi, 0), length - 1)

    def eventually_mask(self) -> torch.Tensor:
        """``[P]`` bool: the decoded type (True = F, κ > 0.5)."""
        return self.kappa > 0.5

    def forward(
        self,
        r: torch.Tensor,
        valid: torch.Tensor,
        *,
        sliding: bool,
        hard: bool,
        beta: float,
        h: float,
        straight_through: bool = False,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Apply the temporal modules.

        Args:
            r: input traces ``[B, P, L]``.
            valid: validity of the input samples ``[P, L]`` (1 = defined).
            sliding: evaluate at every start time (inner operator) instead of only at t = 0.
            hard: exact min/max over the hard window, decoded type.
            beta, h: sparse-softmax temperature and scale.
            straight_through: soft mode with the decoded window and type in the forward pass and
                the gradients of the soft window and of the κ-mix in the backward pass.

        Returns:
            ``(values, validity)``: ``[B, P, L]`` and ``[P, L]`` when sliding, else ``[B, P]`` and
            ``[P]``.
        """
        w = self.windows(hard=hard)  # [P, L]
        if straight_through and not hard:
            w = _straight_through(w >= 0.5, w)
        length = r.shape[-1]
        if sliding:
            # Only the offsets some module can weight (its soft window is 0 beyond ±τ of [t1, t2])
            # are unfolded: [lo, hi] instead of all L, which is exact and saves O(L²) work.
            lo, hi = self.support(length)
            x = sliding_windows(r, hi + 1, 0.0)[..., lo:]  # [B, P, L, K]: r[i+lo : i+hi+1], 0-padded
            # Offsets past the end (and undefined inner samples) carry weight 0: windows are cut.
            weights = w[:, None, lo : hi + 1] * sliding_windows(valid, hi + 1, 0.0)[..., lo:]  # [P, L, K]
        else:
            x, weights = r, w * valid  # [B, P, L], [P, L]
        if hard:
            inside = weights > 0
            top = torch.where(inside, x, torch.full_like(x, -math.inf)).amax(-1)
            bottom = torch.where(inside, x, torch.full_like(x, math.inf)).amin(-1)
            out = torch.where(
                self.eventually_mask()[..., None] if sliding else self.eventually_mask(), top, bottom
            )
            return out, inside.any(-1).to(r.dtype)
        kappa = self.kappa[:, None] if sliding else self.kappa
        top = sparse_softmax_max(x, weights, beta, h)
        bottom = sparse_softmax_min(x, weights, beta, h)
        out = kappa * top + (1 - kappa) * bottom
        if straight_through:
            out = _straight_through(torch.where(kappa > 0.5, top, bottom), out)
        return out, weights.sum(-1).clamp(max=1.0)

    @torch.no_grad()
    def project_(self) -> None:
        """Clamp ``t2 ∈ [1, T]``, ``t1 ∈ [0, T−1]``, then ``t1 ≤ t2 − 1``; clamp κ to [0, 1]."""
        t2 = self.t2.clamp(1.0, float(self.horizon))
        t1 = torch.minimum(self.t1.clamp(0.0, float(self.horizon - 1)), t2 - 1.0)
        self.t2.data.copy_(t2)
        self.t1.data.copy_(t1)
        if self.learned_type:
            self.kappa.data.clamp_(0.0, 1.0)


class BooleanLayer(nn.Module):
    """``m`` Boolean modules over ``n`` inputs: ``κ_j·AM_{p_j}(R) + (1−κ_j)·AMmin_{p_j}(R)``.

    Attributes:
        p: activations ``[m, n]`` in [0, 1] (input i is an operand of module j if ``p_ji ≥ 0.5``).
        kappa: type ``[m]`` in [0, 1] (parameter if learned; buffer 1 = ∨, 0 = ∧ if fixed).
    """

    kappa: torch.Tensor

    def __init__(self, n_inputs: int, width: int, kind: str, dtype: torch.dtype):
        super().__init__()
        self.kind = kind
        self.p = nn.Parameter(torch.full((width, n_inputs), 0.5, dtype=dtype))
        if kind == "learned":
            self.kappa = nn.Parameter(torch.full((width,), 0.5, dtype=dtype))
        else:
            self.register_buffer("kappa", torch.full((width,), 1.0 if kind == "or" else 0.0, dtype=dtype))

    @property
    def learned_type(self) -> bool:
        return self.kind == "learned"

    def hard_mask(self) -> torch.Tensor:
        """``[m, n]`` bool: the decoded operand selection ``p ≥ 0.5``."""
        return self.p >= 0.5

    def disjunction_mask(self) -> torch.Tensor:
        """``[m]`` bool: the decoded type (True = ∨, κ > 0.5)."""
        return self.kappa > 0.5

    def forward(
        self,
        r: torch.Tensor,
        *,
        hard: bool,
        mask: torch.Tensor | None = None,
        straight_through: bool = False,
    ) -> torch.Tensor:
        """Inputs ``[B, n]`` → outputs ``[B, m]``.

        Soft: averaged max/min, vectorised over the modules (one sort per sample); with
        ``straight_through`` the forward value uses the binarised p and κ (exact max/min over the
        selection, 0 when it is empty, as AM gives) and the gradient is that of the soft mix. Hard: exact
        max/min over the selected inputs (``mask``, default ``p ≥ 0.5``); an empty ∨ is −∞ (false)
        and an empty ∧ is +∞ (true), so a parent that selects it behaves as if it were absent.
        """
        x = r[:, None, :]  # [B, 1, n] against p [m, n]
        if hard:
            sel = self.hard_mask() if mask is None else mask
            top = torch.where(sel, x, torch.full_like(x, -math.inf)).amax(-1)
            bottom = torch.where(sel, x, torch.full_like(x, math.inf)).amin(-1)
            return torch.where(self.disjunction_mask(), top, bottom)
        top, bottom = averaged_max(x, self.p), averaged_min(x, self.p)
        out = self.kappa * top + (1 - self.kappa) * bottom
        if not straight_through:
            return out
        chosen = self.hard_mask().to(x.dtype)
        exact = torch.where(self.disjunction_mask(), averaged_max(x, chosen), averaged_min(x, chosen))
        return _straight_through(exact, out)

    @torch.no_grad()
    def project_(self, generator: torch.Generator | None = None) -> None:
        """Clamp p and κ to [0, 1]; revive dead rows of p, in place.

        A row is dead when it selects nothing (every ``p < 0.5``): its decoded module is empty and,
        with the straight-through forward pass, its output is a constant 0 that no gradient can
        fix. It is refilled with fresh U[0, 1) values whose largest is raised to 0.75, so the
        module restarts with at least one operand (the reference revives only all-zero rows).
        """
        self.p.data.clamp_(0.0, 1.0)
        dead = (self.p < 0.5).all(dim=1)
        if bool(dead.any()):
            fresh = torch.rand(self.p.shape, generator=generator, dtype=self.p.dtype).to(self.p.device)
            top = fresh.argmax(dim=1, keepdim=True)
            fresh.scatter_(1, top, 0.75)
            self.p.data.copy_(torch.where(dead[:, None], fresh, self.p))
        if self.learned_type:
            self.kappa.data.clamp_(0.0, 1.0)


class TLINet(nn.Module):
    """The learned inference network, built from a :class:`TLINetConfig`.

    ``forward(signals [B, T+1, D]) → [B]`` smooth robustness; ``hard=True`` → the exact robustness
    of the decoded formula. Also holds the learned margin ``epsilon`` of the loss.
    """

    temporal: Sequence[TemporalLayer]  # nn.ModuleLists, typed by their items
    boolean: Sequence[BooleanLayer]

    def __init__(self, config: TLINetConfig, *, generator: torch.Generator | None = None):
        super().__init__()
        config.validate()
        self.config = config
        self.dtype = torch_dtype(config.dtype)
        self.horizon = config.horizon
        n = config.predicate_count
        self.predicates = PredicateLayer(config, self.dtype)
        self.temporal = nn.ModuleList(  # type: ignore[assignment]
            TemporalLayer(n, config.horizon, layer.type, layer.tau, self.dtype) for layer in config.temporal
        )
        widths = [n] + [layer.width for layer in config.boolean]
        self.boolean = nn.ModuleList(  # type: ignore[assignment]
            BooleanLayer(widths[i], layer.width, layer.type, self.dtype)
            for i, layer in enumerate(config.boolean)
        )
        self.epsilon = nn.Parameter(torch.tensor(0.1, dtype=self.dtype))
        # β·h must make SSM sign-exact on the longest window (T + 1 samples), with a 5 % margin.
        self.beta = max(config.beta, 1.05 * minimum_beta_h(config.horizon + 1) / config.h)
        self.h = config.h
        self.reset_parameters(generator)

    # ----------------------------------------------------------------------------- initialisation
    def reset_parameters(self, generator: torch.Generator | None = None) -> None:
        """Random initial parameters (:func:`stlgan.nn.tlinet_init.reset_parameters`)."""
        tlinet_init.reset_parameters(self, generator)

    def fit_data(
        self,
        features: torch.Tensor,
        generator: torch.Generator | None = None,
        labels: torch.Tensor | None = None,
    ) -> None:
        """Data-driven initialisation from features ``[N, T+1, D]`` (and labels ``[N]``):
        normalisation, thresholds inside the data, and with labels and ``init: search`` the
        branches placed by a search (:func:`stlgan.nn.tlinet_init.fit_data`)."""
        tlinet_init.fit_data(self, features, generator, labels)

    # ------------------------------------------------------------------------------------ forward
    def check_signals(self, signals: torch.Tensor) -> torch.Tensor:
        """Validate ``[B, T+1, D]`` signals and cast them to the network's dtype."""
        expected = (self.horizon + 1, self.config.n_features)
        if signals.dim() != 3 or tuple(signals.shape[1:]) != expected:
            raise SignalError(
                f"signals must have shape [B, {expected[0]}, {expected[1]}] (horizon {self.horizon}, "
                f"{expected[1]} features), got {list(signals.shape)}"
            )
        return signals.to(self.dtype)

    def branches(self, signals: torch.Tensor, *, hard: bool = False) -> torch.Tensor:
        """The temporal branches at t = 0, ``[B, P]`` (the inputs of the first Boolean layer)."""
        r = self.predicates(self.check_signals(signals), hard=hard)  # [B, P, L]
        valid = torch.ones(r.shape[1:], dtype=r.dtype, device=r.device)
        last = len(self.temporal) - 1
        ste = self.config.straight_through
        for i, layer in enumerate(self.temporal):
            r, valid = layer(
                r, valid, sliding=i < last, hard=hard, beta=self.beta, h=self.h, straight_through=ste
            )
        return r

    def combine(
        self, branches: torch.Tensor, *, hard: bool = False, masks: Sequence[torch.Tensor] | None = None
    ) -> torch.Tensor:
        """The Boolean layers: ``[B, P] → [B]``; ``masks`` overrides the hard selections per layer."""
        r = branches
        for i, layer in enumerate(self.boolean):
            mask = None if masks is None else masks[i]
            r = layer(r, hard=hard, mask=mask, straight_through=self.config.straight_through)
        return r[:, 0]

    def forward(
        self, signals: torch.Tensor, *, hard: bool = False, masks: Sequence[torch.Tensor] | None = None
    ) -> torch.Tensor:
        """Smooth robustness ``[B]`` of signals ``[B, T+1, D]`` (``hard=True``: the decoded formula's)."""
        return self.combine(self.branches(signals, hard=hard), hard=hard, masks=masks)

    def hard_masks(self) -> list[torch.Tensor]:
        """The decoded operand selections of every Boolean layer (``p ≥ 0.5``)."""
        return [layer.hard_mask() for layer in self.boolean]

    # -------------------------------------------------------------------------------- projections
    @torch.no_grad()
    def project_(self, generator: torch.Generator | None = None) -> None:
        """All projections, in place: windows, κ, p (with dead-row revival), gains, ε ≥ 1e-5.

        With two temporal levels the inner start is also bounded so that ``t1_outer + t1_inner ≤
        T − 1``: the hard starts then satisfy ``a_outer + a_inner ≤ T``, so the outer window always
        reads at least one defined inner value.
        """
        self.predicates.project_()
        for layer in self.temporal:
            layer.project_()
        if len(self.temporal) == 2:
            inner, outer = self.temporal
            room = float(self.horizon - 1) - outer.t1
            inner.t1.data.copy_(torch.minimum(inner.t1, room.clamp_min(0.0)))
        for boolean in self.boolean:
            boolean.project_(generator)
        self.epsilon.data.clamp_(min=MIN_EPSILON)

    # ------------------------------------------------------------------------------- regularisers
    def bimodal_groups(self) -> list[torch.Tensor]:
        """The parameter groups of the bimodal regulariser (TLINET §6.1): learned κ's per layer, p's."""
        groups = [layer.kappa for layer in self.temporal if layer.learned_type]
        groups += [layer.kappa for layer in self.boolean if layer.learned_type]
        groups += [layer.p.reshape(-1) for layer in self.boolean]
        return groups

    def activation_groups(self) -> list[torch.Tensor]:
        """The Boolean activations ``p`` of every layer (the l2 regulariser's groups)."""
        return [layer.p for layer in self.boolean]


def _straight_through(forward_value: torch.Tensor, surrogate: torch.Tensor) -> torch.Tensor:
    """``forward_value`` in the forward pass, the gradient of ``surrogate`` in the backward pass."""
    return forward_value.to(surrogate.dtype) + (surrogate - surrogate.detach())
