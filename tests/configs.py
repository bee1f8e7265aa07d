"""The tiny training configs the tests share: every code path runs, in a second or two.

Each function returns a fresh plain mapping (safe to change, ready for ``yaml.safe_dump``);
keyword arguments replace entries, so a test states only how its config differs.
"""

from __future__ import annotations

from typing import Any

from stlgan.config import AdversarialConfig


def tiny_policy(**changes: Any) -> dict[str, Any]:
    """Policy training of 3 steps on batches of 8, a one-layer LSTM of 8 units, no evaluation."""
    return {
        "steps": 3,
        "batch_size": 8,
        "hidden_size": 8,
        "num_layers": 1,
        "eval_every": 0,
        "eval_size": 8,
        **changes,
    }


def tiny_inference(**changes: Any) -> dict[str, Any]:
    """TLINet training of 3 epochs on batches of 16."""
    return {"epochs": 3, "batch_size": 16, **changes}


def tiny_run(
    *, inference: dict[str, Any] | None = None, policy: dict[str, Any] | None = None, **changes: Any
) -> dict[str, Any]:
    """An adversarial config mapping: :func:`tiny_inference` and :func:`tiny_policy` (or the sections
    given), plus ``changes`` at the top level (``iterations=2``)."""
    return {
        "inference": tiny_inference() if inference is None else inference,
        "policy": tiny_policy() if policy is None else policy,
        **changes,
    }


def tiny_adversarial(iterations: int = 1) -> AdversarialConfig:
    """The loop's tiny config as a model: ``iterations`` iterations, TLINet evaluated every epoch."""
    return AdversarialConfig.from_dict(
        tiny_run(inference=tiny_inference(eval_every=1), iterations=iterations)
    )
