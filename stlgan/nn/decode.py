"""Decoding a TLINet into an STL formula, and the greedy pruning of redundant operands.

The decoded formula is the network in hard mode (see :mod:`stlgan.nn.tlinet`), written as an AST:

- predicate i: ``y_c > θ`` if ``a > 0``, ``y_c < θ`` if ``a < 0`` (θ in the data's units, the
  normalisation undone); linear predicates print as ``Σ coef·y > bound``;
- temporal module: ``F`` if κ > 0.5 else ``G``, interval = the hard window ``{k : w_k ≥ 0.5}``; an
  outer window over an inner operator is cut where the inner one would start past the end of the
  signal (``[a2, min(b2, T − a1)]``), which is exactly the part the network reads;
- Boolean module: ``∨`` if κ > 0.5 else ``∧`` over the inputs with ``p ≥ 0.5``; a module with no
  operands is ``true`` (∧) or ``false`` (∨) and is absorbed by its parent (TLINET §11.6: an
  inactive module is pruned, and nothing that is not a formula is ever emitted).

The hard network output equals the exact robustness of :func:`decode_tlinet`'s formula (a property
test checks this on random networks). :func:`greedy_prune` then drops operands one at a time
(top layer first) when doing so leaves the number of misclassified training traces unchanged.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from stlgan.formula.ast import (
    Always,
    Eventually,
    Formula,
    Interval,
    Predicate,
)
from stlgan.formula.edit import conjoin, disjoin
from stlgan.nn.tlinet import TLINet


def decode_predicates(net: TLINet, feature_names: Sequence[str]) -> list[Predicate]:
    """One :class:`Predicate` per predicate module, in real units."""
    pred = net.predicates
    u, v = (t.detach().cpu().tolist() for t in pred.real_units())
    if pred.kind == "coordinate":
        # 12 significant digits hide the float noise of θ = offset + scale·b/a (≈1e-16 relative).
        return [
            Predicate(((1.0, feature_names[c]),), ">" if sign > 0 else "<", float(f"{theta:.12g}"))
            for sign, theta, c in zip(u, v, pred.coords.tolist(), strict=True)
        ]
    return [
        Predicate(
            tuple((float(c), name) for c, name in zip(row, feature_names, strict=True)), ">", float(bound)
        )
        for row, bound in zip(u, v, strict=True)
    ]


@torch.no_grad()
def snap_thresholds_(net: TLINet, digits: int = 2) -> None:
    """Round every coordinate predicate's threshold θ to a readable grid, in place.

    The grid step is ``10^(⌊log10 scale_c⌋ − digits)`` in the feature's own units (scale_c the
    normalisation scale, 1 without normalisation): about ``digits + 1`` significant figures of the
    feature's spread, so ``d_g1 < 0.4137…`` becomes ``d_g1 < 0.41``. ``b`` is set so that the
    network represents exactly the rounded threshold (decoding stays exact). Linear predicates are
    left as they are.
    """
    pred = net.predicates
    if pred.kind != "coordinate":
        return
    step = threshold_grid(net, digits)
    _, theta = pred.real_units()
    set_thresholds_(net, torch.round(theta / step) * step)


def threshold_grid(net: TLINet, digits: int = 2) -> torch.Tensor:
    """``[P]`` rounding step of each coordinate predicate: ``10^(⌊log10 scale_c⌋ − digits)``."""
    scale = net.predicates.scale[net.predicates.coords]
    return torch.pow(torch.tensor(10.0, dtype=scale.dtype), torch.floor(torch.log10(scale)) - digits)


def set_thresholds_(net: TLINet, theta: torch.Tensor, index: int | slice = slice(None)) -> None:
    """Make coordinate predicates ``index`` represent the real-unit thresholds ``theta`` exactly."""
    pred = net.predicates
    c = pred.coords[index]
    pred.b.data[index] = pred.a[index] * (theta - pred.offset[c]) / pred.scale[c]


def relax_conjuncts_(
    net: TLINet,
    positives: torch.Tensor,
    masks: Sequence[torch.Tensor] | None = None,
    coverage: float = 1.0,
    digits: int = 2,
) -> int:
    """Loosen the thresholds of a conjunction's branches until each accepts ``coverage`` of the positives.

    :func:`fit_conjuncts_` without tightening; returns the number of branches loosened.
    """
    return fit_conjuncts_(net, positives, masks, coverage, digits, tighten=False)[0]


@torch.no_grad()
def fit_conjuncts_(
    net: TLINet,
    positives: torch.Tensor,
    masks: Sequence[torch.Tensor] | None = None,
    coverage: float = 1.0,
    digits: int = 2,
    *,
    tighten: bool = False,
) -> tuple[int, int]:
    """Move each threshold of a conjunction's branches so that it accepts ``coverage`` of the positives.

    Applies to a network that decodes to a conjunction of temporal branches (one Boolean layer of
    one ∧ module, coordinate predicates); anything else is left as it is (returns ``(0, 0)``). A
    branch ``O_[a,b] (s·(y_c − θ) > 0)`` has exact robustness ``r`` that moves one-for-one with
    ``θ``, so ``θ ← θ + s·q`` with ``q = quantile_{1−coverage}(r over the positives)`` makes it
    accept that share. ``q < 0`` (the branch rejects too many) loosens it; ``q > 0`` (it accepts
    more, with room to spare) tightens it onto the positives' envelope, only with ``tighten``.
    The new θ is rounded outwards on the grid of :func:`snap_thresholds_`, so the rounding never
    takes the acceptance back.

    Args:
        net: the network (changed in place).
        positives: ``[N, T+1, D]`` traces the conjunction should hold on.
        masks: the decoded operand selections (default ``p ≥ 0.5``).
        coverage: the share of positives every selected branch must accept, in (0, 1].
        digits: the rounding grid (as :func:`snap_thresholds_`).
        tighten: also move thresholds inwards (a TLINet margin-maximising threshold sits halfway
            between positives and negatives; tightened, the formula says what the expert does).

    Returns:
        ``(loosened, tightened)``: how many branches moved each way.
    """
    pred = net.predicates
    masks = net.hard_masks() if masks is None else masks
    if (
        pred.kind != "coordinate"
        or len(net.boolean) != 1
        or masks[0].shape[0] != 1
        or bool(net.boolean[0].disjunction_mask()[0])
        or positives.shape[0] == 0
    ):
        return 0, 0
    selected = masks[0][0].nonzero().flatten()
    branches = net.branches(positives, hard=True)  # [N, P], real units
    sign, theta = pred.real_units()
    step = threshold_grid(net, digits)
    moved = [0, 0]
    for i in selected.tolist():
        spare = float(torch.quantile(branches[:, i], 1.0 - coverage))
        if spare == 0 or (spare > 0 and not tighten):
            continue
        target = theta[i] + sign[i] * spare
        # outwards: down for "y > θ", up for "y < θ"
        rounded = (
            torch.floor(target / step[i]) * step[i] if sign[i] > 0 else torch.ceil(target / step[i]) * step[i]
        )
        if spare > 0 and bool(rounded == theta[i]):
            continue  # within one rounding step already
        set_thresholds_(net, rounded, i)
        moved[spare > 0] += 1
    return moved[0], moved[1]


def decode_intervals(net: TLINet) -> list[list[Interval]]:
    """The decoded interval of every temporal module, ``[layer][branch]`` (innermost layer first)."""
    horizon = net.horizon
    spans = []
    for layer in net.temporal:
        w = layer.windows(hard=True).detach().cpu() > 0
        k = torch.arange(w.shape[1])
        starts = torch.where(w, k, horizon + 1).amin(1).tolist()
        ends = torch.where(w, k, -1).amax(1).tolist()
        spans.append([[int(s), int(e)] for s, e in zip(starts, ends, strict=True)])
    if len(spans) == 2:  # the outer window reads the inner operator only where it is defined
        for inner, outer in zip(spans[0], spans[1], strict=True):
            outer[1] = min(outer[1], horizon - inner[0])
    return [[Interval(s, e) for s, e in layer] for layer in spans]


def decode_branches(net: TLINet, feature_names: Sequence[str]) -> list[Formula]:
    """The temporal branches ``O2 O1 π_i`` as formulas, one per predicate module."""
    formulas: list[Formula] = list(decode_predicates(net, feature_names))
    for layer, intervals in zip(net.temporal, decode_intervals(net), strict=True):
        kinds = layer.eventually_mask().tolist()
        formulas = [
            (Eventually if is_f else Always)(child, interval)
            for child, interval, is_f in zip(formulas, intervals, kinds, strict=True)
        ]
    return formulas


def decode_tlinet(
    net: TLINet, feature_names: Sequence[str], masks: Sequence[torch.Tensor] | None = None
) -> Formula:
    """The formula a TLINet represents in hard mode.

    Args:
        net: the network.
        feature_names: the names of the D feature columns.
        masks: operand selections per Boolean layer (``[m, n]`` bool); default ``p ≥ 0.5``.

    Returns:
        A :class:`Formula` whose exact robustness equals ``net(signals, hard=True, masks=masks)``.
    """
    if len(feature_names) != net.config.n_features:
        raise ValueError(f"expected {net.config.n_features} feature names, got {len(feature_names)}")
    formulas = decode_branches(net, feature_names)
    masks = net.hard_masks() if masks is None else masks
    for layer, mask in zip(net.boolean, masks, strict=True):
        kinds = layer.disjunction_mask().tolist()
        rows = mask.detach().cpu().tolist()
        formulas = [
            (disjoin if is_or else conjoin)([f for f, used in zip(formulas, row, strict=True) if used])
            for row, is_or in zip(rows, kinds, strict=True)
        ]
    return formulas[0]


def misclassified(robustness: torch.Tensor, labels: torch.Tensor) -> int:
    """How many traces the sign of ``robustness`` gets wrong (``r > 0`` → +1, else −1)."""
    predicted = torch.where(robustness > 0, 1, -1)
    return int((predicted != labels.to(predicted.dtype)).sum())


@torch.no_grad()
def greedy_prune(
    net: TLINet,
    signals: torch.Tensor,
    labels: torch.Tensor,
    masks: Sequence[torch.Tensor] | None = None,
    *,
    extra: torch.Tensor | None = None,
    allow_improvement: bool = True,
) -> list[torch.Tensor]:
    """Drop operands whose removal does not increase the training misclassification count.

    Tries the active operands of the top Boolean layer first, then the layers below, each once, in
    order; a removal is kept when the number of misclassified traces (exact, hard mode) stays the
    same — or drops, with ``allow_improvement`` (then the count to beat is updated), so the pruned
    formula is never worse on the data than the unpruned one. The temporal branches are computed
    once; only the Boolean layers are re-evaluated.

    Args:
        net: the network.
        signals: training signals ``[N, T+1, D]``.
        labels: ``[N]`` in {1, −1}.
        masks: the starting selections (default ``p ≥ 0.5``).
        extra: ``[N]`` exact robustness of frozen rules conjoined with the network (their min is
            what is classified), or None.
        allow_improvement: also keep removals that lower the count (False: only those that leave
            it exactly unchanged).

    Returns:
        The pruned selections, one ``[m, n]`` bool tensor per Boolean layer.
    """
    current = [m.clone() for m in (net.hard_masks() if masks is None else masks)]
    branches = net.branches(signals, hard=True)

    def errors() -> int:
        r = net.combine(branches, hard=True, masks=current)
        if extra is not None:
            r = torch.minimum(r, extra)
        return misclassified(r, labels)

    baseline = errors()
    for layer in reversed(range(len(current))):
        for j, i in current[layer].nonzero().tolist():
            current[layer][j, i] = False
            count = errors()
            if count < baseline and allow_improvement:
                baseline = count
            elif count != baseline:
                current[layer][j, i] = True
    return current
