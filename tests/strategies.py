"""Hypothesis strategies for random formulas and traces, shared by the property tests.

``formulas()`` draws formulas of every operator (nested temporal operators, until, unbounded
operators, multi-term predicates) over a fixed set of signal names, with windows small enough that
``max_horizon`` bounds how far into the signal any formula looks (so a trace of
``max_horizon + 1`` samples is always long enough to evaluate it at t=0).
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from stlgan.formula.ast import (
    FALSE,
    TRUE,
    Always,
    And,
    Eventually,
    Formula,
    Implies,
    Interval,
    Not,
    Or,
    Predicate,
    Until,
)

SIGNALS = ("x", "y", "z")
COMPARISON_OPS = ("<", "<=", ">", ">=")

# Round numbers print and parse back exactly; the printer's float format is exercised elsewhere.
coefficients = st.sampled_from([1.0, -1.0, 2.0, -0.5, 0.25, 3.0, 1e-3])
bounds = st.one_of(st.integers(-5, 5).map(float), st.sampled_from([0.5, -0.25, 1.5, 2.35, 1e-4, 1e3]))


@st.composite
def predicates(draw, signals: tuple[str, ...] = SIGNALS) -> Predicate:
    names = draw(st.lists(st.sampled_from(signals), min_size=1, max_size=2, unique=True))
    terms = tuple((draw(coefficients), name) for name in names)
    return Predicate(terms, draw(st.sampled_from(COMPARISON_OPS)), draw(bounds))


@st.composite
def intervals(draw, budget: int) -> Interval:
    start = draw(st.integers(0, budget))
    end = draw(st.integers(start, budget))
    return Interval(start, end)


@st.composite
def formulas(
    draw,
    signals: tuple[str, ...] = SIGNALS,
    max_depth: int = 4,
    max_horizon: int = 12,
    unbounded: bool = True,
    constants: bool = True,
) -> Formula:
    """A random formula whose bounded windows add up to at most ``max_horizon`` steps."""

    def build(depth: int, budget: int) -> Formula:
        leaf_choices = ["pred", "pred", "pred"] + (["const"] if constants else [])
        if depth == 0:
            kind = draw(st.sampled_from(leaf_choices))
        else:
            kind = draw(
                st.sampled_from(
                    leaf_choices + ["not", "and", "or", "implies", "always", "eventually", "until"] * 2
                )
            )
        if kind == "pred":
            return draw(predicates(signals))
        if kind == "const":
            return draw(st.sampled_from([TRUE, FALSE]))
        if kind == "not":
            return Not(build(depth - 1, budget))
        if kind in ("and", "or"):
            n = draw(st.integers(2, 3))
            operands = tuple(build(depth - 1, budget) for _ in range(n))
            return And(operands) if kind == "and" else Or(operands)
        if kind == "implies":
            return Implies(build(depth - 1, budget), build(depth - 1, budget))
        use_unbounded = unbounded and draw(st.integers(0, 5)) == 0
        interval = None if use_unbounded else draw(intervals(budget))
        rest = budget if interval is None else budget - interval.end
        if kind == "always":
            return Always(build(depth - 1, rest), interval)
        if kind == "eventually":
            return Eventually(build(depth - 1, rest), interval)
        return Until(build(depth - 1, rest), build(depth - 1, rest), interval)

    return build(max_depth, max_horizon)


@st.composite
def traces(draw, batch: int = 4, length: int = 13, dims: int = len(SIGNALS)) -> np.ndarray:
    """A float64 array ``[batch, length, dims]`` of seeded random values (drawn seed)."""
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    return rng.normal(0.0, 2.0, size=(batch, length, dims))
