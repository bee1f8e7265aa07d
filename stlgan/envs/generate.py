"""Demonstration data sets of a registered system: what ``stlgan generate`` writes.

A seed fixes everything: the expert's and the negatives' random streams are spawned from one
``numpy.random.SeedSequence(seed)``, and the experts run single-threaded, so the same command
writes the same bytes.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from stlgan.data import Demonstrations, concatenate
from stlgan.envs.base import MixedDataSystem, System, check_count
from stlgan.errors import StlganError
from stlgan.progress import Progress


def generate_demonstrations(
    system: System,
    n: int,
    *,
    negatives: int = 0,
    seed: int = 0,
    progress: Progress | None = None,
) -> Demonstrations:
    """The demonstrations ``stlgan generate`` writes.

    Args:
        system: the system to generate for.
        n: expert demonstrations; for a system with a mixed data set (a
            :class:`~stlgan.envs.base.MixedDataSystem`, the
            driving scenario) the total, split as that system documents.
        negatives: extra negatives (labelled −1) appended after the experts; not for mixed sets.
        seed: random seed.
        progress: receives the expert's :class:`~stlgan.progress.ProgressEvent` s.

    Returns:
        A :class:`stlgan.data.Demonstrations`; ``meta`` records the seed and sizes.

    Raises:
        StlganError: impossible sizes, or ``negatives`` for a mixed data set.
    """
    n = check_count(n)
    if isinstance(negatives, bool) or not isinstance(negatives, (int, np.integer)) or negatives < 0:
        raise StlganError(f"the number of negatives must be a non-negative integer, got {negatives!r}")
    expert_seed, negative_seed = np.random.SeedSequence(seed).spawn(2)
    if isinstance(system, MixedDataSystem):
        if negatives:
            raise StlganError(
                f"{system.name}: -n is the total of a mixed data set (positives and negatives); "
                "--negatives does not apply"
            )
        demos = system.dataset(n, np.random.default_rng(expert_seed), progress)
    else:
        demos = system.expert(n, np.random.default_rng(expert_seed), progress)
        if negatives:
            demos = concatenate([demos, system.negatives(negatives, np.random.default_rng(negative_seed))])
    meta = {
        **demos.meta,
        "generated_by": "stlgan generate",
        "seed": int(seed),
        "n": n,
        "negatives": negatives,
    }
    return dataclasses.replace(demos, meta=meta)
