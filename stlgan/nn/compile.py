"""Compile a formula into a frozen torch module that computes its sound smooth robustness.

``compile_formula(φ, feature_names)`` binds the formula's signals to the columns of a dataset and
returns a :class:`CompiledFormula`: an ``nn.Module`` without trainable parameters whose forward pass
maps signals ``[B, T+1, D]`` to

- the *smooth* robustness at t = 0 (default): every min/max of the exact semantics replaced by the
  sparse softmax of :mod:`stlgan.nn.smooth`, differentiable w.r.t. the signals, and **sound** — it
  has the sign of the exact robustness wherever that is nonzero;
- the *exact* robustness with ``hard=True`` (torch min/max; equal to
  :func:`stlgan.formula.robustness`).

The rules (``r̃`` smooth robustness, ``SSM``/``SSmin`` the sparse softmax max/min with binary
weights, all reductions over the last axis)::

    aᵀy ≥ b:  aᵀy(t) − b            aᵀy ≤ b:  b − aᵀy(t)            ¬φ:  −r̃(φ)
    φ1 ∧ … ∧ φn:  SSmin(r̃(φ1), …, r̃(φn))              φ1 ∨ … ∨ φn:  SSM(…)
    G[a,b] φ:  SSmin over t' ∈ [t+a, min(t+b, T)] of r̃(φ, t')     (F: SSM; unbounded: to T)
    φ U[a,b] ψ:  the exact rule of formula/semantics.py with every pairwise min/max smoothed:
        the window [t+a, t+b] is composed from blocks of 2^k steps, a block carrying (U, L) =
        (until value, running left minimum), U_AB = SSM(U_A, SSmin(L_A, U_B)), L_AB = SSmin(L_A, L_B);
        for a > 0 the result is SSmin(U, SSmin_{t ≤ t'' < t+a} r̃(φ, t'')).

Soundness is structural: the sign of a (sparse softmax) max/min depends only on the signs of its
operands, provided ``β·h`` is large enough for the number of operands (:func:`minimum_beta_h`).
Every operator therefore uses ``β = max(temperature · β₀, 1.05 · minimum_beta_h(n) / h)`` for its
own operand count ``n`` (the 5% margin keeps rounding from flipping a sign at the bound). With
``beta=None``, ``β₀`` is chosen from the longest window of the signal being evaluated:
``max(2.5, 1.05 · minimum_beta_h(n_max) / h)``. Raising :attr:`CompiledFormula.temperature` sharpens
every operator, and the smooth robustness tends to the exact one.

The formula is first put in negation normal form (:func:`stlgan.formula.edit.negation_normal_form`:
implications eliminated, ``!`` pushed to the predicates), which lets nested ``∧``/``∨`` flatten into
one smooth min/max. It changes no value: ``SSmin(x) = −SSM(−x)`` holds exactly, so ``¬G φ`` and
``F ¬φ`` (De Morgan's laws, ``¬(x ≤ 4)`` vs ``x > 4``) give the same numbers. ``¬`` stays only above
``Until`` (it has no dual in the language), where it is the negation of the smooth value — sound too.

The formula is lowered to the small torch-free IR of :mod:`stlgan.formula.ir` (predicates bound to
rows of one matrix, ∧/∨ flattened); this module evaluates that IR in torch. Constants
``true``/``false`` are absorbed at compile time (``φ ∧ true = φ``, ``F true = true``,
``φ U false = false``, …) so no infinity enters the smooth path. A formula that is constant
altogether evaluates to ``+inf``/``−inf`` in both modes, as the exact robustness does.

Windows are cut at the end of the signal, and a value at t = 0 that needs a window starting past
the end raises :class:`~stlgan.errors.EvaluationError` (the same check as the exact robustness).
With ``trace=True`` the steps whose value depends on such a window are NaN, as in the exact trace.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

from stlgan.errors import EvaluationError, SchemaError, SignalError
from stlgan.formula import ir
from stlgan.formula.ast import Always, Eventually, Formula, Until
from stlgan.formula.edit import negation_normal_form
from stlgan.formula.semantics import check_defined, robustness
from stlgan.nn.smooth import DEFAULT_BETA, binary_softmax_max, minimum_beta_h, sliding_windows

__all__ = ["CompiledFormula", "compile_formula"]

#: Every operator's βh is at least this factor times the sound minimum for its operand count.
SOUNDNESS_MARGIN = 1.05


# --------------------------------------------------------------------------------------------
# The module


class CompiledFormula(nn.Module):
    """A formula bound to named features, evaluated as sound smooth (or exact) robustness.

    Build it with :func:`compile_formula`. It has no trainable parameters: the predicate matrix is
    a buffer (``requires_grad=False``), and gradients flow only to the signals.

    Attributes:
        formula: the compiled formula (as given).
        feature_names: the D feature names, in the column order of the signals.
        beta: the base temperature β₀, or None (chosen from the longest window at each call).
        h: the scale h of the sparse softmax.
        temperature: a multiplier of β₀; larger values bring the smooth robustness closer to the
            exact one (it never lowers an operator's β below its sound minimum).
        horizon_needed: the steps after t = 0 that the formula reads (unbounded operators read to
            the end of whatever signal is given and count 0 here; see ``unbounded``).
        unbounded: whether the formula has an unbounded temporal operator.
    """

    coefficients: torch.Tensor
    offsets: torch.Tensor

    def __init__(
        self,
        formula: Formula,
        feature_names: Sequence[str],
        *,
        beta: float | None = None,
        h: float = 1.0,
        dtype: torch.dtype = torch.float64,
    ):
        super().__init__()
        names = tuple(feature_names)
        if isinstance(feature_names, str) or not all(isinstance(n, str) for n in names):
            raise SchemaError(f"feature_names must be a sequence of strings, got {feature_names!r}")
        if len(set(names)) != len(names):
            duplicates = sorted({n for n in names if names.count(n) > 1})
            raise SchemaError(f"duplicate feature names: {', '.join(duplicates)}")
        unknown = sorted(formula.signals() - set(names))
        if unknown:
            plural = "s" if len(unknown) > 1 else ""
            known = ", ".join(names) if names else "(none)"
            raise SignalError(f"unknown signal{plural} {', '.join(unknown)}; the signals are: {known}")
        if beta is not None and not beta > 0:
            raise ValueError(f"beta must be positive, got {beta}")
        if not h > 0:
            raise ValueError(f"h must be positive, got {h}")
        if not torch.empty((), dtype=dtype).is_floating_point():
            raise ValueError(f"dtype must be a floating-point dtype, got {dtype}")

        self.formula = formula
        self.feature_names = names
        self.beta = beta
        self.h = float(h)
        self.temperature = 1.0
        self.horizon_needed = ir.horizon_steps(formula)
        self.unbounded = any(
            isinstance(n, Always | Eventually | Until) and n.interval is None for n in formula.walk()
        )

        builder = ir.Builder({name: i for i, name in enumerate(names)})
        self._root = builder.build(negation_normal_form(formula))
        rows = sorted(builder.rows.items(), key=lambda item: item[1])
        coefficients = torch.tensor([list(a) for (a, _), _ in rows], dtype=dtype).reshape(
            len(rows), len(names)
        )
        offsets = torch.tensor([c for (_, c), _ in rows], dtype=dtype)
        self.register_buffer("coefficients", coefficients)  # [P, D]: r_p = A_p·y − c_p
        self.register_buffer("offsets", offsets)  # [P]
        self._definedness: dict[int, np.ndarray] = {}  # signal length → steps defined (trace)

    @property
    def dtype(self) -> torch.dtype:
        return self.coefficients.dtype

    def extra_repr(self) -> str:
        return f"{self.formula}, features={list(self.feature_names)}, beta={self.beta}, h={self.h}"

    def minimum_length(self) -> int:
        """The fewest samples (T+1) on which the value at t = 0 is defined.

        A binary search over ``1 .. horizon_needed + 1``: a longer signal only moves the end of
        every window out, so once defined the value stays defined. Each probe is a check of
        integer ranges (no signal is built), so a horizon of 10¹⁸ costs 60 probes.
        """
        low, high = 1, self.horizon_needed + 1  # defined at `high` (every window fits)
        while low < high:
            middle = (low + high) // 2
            try:
                self._check_defined(middle)
            except EvaluationError:
                low = middle + 1
            else:
                high = middle
        return low

    def forward(
        self, signals: torch.Tensor | np.ndarray, *, hard: bool = False, trace: bool = False
    ) -> torch.Tensor:
        """Robustness of the formula on a batch of signals.

        Args:
            signals: ``[B, T+1, D]``, columns in the order of :attr:`feature_names`; converted to
                the module's dtype (float64 unless compiled otherwise).
            hard: exact robustness (torch min/max) instead of the smooth one.
            trace: the value at every step ``[B, T+1]`` instead of at t = 0 only; steps that depend
                on a window starting past the end of the signal are NaN.

        Returns:
            ``[B]`` (or ``[B, T+1]``) in the module's dtype.

        Raises:
            SchemaError: ``signals`` is not a finite ``[B, T+1, D]`` array, D = ``len(feature_names)``.
            EvaluationError: the value at t = 0 needs a window that starts past the end.
        """
        x = self._checked(signals)
        batch, length, _ = x.shape
        self._check_defined(length)
        last = length - 1
        if isinstance(self._root, ir.Const):
            value = np.inf if self._root.value else -np.inf
            out = torch.full((batch, length if trace else 1), value, dtype=x.dtype, device=x.device)
            out = out + 0.0 * x[:, :1, 0]  # attached to the signals (zero gradient): a loss can backprop
        else:
            predicates = nn.functional.linear(x, self.coefficients, -self.offsets)  # [B, T+1, P]
            evaluator = _Evaluator(predicates, hard, self._operator_beta(length), self.h)
            out = evaluator.values(self._root, 0, last if trace else 0)
        if not trace:
            return out[:, 0]
        defined = torch.as_tensor(self._defined_steps(length), device=out.device)
        return torch.where(defined, out, torch.full_like(out, np.nan))

    # --- helpers ------------------------------------------------------------------------------

    def _checked(self, signals: torch.Tensor | np.ndarray) -> torch.Tensor:
        if not torch.is_tensor(signals):
            array = np.asarray(signals)
            if array.dtype.kind not in "fiu":
                raise SchemaError(f"signals must be a real-valued array, got dtype {array.dtype}")
            signals = torch.as_tensor(array)
        if signals.dim() != 3 or signals.shape[-1] != len(self.feature_names) or signals.shape[1] == 0:
            raise SchemaError(
                f"signals must have shape [B, T+1, D] with D = {len(self.feature_names)} features "
                f"({', '.join(self.feature_names)}), got shape {list(signals.shape)}"
            )
        if signals.is_complex() or signals.dtype == torch.bool:
            raise SchemaError(f"signals must be real-valued, got dtype {signals.dtype}")
        x = signals.to(device=self.coefficients.device, dtype=self.dtype)
        finite = torch.isfinite(x)
        if not bool(finite.all()):
            trace_index, step, column = (int(i) for i in torch.nonzero(~finite)[0])
            raise SchemaError(
                f"signal {self.feature_names[column]!r} is {x[trace_index, step, column].item()} in trace "
                f"{trace_index} at step {step}; signals must be finite"
            )
        return x

    def _check_defined(self, length: int) -> None:
        """Raise EvaluationError (the exact monitor's message) if t = 0 needs a window past the end."""
        check_defined(self.formula, length)

    def _defined_steps(self, length: int) -> np.ndarray:
        """bool ``[length]``: the steps whose value does not depend on a window past the end.

        Definedness depends only on the signal length, so it is the exact robustness's own rule
        applied to a zero signal of one trace (NaN marks undefined steps) and cached per length.
        """
        cached = self._definedness.get(length)
        if cached is None:
            zeros = np.zeros((1, length, len(self.feature_names)))
            cached = ~np.isnan(robustness(self.formula, zeros, self.feature_names, trace=True)[0])
            self._definedness[length] = cached
        return cached

    def _operator_beta(self, length: int) -> float:
        """The base β for this signal length: β₀ (auto: from the longest window) × temperature."""
        if self.beta is not None:
            base = self.beta
        else:
            longest = ir.longest_operands(self._root, length)
            base = max(DEFAULT_BETA, _sound_beta_h(longest) / self.h)
        return base * self.temperature


# Evaluation: demand-driven, batch-first [B, steps] tensors, smooth or exact reductions


@functools.lru_cache(maxsize=4096)
def _sound_beta_h(n: int) -> float:
    return SOUNDNESS_MARGIN * minimum_beta_h(n)


class _Evaluator:
    """Computes IR nodes on step ranges ``lo..hi`` as ``[B, hi − lo + 1]`` tensors (memoised).

    Values on steps whose windows have no samples are finite placeholders (0); they only flow into
    values that are undefined themselves (NaN-masked in a trace, refused at t = 0).
    """

    def __init__(self, predicates: torch.Tensor, hard: bool, beta: float, h: float):
        self.predicates = predicates  # [B, T+1, P]
        self.last = predicates.shape[1] - 1
        self.hard = hard
        self.beta = beta
        self.h = h
        self.cache: dict[tuple[ir.Node, int, int], torch.Tensor] = {}

    # --- reductions: the only place where smooth and exact differ --------------------------

    def reduce(self, is_max: bool, x: torch.Tensor, mask: torch.Tensor | None, n: int) -> torch.Tensor:
        """Max (or min) of ``x [..., n]`` over the last axis where ``mask`` (bool; all if None).

        Every row has at least one in-window entry; ``n`` is the most any row has (it sets the
        sound minimum of β).
        """
        if self.hard:
            if mask is None:
                return x.amax(-1) if is_max else x.amin(-1)
            if is_max:
                return x.masked_fill(~mask, -np.inf).amax(-1)
            return x.masked_fill(~mask, np.inf).amin(-1)
        beta_h = max(self.beta * self.h, _sound_beta_h(n))
        if is_max:
            return binary_softmax_max(x, mask, beta_h)
        return -binary_softmax_max(-x, mask, beta_h)

    def pair(self, is_max: bool, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        if self.hard:
            return torch.maximum(a, b) if is_max else torch.minimum(a, b)
        return self.reduce(is_max, torch.stack([a, b], dim=-1), None, 2)

    # --- nodes --------------------------------------------------------------------------------

    def values(self, node: ir.Node, lo: int, hi: int) -> torch.Tensor:
        key = (node, lo, hi)
        cached = self.cache.get(key)
        if cached is None:
            cached = self._compute(node, lo, hi)
            self.cache[key] = cached
        return cached

    def _compute(self, node: ir.Node, lo: int, hi: int) -> torch.Tensor:
        match node:
            case ir.Pred(index=index):
                return self.predicates[:, lo : hi + 1, index]
            case ir.Neg(child=child):
                return -self.values(child, lo, hi)
            case ir.Reduce(is_max=is_max, operands=operands):
                stacked = torch.stack([self.values(o, lo, hi) for o in operands], dim=-1)
                return self.reduce(is_max, stacked, None, len(operands))
            case ir.Window():
                return self._window(node, lo, hi)
            case ir.Until():
                return self._until(node, lo, hi)
            case ir.Const():  # absorbed at compile time; only a constant root gets here
                raise TypeError("constants are folded before evaluation")
        raise TypeError(f"unknown IR node {type(node).__name__}")

    def _bounds(self, start: int, end: int | None, lo: int) -> tuple[int, int]:
        """``(a, b)`` of a window needed from step ``lo`` on, ``b`` clipped to the trace.

        Every window from a step ``>= lo`` ends by ``T``, so a longer one reads nothing more:
        clipping before any tensor is sized from it keeps ``G[0,10^18]`` as cheap as ``G[0,T]``.
        """
        if end is None:
            return start, self.last - lo
        return start, max(min(end, self.last - lo), start)

    def _pad_steps(self, values: torch.Tensor, steps: int) -> torch.Tensor:
        """Append placeholder zeros for the undefined steps after the defined ones."""
        missing = steps - values.shape[-1]
        if missing <= 0:
            return values
        return torch.cat([values, values.new_zeros(values.shape[0], missing)], dim=-1)

    def _window(self, node: ir.Window, lo: int, hi: int) -> torch.Tensor:
        """G/F: min/max of the child over ``[t+a, min(t+b, T)]`` for ``t = lo..hi``."""
        start, end = self._bounds(node.start, node.end, lo)
        steps = hi - lo + 1
        defined = min(hi, self.last - start) - lo + 1  # steps whose window has samples
        if defined <= 0:
            return self.predicates.new_zeros(self.predicates.shape[0], steps)
        child = self.values(node.child, lo + start, min(hi + end, self.last))  # [B, n_c]
        width = end - start + 1
        if defined == 1:  # one window: the whole child range (already cut at the end)
            result = self.reduce(node.is_max, child, None, child.shape[-1]).unsqueeze(-1)
        else:
            if child.shape[-1] >= defined - 1 + width:  # every window is full: no padding needed
                windows = child.unfold(-1, width, 1)[:, :defined]  # [B, defined, W]
            else:
                windows = sliding_windows(child, width, 0.0)[:, :defined]
            # In window: samples that exist (the window is cut at the end of the child's range).
            step = torch.arange(defined, device=child.device).unsqueeze(-1)
            inside = step + torch.arange(width, device=child.device) < child.shape[-1]
            result = self.reduce(node.is_max, windows, None if bool(inside.all()) else inside, width)
        return self._pad_steps(result, steps)

    def _until(self, node: ir.Until, lo: int, hi: int) -> torch.Tensor:
        """``max_{t' ∈ [t+a, min(t+b,T)]} min(r(ψ,t'), min_{t ≤ t'' < t'} r(φ,t''))``, smoothed."""
        start, end = self._bounds(node.start, node.end, lo)
        steps = hi - lo + 1
        batch = self.predicates.shape[0]
        defined = min(hi, self.last - start) - lo + 1
        if defined <= 0:
            return self.predicates.new_zeros(batch, steps)
        right_hi = min(hi + end, self.last)
        width = end - start + 1
        padded = defined - 1 + width
        # Right child on [lo+a, right_hi]; positions past it carry no witness (valid = False).
        rights = self.values(node.right, lo + start, right_hi)
        valid = torch.arange(padded, device=rights.device) < rights.shape[-1]
        rights = self._pad_steps(rights, padded)[:, :padded]
        # Left child on [lo, right_hi − 1] (never needed at right_hi), zero-padded.
        lefts = (
            self.values(node.left, lo, right_hi - 1)
            if right_hi - 1 >= lo
            else self.predicates.new_zeros(batch, 0)
        )
        lefts = self._pad_steps(lefts, start + padded)[:, : start + padded]
        result = self._sliding_until(rights, valid, lefts[:, start:], width, defined)
        if start > 0:  # the left child must also hold on [t, t+a)
            prefix = lefts[:, : defined - 1 + start].unfold(-1, start, 1)  # [B, defined, a]
            result = self.pair(False, result, self.reduce(False, prefix, None, start))
        return self._pad_steps(result, steps)

    def _sliding_until(
        self, rights: torch.Tensor, valid: torch.Tensor, lefts: torch.Tensor, width: int, count: int
    ) -> torch.Tensor:
        """``out[i] = max_{k<width} min(rights[i+k], min_{j<k} lefts[i+j])`` for ``i < count``.

        Doubling over blocks of ``2^m`` steps, each carrying ``(U, L)``; a block is valid when its
        first position is (validity is a prefix), and an invalid right block leaves ``U`` unchanged.
        """
        levels = [(rights, lefts, valid)]
        block = 1
        while block * 2 <= width:
            u, low, ok = levels[-1]
            joined = self.pair(True, u[:, :-block], self.pair(False, low[:, :-block], u[:, block:]))
            u_next = torch.where(ok[block:], joined, u[:, :-block])
            low_next = self.pair(False, low[:, :-block], low[:, block:])
            levels.append((u_next, low_next, ok[:-block]))
            block *= 2
        result_u: torch.Tensor | None = None
        result_low: torch.Tensor | None = None
        offset = 0
        for m in range(len(levels) - 1, -1, -1):
            size = 1 << m
            if not width & size:
                continue
            u, low, ok = levels[m]
            u_part, low_part = u[:, offset : offset + count], low[:, offset : offset + count]
            if result_u is None or result_low is None:
                result_u, result_low = u_part, low_part
            else:
                joined = self.pair(True, result_u, self.pair(False, result_low, u_part))
                result_u = torch.where(ok[offset : offset + count], joined, result_u)
                result_low = self.pair(False, result_low, low_part)
            offset += size
        if result_u is None:
            raise AssertionError("width >= 1 always has a set bit")
        return result_u


def compile_formula(
    formula: Formula,
    feature_names: Sequence[str],
    *,
    beta: float | None = None,
    h: float = 1.0,
    dtype: torch.dtype = torch.float64,
) -> CompiledFormula:
    """Compile ``formula`` against the features of a dataset into a frozen robustness module.

    Args:
        formula: any formula of the language.
        feature_names: the D feature names, in the column order of the signals it will see.
        beta: base temperature β₀ of the sparse softmax; None chooses it from the longest window
            (at least TLINet's 2.5). Every operator's β is raised to its sound minimum if needed.
        h: the sparse softmax's scale h.
        dtype: dtype of the buffers and of the computation.

    Returns:
        A :class:`CompiledFormula` (no trainable parameters).

    Raises:
        SignalError: the formula names a signal that is not in ``feature_names`` (the message lists
            the known ones).
    """
    return CompiledFormula(formula, feature_names, beta=beta, h=h, dtype=dtype)
