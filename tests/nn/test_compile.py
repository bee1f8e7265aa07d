"""The formula compiler: exact mode equals the exact monitor, errors, frozen module, gradients."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings

from stlgan.errors import EvaluationError, SchemaError, SignalError
from stlgan.formula.ast import (
    FALSE,
    NODE_TYPES,
    TRUE,
    Always,
    And,
    Eventually,
    Implies,
    Interval,
    Not,
    Or,
    Predicate,
    Until,
)
from stlgan.formula.semantics import robustness
from stlgan.nn.compile import CompiledFormula, compile_formula
from stlgan.nn.smooth import sparse_bound
from tests.strategies import SIGNALS, formulas, traces

NAMES = ("x", "y")


def gt(name: str, bound: float) -> Predicate:
    return Predicate(((1.0, name),), ">", bound)


def lt(name: str, bound: float) -> Predicate:
    return Predicate(((1.0, name),), "<", bound)


def signal(*columns: list[float]) -> torch.Tensor:
    """One trace ``[1, T+1, D]`` from per-feature value lists."""
    return torch.tensor(np.stack(columns, axis=-1)[None], dtype=torch.float64)


# --- exact mode ------------------------------------------------------------------------------


@settings(max_examples=150, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
@given(formulas(), traces(batch=3))
def test_hard_mode_equals_the_exact_monitor(formula, x):
    try:
        expected = robustness(formula, x, SIGNALS, trace=True)
    except EvaluationError:
        with pytest.raises(EvaluationError):
            compile_formula(formula, SIGNALS)(torch.tensor(x), hard=True)
        return
    compiled = compile_formula(formula, SIGNALS)
    got = compiled(torch.tensor(x), hard=True, trace=True).numpy()
    assert np.array_equal(np.isnan(got), np.isnan(expected))
    finite = np.isfinite(expected)
    assert np.array_equal(got[~finite & ~np.isnan(expected)], expected[~finite & ~np.isnan(expected)])
    np.testing.assert_allclose(got[finite], expected[finite], rtol=0, atol=1e-9)
    at_zero = compiled(torch.tensor(x), hard=True).numpy()
    np.testing.assert_allclose(at_zero, robustness(formula, x, SIGNALS), rtol=0, atol=1e-9)


def test_hand_computed_values():
    x = signal([1.0, -2.0, 3.0, 0.5], [0.0, 0.0, 0.0, 0.0])
    cases = {
        Always(gt("x", 0.0), Interval(0, 2)): -2.0,
        Eventually(gt("x", 0.0), Interval(1, 3)): 3.0,
        Always(gt("x", 0.0)): -2.0,  # unbounded: to the end
        Eventually(gt("x", 0.0), Interval(3, 10)): 0.5,  # cut at the end
        Until(gt("x", 0.0), gt("x", 2.0), Interval(0, 3)): -1.0,  # x > 2 first at t'=2, but x(1) < 0
        Until(gt("x", -5.0), gt("x", 2.0), Interval(0, 3)): 1.0,
        Implies(gt("x", 0.0), lt("y", 1.0)): 1.0,
        Not(Eventually(gt("x", 0.0), Interval(0, 3))): -3.0,
    }
    for formula, expected in cases.items():
        compiled = compile_formula(formula, NAMES)
        assert compiled(x, hard=True).item() == pytest.approx(expected), formula
        assert robustness(formula, x.numpy(), NAMES)[0] == pytest.approx(expected), formula


def test_every_node_type_compiles():
    formula = And(
        (
            Always(Or((gt("x", 0.0), Not(lt("y", 1.0)))), Interval(0, 2)),
            Implies(Eventually(gt("y", 0.5)), Until(gt("x", -1.0), lt("y", 0.0), Interval(1, 2))),
            TRUE,
        )
    )
    seen = {type(node) for node in formula.walk()}
    assert seen == set(NODE_TYPES)
    x = torch.tensor(np.random.default_rng(0).normal(size=(5, 6, 2)))
    np.testing.assert_allclose(
        compile_formula(formula, NAMES)(x, hard=True).numpy(),
        robustness(formula, x.numpy(), NAMES),
        atol=1e-12,
    )


# --- constants -------------------------------------------------------------------------------


def test_constant_formulas_are_infinite_and_constants_are_absorbed(rng):
    x = torch.tensor(rng.normal(size=(4, 5, 2)), requires_grad=True)
    for formula, value in [(TRUE, math.inf), (FALSE, -math.inf), (Always(TRUE, Interval(0, 2)), math.inf)]:
        for hard in (False, True):
            out = compile_formula(formula, NAMES)(x, hard=hard)
            assert torch.all(out == value)
    out = compile_formula(Or((FALSE, Eventually(FALSE))), NAMES)(x)
    out.sum().backward()  # still attached to the signals, with zero gradient
    assert torch.all(out == -math.inf) and torch.equal(x.grad, torch.zeros_like(x))
    plain = compile_formula(Eventually(gt("x", 0.0), Interval(0, 3)), NAMES)(x)
    for folded in [
        And((Eventually(gt("x", 0.0), Interval(0, 3)), TRUE)),
        Until(TRUE, gt("x", 0.0), Interval(0, 3)),
        Or((Eventually(gt("x", 0.0), Interval(0, 3)), FALSE, Not(TRUE))),
    ]:
        torch.testing.assert_close(compile_formula(folded, NAMES)(x), plain)
    # φ U[2,3] true = G[0,1] φ; false U[0,3] ψ = ψ.
    torch.testing.assert_close(
        compile_formula(Until(gt("y", 0.0), TRUE, Interval(2, 3)), NAMES)(x),
        compile_formula(Always(gt("y", 0.0), Interval(0, 1)), NAMES)(x),
    )
    torch.testing.assert_close(
        compile_formula(Until(FALSE, gt("y", 0.0), Interval(0, 3)), NAMES)(x), x[:, 0, 1].detach()
    )


def test_negation_compiles_like_its_normal_form(rng):
    # SSmin(x) = −SSM(−x) exactly, so ¬ over G/&/predicates equals its negation normal form.
    x = torch.tensor(rng.normal(size=(6, 8, 2)))
    pairs = [
        (
            Not(Always(Predicate(((1.0, "x"),), "<=", 1.0), Interval(0, 3))),
            Eventually(gt("x", 1.0), Interval(0, 3)),
        ),
        (Not(And((gt("x", 0.0), Eventually(lt("y", 0.5))))), Or((lt("x", 0.0), Always(gt("y", 0.5))))),
        (Implies(gt("x", 0.0), gt("y", 0.0)), Or((lt("x", 0.0), gt("y", 0.0)))),
    ]
    for negated, normal in pairs:
        torch.testing.assert_close(
            compile_formula(negated, NAMES)(x), compile_formula(normal, NAMES)(x), rtol=1e-13, atol=1e-13
        )


# --- errors ----------------------------------------------------------------------------------


def test_unknown_signal_lists_the_known_ones():
    with pytest.raises(SignalError, match=r"unknown signal speed; the signals are: x, y"):
        compile_formula(Always(gt("speed", 1.0)), NAMES)


def test_bad_signals_are_refused():
    compiled = compile_formula(gt("x", 0.0), NAMES)
    for bad in (torch.zeros(3, 4), torch.zeros(2, 4, 3), torch.zeros(2, 0, 2), np.array([[["a", "b"]]])):
        with pytest.raises(SchemaError, match="signals"):
            compiled(bad)
    nan = torch.zeros(2, 4, 2, dtype=torch.float64)
    nan[1, 2, 1] = float("nan")
    with pytest.raises(SchemaError, match="signal 'y' is nan in trace 1 at step 2"):
        compiled(nan)
    with pytest.raises(SchemaError, match="duplicate"):
        compile_formula(gt("x", 0.0), ("x", "x"))


def test_window_past_the_end_is_an_error_and_nan_in_a_trace():
    formula = Eventually(gt("x", 0.0), Interval(3, 4))
    compiled = compile_formula(formula, NAMES)
    with pytest.raises(EvaluationError, match="past the end"):
        compiled(torch.zeros(1, 3, 2, dtype=torch.float64))
    x = signal([0.0, 1.0, 2.0, 3.0, -4.0], [0.0] * 5)
    for hard in (False, True):
        out = compiled(x, trace=True, hard=hard)
        assert torch.isnan(out[0, 2:]).all() and not torch.isnan(out[0, :2]).any()
    assert compiled.minimum_length() == 4


# --- module properties -----------------------------------------------------------------------


def test_module_is_frozen_but_differentiable_in_the_signals():
    formula = And(
        (Always(Eventually(gt("x", 0.2), Interval(0, 2)), Interval(0, 2)), Until(lt("y", 1.0), gt("x", 0.5)))
    )
    compiled = compile_formula(formula, NAMES)
    assert isinstance(compiled, CompiledFormula)
    assert list(compiled.parameters()) == []
    assert all(not b.requires_grad for b in compiled.buffers())
    gen = torch.Generator().manual_seed(3)
    x = torch.randn(2, 6, 2, dtype=torch.float64, generator=gen, requires_grad=True)
    assert torch.autograd.gradcheck(lambda s: compiled(s), (x,))
    compiled(x).sum().backward()
    assert x.grad.abs().sum() > 0


def test_attributes_and_dtypes():
    formula = Always(Eventually(gt("x", 0.0), Interval(0, 10)), Interval(5, 40))
    compiled = compile_formula(formula, NAMES)
    assert compiled.formula is formula and compiled.feature_names == NAMES
    assert compiled.horizon_needed == 50 and not compiled.unbounded
    assert compile_formula(Until(gt("x", 0.0), gt("y", 0.0)), NAMES).unbounded
    x32 = torch.zeros(2, 51, 2)
    assert compiled(x32).dtype == torch.float64
    single = compile_formula(formula, NAMES, dtype=torch.float32)
    assert single(x32).dtype == torch.float32 and single.coefficients.dtype == torch.float32
    with pytest.raises(ValueError):
        compile_formula(formula, NAMES, beta=0.0)


def test_linear_predicates_bind_columns_by_name(rng):
    formula = Predicate(((2.0, "y"), (-0.5, "x")), "<=", 1.0)
    x = rng.normal(size=(5, 3, 2))
    got = compile_formula(formula, NAMES)(torch.tensor(x)).numpy()
    np.testing.assert_allclose(got, 1.0 - (2.0 * x[:, 0, 1] - 0.5 * x[:, 0, 0]), atol=1e-12)
    # Reordered columns: the same formula on the same data gives the same values.
    swapped = compile_formula(formula, ("y", "x"))(torch.tensor(x[..., ::-1].copy())).numpy()
    np.testing.assert_allclose(swapped, got, atol=1e-12)


def test_long_windows_get_a_sound_temperature():
    # 200 in-window steps exceed β = 2.5's bound (83): the worst input must keep its sign anyway.
    n = 200
    assert n > sparse_bound(2.5)
    worst = [1.0] + [-1.0 / 2.5] * (n - 1)
    x = signal(worst, [0.0] * n)
    for beta in (None, 2.5, 0.1):
        compiled = compile_formula(Eventually(gt("x", 0.0)), NAMES, beta=beta)
        assert compiled(x).item() > 0
        compiled_bounded = compile_formula(Always(lt("x", 0.0), Interval(0, n - 1)), NAMES, beta=beta)
        assert compiled_bounded(x).item() < 0


def test_example_driving_formula_compiles(rng):
    from pathlib import Path

    from stlgan.formula.parser import parse_file

    path = Path(__file__).parents[2] / "examples" / "formulas" / "driving.stl"
    formula = parse_file(path)
    names = ("v_eg", "v_ot", "d_x", "d_y")
    x = rng.normal(2.0, 2.0, size=(8, 58, 4))
    compiled = compile_formula(formula, names)
    exact = robustness(formula, x, names)
    np.testing.assert_allclose(compiled(torch.tensor(x), hard=True).numpy(), exact, atol=1e-12)
    assert np.array_equal(np.sign(compiled(torch.tensor(x)).numpy()), np.sign(exact))


def test_windows_longer_than_the_trace_are_clipped_before_allocating(rng):
    # G[0,10^18] on 6 samples must cost what G[0,5] costs (it used to size tensors by the window).
    x = torch.as_tensor(rng.normal(size=(3, 6, len(SIGNALS))))
    cases = [
        (Always(gt("x", -100.0), Interval(0, 10**18)), Always(gt("x", -100.0), Interval(0, 5))),
        (
            Eventually(Always(gt("x", 0.0), Interval(0, 1_000_000)), Interval(0, 2)),
            Eventually(Always(gt("x", 0.0)), Interval(0, 2)),
        ),
        (
            Until(gt("x", 0.0), lt("y", 0.5), Interval(1, 10**18)),
            Until(gt("x", 0.0), lt("y", 0.5), Interval(1, 5)),
        ),
    ]
    for huge, clipped in cases:
        a, b = compile_formula(huge, SIGNALS), compile_formula(clipped, SIGNALS)
        for hard in (True, False):
            torch.testing.assert_close(a(x, hard=hard), b(x, hard=hard), rtol=0, atol=0)
            torch.testing.assert_close(
                a(x, hard=hard, trace=True), b(x, hard=hard, trace=True), rtol=0, atol=0, equal_nan=True
            )
        assert a.minimum_length() == 1 if huge.interval.start == 0 else a.minimum_length() == 2


def test_minimum_length_of_a_far_window_is_found_without_building_signals():
    far = compile_formula(Eventually(gt("x", 0.0), Interval(10**12, 10**12 + 5)), SIGNALS)
    assert far.minimum_length() == 10**12 + 1
    nested = compile_formula(Always(Eventually(gt("x", 0.0), Interval(3, 3)), Interval(0, 5)), SIGNALS)
    assert nested.minimum_length() == 9  # G needs F up to step 5, F reads step 5 + 3 = 8
    for length in range(1, 9):
        with pytest.raises(EvaluationError):
            nested(torch.zeros(1, length, len(SIGNALS)))
    nested(torch.zeros(1, 9, len(SIGNALS)))
