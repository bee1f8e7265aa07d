"""The exact monitor against an independent oracle: rtamt's discrete-time offline evaluation.

Every compared example is a random formula of ``tests.strategies.formulas`` (every operator,
nested temporal operators, until, unbounded operators) on a random trace whose length is drawn
independently, so windows often run past the end of the signal (rtamt cuts them; so does stlgan).
Where stlgan refuses a formula because a window *starts* past the end (rtamt would silently give
±inf there) the example is discarded with ``assume``: hypothesis then keeps drawing until 1000
examples were actually compared. The refusals themselves are tested against a plain reference in
``test_robustness.py``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from stlgan.errors import EvaluationError
from stlgan.formula.ast import Const, Formula, Predicate
from stlgan.formula.parser import parse
from stlgan.formula.printer import to_string
from stlgan.formula.semantics import robustness
from tests.strategies import SIGNALS, formulas

rtamt = pytest.importorskip("rtamt")

#: rtamt has no ``true``/``false`` literal (and the printer refuses them in its rtamt style): they
#: become predicates over a signal held at +inf, whose robustness is exactly ±inf.
TOP = "stlgan_top"
TOP_TRUE = Predicate(((1.0, TOP),), ">", 0.0)
TOP_FALSE = Predicate(((1.0, TOP),), "<", 0.0)


def constants_as_signals(node: Formula) -> Formula:
    """``node`` with ``true``/``false`` replaced by predicates over the +inf signal ``TOP``."""
    if isinstance(node, Const):
        return TOP_TRUE if node.value else TOP_FALSE
    children = node.children()
    return node.with_children(tuple(constants_as_signals(child) for child in children)) if children else node


def to_rtamt(node: Formula) -> str:
    """The spec string rtamt parses, from stlgan's own printer (rtamt style)."""
    return to_string(constants_as_signals(node), "rtamt")


def rtamt_robustness(formula: Formula, trace: np.ndarray) -> float:
    """rtamt's robustness at t=0 of ``formula`` on one trace ``[T+1, len(SIGNALS)]``."""
    spec = rtamt.StlDiscreteTimeSpecification()
    for name in (*SIGNALS, TOP):
        spec.declare_var(name, "float")
    spec.spec = to_rtamt(formula)
    spec.parse()
    steps = list(range(trace.shape[0]))
    dataset = {"time": steps, TOP: [math.inf] * len(steps)}
    dataset.update({name: trace[:, d].tolist() for d, name in enumerate(SIGNALS)})
    return float(spec.evaluate(dataset)[0][1])


@settings(
    max_examples=1000,
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
@given(
    formula=formulas(max_depth=4, max_horizon=12),
    length=st.integers(8, 16),  # rtamt cannot evaluate a single sample (its own bug)
    seed=st.integers(0, 2**32 - 1),
)
def test_agrees_with_rtamt_at_t0(formula: Formula, length: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    # Values on a coarse grid make exact ties (robustness 0, equal window entries) common.
    trace = np.round(rng.normal(0.0, 2.0, size=(length, len(SIGNALS))) * 4) / 4
    try:
        ours = robustness(formula, trace[None], SIGNALS)[0]
    except EvaluationError:
        assume(False)  # a window starts past the end: rtamt's ±inf is not comparable
        return
    theirs = rtamt_robustness(formula, trace)
    if math.isinf(theirs):
        assert ours == theirs
    else:
        assert ours == pytest.approx(theirs, abs=1e-9, rel=1e-12)


@pytest.mark.parametrize(
    "text",
    [
        "F[2,9] (x > 0)",  # window cut at the end (5 samples)
        "G[1,20] (x - 0.5*y <= 1)",
        "G (x > -1) & F (y > 1)",  # unbounded: to the end
        "(x > 0) U[1,9] (y > 1)",  # until window cut at the end
        "(x > 0) U (y > 1)",
        "!(x > 0) U[0,0] (z < 0)",  # until over [0,0]: the right operand at t only
        "true & G[0,2] (z >= 0)",
        "false | (x > 0 -> F[0,4] (y > 0))",
        "G[0,2] F[1,2] (x > 0)",  # the inner window reaches exactly the last step
    ],
)
def test_rtamt_quirks_explicitly(text: str) -> None:
    formula = parse(text)
    trace = np.array(
        [[1.0, -2.0, 0.5], [-1.0, 3.0, 0.0], [2.0, 0.5, -1.0], [0.0, 2.0, 1.0], [1.5, -1.0, 2.0]]
    )
    ours = robustness(formula, trace[None], SIGNALS)[0]
    assert ours == pytest.approx(rtamt_robustness(formula, trace), abs=1e-9)
