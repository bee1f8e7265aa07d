"""Command-line interface: ``stlgan COMMAND``. See :mod:`stlgan.cli.app` for the conventions."""

from stlgan.cli import env_cmds, formula_cmds, monitor_cmd, nn_cmds, sweep_cmds, train_cmds  # noqa: F401
from stlgan.cli.app import app, main

__all__ = ["app", "main"]
