"""Sound smooth max/min operators and soft time windows (TLINet, TLINET.md §3.1, §3.4 and §5).

Everything here is a pure tensor function: no Python loop over time steps or modules, the result
has the dtype and device of the values ``x`` (weights, probabilities and temperatures are cast to
it, so float32 and float64 never mix), and the reduction runs along ``dim`` (the last axis by
default).

Two smooth maxima are provided:

- :func:`sparse_softmax_max` (SSM): a softmax-weighted average of the in-window values, *sound* —
  it has the sign of the true maximum — whenever ``β·h`` is large enough for the window
  (:func:`minimum_beta_h`). Used by temporal operators and by the compiler everywhere.
- :func:`averaged_max` (AM): the expected maximum over a random subset of the inputs in which input
  ``i`` is present with probability ``p_i``. Exact for binary ``p``; used by TLINet's Boolean layers.

Deviation from the TLINet reference code: SSM's scale normaliser ``m`` is taken over the
*in-window* entries only (weights > 0), not over all entries. In the reference an all-negative
window inside a longer signal gets ``m`` from the zero-weight entries (``m = 0 → 1``), which
softens the weighting arbitrarily (the sign stays right, the value does not); here the top
in-window entry always gets the exponent ``±h``, so β and h mean the same on every window.
"""

from __future__ import annotations

import math

import torch
from torch.autograd.function import once_differentiable

#: The reference TLINet temperature and scale (TLINET.md §3.2).
DEFAULT_BETA = 2.5
DEFAULT_H = 1.0


def _as_like(value: torch.Tensor | float, like: torch.Tensor) -> torch.Tensor:
    """``value`` as a tensor of ``like``'s dtype and device (never a silent float32/float64 mix)."""
    if torch.is_tensor(value):
        return value.to(device=like.device, dtype=like.dtype)
    return torch.as_tensor(value, dtype=like.dtype, device=like.device)


def _check_floating(x: torch.Tensor, name: str = "x") -> None:
    if not torch.is_tensor(x) or not torch.is_floating_point(x):
        kind = x.dtype if torch.is_tensor(x) else type(x).__name__
        raise TypeError(f"{name} must be a floating-point tensor, got {kind}")


def _normaliser(top: torch.Tensor) -> torch.Tensor:
    """``|top|``, with 0 replaced by 1 (the reference rule) and tiny magnitudes raised to √tiny.

    The floor (about 1e-19 in float32, 1e-154 in float64) keeps ``1/m`` and its gradient
    ``1/m²`` finite; magnitudes that small are below the precision of any robustness value.
    """
    scale = top.abs()
    floor = math.sqrt(torch.finfo(top.dtype).tiny)
    return torch.where(scale > 0, scale.clamp_min(floor), torch.ones_like(scale))


def sparse_bound(beta_h: float) -> float:
    """The longest window on which SSM with binary weights is sign-exact: ``1 + βh·e^{1+βh}``.

    A window of ``n`` entries is safe when ``n < sparse_bound(βh)`` (for β = 2.5, h = 1: n ≤ 83).
    """
    return 1.0 + beta_h * math.exp(1.0 + beta_h)


def minimum_beta_h(n: int) -> float:
    """The smallest ``β·h`` for which SSM is sign-exact on every binary window of ``n`` entries.

    It solves ``βh · e^{1+βh} = n − 1`` (the worst input is ``(1, −1/(βh), …, −1/(βh))``, whose
    smooth maximum is exactly 0 at this βh); any larger βh is sound, a smaller one is not. Windows of
    0 or 1 entries need no temperature at all (0.0).

    Args:
        n: the number of in-window entries.

    Returns:
        The threshold ``βh``; use a slightly larger value (the compiler adds a 5% margin) so that
        rounding cannot flip the sign at the boundary.
    """
    if n <= 1:
        return 0.0
    target = math.log(n - 1.0)
    # g(c) = log c + 1 + c is increasing; bisection on [lo, hi] is robust for every n.
    lo, hi = 1e-12, max(1.0, target + 1.0)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if math.log(mid) + 1.0 + mid < target:
            lo = mid
        else:
            hi = mid
    return hi


def sparse_softmax_max(
    x: torch.Tensor,
    weights: torch.Tensor | float,
    beta: torch.Tensor | float = DEFAULT_BETA,
    h: torch.Tensor | float = DEFAULT_H,
    dim: int = -1,
) -> torch.Tensor:
    """Sparse softmax maximum of ``x`` over the window given by non-negative ``weights``.

    With ``ŵ = w / Σw``, ``u_i = ŵ_i x_i``, ``m = |max_{i: w_i>0} u_i|`` (1 if that is 0) and
    ``z_i = h·u_i/m``::

        SSM_w(x) = Σ_i ŵ_i e^{β z_i} x_i / Σ_i ŵ_i e^{β z_i}

    a weighted average of the in-window values in which values below the top are suppressed
    exponentially; out-of-window entries (``w_i = 0``) get exactly zero weight. The exponent is
    shifted by its in-window maximum before ``exp``, so nothing overflows at any temperature, and
    ``SSM → max`` as ``β → ∞``.

    Soundness: for binary weights on a window of ``n`` entries the sign is exact — ``SSM > 0`` iff
    ``max x > 0`` and ``SSM < 0`` iff ``max x < 0`` — whenever ``n < 1 + βh·e^{1+βh}``
    (:func:`sparse_bound`; see :func:`minimum_beta_h` for the converse). A negative maximum always
    gives a negative result (a convex combination of negatives); a positive one needs the bound,
    which is tight: on ``(1, −1/(βh), …)`` the result turns negative one entry past it.
    Fractional weights (soft window edges) carry no such guarantee.

    Empty windows (all weights 0) return 0 with zero gradient, as averaged max does.

    Args:
        x: values ``[..., n, ...]``, floating point.
        weights: non-negative window weights broadcastable to ``x`` (e.g. ``[n]`` or ``[M, n]``).
        beta: temperature β > 0 (tensor or float, broadcastable to the reduced shape).
        h: scale h > 0 of the top entry's exponent.
        dim: the axis to reduce.

    Returns:
        The smooth maximum, ``x``'s broadcast shape with ``dim`` removed, in ``x``'s dtype.
    """
    _check_floating(x)
    w = _as_like(weights, x)
    x, w = torch.broadcast_tensors(x, w)
    x, w = x.movedim(dim, -1), w.movedim(dim, -1)
    beta_t = _as_like(beta, x).unsqueeze(-1) if torch.is_tensor(beta) else beta
    h_t = _as_like(h, x).unsqueeze(-1) if torch.is_tensor(h) else h

    inside = w > 0
    total = w.sum(-1, keepdim=True)
    nonempty = total > 0
    w_hat = w / torch.where(nonempty, total, torch.ones_like(total))
    u = w_hat * x
    # The in-window normaliser (the deviation from the reference): top in-window entry → z = ±h.
    u_top = torch.where(inside, u, torch.full_like(u, -math.inf)).amax(-1, keepdim=True)
    u_top = torch.where(nonempty, u_top, torch.zeros_like(u_top))
    scale = _normaliser(u_top)
    logits = beta_t * h_t * (u - u_top) / scale  # ≤ 0 inside the window
    logits = torch.where(inside, logits, torch.zeros_like(logits))  # finite; weight is 0 anyway
    q = w_hat * torch.exp(logits)
    den = q.sum(-1)
    num = (q * x).sum(-1)
    safe = den > 0
    return torch.where(safe, num / torch.where(safe, den, torch.ones_like(den)), torch.zeros_like(num))


def binary_softmax_max(
    x: torch.Tensor, mask: torch.Tensor | None = None, beta_h: float = DEFAULT_BETA * DEFAULT_H, dim: int = -1
) -> torch.Tensor:
    """:func:`sparse_softmax_max` for 0/1 weights, fused (the compiler's path).

    With binary weights ``ŵ`` is uniform on the window and cancels, so with ``M`` the in-window
    maximum (``|M|`` replaced by 1 if it is 0)::

        SSM(x) = Σ_{i in window} p_i x_i,   p = softmax(βh · (x − M) / |M|)

    the same function as ``sparse_softmax_max(x, mask, β, h)``, with the same soundness bound.
    Its gradient is written out (a custom autograd function: a few passes over ``x`` instead of one
    per elementary operation)::

        ∂SSM/∂x_j = p_j (1 + c (x_j − SSM)) − [j = argmax] · c·sign(M)/|M| · Var_p(x),   c = βh/|M|

    (the second term is the dependence through the normaliser ``M``). It supports first-order
    gradients (no double backward, no ``torch.func`` transforms). Every row must have at least one
    in-window entry.

    Args:
        x: values, floating point.
        mask: bool, True where in window, broadcastable to ``x``; None: every entry.
        beta_h: the product β·h.
        dim: the axis to reduce.

    Returns:
        ``x``'s shape with ``dim`` removed.
    """
    _check_floating(x)
    if mask is not None:
        mask = torch.broadcast_to(mask, x.shape).movedim(dim, -1)
    x = x.movedim(dim, -1)
    return _BinarySoftmaxMax.apply(x, mask, float(beta_h))


class _BinarySoftmaxMax(torch.autograd.Function):
    """Forward and hand-written backward of :func:`binary_softmax_max` over the last axis."""

    @staticmethod
    def forward(ctx, x: torch.Tensor, mask: torch.Tensor | None, beta_h: float) -> torch.Tensor:  # type: ignore[override]
        masked = x if mask is None else x.masked_fill(~mask, -math.inf)
        top, index = masked.max(-1, keepdim=True)
        scale = _normaliser(top)
        c = beta_h / scale
        weights = torch.sub(masked, top).mul_(c).exp_()  # ≤ 1, 1 at the top: the sum is ≥ 1
        total = weights.sum(-1, keepdim=True)
        out = torch.linalg.vecdot(weights, x).unsqueeze(-1).div_(total)
        ctx.save_for_backward(x, weights, total, out, top, c, scale, index)
        return out.squeeze(-1)

    @staticmethod
    @once_differentiable
    def backward(ctx, grad: torch.Tensor):  # type: ignore[override]
        x, weights, total, out, top, c, scale, index = ctx.saved_tensors
        g = grad.unsqueeze(-1) / total  # dL/dSSM, with p = weights / total folded in
        deviation = x - out  # x_i − SSM
        weighted = deviation * weights  # e_i (x_i − SSM)
        spread = torch.linalg.vecdot(weighted, deviation).unsqueeze(-1)  # total · Var_p(x)
        through_top = (c * torch.sign(top) / scale) * spread
        grad_x = torch.addcmul(weights, weighted, c).mul_(g)  # g p (1 + c (x − SSM))
        grad_x.scatter_add_(-1, index, -g * through_top)
        return grad_x, None, None


def sparse_softmax_min(
    x: torch.Tensor,
    weights: torch.Tensor | float,
    beta: torch.Tensor | float = DEFAULT_BETA,
    h: torch.Tensor | float = DEFAULT_H,
    dim: int = -1,
) -> torch.Tensor:
    """Sparse softmax minimum: ``SSmin_w(x) = −SSM_w(−x)``; sound under the same bound."""
    return -sparse_softmax_max(-x, weights, beta, h, dim)


def _broadcast_shape(a: tuple[int, ...], b: tuple[int, ...]) -> tuple[int, ...]:
    """The broadcast of two shapes of equal rank (``torch.broadcast_shapes`` without its cost).

    ``torch.broadcast_shapes`` runs symbolic-shape code in Python (and imports sympy and torch.fx
    on its first call: seconds per process); TLINet's Boolean layers call it on every forward pass.
    """
    shape = []
    for m, n in zip(a, b, strict=True):
        if m != n and m != 1 and n != 1:
            raise ValueError(f"shapes {tuple(a)} and {tuple(b)} do not broadcast")
        shape.append(n if m == 1 else m)
    return tuple(shape)


def averaged_max(x: torch.Tensor, p: torch.Tensor | float, dim: int = -1) -> torch.Tensor:
    """Averaged maximum (TLINET.md §5.2): the expected max over a random subset of the inputs.

    Sort each row descending, ``x_(1) ≥ … ≥ x_(n)``, carrying ``p`` along::

        AM_p(x) = Σ_k x_(k) · p_(k) · Π_{j<k} (1 − p_(j))

    Input ``i`` is present with probability ``p_i`` and an empty subset counts as 0. With binary
    ``p`` this is exactly the max over the selected inputs (0 if none is selected). ``x`` is sorted
    once and ``p`` gathered by the sort order, so ``x [B, 1, n]`` with ``p [M, n]`` evaluates ``M``
    modules with one sort. Fractional ``p`` carries no sign guarantee.

    Args:
        x: values ``[..., n]`` (reduced along ``dim``), floating point.
        p: activation probabilities in [0, 1], broadcastable against ``x``.
        dim: the axis to reduce.

    Returns:
        ``broadcast(x, p)`` with ``dim`` removed, in ``x``'s dtype.
    """
    _check_floating(x)
    p_t = _as_like(p, x)
    ndim = max(x.dim(), p_t.dim())
    x = x.reshape((1,) * (ndim - x.dim()) + x.shape).movedim(dim, -1)
    p_t = p_t.reshape((1,) * (ndim - p_t.dim()) + p_t.shape).movedim(dim, -1)
    shape = _broadcast_shape(x.shape, p_t.shape)
    x_sorted, order = torch.sort(x, dim=-1, descending=True)
    x_sorted, order = x_sorted.expand(shape), order.expand(shape)
    p_sorted = p_t.expand(shape).gather(-1, order)
    survive = torch.cumprod(1 - p_sorted, dim=-1)
    # Exclusive product Π_{j<k}(1 − p_(j)): shift right by one, starting at 1.
    before = torch.cat([torch.ones_like(survive[..., :1]), survive[..., :-1]], dim=-1)
    return (x_sorted * p_sorted * before).sum(-1)


def averaged_min(x: torch.Tensor, p: torch.Tensor | float, dim: int = -1) -> torch.Tensor:
    """Averaged minimum: ``AMmin_p(x) = −AM_p(−x)`` (exact min over the selection for binary p)."""
    return -averaged_max(-x, p, dim)


def time_window(
    t1: torch.Tensor | float,
    t2: torch.Tensor | float,
    length: int,
    tau: float = 1.0,
    *,
    dtype: torch.dtype | None = None,
) -> torch.Tensor:
    """Soft trapezoid time weights for the window ``[t1, t2]`` (TLINET.md §3.1).

    For ``k = 0 .. length−1``::

        w_k = min(clamp((k − t1)/τ + 1, 0, 1), clamp((t2 − k)/τ + 1, 0, 1))

    1 on ``[t1, t2]``, linear ramps of width τ outside it, 0 elsewhere. For integer ``t1, t2`` and
    τ = 1 the support is exactly ``{t1 .. t2}``. Gradients reach ``t1``/``t2`` through the ramps.

    Args:
        t1: window starts, a scalar or shape ``[M]`` (one per module).
        t2: window ends, same shape as ``t1``.
        length: the number of time steps ``K``.
        tau: ramp width τ > 0.
        dtype: result dtype when ``t1`` is not a floating tensor (default float64).

    Returns:
        Weights ``[M, K]`` (``[K]`` for scalar bounds), in ``t1``'s dtype.
    """
    if tau <= 0:
        raise ValueError(f"tau must be positive, got {tau}")
    if torch.is_tensor(t1) and torch.is_floating_point(t1):
        ref = t1
    else:
        ref = torch.as_tensor(t1, dtype=dtype or torch.float64)
    t1_t = _as_like(t1, ref).unsqueeze(-1)
    t2_t = _as_like(t2, ref).unsqueeze(-1)
    k = torch.arange(length, dtype=ref.dtype, device=ref.device)
    rise = torch.clamp((k - t1_t) / tau + 1, 0, 1)
    fall = torch.clamp((t2_t - k) / tau + 1, 0, 1)
    return torch.minimum(rise, fall)


def hard_window(
    t1: torch.Tensor | float,
    t2: torch.Tensor | float,
    length: int,
    tau: float = 1.0,
    *,
    dtype: torch.dtype | None = None,
) -> torch.Tensor:
    """The decoded window ``{k : w_k ≥ 0.5}`` of :func:`time_window`, as 0/1 weights ``[M, K]``."""
    w = time_window(t1, t2, length, tau, dtype=dtype)
    return (w >= 0.5).to(w.dtype)


def sliding_windows(r: torch.Tensor, length: int, pad_value: torch.Tensor | float) -> torch.Tensor:
    """All windows of ``length`` samples of a trace, padded past its end.

    Row ``i`` of the result is ``r[..., i : i+length]``, with the samples past the end of ``r``
    replaced by ``pad_value`` (one pad + ``unfold``, a view of the padded trace; no loop).

    Args:
        r: a trace ``[..., L]``.
        length: the window length ``W ≥ 1``.
        pad_value: a scalar, or a tensor broadcastable to ``[..., 1]`` (e.g. a per-sample minimum
            for TLINet's neutral padding).

    Returns:
        ``[..., L, W]``.
    """
    _check_floating(r, "r")
    if length < 1:
        raise ValueError(f"window length must be at least 1, got {length}")
    if length == 1:
        return r.unsqueeze(-1)
    pad = _as_like(pad_value, r)
    pad = pad.expand(*r.shape[:-1], length - 1)
    return torch.cat([r, pad], dim=-1).unfold(-1, length, 1)


def window_mask(
    trace_length: int, length: int, weights: torch.Tensor | None = None, *, like: torch.Tensor
) -> torch.Tensor:
    """Weights ``[L, W]`` for :func:`sliding_windows`: ``weights[k]`` where ``i + k < L``, else 0.

    This is how "windows are cut at the signal end" is done: padded samples are out of window.

    Args:
        trace_length: ``L``, the number of samples of the trace.
        length: ``W``, the window length.
        weights: in-window weights ``[W]`` (or ``[M, W]``); ones when omitted.
        like: a tensor whose dtype and device the result takes.

    Returns:
        ``[L, W]`` (``[M, L, W]`` for per-module weights).
    """
    i = torch.arange(trace_length, device=like.device).unsqueeze(-1)
    k = torch.arange(length, device=like.device)
    inside = (i + k < trace_length).to(like.dtype)
    if weights is None:
        return inside
    return _as_like(weights, like).unsqueeze(-2) * inside


def masked_sliding_windows(
    r: torch.Tensor, length: int, weights: torch.Tensor | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Sliding windows of ``r`` together with weights that mark the padded samples out of window.

    Args:
        r: a trace ``[..., L]``.
        length: the window length ``W``.
        weights: in-window weights ``[W]`` or ``[M, W]``; ones when omitted.

    Returns:
        ``(windows [..., L, W], weights [L, W] or [M, L, W])``; the padding is 0 and carries zero
        weight, so :func:`sparse_softmax_max` over the last axis is the max over the cut window.
    """
    windows = sliding_windows(r, length, 0.0)
    return windows, window_mask(r.shape[-1], length, weights, like=r)
