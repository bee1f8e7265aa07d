"""Minimisation against labelled data: removal that keeps every classification, then tightening."""

from __future__ import annotations

import numpy as np
import pytest

from stlgan.errors import SchemaError
from stlgan.formula.minimize import minimize, misclassification_rate
from stlgan.formula.parser import parse
from stlgan.formula.semantics import satisfied

NAMES = ("x", "y")


def _data(rng: np.random.Generator, n: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """Positives: x stays below 1 and y exceeds 2 at some step; negatives break one of the two."""
    x = rng.uniform(-1.0, 0.8, size=(n, 10))
    y = rng.uniform(-1.0, 1.0, size=(n, 10))
    y[np.arange(n), rng.integers(0, 10, size=n)] = rng.uniform(2.5, 3.0, size=n)
    labels = np.ones(n, dtype=np.int64)
    bad = rng.permutation(n)[: n // 2]
    breaks_x, breaks_y = bad[: n // 4], bad[n // 4 :]
    x[breaks_x, rng.integers(0, 10, size=len(breaks_x))] = 1.5
    y[breaks_y] = np.minimum(y[breaks_y], 1.0)
    labels[bad] = -1
    return np.stack([x, y], axis=-1), labels


def test_removes_clauses_that_reject_nothing_and_keeps_the_classification(rng) -> None:
    signals, labels = _data(rng)
    # G[0,3] (x < 5) is implied by G (x < 1.2) and goes without looking at the data; the other
    # three are implied by nothing but reject no trace the first two accept.
    formula = parse(
        "G (x < 1.2) & F (y > 2) & G[0,3] (x < 5) & F[0,9] (y > -10) & G (y < 50) & G[0,3] (y < 5)"
    )
    result = minimize(formula, signals, NAMES, labels, tighten=False)
    assert result.mcr_before == 0.0
    assert result.mcr_after == 0.0
    assert result.formula == parse("G (x < 1.2) & F (y > 2)")
    assert {str(f) for f in result.removed} == {"F[0,9] (y > -10)", "G (y < 50)", "G[0,3] (y < 5)"}
    assert result.size_before.conjuncts == 6 and result.size_after.conjuncts == 2


def test_tightening_moves_thresholds_to_the_positives_without_rejecting_one(rng) -> None:
    signals, labels = _data(rng)
    formula = parse("G (x < 1.4) & F (y > 1.5)")
    result = minimize(formula, signals, NAMES, labels)
    (g, f) = result.formula.operands
    highest_positive_x = signals[labels == 1, :, 0].max()
    lowest_positive_peak_y = signals[labels == 1, :, 1].max(axis=1).min()
    assert highest_positive_x < g.child.bound < 1.4
    assert 1.5 < f.child.bound < lowest_positive_peak_y
    assert satisfied(result.formula, signals, NAMES)[labels == 1].all()
    assert result.mcr_after <= result.mcr_before
    assert len(result.tightened) == 2


def test_tolerance_allows_a_bounded_rise_in_mcr(rng) -> None:
    signals, labels = _data(rng)
    formula = parse("G (x < 1.2) & F (y > 2)")
    strict = minimize(formula, signals, NAMES, labels, tighten=False)
    assert strict.formula == formula  # each conjunct is the only one rejecting its negatives
    loose = minimize(formula, signals, NAMES, labels, tolerance=0.3, tighten=False)
    assert loose.size_after.conjuncts == 1
    assert loose.mcr_after <= 0.3 + 1e-12
    assert loose.mcr_after == pytest.approx(misclassification_rate(loose.formula, signals, NAMES, labels))


def test_removes_disjuncts_and_conjuncts_inside_a_disjunction(rng) -> None:
    signals, labels = _data(rng)
    formula = parse("(G (x < 1.2) & F (y > 2) & G (x < 9)) | (G (x < -5) & F (y > 2))")
    result = minimize(formula, signals, NAMES, labels, tighten=False)
    assert result.formula == parse("G (x < 1.2) & F (y > 2)")
    assert result.mcr_after == result.mcr_before == 0.0


def test_a_conjunct_budget_removes_the_least_useful_conjuncts_past_the_tolerance(rng) -> None:
    signals, labels = _data(rng)
    # A third conjunct that rejects a handful of the negatives the first one rejects, and no other.
    x_breakers = np.flatnonzero((signals[:, :, 0] > 1.2).any(axis=1))
    signals[x_breakers[:5], 0, 1] = -3.0
    # and ten negatives that break both x and y: G (x < 1.2) alone is then the better classifier
    y_breakers = np.flatnonzero((labels == -1) & (signals[:, :, 1].max(axis=1) <= 1.0))
    signals[y_breakers[:10], 3, 0] = 1.5
    formula = parse("G (x < 1.2) & F (y > 2) & G[0,0] (y > -2)")
    free = minimize(formula, signals, NAMES, labels, tighten=False)
    assert free.formula == parse("G (x < 1.2) & F (y > 2)") and free.over_budget == ()
    budget = minimize(formula, signals, NAMES, labels, tighten=False, max_conjuncts=1)
    assert budget.size_after.conjuncts == 1
    # the one kept is the better classifier of the two left after the tolerance phase
    alone = {
        text: misclassification_rate(parse(text), signals, NAMES, labels)
        for text in ("G (x < 1.2)", "F (y > 2)")
    }
    kept = min(alone, key=alone.get)
    assert alone["G (x < 1.2)"] < alone["F (y > 2)"]
    assert budget.formula == parse(kept)
    assert budget.as_dict()["over_budget"] == [t for t in alone if t != kept]
    assert budget.mcr_after == pytest.approx(alone[kept])
    assert minimize(formula, signals, NAMES, labels, max_conjuncts=5).over_budget == ()
    with pytest.raises(SchemaError, match="max_conjuncts must be an integer ≥ 1, got 0"):
        minimize(formula, signals, NAMES, labels, max_conjuncts=0)


@pytest.mark.parametrize(
    ("labels", "tolerance", "message"),
    [
        (np.ones(200, dtype=int), 0.0, "both classes"),
        (np.ones(3, dtype=int), 0.0, "shape"),
        (np.full(200, 2), 0.0, "labels must be 1"),
        (None, float("nan"), "tolerance"),
    ],
)
def test_bad_input_is_refused(rng, labels, tolerance, message) -> None:
    signals, good = _data(rng)
    with pytest.raises(SchemaError, match=message):
        minimize(parse("G (x < 1)"), signals, NAMES, good if labels is None else labels, tolerance=tolerance)


def test_tightened_bounds_stay_short_decimals(rng) -> None:
    signals, labels = _data(rng)
    # the highest positive x sits just under the bound: a 3-digit bound cannot move towards it
    signals[np.flatnonzero(labels == 1)[0], 4, 0] = 1.39991
    result = minimize(parse("G (x < 1.4) & F (y > 2)"), signals, NAMES, labels)
    assert str(result.formula.operands[0]) == "G (x < 1.4)"
    (_, f) = result.formula.operands
    assert len(repr(f.child.bound).rstrip("0").split(".")[1]) <= 3  # e.g. 2.48, not 2.4812345
    assert satisfied(result.formula, signals, NAMES)[labels == 1].all()
