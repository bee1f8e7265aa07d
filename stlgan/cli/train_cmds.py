"""Commands: train-policy, adversarial, finetune, evaluate, train-bc and demo."""

from __future__ import annotations

from stlgan.cli.app import app  # noqa: F401
