"""Exact robustness and Boolean semantics: hand-computed cases, a plain reference, errors."""

from __future__ import annotations

import importlib
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlgan.errors import EvaluationError, SchemaError, SignalError
from stlgan.formula.ast import (
    FALSE,
    NODE_TYPES,
    TRUE,
    Always,
    And,
    Const,
    Eventually,
    Formula,
    Implies,
    Interval,
    Not,
    Or,
    Predicate,
    Until,
)
from stlgan.formula.semantics import robustness, satisfied
from tests.strategies import SIGNALS, formulas

NAMES = ("x", "y")


def pred(name: str, op: str, bound: float, coef: float = 1.0) -> Predicate:
    return Predicate(((coef, name),), op, bound)  # type: ignore[arg-type]


def signal(x: list[float], y: list[float] | None = None) -> np.ndarray:
    """One trace ``[1, T+1, 2]`` with columns x, y."""
    y = [0.0] * len(x) if y is None else y
    return np.array([list(zip(x, y, strict=True))], dtype=float)


# --------------------------------------------------------------------------------------------
# A plain reference: the definitions written out step by step (None = undefined).


def reference(node: Formula, trace: np.ndarray, t: int, names=SIGNALS, boolean: bool = False):
    """Robustness (or Boolean value) of ``node`` at step ``t`` on one trace ``[T+1, D]``."""
    last = trace.shape[0] - 1

    def at(child: Formula, step: int):
        return reference(child, trace, step, names, boolean)

    def window(interval: Interval | None) -> tuple[int, int]:
        return (0, last - t) if interval is None else (interval.start, interval.end)

    match node:
        case Const(value=value):
            return value if boolean else (math.inf if value else -math.inf)
        case Predicate(terms=terms, op=op, bound=bound):
            total = sum(coef * trace[t, names.index(name)] for coef, name in terms)
            if boolean:
                holds = {"<": total < bound, "<=": total <= bound, ">": total > bound, ">=": total >= bound}
                return holds[op]
            return total - bound if op in (">", ">=") else bound - total
        case Not(child=child):
            value = at(child, t)
            return None if value is None else (not value if boolean else -value)
        case And() | Or() | Implies() as combo:
            parts = [at(child, t) for child in combo.children()]
            if any(value is None for value in parts):
                return None
            if isinstance(combo, Implies):
                parts[0] = (not parts[0]) if boolean else -parts[0]
            return min(parts) if isinstance(combo, And) else max(parts)
        case Always(child=child, interval=interval) | Eventually(child=child, interval=interval):
            a, b = window(interval)
            if t + a > last:
                return None
            parts = [at(child, step) for step in range(t + a, min(t + b, last) + 1)]
            if any(value is None for value in parts):
                return None
            return min(parts) if isinstance(node, Always) else max(parts)
        case Until(left=left, right=right, interval=interval):
            a, b = window(interval)
            if t + a > last:
                return None
            best = False if boolean else -math.inf
            lefts = [at(left, step) for step in range(t, min(t + b, last))]
            rights = [at(right, step) for step in range(t + a, min(t + b, last) + 1)]
            if any(value is None for value in lefts + rights):
                return None
            for offset, right_value in enumerate(rights):
                witness = t + a + offset
                hold = min([True if boolean else math.inf] + lefts[: witness - t])
                best = max(best, min(right_value, hold))
            return best
    raise TypeError(type(node).__name__)


# --------------------------------------------------------------------------------------------
# Hand-computed cases


def test_every_node_type_is_handled() -> None:
    p = pred("x", ">", 0.0)
    instances = {
        Const: TRUE,
        Predicate: p,
        Not: Not(p),
        And: And((p, TRUE)),
        Or: Or((p, FALSE)),
        Implies: Implies(p, p),
        Always: Always(p, Interval(0, 1)),
        Eventually: Eventually(p),
        Until: Until(p, p, Interval(0, 1)),
    }
    assert set(instances) == set(NODE_TYPES)
    trace = signal([1.0, -2.0, 3.0])
    for node_type, node in instances.items():
        value = robustness(node, trace, NAMES)
        assert value.shape == (1,), node_type
        assert value[0] == reference(node, trace[0], 0, NAMES)
        assert satisfied(node, trace, NAMES)[0] == reference(node, trace[0], 0, NAMES, boolean=True)


def test_unknown_node_class_is_refused() -> None:
    class Strange(Formula):
        pass

    with pytest.raises(TypeError, match="Strange"):
        robustness(Strange(), signal([1.0]), NAMES)


def test_predicates_are_linear_with_the_documented_sign() -> None:
    trace = signal([1.0, 2.0], [3.0, -1.0])
    combo = Predicate(((2.0, "x"), (-0.5, "y")), ">=", 1.0)  # 2x - 0.5y - 1 at t=0: 2 - 1.5 - 1
    assert robustness(combo, trace, NAMES)[0] == pytest.approx(-0.5)
    assert robustness(pred("x", "<", 4.0), trace, NAMES)[0] == 3.0  # 4 - x
    assert robustness(pred("x", "<=", 4.0), trace, NAMES)[0] == 3.0
    assert robustness(pred("x", ">", 4.0), trace, NAMES)[0] == -3.0  # x - 4
    assert np.array_equal(robustness(pred("y", ">", 0.0), trace, NAMES, trace=True), [[3.0, -1.0]])


def test_constants_and_boolean_connectives() -> None:
    trace = signal([1.0])
    assert robustness(TRUE, trace, NAMES)[0] == math.inf
    assert robustness(FALSE, trace, NAMES)[0] == -math.inf
    x_pos, x_big = pred("x", ">", 0.0), pred("x", ">", 5.0)  # robustness 1 and -4
    assert robustness(And((x_pos, x_big)), trace, NAMES)[0] == -4.0
    assert robustness(Or((x_pos, x_big)), trace, NAMES)[0] == 1.0
    assert robustness(Not(x_big), trace, NAMES)[0] == 4.0
    assert robustness(Implies(x_pos, x_big), trace, NAMES)[0] == -1.0  # max(-1, -4)
    assert robustness(And((x_pos, TRUE)), trace, NAMES)[0] == 1.0


def test_windows_are_cut_at_the_end_of_the_signal() -> None:
    trace = signal([5.0, 4.0, 3.0, 2.0, 1.0])  # T = 4
    x = pred("x", ">", 0.0)
    assert robustness(Always(x, Interval(1, 3)), trace, NAMES)[0] == 2.0
    assert robustness(Always(x, Interval(2, 9)), trace, NAMES)[0] == 1.0  # cut to steps 2..4
    assert robustness(Eventually(x, Interval(2, 9)), trace, NAMES)[0] == 3.0
    assert robustness(Always(x), trace, NAMES)[0] == 1.0  # unbounded: to the end
    got = robustness(Always(x, Interval(1, 2)), trace, NAMES, trace=True)[0]
    # steps 0..3 have windows with samples; step 4's window [5, 6] starts past the end: undefined
    np.testing.assert_array_equal(got, [3.0, 2.0, 1.0, 1.0, np.nan])
    np.testing.assert_array_equal(robustness(Eventually(x), trace, NAMES, trace=True)[0], [5, 4, 3, 2, 1])


def test_until_requires_the_left_operand_from_t_up_to_the_witness() -> None:
    # x > 0 holds on steps 0..2; y > 0 first holds at step 3.
    trace = signal([1.0, 2.0, 3.0, -1.0, -1.0], [-2.0, -2.0, -1.0, 4.0, 1.0])
    left, right = pred("x", ">", 0.0), pred("y", ">", 0.0)
    # witness 3: min(y(3)=4, min x on 0..2 = 1) = 1; witness 4: min(1, min x on 0..3 = -1) = -1
    assert robustness(Until(left, right, Interval(2, 4)), trace, NAMES)[0] == 1.0
    assert robustness(Until(left, right), trace, NAMES)[0] == 1.0
    # a window [0, 2] has no witness with y > 0: max(y(0), min(x(0), y(1)), min(x(0..1), y(2))) = -1
    assert robustness(Until(left, right, Interval(0, 2)), trace, NAMES)[0] == -1.0
    # with a > 0 the left operand is still required from t itself: x(0) = -5 spoils every witness
    spoiled = signal([-5.0, 2.0, 3.0, -1.0, -1.0], [-2.0, -2.0, -1.0, 4.0, 1.0])
    assert robustness(Until(left, right, Interval(3, 3)), spoiled, NAMES)[0] == -5.0


def test_shared_subformulas_are_evaluated_consistently() -> None:
    rule = Always(pred("x", "<", 3.0), Interval(1, 2))
    formula = Or((And((rule, pred("y", ">", 0.0))), And((rule, Not(rule)))))
    trace = signal([0.0, 1.0, 2.0, 5.0], [1.0, 0.0, 0.0, 0.0])
    assert robustness(formula, trace, NAMES)[0] == reference(formula, trace[0], 0, NAMES)


def test_the_t0_result_reads_only_the_steps_it_needs() -> None:
    # Demand-driven: G[2,3] reads steps 2..3 only, so a NaN elsewhere is never touched.
    trace = signal([math.nan, math.nan, 1.0, 2.0, math.nan])
    assert robustness(Always(pred("x", ">", 0.0), Interval(2, 3)), trace, NAMES)[0] == 1.0


def test_batches_larger_than_a_chunk_match_trace_by_trace(monkeypatch, rng) -> None:
    monkeypatch.setattr(importlib.import_module("stlgan.formula.semantics"), "CHUNK", 7)
    signals = rng.normal(size=(30, 9, 2))
    formula = Or((Always(Eventually(pred("x", ">", 0.0), Interval(0, 2)), Interval(1, 4)), pred("y", "<", 0)))
    batched = robustness(formula, signals, NAMES)
    one_by_one = [robustness(formula, signals[i : i + 1], NAMES)[0] for i in range(30)]
    np.testing.assert_array_equal(batched, one_by_one)
    traces = robustness(formula, signals, NAMES, trace=True)
    assert traces.shape == (30, 9)
    np.testing.assert_array_equal(traces[:, 0], batched)
    assert satisfied(formula, signals, NAMES).tolist() == [value > 0 for value in one_by_one]


def test_empty_batch_and_integer_signals() -> None:
    assert robustness(pred("x", ">", 0.0), np.zeros((0, 3, 2)), NAMES).shape == (0,)
    assert robustness(pred("x", ">", 0.0), np.array([[[2, 0]]]), NAMES)[0] == 2.0


# --------------------------------------------------------------------------------------------
# Boolean semantics and ties at exactly 0


@pytest.mark.parametrize(
    ("op", "holds_at_zero"),
    [(">=", True), (">", False), ("<=", True), ("<", False)],
)
def test_strictness_decides_at_exactly_zero(op: str, holds_at_zero: bool) -> None:
    trace = signal([2.0, 2.0, 2.0])
    at_bound = pred("x", op, 2.0)
    assert robustness(at_bound, trace, NAMES)[0] == 0.0
    assert satisfied(at_bound, trace, NAMES)[0] == holds_at_zero
    assert satisfied(Not(at_bound), trace, NAMES)[0] == (not holds_at_zero)
    assert satisfied(Always(at_bound, Interval(0, 2)), trace, NAMES)[0] == holds_at_zero
    assert satisfied(Eventually(at_bound), trace, NAMES)[0] == holds_at_zero


def test_tie_resolution_through_connectives() -> None:
    trace = signal([0.0, 1.0], [0.0, -1.0])
    strict, loose = pred("x", ">", 0.0), pred("y", ">=", 0.0)  # both robustness 0 at t = 0
    assert satisfied(Or((strict, loose)), trace, NAMES)[0]
    assert not satisfied(And((strict, loose)), trace, NAMES)[0]
    assert satisfied(Implies(strict, pred("x", "<", -1.0)), trace, NAMES)[0]  # false antecedent
    assert satisfied(Until(loose, strict, Interval(0, 1)), trace, NAMES)[0]  # witness at step 1


@settings(max_examples=300, derandomize=True, deadline=None)
@given(
    formula=formulas(max_depth=3, max_horizon=8),
    length=st.integers(1, 12),
    seed=st.integers(0, 2**32 - 1),
)
def test_matches_the_plain_reference(formula: Formula, length: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    signals = np.round(rng.normal(0.0, 2.0, size=(3, length, len(SIGNALS))) * 2) / 2  # many ties
    expected = [[reference(formula, trace, t) for t in range(length)] for trace in signals]
    if expected[0][0] is None:  # undefined at t = 0 (for every trace alike)
        with pytest.raises(EvaluationError):
            robustness(formula, signals, SIGNALS)
        with pytest.raises(EvaluationError):
            satisfied(formula, signals, SIGNALS)
        return
    got = robustness(formula, signals, SIGNALS, trace=True)
    want = np.array([[math.nan if v is None else v for v in row] for row in expected])
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(robustness(formula, signals, SIGNALS), got[:, 0])
    verdicts = [reference(formula, trace, 0, boolean=True) for trace in signals]
    assert satisfied(formula, signals, SIGNALS).tolist() == verdicts
    # Soundness of the sign: positive robustness means satisfied, negative means violated.
    for value, verdict in zip(got[:, 0], verdicts, strict=True):
        assert not (value > 0 and not verdict) and not (value < 0 and verdict)


# --------------------------------------------------------------------------------------------
# Errors


def test_window_starting_past_the_end_is_an_error_naming_the_operator() -> None:
    trace = signal([1.0, 2.0, 3.0])  # 3 samples
    with pytest.raises(EvaluationError) as info:
        robustness(Always(pred("x", ">", 0.0), Interval(3, 5)), trace, NAMES)
    message = str(info.value)
    assert message.startswith("G[3,5] (x > 0): at step 0 its window starts at step 3, past the end")
    assert "(3 samples, steps 0..2)" in message
    nested = Eventually(Always(pred("x", ">", 0.0), Interval(2, 2)), Interval(0, 1))  # G needed at step 1
    with pytest.raises(
        EvaluationError, match="needs its value up to step 1, where its window starts at step 3"
    ):
        satisfied(nested, trace, NAMES)
    with pytest.raises(EvaluationError):
        robustness(Until(TRUE, pred("x", ">", 0.0), Interval(4, 4)), trace, NAMES, trace=True)
    # ... but only where the t = 0 value needs it: later steps of a trace are NaN.
    partial = robustness(Always(pred("x", ">", 0.0), Interval(2, 2)), trace, NAMES, trace=True)
    np.testing.assert_array_equal(partial, [[3.0, np.nan, np.nan]])


def test_unknown_signal_lists_the_known_ones() -> None:
    with pytest.raises(SignalError, match=r"unknown signal v_eg; the signals are: x, y"):
        robustness(pred("v_eg", ">", 0.0), signal([1.0]), NAMES)


@pytest.mark.parametrize(
    ("signals", "names", "message"),
    [
        (np.zeros((3, 2)), NAMES, r"shape \[B, T\+1, D\] \(rank 3\), got shape \[3, 2\]"),
        (np.zeros((1, 3, 3)), NAMES, r"3 features .* but 2 names"),
        (np.zeros((1, 0, 2)), NAMES, "no time steps"),
        (np.array([[["a", "b"]]]), NAMES, "real-valued"),
        (np.zeros((1, 2, 2)), ("x", "x"), "duplicate feature names: x"),
        (np.zeros((1, 2, 1)), "x", "sequence of feature names"),
    ],
)
def test_malformed_signals_are_schema_errors(signals, names, message) -> None:
    with pytest.raises(SchemaError, match=message):
        robustness(pred("x", ">", 0.0), signals, names)


def test_non_finite_values_name_the_trace_step_and_signal() -> None:
    signals = np.zeros((4, 5, 2))
    signals[2, 3, 1] = np.inf
    with pytest.raises(SchemaError, match=r"signal 'y' is inf in trace 2 at step 3"):
        robustness(Eventually(pred("y", ">", 0.0), Interval(1, 4)), signals, NAMES)
    signals[1, 0, 0] = np.nan
    with pytest.raises(SchemaError, match=r"signal 'x' is nan in trace 1 at step 0"):
        satisfied(pred("x", ">", 0.0), signals, NAMES)


def test_package_re_export_is_the_function_in_any_import_order() -> None:
    import stlgan.formula
    import stlgan.formula.semantics

    trace = signal([1.0, 3.0])
    formula = Eventually(pred("x", ">", 0.0))
    # The module (semantics) is imported already: the package attribute is still the function.
    assert stlgan.formula.robustness is stlgan.formula.semantics.robustness
    assert stlgan.formula.robustness(formula, trace, NAMES)[0] == 3.0
    assert stlgan.formula.robustness(formula, trace, NAMES, trace=True).shape == (1, 2)
    assert stlgan.formula.satisfied(formula, trace, NAMES)[0]


@pytest.mark.parametrize(
    "formula",
    [
        Always(
            Eventually(Predicate(((-1.0, "x"),), ">", -2.0), Interval(0, 1)), Interval(0, 2)
        ),  # g decreasing
        Eventually(Always(pred("x", "<=", 2.0), Interval(1, 2)), Interval(0, 2)),
        Always(Always(pred("x", ">=", 2.0, coef=0.5), Interval(0, 1)), Interval(1, 1)),
        Eventually(Eventually(pred("x", "<", 2.0)), Interval(2, 3)),
    ],
)
def test_temporal_chains_over_one_signal_match_the_reference_with_ties(formula: Formula) -> None:
    # G/F chains over a one-signal predicate are windowed on the raw signal: check them on traces
    # that hit the bound exactly, for robustness, traces and Boolean verdicts.
    signals = np.array(
        [
            [[2.0, 0], [3.0, 0], [2.0, 0], [1.0, 0], [2.0, 0]],
            [[4.0, 0], [2.0, 0], [4.0, 0], [4.0, 0], [4.0, 0]],
        ]
    )
    for trace in signals:
        want = [reference(formula, trace, t, NAMES) for t in range(5)]
        got = robustness(formula, trace[None], NAMES, trace=True)[0]
        np.testing.assert_array_equal(got, [math.nan if v is None else v for v in want])
        assert satisfied(formula, trace[None], NAMES)[0] == reference(formula, trace, 0, NAMES, boolean=True)


# --------------------------------------------------------------------------------------------
# Long traces, chunks, windows longer than the trace, memory


@settings(max_examples=40, derandomize=True, deadline=None)
@given(
    formula=formulas(max_depth=2, max_horizon=30),
    length=st.integers(30, 70),
    seed=st.integers(0, 2**32 - 1),
)
def test_long_traces_in_small_chunks_match_the_plain_reference(
    formula: Formula, length: int, seed: int
) -> None:
    # Traces longer than any window (the until's block recurrence runs several blocks, windows
    # that reach the end and windows that do not both occur), and chunks of one trace.
    module = importlib.import_module("stlgan.formula.semantics")
    rng = np.random.default_rng(seed)
    signals = np.round(rng.normal(0.0, 2.0, size=(2, length, len(SIGNALS))) * 2) / 2
    expected = [[reference(formula, trace, t) for t in range(length)] for trace in signals]
    want = np.array([[math.nan if v is None else v for v in row] for row in expected])
    original = module.CHUNK_ELEMENTS
    module.CHUNK_ELEMENTS = 8  # one trace per chunk
    try:
        if expected[0][0] is None:  # undefined at t = 0: refused (tested against rtamt elsewhere)
            with pytest.raises(EvaluationError):
                robustness(formula, signals, SIGNALS, trace=True)
            return
        got = robustness(formula, signals, SIGNALS, trace=True)
    finally:
        module.CHUNK_ELEMENTS = original
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(
    ("interval", "gap"),
    [
        (None, 0),
        (Interval(0, 7), 0),
        (Interval(0, 7), 4),
        (Interval(3, 11), 4),
        (Interval(2, 150), 0),
        (Interval(2, 10**6), 0),  # every window reaches the end: the recurrence, after a = 2 steps
    ],
)
def test_until_on_long_traces_matches_the_recurrence(interval: Interval | None, gap: int, rng) -> None:
    # ρ(t) = max(ψ(t), min(φ(t), ρ(t+1))), ρ(T) = ψ(T), written out step by step, with the window
    # [a, b] applied by brute force. ψ = G[gap, 6] (y < 1): with gap > 0 it is undefined (NaN) at
    # the last steps, and so are the untils that need it there.
    length = 600
    signals = np.round(rng.normal(size=(3, length, 2)) * 2) / 2
    left, right = pred("x", ">", -1.0), Always(pred("y", "<", 1.0), Interval(gap, 6))
    got = robustness(Until(left, right, interval), signals, NAMES, trace=True)
    phi = 1.0 + signals[:, :, 0]
    psi = np.full((3, length), np.nan)
    for t in range(length - gap):
        psi[:, t] = np.min(1.0 - signals[:, t + gap : min(t + 6, length - 1) + 1, 1], axis=1)
    a, b = (0, length) if interval is None else (interval.start, interval.end)
    want = np.full((3, length), np.nan)
    for t in range(length - a):
        best = np.full(3, -np.inf)
        hold = np.min(phi[:, t : t + a], axis=1) if a else np.full(3, np.inf)
        for witness in range(t + a, min(t + b, length - 1) + 1):
            best = np.maximum(best, np.minimum(psi[:, witness], hold))
            hold = np.minimum(hold, phi[:, witness])
        want[:, t] = best
    np.testing.assert_array_equal(got, want)
    assert np.isnan(got[:, -1]).all() == (gap > 0 or a > 0)


def test_windows_longer_than_the_trace_are_clipped_before_allocating() -> None:
    import tracemalloc

    trace = signal([1.0, -2.0, 3.0, 0.5])
    x = pred("x", ">", -100.0)
    cases = [
        (Always(x, Interval(0, 10**18)), Always(x, Interval(0, 3))),
        (
            Eventually(Always(x, Interval(0, 1_000_000)), Interval(0, 2)),
            Eventually(Always(x), Interval(0, 2)),
        ),
        (Until(x, pred("y", ">", 0.0), Interval(1, 10**18)), Until(x, pred("y", ">", 0.0), Interval(1, 3))),
    ]
    for huge, clipped in cases:
        tracemalloc.start()
        try:
            values = robustness(huge, trace, NAMES, trace=True)
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        assert peak < 1 << 20, huge
        np.testing.assert_array_equal(values, robustness(clipped, trace, NAMES, trace=True))
        assert satisfied(huge, trace, NAMES)[0] == satisfied(clipped, trace, NAMES)[0]


@pytest.mark.parametrize(
    "text", ["(x > 0) U[0,900] (y > 1)", "(x > 0) U[10,4000] (y > 1)", "(x > 0) U (y > 1)"]
)
@pytest.mark.parametrize("trace", [False, True])
def test_memory_beside_the_input_is_bounded_by_the_chunk(text: str, trace: bool, monkeypatch) -> None:
    import tracemalloc

    from stlgan.formula.parser import parse

    module = importlib.import_module("stlgan.formula.semantics")
    monkeypatch.setattr(module, "CHUNK_ELEMENTS", 1 << 14)  # chunks of 3 traces of 5,001 steps
    signals = np.random.default_rng(0).normal(size=(96, 5001, 2))
    formula = parse(text)
    tracemalloc.start()
    try:
        robustness(formula, signals, NAMES, trace=trace)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    result = signals.shape[0] * signals.shape[1] * 8 if trace else 0
    chunk_array = (1 << 14) * 8  # bytes of one chunk-sized array
    # A bounded number of chunk-sized arrays, whatever the window and the number of traces (the
    # input is 7.7 MB, 60 chunk arrays; the code before this bound peaked at 8-19x the input).
    assert peak - result < 32 * chunk_array


def test_reused_buffers_never_leak_values_between_calls(rng) -> None:
    import threading

    formulas_and_signals = [
        (Until(pred("x", ">", 0.0), pred("y", ">", 0.5), Interval(1, 6)), rng.normal(size=(40, 30, 2))),
        (
            Always(Eventually(pred("x", "<", 0.2), Interval(0, 3)), Interval(2, 9)),
            rng.normal(size=(7, 30, 2)),
        ),
        (
            Or((pred("x", ">", 1.0), Until(pred("y", ">", -1.0), pred("x", ">", 0.0)))),
            rng.normal(size=(40, 31, 2)),
        ),
    ]
    first = [robustness(f, s, NAMES, trace=True) for f, s in formulas_and_signals]
    again = [robustness(f, s, NAMES, trace=True) for f, s in reversed(formulas_and_signals)][::-1]
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a, b)
    results: dict[int, list[np.ndarray]] = {}

    def work(index: int) -> None:
        results[index] = [robustness(f, s, NAMES, trace=True) for f, s in formulas_and_signals * 5]

    threads = [threading.Thread(target=work, args=(i,)) for i in range(3)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    for index in range(3):
        for got, want in zip(results[index], first * 5, strict=True):
            np.testing.assert_array_equal(got, want)


def test_a_wide_flat_formula_is_evaluated_whole() -> None:
    # 100,000 conjuncts: the evaluation is linear in the formula (the nodes are keyed in O(1)).
    conjuncts = tuple(pred("x", ">", -float(i)) for i in range(100_000))
    trace = signal([1.0, 2.0])
    assert robustness(And(conjuncts), trace, NAMES)[0] == 1.0
    assert robustness(And((*conjuncts, pred("y", ">", 0.5))), trace, NAMES)[0] == -0.5


def test_check_defined_needs_no_signal() -> None:
    from stlgan.formula.semantics import check_defined

    check_defined(Always(pred("x", ">", 0.0), Interval(0, 10**18)), 5)
    check_defined(Eventually(pred("x", ">", 0.0), Interval(10**12, 10**12)), 10**12 + 1)
    with pytest.raises(EvaluationError, match="past the end of the signal"):
        check_defined(Eventually(pred("x", ">", 0.0), Interval(10**12, 10**12)), 10**12)
