"""The exact monitor's machinery: chunks replayed from a recording, linear forms computed once per
chunk, G/F chains windowed on a form, the cheap NaN/inf check and its exact fallback."""

from __future__ import annotations

import importlib
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlgan.errors import EvaluationError, SchemaError
from stlgan.formula.ast import Always, Eventually, Formula, Interval, Or, Predicate, Until
from stlgan.formula.parser import parse
from stlgan.formula.semantics import robustness, satisfied
from tests.formula.test_robustness import reference
from tests.strategies import SIGNALS, formulas

NAMES = ("x", "y")


@settings(max_examples=150, derandomize=True, deadline=None)
@given(
    formula=formulas(max_depth=3, max_horizon=8),
    length=st.integers(1, 14),
    batch=st.integers(1, 11),
    seed=st.integers(0, 2**32 - 1),
)
def test_replayed_chunks_match_one_trace_at_a_time(
    formula: Formula, length: int, batch: int, seed: int
) -> None:
    # Chunks of 3 traces: the first chunk records its numpy calls, the later full ones replay
    # them on their own values, a shorter last one records again. Every trace must come out as
    # if it had been evaluated alone (its own call: one chunk, nothing replayed).
    rng = np.random.default_rng(seed)
    signals = np.round(rng.normal(0.0, 2.0, size=(batch, length, len(SIGNALS))) * 2) / 2
    try:
        alone = [robustness(formula, signals[i : i + 1], SIGNALS, trace=True)[0] for i in range(batch)]
    except EvaluationError:
        return  # undefined at t = 0: refused whatever the batch (tested elsewhere)
    module = importlib.import_module("stlgan.formula.semantics")
    original, module.CHUNK = module.CHUNK, 3
    try:
        np.testing.assert_array_equal(robustness(formula, signals, SIGNALS, trace=True), alone)
        np.testing.assert_array_equal(robustness(formula, signals, SIGNALS), [row[0] for row in alone])
        verdicts = satisfied(formula, signals, SIGNALS).tolist()
    finally:
        module.CHUNK = original
    assert verdicts == [satisfied(formula, signals[i : i + 1], SIGNALS)[0] for i in range(batch)]


def form(*terms: tuple[float, str], op: str = ">", bound: float = 0.0) -> Predicate:
    return Predicate(tuple(terms), op, bound)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "formula",
    [
        # G/F chains over forms are windowed on aᵀy and mapped once: increasing and decreasing maps
        Always(Eventually(form((1.0, "x"), (-1.0, "y"), op=">", bound=1.0), Interval(0, 1)), Interval(0, 2)),
        Eventually(Always(form((2.0, "x"), (-0.5, "y"), op="<=", bound=3.0), Interval(1, 2)), Interval(0, 2)),
        # one form on different steps, beside the same product (0.5·y) alone and the raw signals
        Or(
            (
                Always(form((1.0, "x"), (0.5, "y"), op=">=", bound=2.0), Interval(0, 3)),
                Eventually(form((1.0, "x"), (0.5, "y"), op="<", bound=4.0), Interval(2, 4)),
                Until(
                    form(
                        (0.5, "y"),
                    ),
                    form((-1.0, "x"), (0.5, "y"), op=">", bound=-3.0),
                    Interval(1, 3),
                ),
                Eventually(
                    form(
                        (1.0, "y"),
                    ),
                    Interval(1, 2),
                ),
            )
        ),
    ],
)
def test_linear_forms_match_the_reference_exactly_with_ties(formula: Formula) -> None:
    # Values on a grid of halves hit the bounds exactly: robustness, every step and verdicts must
    # equal the definition summed term by term (no tolerance).
    signals = np.array(
        [
            [[2.0, 1.0], [3.0, 2.0], [2.0, 0.0], [1.0, 2.0], [2.0, 4.0]],
            [[4.0, -2.0], [2.0, 2.0], [2.5, 1.0], [3.0, 0.0], [1.5, 1.0]],
        ]
    )
    for trace in signals:
        want = [reference(formula, trace, t, NAMES) for t in range(5)]
        got = robustness(formula, trace[None], NAMES, trace=True)[0]
        np.testing.assert_array_equal(got, [math.nan if v is None else v for v in want])
        assert robustness(formula, trace[None], NAMES)[0] == want[0]
        assert satisfied(formula, trace[None], NAMES)[0] == reference(formula, trace, 0, NAMES, boolean=True)


@pytest.mark.filterwarnings("ignore:overflow encountered")  # x - y overflows, as written
def test_huge_finite_values_are_not_taken_for_non_finite() -> None:
    # The cheap check sums what was gathered: 1e308 + 1e308 overflows to inf (and so does the
    # form x - y at step 1); the exact check then finds every input finite, so the call goes on
    # and gives the robustness of the definition.
    trace = np.array([[[1e308, 1e308], [1e308, -1e308], [1e308, 1e308]]])
    formula = parse("G (x > 0) & F[0,2] (x - y > 0)")
    assert robustness(formula, trace, NAMES)[0] == reference(formula, trace[0], 0, NAMES) == 1e308
    assert satisfied(formula, trace, NAMES)[0]


def test_a_nan_in_a_signal_read_only_through_a_form_is_reported() -> None:
    signals = np.zeros((4, 6, 2))
    signals[2, 4, 1] = np.nan
    with pytest.raises(SchemaError, match=r"signal 'y' is nan in trace 2 at step 4"):
        robustness(parse("F[2,5] (x - 2*y > 0)"), signals, NAMES)
    # outside the steps the form is read on: not read, not refused
    assert robustness(parse("F[0,3] (x - 2*y > 0)"), signals, NAMES).tolist() == [0.0] * 4
