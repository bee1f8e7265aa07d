"""Sliding-window and until kernels of the exact monitor, on time-major ``[steps, B]`` arrays.

Internal to :mod:`stlgan.formula.semantics` (the semantics and their definitions are documented
there). Every kernel takes ``new(rows)``, the evaluator's allocator of uninitialised ``[rows, B]``
float64 arrays (pooled between calls), and never writes into its inputs.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from stlgan.formula.ast import Interval

#: ``new(rows)``: an uninitialised ``[rows, B]`` float64 array.
Allocator = Callable[[int], np.ndarray]

_INF = np.inf


def bounds(interval: Interval | None, lo: int, last: int) -> tuple[int, int]:
    """``(a, b)`` of a window; unbounded = ``[0, T − lo]``, which reaches the end from every step."""
    if interval is None:
        return 0, last - lo
    # Every window from a step >= lo ends by T, so a longer one reads nothing more: clip it here,
    # before any array is sized from it (G[0,10^18] needs no more memory than G[0,T]).
    return interval.start, max(min(interval.end, last - lo), interval.start)


def sliding(
    new: Allocator, combine: np.ufunc, identity: float, values: np.ndarray, width: int, count: int
) -> np.ndarray:
    """``out[i] = combine(values[i .. i+width−1])`` for ``i < count``, entries past the end = identity.

    Doubling (sparse table): ``O(log width)`` passes over ``[steps, B]`` arrays, alternating two
    buffers (writing a level over the one it is read from would make numpy copy the input).
    """
    needed = count - 1 + width
    if len(values) < needed:
        padded = new(needed)
        padded[: len(values)] = values
        padded[len(values) :] = identity
        values = padded
    if width == 1:
        out = new(count)
        out[...] = values[:count]
        return out
    length = needed - 1
    level = combine(values[:length], values[1 : length + 1], out=new(length))
    spare = new(length) if width >= 4 else level
    block = 2
    while block * 2 <= width:
        length -= block
        combine(level[:length], level[block : block + length], out=spare[:length])
        level, spare = spare, level
        block *= 2
    return combine(level[:count], level[width - block : width - block + count], out=new(count))


# --- until --------------------------------------------------------------------------------


def until_once(new: Allocator, lefts: np.ndarray | None, rights: np.ndarray, start: int) -> np.ndarray:
    """The until at the single step ``lo`` (``[1, B]``).

    ``rights[k] = ψ(lo+a+k)`` for the ``n`` witnesses, ``lefts[j] = φ(lo+j)`` for ``j < a+n−1``
    (or None when ``n = 1`` and ``a = 0``). With ``W = max_k min(ψ(lo+a+k), min φ[lo+a, lo+a+k))``
    the until is ``min(min φ[lo, lo+a), W)`` (min distributes over max).

    ``W`` is a balanced reduction over blocks of witnesses carrying ``(U, L)``: the until value
    within the block and the block's left minimum, composed as ``U_AB = max(U_A, min(L_A, U_B))``,
    ``L_AB = min(L_A, L_B)`` (the pairs of the doubling scheme, here halving the rows at each
    level). About ``3n`` elementwise operations in ``3 log2 n`` numpy calls over whole rows of
    traces, where a running minimum needs one call per step or numpy's slow ``accumulate``. The
    last block's ``L`` is never needed, so ``φ`` at the last witness is never read.
    """
    count = len(rights)
    u = rights
    low = lefts[start:] if lefts is not None else None  # L of each witness but the last
    while count > 1:
        pairs, odd = count // 2, count & 1
        rows = pairs + odd
        assert low is not None  # count > 1: φ is read on the witnesses but the last
        next_u = new(rows)
        np.minimum(low[0 : 2 * pairs : 2], u[1 : 2 * pairs : 2], out=next_u[:pairs])
        np.maximum(u[0 : 2 * pairs : 2], next_u[:pairs], out=next_u[:pairs])
        if odd:
            next_u[pairs] = u[count - 1]
        if rows > 1:  # the new blocks' L, but the last one's
            next_low = new(rows - 1)
            np.minimum(low[0 : 2 * (rows - 1) : 2], low[1 : 2 * (rows - 1) : 2], out=next_low)
            low = next_low
        u, count = next_u, rows
    if start == 0:
        return u
    assert lefts is not None  # a > 0: φ is read on [lo, lo+a)
    before = np.minimum.reduce(lefts[:start], axis=0, keepdims=True, out=new(1))
    return np.minimum(before, u, out=before)


def until_to_end(
    new: Allocator, lefts: np.ndarray | None, rights: np.ndarray, start: int, count: int
) -> np.ndarray:
    """Until on ``count`` steps whose windows all reach the end: ``[count, B]``.

    With ``s = lo + a``, ``V(t') = max_{t'' ∈ [t', T]} min(ψ(t''), min φ[t', t''))`` obeys
    ``V(T) = ψ(T)``, ``V(t') = max(ψ(t'), min(φ(t'), V(t'+1)))``; the until at ``t`` is
    ``min(min φ[t, t+a), V(t+a))``.
    """
    values = recurrence_to_end(new, rights, lefts[start:] if lefts is not None else None)
    result = values[:count]
    if start > 0:
        assert lefts is not None  # a > 0 and the window has samples: φ is read on [lo, lo+a)
        before = sliding(new, np.minimum, _INF, lefts, start, count)
        np.minimum(result, before, out=before)
        return before
    return result


def until_windows(
    new: Allocator, lefts: np.ndarray | None, rights: np.ndarray, start: int, width: int, count: int
) -> np.ndarray:
    """Bounded until on ``count`` steps whose windows of ``width`` entries need not reach the end.

    ``out[i] = max_{k < width} min(ψ[i+k], min_{j < k} φ[i+j])`` over the window from ``t+a``
    (positions past the end: ``ψ = −inf``, no witness), then ``min`` with ``min φ[t, t+a)``.
    Level ``m`` holds, for blocks of ``2^m`` steps, the until value ``U`` and the left minimum
    ``L``; blocks compose as ``U_AB = max(U_A, min(L_A, U_B))``, ``L_AB = min(L_A, L_B)``. The
    window is the blocks of the binary expansion of ``width``, smallest first, each folded into
    the result as soon as its level exists, so only two levels are alive at a time.
    """
    needed = count - 1 + width
    if len(rights) < needed:  # windows cut at the end: no witness past it
        padded = new(needed)
        padded[: len(rights)] = rights
        padded[len(rights) :] = -_INF
        rights = padded
    # φ on [lo, lo + a + needed), +inf past the end (it is always at least one row short).
    all_lefts = new(start + needed)
    known = 0 if lefts is None else min(len(lefts), start + needed)
    if known:
        all_lefts[:known] = lefts[:known]
    all_lefts[known:] = _INF
    before = sliding(new, np.minimum, _INF, all_lefts, start, count) if start > 0 else None
    u, low = rights[:needed], all_lefts[start : start + needed]
    buffers = [(new(needed - 1), new(needed - 1)), (new(needed - 1), new(needed - 1))] if width > 1 else []
    result_u = new(count)
    result_low = new(count) if width & (width - 1) else None  # needed only with 2+ blocks
    scratch = new(count) if result_low is not None else None
    first = True
    offset = 0
    block = 1
    level = 0
    while True:
        if width & block:
            u_part, low_part = u[offset : offset + count], low[offset : offset + count]
            if first:
                result_u[...] = u_part
                if result_low is not None:
                    result_low[...] = low_part
                first = False
            else:
                assert result_low is not None and scratch is not None
                np.minimum(result_low, u_part, out=scratch)
                np.maximum(result_u, scratch, out=result_u)
                np.minimum(result_low, low_part, out=result_low)
            offset += block
        if block * 2 > width:
            break
        length = len(u) - block
        next_u, next_low = buffers[level % 2]
        next_u, next_low = next_u[:length], next_low[:length]
        np.minimum(low[:length], u[block : block + length], out=next_u)
        np.maximum(u[:length], next_u, out=next_u)
        np.minimum(low[:length], low[block : block + length], out=next_low)
        u, low = next_u, next_low
        block *= 2
        level += 1
    if before is not None:
        np.minimum(result_u, before, out=result_u)
    return result_u


def recurrence_to_end(new: Allocator, rights: np.ndarray, lefts: np.ndarray | None) -> np.ndarray:
    """``V(r) = max(ψ(r), min(φ(r), V(r+1)))``, ``V(n−1) = ψ(n−1)``, for ``r < n = len(rights)``.

    ``rights`` is ``ψ`` ``[n, B]``, ``lefts`` holds ``φ`` on at least the first ``n − 1`` rows.
    A row-by-row loop would cost one Python step per time step; instead the rows are cut into
    ``nb`` blocks of ``K ≈ √n`` rows and the recurrence runs on all blocks at once:

    1. each block's summary, the recurrence inside it entered with ``−inf`` (``U``) and its left
       minimum (``L``), loops over the ``K`` rows of every block together;
    2. the value entering each block, ``V(start of block j+1)``, from the last block back:
       ``V(start_j) = max(U_j, min(L_j, V(start_{j+1})))`` (``nb`` steps of one row each);
    3. the recurrence inside every block again, entered with that value, writing ``V``.

    Min and max only select values, so the result is exactly the row-by-row recurrence's
    (NaN propagates to every earlier row, as there). About ``5n`` elementwise operations and
    ``4√n`` Python steps; one output array and two ``[nb, B]`` rows of extra memory.
    """
    n = len(rights)
    out = new(n)
    out[n - 1] = rights[n - 1]
    if n == 1:
        return out
    assert lefts is not None and len(lefts) >= n - 1
    size = max(int(math.isqrt(n - 1)), 1)
    blocks = (n - 1) // size  # full blocks on rows [0, blocks·size); the rest is the tail
    tail_start = blocks * size
    for row in range(n - 2, tail_start - 1, -1):  # the tail, entered with V(n−1)
        np.minimum(lefts[row], out[row + 1], out=out[row])
        np.maximum(rights[row], out[row], out=out[row])
    if blocks == 0:
        return out
    batch = rights.shape[1]
    psi = rights[:tail_start].reshape(blocks, size, batch)
    phi = lefts[:tail_start].reshape(blocks, size, batch)
    result = out[:tail_start].reshape(blocks, size, batch)
    summary = new(blocks)  # U_j
    summary[...] = psi[:, size - 1]
    for k in range(size - 2, -1, -1):
        np.minimum(phi[:, k], summary, out=summary)
        np.maximum(psi[:, k], summary, out=summary)
    low = np.minimum.reduce(phi, axis=1, out=new(blocks))  # L_j
    entering = new(blocks)  # V at the first row after block j
    entering[blocks - 1] = out[tail_start]
    for j in range(blocks - 1, 0, -1):
        np.minimum(low[j], entering[j], out=entering[j - 1])
        np.maximum(summary[j], entering[j - 1], out=entering[j - 1])
    np.minimum(phi[:, size - 1], entering, out=result[:, size - 1])
    np.maximum(psi[:, size - 1], result[:, size - 1], out=result[:, size - 1])
    for k in range(size - 2, -1, -1):
        np.minimum(phi[:, k], result[:, k + 1], out=result[:, k])
        np.maximum(psi[:, k], result[:, k], out=result[:, k])
    return out
