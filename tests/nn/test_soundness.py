"""Soundness of the compiled smooth robustness: its sign is the exact robustness's sign, always.

The property test draws formulas of every operator (nested temporal operators, until, unbounded
operators, constants, multi-term predicates) with 8 traces each: 300 formulas × 8 traces = 2400
(formula, trace) pairs per run, pairs with |exact robustness| ≤ 1e-6 excluded.
"""

from __future__ import annotations

import numpy as np
import torch
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from stlgan.errors import EvaluationError
from stlgan.formula.ast import Always, And, Eventually, Implies, Interval, Not, Or, Predicate, Until
from stlgan.formula.semantics import robustness
from stlgan.nn.compile import compile_formula
from tests.strategies import SIGNALS, formulas, traces

TRACES_PER_FORMULA = 8


@settings(max_examples=300, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
@given(
    formulas(max_depth=4, max_horizon=12), traces(batch=TRACES_PER_FORMULA), st.sampled_from([1.0, 1e-3, 1e3])
)
def test_smooth_sign_equals_exact_sign(formula, x, scale):
    x = x * scale  # the sparse softmax is scale-free: tiny and huge signals behave the same
    try:
        exact = robustness(formula, x, SIGNALS)
    except EvaluationError:
        assume(False)
    decided = np.abs(exact) > 1e-6 * scale
    assume(decided.any())
    compiled = compile_formula(formula, SIGNALS)
    smooth = compiled(torch.tensor(x)).numpy()
    assert np.array_equal(np.sign(smooth[decided]), np.sign(exact[decided])), (str(formula), exact, smooth)
    # Every step of the trace, not only t = 0 (undefined steps are NaN in both).
    exact_trace = robustness(formula, x, SIGNALS, trace=True)
    smooth_trace = compiled(torch.tensor(x), trace=True).numpy()
    assert np.array_equal(np.isnan(smooth_trace), np.isnan(exact_trace))
    decided_steps = np.abs(np.nan_to_num(exact_trace)) > 1e-6 * scale
    assert np.array_equal(np.sign(smooth_trace[decided_steps]), np.sign(exact_trace[decided_steps]))


@settings(max_examples=60, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
@given(formulas(max_depth=3, max_horizon=40, constants=False), traces(batch=4, length=41))
def test_smooth_sign_on_long_windows(formula, x):
    # Windows of up to 41 steps, unbounded operators on 41 samples.
    try:
        exact = robustness(formula, x, SIGNALS)
    except EvaluationError:
        assume(False)
    decided = np.abs(exact) > 1e-6
    assume(decided.any())
    smooth = compile_formula(formula, SIGNALS)(torch.tensor(x)).numpy()
    assert np.array_equal(np.sign(smooth[decided]), np.sign(exact[decided])), str(formula)


def test_smooth_tends_to_exact_as_the_temperature_grows():
    def p(name: str, op: str, bound: float) -> Predicate:
        return Predicate(((1.0, name),), op, bound)

    cases = [
        Always(Eventually(p("x", ">", 0.0), Interval(0, 3)), Interval(0, 6)),
        And(
            (Eventually(p("y", "<", 1.0)), Always(Or((p("x", ">", -1.0), p("z", "<=", 0.5))), Interval(2, 8)))
        ),
        Until(p("x", ">", -2.0), p("y", ">", 1.5), Interval(1, 9)),
        Not(Until(p("z", "<", 1.0), p("x", ">=", 0.5))),
        Implies(Eventually(p("x", ">", 2.0), Interval(0, 4)), Always(p("y", "<", 3.0), Interval(0, 10))),
        Or(
            (
                Always(Predicate(((1.0, "x"), (-0.5, "y")), "<", 1.0)),
                Eventually(p("z", ">", 1.0), Interval(5, 10)),
            )
        ),
    ]
    rng = np.random.default_rng(7)
    signals = torch.tensor(rng.normal(0, 2, size=(32, 11, 3)))
    errors = []
    for temperature in (1.0, 4.0, 16.0, 64.0, 256.0):
        worst = 0.0
        for formula in cases:
            compiled = compile_formula(formula, SIGNALS)
            compiled.temperature = temperature
            exact = compiled(signals, hard=True)
            worst = max(worst, (compiled(signals) - exact).abs().max().item())
        errors.append(worst)
    assert errors == sorted(errors, reverse=True), errors
    assert errors[0] > 1e-2 and errors[-1] < errors[0] / 20, errors
