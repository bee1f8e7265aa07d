"""generate_demonstrations: sizes, reproducibility and the mixed driving set."""

from __future__ import annotations

import numpy as np
import pytest

from stlgan.envs import get_system
from stlgan.envs.generate import generate_demonstrations
from stlgan.errors import StlganError


def test_navigation_experts_then_negatives():
    demos = generate_demonstrations(get_system("navigation"), 4, negatives=4, seed=1)
    np.testing.assert_array_equal(demos.labels, [1, 1, 1, 1, -1, -1, -1, -1])
    assert demos.meta["seed"] == 1 and demos.meta["negatives"] == 4
    assert demos.meta["behaviour"][:4] == ["expert"] * 4 and len(demos.meta["behaviour"]) == 8


def test_same_seed_same_data_other_seed_other_data():
    system = get_system("driving")
    a = generate_demonstrations(system, 8, seed=5)
    b = generate_demonstrations(system, 8, seed=5)
    c = generate_demonstrations(system, 8, seed=6)
    assert a == b
    assert not np.array_equal(a.features, c.features)


@pytest.mark.parametrize(("n", "negatives"), [(0, 0), (-2, 0), (4, -1)])
def test_impossible_sizes_are_errors(n, negatives):
    with pytest.raises(StlganError):
        generate_demonstrations(get_system("navigation"), n, negatives=negatives)


def test_driving_rejects_extra_negatives():
    with pytest.raises(StlganError, match="--negatives does not apply"):
        generate_demonstrations(get_system("driving"), 8, negatives=4)
