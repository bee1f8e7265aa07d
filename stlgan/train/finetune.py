"""Fine-tuning: continue training a policy on a (learned or edited) formula in another system variant.

No new expert data is involved: initial states come from the new system's ``P0`` and environments
from its own generator (``navigation-ood``'s moved regions, or ``driving`` under a tightened speed
limit written into the formula), and the policy climbs the objective's robustness exactly as in
:func:`stlgan.train.policy.train_policy`, warm-started from the given policy.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from stlgan.nn.policy import LSTMPolicy
from stlgan.train.policy import Objective, PolicyConfig, PolicyProgress, train_policy


def finetune_policy(
    system: Any,
    policy: LSTMPolicy,
    objective: Objective,
    *,
    config: PolicyConfig | None = None,
    reference_features: np.ndarray | None = None,
    seed: int = 0,
    progress: PolicyProgress | None = None,
    device: str = "cpu",
) -> tuple[LSTMPolicy, dict[str, Any]]:
    """Train a copy of ``policy`` further on ``objective`` in ``system`` (its own environments).

    The policy keeps its input scaling: the new variant's states are close enough to the old ones
    (the regions move, the speed limit drops) that re-fitting it would only throw away what the
    LSTM has learned to read.

    ``reference_features``: the (old) demonstrations' features that calibrate
    ``policy.objective: expert``; its targets never go below 0, so an edited conjunct the
    demonstrations violate is still required.

    Returns:
        ``(policy, metrics)`` as :func:`stlgan.train.policy.train_policy`.
    """
    return train_policy(
        system,
        objective,
        config=config,
        policy=policy,
        seed=seed,
        env_pool=None,
        reference_features=reference_features,
        progress=progress,
        device=device,
    )
