"""TLINet's initialisation: random parameters, then data-driven thresholds and branch placement.

A fresh :class:`~stlgan.nn.tlinet.TLINet` starts from :func:`reset_parameters` (random windows,
types and activations; coordinate predicates with alternating signs). Before training,
:func:`fit_data` sets the feature normalisation and puts every predicate's threshold inside the data;
with labels and ``init: search`` it then calls :func:`search_init`, which places each branch
(windows, temporal types, threshold) by a greedy set cover of the negatives (one conjunction), or
by FOIL-style sequential covering of the positives (a DNF) when the first Boolean layer has
several modules. The training that follows refines everything.

Every function edits the network's parameters in place (``.data.copy_``, under ``no_grad``) and ends
with :meth:`TLINet.project_`, so the parameters are feasible afterwards.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import torch

if TYPE_CHECKING:  # the network calls these functions; only its type is needed here
    from stlgan.nn.tlinet import TLINet

__all__ = ["SEARCH_TRACES", "fit_data", "reset_parameters", "search_init"]

#: The search initialisation looks at no more than this many traces (a random subset).
SEARCH_TRACES = 2000


@torch.no_grad()
def reset_parameters(net: TLINet, generator: torch.Generator | None = None) -> None:
    """Random initial parameters (windows as the reference: t1 ∈ [0, T/2), t2 ∈ [T/2, T])."""

    def uniform(shape: Sequence[int] | torch.Size, low: float = 0.0, high: float = 1.0) -> torch.Tensor:
        return low + (high - low) * torch.rand(tuple(shape), generator=generator, dtype=net.dtype)

    horizon = float(net.horizon)
    for layer in net.temporal:
        # Half the windows wide (t1 ∈ [0, T/4), t2 ∈ [3T/4, T]), half anywhere (two sorted
        # uniform points): a window only moves through its edge samples, so an interval such
        # as [0, 8] in T = 24 must be near its place from the start. (Reference: t1 ∈ [0, T/2),
        # t2 ∈ [T/2, T], which never starts a short early or late window.)
        n = layer.t1.shape[0]
        wide = torch.rand(n, generator=generator, dtype=net.dtype) < 0.5
        ends = torch.sort(uniform((n, 2), 0.0, horizon), dim=1).values
        layer.t1.data.copy_(torch.where(wide, uniform((n,), 0.0, horizon / 4), ends[:, 0]))
        layer.t2.data.copy_(torch.where(wide, uniform((n,), 0.75 * horizon, horizon), ends[:, 1]))
        if layer.learned_type:
            layer.kappa.data.copy_(uniform(layer.kappa.shape))
    for boolean in net.boolean:
        boolean.p.data.copy_(uniform(boolean.p.shape))
        if boolean.learned_type:
            boolean.kappa.data.copy_(uniform(boolean.kappa.shape))
    pred = net.predicates
    if pred.kind == "coordinate":
        pred.a.data.copy_(torch.tensor(_alternating_signs(pred.coords.tolist()), dtype=net.dtype))
        pred.b.data.copy_(pred.a * uniform(pred.b.shape, -1.0, 1.0))
    else:
        a = torch.randn(pred.a.shape, generator=generator, dtype=net.dtype)
        pred.a.data.copy_(a / a.norm(dim=1, keepdim=True))
        pred.b.data.copy_(uniform(pred.b.shape, -1.0, 1.0))
    net.project_(generator)


@torch.no_grad()
def fit_data(
    net: TLINet,
    features: torch.Tensor,
    generator: torch.Generator | None = None,
    labels: torch.Tensor | None = None,
) -> None:
    """Data-driven initialisation from training features ``[N, T+1, D]`` (and labels ``[N]``).

    Sets the normalisation (when ``config.normalize``: offset = per-feature median, scale =
    interquartile range / 1.349, a robust standard deviation; 1 where that is 0) and puts each
    predicate's threshold at a random quantile in [0.1, 0.9] of its feature (or of ``aᵀŷ``), so
    that every predicate starts out splitting the data rather than being constant. With labels
    and ``config.init == "search"`` the branches are then placed by :func:`search_init`.
    """
    features = features.to(net.dtype)
    flat = features.reshape(-1, features.shape[-1])
    pred = net.predicates
    if net.config.normalize:
        q = torch.quantile(flat, torch.tensor([0.25, 0.5, 0.75], dtype=net.dtype), dim=0)
        scale = (q[2] - q[0]) / 1.349
        fallback = flat.std(dim=0)
        scale = torch.where(
            scale > 1e-12, scale, torch.where(fallback > 1e-12, fallback, torch.ones_like(scale))
        )
        pred.offset.data.copy_(q[1])
        pred.scale.data.copy_(scale)
    y = pred.normalise(flat)
    levels = 0.1 + 0.8 * torch.rand(pred.n_modules, generator=generator, dtype=net.dtype)
    values = y[:, pred.coords] if pred.kind == "coordinate" else y @ pred.a.T  # [S, P]
    thresholds = torch.stack([torch.quantile(values[:, i], levels[i]) for i in range(pred.n_modules)])
    pred.b.data.copy_(thresholds * pred.a if pred.kind == "coordinate" else thresholds)
    net.project_(generator)
    if labels is not None and net.config.init == "search":
        search_init(net, features, labels, generator)


@torch.no_grad()
def search_init(
    net: TLINet, features: torch.Tensor, labels: torch.Tensor, generator: torch.Generator | None = None
) -> None:
    """Place each branch (windows, types, threshold) where it best serves as a conjunct.

    Gradients move a window only through its edge samples and a type only as a whole, so a
    random start often sits in a poor local optimum (``F[0,20] (d_g1 < 0.09)`` for
    ``F[0,8] (d_g1 < 0.5)``). For a coordinate predicate on feature ``c`` with sign ``s``, a
    candidate is a type (F/G, or the layer's fixed type) and a window ``[a, b]`` from a grid
    per temporal level; its value per trace is the candidate's temporal operators applied to
    ``s·ŷ_c`` with exact max/min (thresholding commutes with them, so the branch holds iff
    that value exceeds θ), its threshold the 2 % quantile of the value over the positives (98 %
    of them satisfy it), and its score the weighted share of negatives it rejects. Branches are
    assigned greedily, best first, and the negatives a chosen branch rejects lose weight
    (×0.2), so later branches look for what is still unexplained (a set cover). The first
    Boolean layer starts with the useful branches selected (p = 0.7, others 0.3) and leaning to
    ∧; with several modules in that layer, :func:`_search_disjuncts` builds a DNF instead.
    Coordinate predicates only; the training that follows refines everything.
    """
    pred = net.predicates
    if pred.kind != "coordinate":
        return
    if features.shape[0] > SEARCH_TRACES:  # bounded time and memory: a random subset decides
        keep = torch.randperm(features.shape[0], generator=generator)[:SEARCH_TRACES]
        features, labels = features[keep], labels[keep]
    positive, negative = labels > 0, labels < 0
    if int(positive.sum()) < 2 or int(negative.sum()) < 1:
        return
    y = pred.normalise(features.to(net.dtype))  # [N, L, D]
    specs = _candidate_specs(net)
    cache: dict[tuple[int, bool], torch.Tensor] = {}

    def values(i: int) -> torch.Tensor:
        """``v [N, K]``: every candidate's temporal operators applied to ``s·ŷ_c``."""
        key = (int(pred.coords[i]), float(pred.a[i]) > 0)
        if key not in cache:
            x = y[..., key[0]] if key[1] else -y[..., key[0]]
            cache[key] = _candidate_values(x, specs, net.horizon)
        return cache[key]

    if net.boolean[0].p.shape[0] > 1:
        _search_disjuncts(net, values, specs, positive, negative, generator)
        return
    weights = negative.to(net.dtype)
    free = list(range(pred.n_modules))
    useful = torch.zeros(pred.n_modules, dtype=torch.bool)
    while free:
        best = None
        for i in free:
            v = values(i)  # [N, K]
            theta = torch.quantile(v[positive], 0.02, dim=0)  # [K]
            rejected = (v <= theta).to(net.dtype)  # [N, K]
            scores = (weights[:, None] * rejected).sum(0) / weights.sum().clamp_min(1e-12)
            k = int(scores.argmax())
            if best is None or float(scores[k]) > best[0]:
                best = (float(scores[k]), i, specs[k], float(theta[k]), rejected[:, k])
        if best is None:  # unreachable: there is always a candidate
            return
        score, i, spec, chosen_theta, rejected = best
        free.remove(i)
        useful[i] = score > 0.05
        _apply_spec(net, i, spec, chosen_theta)
        weights = weights * torch.where(rejected > 0, 0.2, 1.0)
    first = net.boolean[0]
    first.p.data.copy_(torch.where(useful, 0.7, 0.3).to(net.dtype).expand_as(first.p))
    if first.learned_type:
        first.kappa.data.fill_(0.3)
    net.project_(generator)


def _candidate_specs(net: TLINet) -> list[tuple[tuple[bool, int, int], ...]]:
    """Candidate (is_F, start, end) per temporal level, innermost first, from a window grid.

    Nested candidates respect the projection (``a_outer + a_inner ≤ T − 1``) and read the inner
    operator only where it is defined (outer end ≤ ``T − a_inner``).
    """
    horizon = net.horizon
    kinds = [{"learned": (True, False), "F": (True,), "G": (False,)}[layer.kind] for layer in net.temporal]
    steps = 8 if len(net.temporal) == 1 else 6
    grid = sorted({round(horizon * k / steps) for k in range(steps + 1)})
    windows = [(a, b) for a in grid for b in grid if b > a] or [(0, horizon)]
    if len(net.temporal) == 1:
        return [((f, a, b),) for f in kinds[0] for a, b in windows]
    specs: list[tuple[tuple[bool, int, int], ...]] = []
    for f1 in kinds[0]:
        for a1, b1 in windows:
            for f2 in kinds[1]:
                for a2, b2 in windows:
                    end = min(b2, horizon - a1)
                    if a1 + a2 <= horizon - 1 and end >= a2:
                        specs.append(((f1, a1, b1), (f2, a2, end)))
    return specs


def _apply_spec(net: TLINet, i: int, spec: tuple[tuple[bool, int, int], ...], theta: float) -> None:
    """Set branch ``i`` to a candidate: windows, types (κ 0.8 / 0.2 if learned), threshold."""
    for layer, (is_f, a, b) in zip(net.temporal, spec, strict=True):
        layer.t1.data[i] = float(a)
        layer.t2.data[i] = float(b)
        if layer.learned_type:
            layer.kappa.data[i] = 0.8 if is_f else 0.2
    net.predicates.b.data[i] = theta  # s·ŷ > θ: with a = s, r = a·ŷ − b


@torch.no_grad()
def _search_disjuncts(net: TLINet, values, specs, positive, negative, generator) -> None:
    """:func:`search_init` for a first Boolean layer of several modules (a DNF).

    Sequential covering: module j is built as a conjunction over the positives that earlier
    modules do not cover yet. Branches are added greedily by FOIL gain
    ``p1·(log((p1+1)/(p1+n1+2)) − log((p0+1)/(p0+n0+2)))`` (p, n: positives and negatives still
    accepted, before/after the candidate) over thresholds at the 5 %..95 % quantiles of ``v``,
    until no candidate gains; the positives the conjunction accepts are then covered. The
    modules start as ∧ (κ = 0.3) and the layer above as ∨ over them (κ = 0.7, p = 0.7).
    """
    pred, first = net.predicates, net.boolean[0]
    levels = torch.linspace(0.05, 0.95, 19, dtype=net.dtype)
    free = list(range(pred.n_modules))
    uncovered = positive.clone()
    selected = torch.zeros(first.p.shape, dtype=torch.bool)
    for j in range(first.p.shape[0]):
        pos_alive, neg_alive = uncovered.clone(), negative.clone()
        while free and int(neg_alive.sum()) > 0 and int(pos_alive.sum()) > 0:
            p0, n0 = float(pos_alive.sum()), float(neg_alive.sum())
            before = math.log((p0 + 1) / (p0 + n0 + 2))
            best = None
            for i in free:
                v = values(i)  # [N, K]
                theta = torch.quantile(v, levels, dim=0)  # [Lv, K]
                keep = v[:, None, :] > theta[None]  # [N, Lv, K]
                p1 = (keep & pos_alive[:, None, None]).sum(0).to(net.dtype)
                n1 = (keep & neg_alive[:, None, None]).sum(0).to(net.dtype)
                gain = p1 * (torch.log((p1 + 1) / (p1 + n1 + 2)) - before)
                lv, k = divmod(int(gain.argmax()), gain.shape[1])
                if best is None or float(gain[lv, k]) > best[0]:
                    best = (float(gain[lv, k]), i, specs[k], float(theta[lv, k]), keep[:, lv, k])
            if best is None or best[0] <= 1.0:
                break
            _, i, spec, chosen_theta, keep = best
            free.remove(i)
            selected[j, i] = True
            _apply_spec(net, i, spec, chosen_theta)
            pos_alive, neg_alive = pos_alive & keep, neg_alive & keep
        if bool(selected[j].any()):
            uncovered &= ~pos_alive
    # Rows must differ so that the modules can specialise.
    jitter = 0.2 * torch.rand(first.p.shape, generator=generator, dtype=net.dtype) - 0.1
    first.p.data.copy_(torch.where(selected, 0.7, 0.3).to(net.dtype) + jitter)
    if first.learned_type:
        first.kappa.data.fill_(0.3)
    if len(net.boolean) > 1:
        second = net.boolean[1]
        second.p.data.fill_(0.7)
        if second.learned_type:
            second.kappa.data.fill_(0.7)
    net.project_(generator)


def _candidate_values(x: torch.Tensor, specs: Sequence[tuple[tuple[bool, int, int], ...]], horizon: int):
    """Exact values ``[N, K]`` of the candidates' temporal operators at t = 0 on traces ``x [N, L]``."""
    columns = []
    inner_cache: dict[tuple[bool, int, int], torch.Tensor] = {}
    for spec in specs:
        if len(spec) == 1:
            is_f, a, b = spec[0]
            window = x[:, a : b + 1]
            columns.append(window.amax(1) if is_f else window.amin(1))
            continue
        inner, (is_f, a, b) = spec
        if inner not in inner_cache:  # the inner operator at every start time, cut at the end
            f1, a1, b1 = inner
            pad = torch.full((x.shape[0], b1), -math.inf if f1 else math.inf, dtype=x.dtype)
            windows = torch.cat([x, pad], 1).unfold(1, b1 + 1, 1)[..., a1:]  # [N, L, b1 − a1 + 1]
            inner_cache[inner] = windows.amax(-1) if f1 else windows.amin(-1)
        trace = inner_cache[inner][:, a : b + 1]
        columns.append(trace.amax(1) if is_f else trace.amin(1))
    return torch.stack(columns, 1)


def _alternating_signs(coords: list[int]) -> list[float]:
    """+1 for the first module on a feature, −1 for the second, +1 for the third, ..."""
    seen: dict[int, int] = {}
    signs = []
    for c in coords:
        signs.append(1.0 if seen.get(c, 0) % 2 == 0 else -1.0)
        seen[c] = seen.get(c, 0) + 1
    return signs
