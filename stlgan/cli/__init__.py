"""Command-line interface: ``stlgan COMMAND``. See :mod:`stlgan.cli.app` for the conventions.

The command modules are not imported here: each loads when its command runs
(:class:`stlgan.cli.app.LazyGroup`).
"""

from stlgan.cli.app import app, main

__all__ = ["app", "main"]
