"""Demonstration data sets of a registered system: what ``stlgan generate`` writes.

A seed fixes everything: the expert's and the negatives' random streams are spawned from one
``numpy.random.SeedSequence(seed)``, and the experts run single-threaded, so the same command
writes the same bytes.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from stlgan.envs.base import ProgressCallback, System, check_count
from stlgan.errors import StlganError


def generate_demonstrations(
    system: System,
    n: int,
    *,
    negatives: int = 0,
    seed: int = 0,
    progress: ProgressCallback | None = None,
):
    """The demonstrations ``stlgan generate`` writes.

    Args:
        system: the system to generate for.
        n: expert demonstrations; for a system with a mixed data set (``system.dataset``, the
            driving scenario) the total, split as that system documents.
        negatives: extra negatives (labelled −1) appended after the experts; not for mixed sets.
        seed: random seed.
        progress: ``progress(done, total)``.

    Returns:
        A :class:`stlgan.data.Demonstrations`; ``meta`` records the seed and sizes.

    Raises:
        StlganError: impossible sizes, or ``negatives`` for a mixed data set.
    """
    n = check_count(n)
    if isinstance(negatives, bool) or not isinstance(negatives, (int, np.integer)) or negatives < 0:
        raise StlganError(f"the number of negatives must be a non-negative integer, got {negatives!r}")
    expert_seed, negative_seed = np.random.SeedSequence(seed).spawn(2)
    dataset = getattr(system, "dataset", None)
    if dataset is not None:
        if negatives:
            raise StlganError(
                f"{system.name}: -n is the total of a mixed data set (positives and negatives); "
                "--negatives does not apply"
            )
        demos = dataset(n, np.random.default_rng(expert_seed), progress)
    else:
        demos = system.expert(n, np.random.default_rng(expert_seed), progress)
        if negatives:
            demos = join_demonstrations(
                demos, system.negatives(negatives, np.random.default_rng(negative_seed))
            )
    meta = {
        **demos.meta,
        "generated_by": "stlgan generate",
        "seed": int(seed),
        "n": n,
        "negatives": negatives,
    }
    return dataclasses.replace(demos, meta=meta)


def join_demonstrations(first: Any, second: Any):
    """``first`` then ``second`` (same system): arrays concatenated, per-episode ``meta`` lists too.

    A ``meta`` value that is a list with one entry per episode in both parts is concatenated; any
    other key keeps ``first``'s value, and ``second``'s is kept under ``"<key>_2"`` where it differs.
    """
    if first.feature_names != second.feature_names or first.state_names != second.state_names:
        raise StlganError("cannot join demonstrations with different features or states")
    n1, n2 = first.labels.shape[0], second.labels.shape[0]

    def cat(a: np.ndarray | None, b: np.ndarray | None) -> np.ndarray | None:
        return None if a is None or b is None else np.concatenate((a, b), axis=0)

    meta: dict[str, Any] = {}
    for key in dict.fromkeys([*first.meta, *second.meta]):
        a, b = first.meta.get(key), second.meta.get(key)
        if isinstance(a, list) and isinstance(b, list) and len(a) == n1 and len(b) == n2:
            meta[key] = a + b
        elif key not in first.meta:
            meta[key] = b
        else:
            meta[key] = a
            if key in second.meta and b != a:
                meta[f"{key}_2"] = b
    return dataclasses.replace(
        first,
        features=np.concatenate((first.features, second.features), axis=0),
        labels=np.concatenate((first.labels, second.labels), axis=0),
        states=cat(first.states, second.states),
        actions=cat(first.actions, second.actions),
        meta=meta,
    )
