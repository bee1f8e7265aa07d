"""One seed scheme: every random draw of a run comes from ``(seed, purpose, index)``.

A run's randomness is split by *purpose* (what the numbers are for) and *index* (the iteration
or the learned-dynamics round), so that a resumed run draws exactly what an uninterrupted one
does, and changing one part (more rollouts, another refit) leaves the others' numbers alone.

Each purpose keeps the derivation stlgan used before the scheme had names, so a seed gives the
same results as in earlier releases:

=================  =========  ===============================================================
purpose            index      seed
=================  =========  ===============================================================
NEGATIVES          iteration  ``SeedSequence([seed, k, 0])`` (iteration 0's random rollouts)
NEGATIVE_SAMPLE    iteration  ``SeedSequence([seed, k, 1])`` (which pool negatives TLINet sees)
INFERENCE          iteration  ``SeedSequence([seed, k, 2])`` (TLINet's training)
POLICY             iteration  ``SeedSequence([seed, k, 3])`` (the policy's training)
ROLLOUTS           iteration  ``SeedSequence([seed, k, 4])`` (fresh starts of the added negatives)
DYNAMICS_FIT       fit        ``seed + i`` (fit 0 before the loop, fit ``r + 1`` after round ``r``)
EXPLORATION        —          the generator ``default_rng([seed, 7])`` (random-control episodes)
REAL_ROLLOUTS      round      ``1000·seed + r`` (the policy's real-simulator episodes of a refit)
SELECTION          —          ``1000·seed + 999`` (real-simulator episodes choosing ``best/``)
=================  =========  ===============================================================

``SeedSequence(...)`` stands for its first 32-bit word with the top bit cleared (a 31-bit seed).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from stlgan.errors import ConfigError


class Purpose(enum.Enum):
    """What a run's random numbers are for (see the module docstring for each derivation)."""

    NEGATIVES = "negatives"
    NEGATIVE_SAMPLE = "negative sample"
    INFERENCE = "inference"
    POLICY = "policy"
    ROLLOUTS = "rollouts"
    DYNAMICS_FIT = "dynamics fit"
    EXPLORATION = "exploration"
    REAL_ROLLOUTS = "real rollouts"
    SELECTION = "selection"


#: the loop's purposes: the third word of ``SeedSequence([seed, iteration, word])``
_LOOP_WORDS = {
    Purpose.NEGATIVES: 0,
    Purpose.NEGATIVE_SAMPLE: 1,
    Purpose.INFERENCE: 2,
    Purpose.POLICY: 3,
    Purpose.ROLLOUTS: 4,
}
#: the seed the real-simulator selection uses, as ``1000·seed + SELECTION_ROUND``
SELECTION_ROUND = 999
EXPLORATION_WORD = 7


def derived_seed(seed: int, iteration: int, word: int) -> int:
    """A 31-bit seed that depends only on ``(seed, iteration, word)``."""
    return int(np.random.SeedSequence([seed, iteration, word]).generate_state(1)[0] & 0x7FFFFFFF)


@dataclass(frozen=True)
class Seeds:
    """A run's seed scheme: ``seeds(Purpose.POLICY, k)`` is the seed of iteration ``k``'s policy.

    Attributes:
        seed: the run's seed (``--seed``), a non-negative integer.
    """

    seed: int

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"seed must be a non-negative integer, got {self.seed!r}")

    def __call__(self, purpose: Purpose, index: int = 0) -> int:
        """The integer seed of ``purpose`` at ``index`` (an iteration, a fit or a round)."""
        if purpose in _LOOP_WORDS:
            return derived_seed(self.seed, index, _LOOP_WORDS[purpose])
        if purpose is Purpose.DYNAMICS_FIT:
            return self.seed + index
        if purpose is Purpose.REAL_ROLLOUTS:
            return self.seed * 1000 + index
        if purpose is Purpose.SELECTION:
            return self.seed * 1000 + SELECTION_ROUND
        raise ValueError(f"{purpose} has a generator, not an integer seed: use Seeds.rng")

    def rng(self, purpose: Purpose, index: int = 0) -> np.random.Generator:
        """A numpy generator for ``purpose`` at ``index``."""
        if purpose is Purpose.EXPLORATION:
            return np.random.default_rng([self.seed, EXPLORATION_WORD])
        return np.random.default_rng(self(purpose, index))
