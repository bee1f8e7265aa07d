"""Commands: generate, envs and plot."""

from __future__ import annotations

from stlgan.cli.app import app  # noqa: F401
