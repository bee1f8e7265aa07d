"""Commands: fmt and edit."""

from __future__ import annotations

from stlgan.cli.app import app  # noqa: F401
