"""Shared fixtures: a seeded random generator, and a CLI runner that goes through the real entry point."""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass

import numpy as np
import pytest


@pytest.fixture(autouse=True, scope="session")
def one_torch_thread() -> None:
    """Every test runs torch on one thread, set before any fixture builds data: the tests' tensors
    are tiny, and on a shared machine (or under pytest-xdist) more threads only add contention."""
    import torch  # imported here, not at the top: most formula tests never load it

    torch.set_num_threads(1)


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded numpy generator: every test that draws random data is deterministic."""
    return np.random.default_rng(20261213)


@dataclass
class CliResult:
    exit_code: int
    stdout: str
    stderr: str


def run_cli(*args: str, stdin: str | None = None, cwd: str | None = None) -> CliResult:
    """Run ``python -m stlgan ARGS`` in a subprocess, as a shell pipeline would."""
    env = {**os.environ, "STLGAN_DEBUG": "0", "COLUMNS": "200"}
    completed = subprocess.run(
        [sys.executable, "-m", "stlgan", *args],
        input=stdin,
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=600,
    )
    return CliResult(completed.returncode, completed.stdout, completed.stderr)


@pytest.fixture
def cli():
    """The :func:`run_cli` helper as a fixture."""
    return run_cli
