"""The adversarial loop's formula upkeep: the accumulated conjunction minimised every iteration,
and the negatives that TLINet sees first.

:func:`minimize_accumulated` keeps the specification readable (docs/training.md, "Minimisation");
:func:`counterexamples_first` picks the pool's negatives that the frozen formula still accepts.
Used by :class:`stlgan.train.loop.AdversarialLoop`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from stlgan.config import AdversarialConfig
from stlgan.formula import Formula, parse, to_string
from stlgan.formula.ast import TRUE
from stlgan.formula.edit import conjoin, top_level_conjuncts
from stlgan.formula.implication import drop_implied
from stlgan.formula.minimize import minimize
from stlgan.formula.semantics import robustness, satisfied
from stlgan.formula.size import formula_size


def minimize_accumulated(
    learned: Sequence[Formula],
    rules: Sequence[Formula],
    positives: np.ndarray,
    negatives: np.ndarray,
    names: tuple[str, ...],
    config: AdversarialConfig,
) -> tuple[Formula, str, dict[str, Any]]:
    """Minimise the learned conjuncts against the positives and the pool; add the rules back.

    ``learned``: the conjuncts to minimise (the new network's, then the earlier kept ones);
    ``positives`` ``[N, T+1, D]`` and ``negatives`` ``[M, T+1, D]`` (the whole pool), signals ``names``.
    The rules (the config's) are never removed; the data are the traces every rule accepts
    (a trace a rule rejects is classified the same whatever the learned part says), labelled
    +1 (positives) and −1 (negatives). Sound
    simplification first (:func:`~stlgan.formula.implication.drop_implied`), then the
    removal of conjuncts that reject nothing the others do not, the size budget, and the
    tightening (:func:`~stlgan.formula.minimize.minimize`).

    Returns:
        ``(formula, accumulated, summary)``: the formula the policy trains on (the kept
        learned conjuncts ∧ the rules, read back from its own text so the file is exactly
        what trains), the kept learned part as text, and the metrics line's ``minimization``.
    """
    parts = [part for formula in learned for part in top_level_conjuncts(formula) if part != TRUE]
    original = conjoin([*parts, *rules])
    summary: dict[str, Any] = {"size_before": formula_size(original).as_dict()}
    kept: Any = conjoin(parts)
    if len(parts) > 0:
        signals = np.concatenate([positives, negatives])
        labels = np.concatenate(
            [np.ones(positives.shape[0], dtype=np.int64), -np.ones(negatives.shape[0], dtype=np.int64)]
        )
        admitted = np.ones(signals.shape[0], dtype=bool)
        for rule in rules:
            admitted &= satisfied(rule, signals, names)
        signals, labels = signals[admitted], labels[admitted]
        summary.update(positives=int(np.sum(labels == 1)), negatives=int(np.sum(labels == -1)))
        if summary["positives"] and summary["negatives"]:
            result = minimize(
                kept, signals, names, labels, tolerance=config.minimize_tolerance,
                tighten=config.minimize_tighten, max_conjuncts=config.max_conjuncts,
            )  # fmt: skip
            kept = result.formula
            summary.update(
                removed=len(result.removed), over_budget=len(result.over_budget),
                tightened=len(result.tightened), mcr_before=result.mcr_before, mcr_after=result.mcr_after,
            )  # fmt: skip
        else:  # nothing to tell apart: only the sound simplification applies
            kept = drop_implied(kept)
    text = to_string(kept)
    formula = parse(to_string(conjoin([kept, *rules])), source="the minimised formula")
    summary["size_after"] = formula_size(formula).as_dict()
    return formula, text, summary


def counterexamples_first(
    negatives: np.ndarray,
    frozen: Sequence[Formula],
    feature_names: tuple[str, ...],
    size: int,
    rng: np.random.Generator,
) -> tuple[np.ndarray, int]:
    """Indices of ``size`` negatives (and how many of the pool are counterexamples).

    Those the ``frozen`` conjunction still accepts come first.

    The accepted ones are the counterexamples the new conjunct has to reject; the rest (already
    rejected) are a random top-up that keeps TLINet's search from overfitting a handful.
    """
    size = min(size, negatives.shape[0])
    accepted = np.ones(negatives.shape[0], dtype=bool)
    for rule in frozen:
        accepted &= robustness(rule, negatives, feature_names) > 0
    survivors, others = np.flatnonzero(accepted), np.flatnonzero(~accepted)
    take = rng.permutation(survivors)[:size]
    rest = rng.choice(others, size=size - take.size, replace=False) if size > take.size else others[:0]
    return np.sort(np.concatenate([take, rest])), int(survivors.size)
