"""The user-defined system of docs/systems.md runs as written and works with the generic expert."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from stlgan.envs import SYSTEMS, get_system
from stlgan.envs.experts import ExpertSettings, optimise_controls

DOC = Path(__file__).resolve().parents[2] / "docs" / "systems.md"


@pytest.fixture
def example():
    code = re.search(r"```python\n(.*?)```", DOC.read_text(encoding="utf-8"), re.S).group(1)
    namespace: dict = {}
    try:
        exec(compile(code, str(DOC), "exec"), namespace)
        yield namespace
    finally:
        SYSTEMS.pop("point-mass", None)


def test_docs_example_runs_and_registers(example):
    assert tuple(example["feats"].shape) == (4, 21, 2)
    assert get_system("point-mass").name == "point-mass"


def test_generic_expert_solves_the_docs_system(example):
    system = example["system"]
    rng = np.random.default_rng(1)
    x0, env = system.sample_initial_agent(4, rng), system.sample_environment(4, rng)
    result = optimise_controls(system, x0, env, settings=ExpertSettings(steps=80, margin=0.05, target=0.02))
    assert result.success.all()
    assert np.all(result.controls >= system.control_low) and np.all(result.controls <= system.control_high)
