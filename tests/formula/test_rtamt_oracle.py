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
from stlgan.formula.ast import (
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
from stlgan.formula.robustness import robustness
from tests.strategies import SIGNALS, formulas

rtamt = pytest.importorskip("rtamt")

#: rtamt has no ``true``/``false`` literal: they become predicates over a signal fixed at +inf,
#: whose robustness is exactly ±inf.
TOP = "stlgan_top"


def _window(interval: Interval | None) -> str:
    return "" if interval is None else f"[{interval.start},{interval.end}]"


def to_rtamt(node: Formula) -> str:
    """A spec string for rtamt's discrete-time STL parser (fully parenthesised)."""
    match node:
        case Const(value=value):
            return f"({TOP} > 0)" if value else f"({TOP} < 0)"
        case Predicate(terms=terms, op=op, bound=bound):
            total = " + ".join(f"{coef!r}*{name}" for coef, name in terms)
            return f"(({total}) {op} {bound!r})"
        case Not(child=child):
            return f"(not {to_rtamt(child)})"
        case And(operands=operands):
            return "(" + " and ".join(to_rtamt(o) for o in operands) + ")"
        case Or(operands=operands):
            return "(" + " or ".join(to_rtamt(o) for o in operands) + ")"
        case Implies(left=left, right=right):
            return f"({to_rtamt(left)} implies {to_rtamt(right)})"
        case Always(child=child, interval=interval):
            return f"(always{_window(interval)} {to_rtamt(child)})"
        case Eventually(child=child, interval=interval):
            return f"(eventually{_window(interval)} {to_rtamt(child)})"
        case Until(left=left, right=right, interval=interval):
            return f"({to_rtamt(left)} until{_window(interval)} {to_rtamt(right)})"
    raise TypeError(type(node).__name__)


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
    length=st.integers(6, 16),  # rtamt cannot evaluate a single sample (its own bug)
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
