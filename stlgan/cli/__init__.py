"""Command-line interface: ``stlgan COMMAND``. See :mod:`stlgan.cli.app` for the conventions."""

from stlgan.cli import (  # noqa: F401
    adversarial_cmd,
    demo_cmd,
    env_cmds,
    formula_cmds,
    monitor_cmd,
    nn_cmds,
    policy_cmds,
    sweep_cmds,
)
from stlgan.cli.app import app, main

__all__ = ["app", "main"]
