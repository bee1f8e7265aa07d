"""Sliding-window and until kernels of the exact monitor, on time-major ``[steps, B]`` arrays.

Internal to :mod:`stlgan.formula.semantics` (the semantics and their definitions are documented
there). Every kernel takes the evaluator's :class:`~stlgan.formula.scratch.Arena`: its arrays come
from ``arena.new(rows)`` (``[rows, B]`` float64), every numpy call on them goes through
``arena.run`` (so that later chunks can replay it), and it never writes into its inputs.
"""

from __future__ import annotations

import math

import numpy as np

from stlgan.formula.ast import Interval
from stlgan.formula.scratch import Arena

_INF = np.inf


def bounds(interval: Interval | None, lo: int, last: int) -> tuple[int, int]:
    """``(a, b)`` of a window; unbounded = ``[0, T − lo]``, which reaches the end from every step."""
    if interval is None:
        return 0, last - lo
    # Every window from a step >= lo ends by T, so a longer one reads nothing more: clip it here,
    # before any array is sized from it (G[0,10^18] needs no more memory than G[0,T]).
    return interval.start, max(min(interval.end, last - lo), interval.start)


def sliding(
    arena: Arena, combine: np.ufunc, identity: float, values: np.ndarray, width: int, count: int
) -> np.ndarray:
    """``out[i] = combine(values[i .. i+width−1])`` for ``i < count``, entries past the end = identity.

    Doubling (sparse table): ``O(log width)`` passes over ``[steps, B]`` arrays, alternating two
    buffers (writing a level over the one it is read from would make numpy copy the input).
    """
    needed = count - 1 + width
    if len(values) < needed:
        padded = arena.new(needed)
        arena.copy(padded[: len(values)], values)
        arena.copy(padded[len(values) :], identity)
        values = padded
    if width == 1:
        out = arena.new(count)
        arena.copy(out, values[:count])
        return out
    length = needed - 1
    level = arena.run(combine, values[:length], values[1 : length + 1], out=arena.new(length))
    spare = arena.new(length) if width >= 4 else level
    block = 2
    while block * 2 <= width:
        length -= block
        arena.run(combine, level[:length], level[block : block + length], out=spare[:length])
        level, spare = spare, level
        block *= 2
    return arena.run(
        combine, level[:count], level[width - block : width - block + count], out=arena.new(count)
    )


# --- until --------------------------------------------------------------------------------


def until_once(arena: Arena, lefts: np.ndarray | None, rights: np.ndarray, start: int) -> np.ndarray:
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
        next_u = arena.new(rows)
        arena.run(np.minimum, low[0 : 2 * pairs : 2], u[1 : 2 * pairs : 2], out=next_u[:pairs])
        arena.run(np.maximum, u[0 : 2 * pairs : 2], next_u[:pairs], out=next_u[:pairs])
        if odd:
            arena.copy(next_u[pairs], u[count - 1])
        if rows > 1:  # the new blocks' L, but the last one's
            next_low = arena.new(rows - 1)
            arena.run(np.minimum, low[0 : 2 * (rows - 1) : 2], low[1 : 2 * (rows - 1) : 2], out=next_low)
            low = next_low
        u, count = next_u, rows
    if start == 0:
        return u
    assert lefts is not None  # a > 0: φ is read on [lo, lo+a)
    before = arena.run(np.minimum.reduce, lefts[:start], axis=0, keepdims=True, out=arena.new(1))
    return arena.run(np.minimum, before, u, out=before)


def until_to_end(
    arena: Arena, lefts: np.ndarray | None, rights: np.ndarray, start: int, count: int
) -> np.ndarray:
    """Until on ``count`` steps whose windows all reach the end: ``[count, B]``.

    With ``s = lo + a``, ``V(t') = max_{t'' ∈ [t', T]} min(ψ(t''), min φ[t', t''))`` obeys
    ``V(T) = ψ(T)``, ``V(t') = max(ψ(t'), min(φ(t'), V(t'+1)))``; the until at ``t`` is
    ``min(min φ[t, t+a), V(t+a))``.
    """
    values = recurrence_to_end(arena, rights, lefts[start:] if lefts is not None else None)
    result = values[:count]
    if start > 0:
        assert lefts is not None  # a > 0 and the window has samples: φ is read on [lo, lo+a)
        before = sliding(arena, np.minimum, _INF, lefts, start, count)
        arena.run(np.minimum, result, before, out=before)
        return before
    return result


def until_windows(
    arena: Arena, lefts: np.ndarray | None, rights: np.ndarray, start: int, width: int, count: int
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
        padded = arena.new(needed)
        arena.copy(padded[: len(rights)], rights)
        arena.copy(padded[len(rights) :], -_INF)
        rights = padded
    # φ on [lo, lo + a + needed), +inf past the end (it is always at least one row short).
    all_lefts = arena.new(start + needed)
    known = 0 if lefts is None else min(len(lefts), start + needed)
    if lefts is not None and known:
        arena.copy(all_lefts[:known], lefts[:known])
    arena.copy(all_lefts[known:], _INF)
    before = sliding(arena, np.minimum, _INF, all_lefts, start, count) if start > 0 else None
    u, low = rights[:needed], all_lefts[start : start + needed]
    buffers = (
        [(arena.new(needed - 1), arena.new(needed - 1)), (arena.new(needed - 1), arena.new(needed - 1))]
        if width > 1
        else []
    )
    result_u = arena.new(count)
    result_low = arena.new(count) if width & (width - 1) else None  # needed only with 2+ blocks
    scratch = arena.new(count) if result_low is not None else None
    first = True
    offset = 0
    block = 1
    level = 0
    while True:
        if width & block:
            u_part, low_part = u[offset : offset + count], low[offset : offset + count]
            if first:
                arena.copy(result_u, u_part)
                if result_low is not None:
                    arena.copy(result_low, low_part)
                first = False
            else:
                assert result_low is not None and scratch is not None
                arena.run(np.minimum, result_low, u_part, out=scratch)
                arena.run(np.maximum, result_u, scratch, out=result_u)
                arena.run(np.minimum, result_low, low_part, out=result_low)
            offset += block
        if block * 2 > width:
            break
        length = len(u) - block
        next_u, next_low = buffers[level % 2]
        next_u, next_low = next_u[:length], next_low[:length]
        arena.run(np.minimum, low[:length], u[block : block + length], out=next_u)
        arena.run(np.maximum, u[:length], next_u, out=next_u)
        arena.run(np.minimum, low[:length], low[block : block + length], out=next_low)
        u, low = next_u, next_low
        block *= 2
        level += 1
    if before is not None:
        arena.run(np.minimum, result_u, before, out=result_u)
    return result_u


def _blocks_of(rows: np.ndarray, blocks: int, size: int) -> np.ndarray:
    """``rows`` ``[blocks·size, B]`` as ``[blocks, size, B]``: a view, never a copy (a recorded call
    on a copy would replay on the first chunk's values)."""
    view = rows.reshape(blocks, size, rows.shape[1])
    assert np.may_share_memory(view, rows)
    return view


def recurrence_to_end(arena: Arena, rights: np.ndarray, lefts: np.ndarray | None) -> np.ndarray:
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
    out = arena.new(n)
    arena.copy(out[n - 1], rights[n - 1])
    if n == 1:
        return out
    assert lefts is not None and len(lefts) >= n - 1
    size = max(int(math.isqrt(n - 1)), 1)
    blocks = (n - 1) // size  # full blocks on rows [0, blocks·size); the rest is the tail
    tail_start = blocks * size
    for row in range(n - 2, tail_start - 1, -1):  # the tail, entered with V(n−1)
        arena.run(np.minimum, lefts[row], out[row + 1], out=out[row])
        arena.run(np.maximum, rights[row], out[row], out=out[row])
    if blocks == 0:
        return out
    psi = _blocks_of(rights[:tail_start], blocks, size)
    phi = _blocks_of(lefts[:tail_start], blocks, size)
    result = _blocks_of(out[:tail_start], blocks, size)
    summary = arena.new(blocks)  # U_j
    arena.copy(summary, psi[:, size - 1])
    for k in range(size - 2, -1, -1):
        arena.run(np.minimum, phi[:, k], summary, out=summary)
        arena.run(np.maximum, psi[:, k], summary, out=summary)
    low = arena.run(np.minimum.reduce, phi, axis=1, out=arena.new(blocks))  # L_j
    entering = arena.new(blocks)  # V at the first row after block j
    arena.copy(entering[blocks - 1], out[tail_start])
    for j in range(blocks - 1, 0, -1):
        arena.run(np.minimum, low[j], entering[j], out=entering[j - 1])
        arena.run(np.maximum, summary[j], entering[j - 1], out=entering[j - 1])
    arena.run(np.minimum, phi[:, size - 1], entering, out=result[:, size - 1])
    arena.run(np.maximum, psi[:, size - 1], result[:, size - 1], out=result[:, size - 1])
    for k in range(size - 2, -1, -1):
        arena.run(np.minimum, phi[:, k], result[:, k + 1], out=result[:, k])
        arena.run(np.maximum, psi[:, k], result[:, k], out=result[:, k])
    return out
