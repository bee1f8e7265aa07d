"""Demonstration data sets of a registered system: what ``stlgan generate`` writes.

A seed fixes everything: the expert's and the negatives' random streams are spawned from one
``numpy.random.SeedSequence(seed)``, and the experts run single-threaded, so the same command
writes the same bytes. :func:`generate_file` is the whole command (sizes, writing);
:func:`configure_expert` sets the MuJoCo systems' PPO expert options.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from stlgan.data import Demonstrations, concatenate, save_demonstrations
from stlgan.envs.base import MixedDataSystem, System, check_count
from stlgan.errors import StlganError, UsageError
from stlgan.progress import Progress, report

#: Default sizes of ``stlgan generate`` (the paper's data sets); other systems: 100.
DEFAULT_SIZES = {
    "navigation": 1000,
    "navigation-ood": 1000,
    "driving": 800,
    "mujoco-pendulum": 1000,
    "mujoco-reacher": 1000,
}


def configure_expert(
    system: System,
    *,
    cache: str | os.PathLike[str] | None = None,
    retrain: bool = False,
    train_more: int | None = None,
) -> None:
    """Set the PPO expert options of a MuJoCo system (its expert is a PPO policy in a cache).

    Args:
        cache: the expert cache folder (None: the default, ``~/.cache/stlgan/experts``).
        retrain: train a new expert, replacing the cached one.
        train_more: continue training the cached expert this many more steps.

    Raises:
        UsageError: any of them given for a system without a PPO expert.
    """
    if hasattr(system, "cache_dir"):  # the MuJoCo systems (stlgan.envs.mujoco)
        system.cache_dir = None if cache is None else str(cache)
        system.retrain = retrain  # type: ignore[attr-defined]
        system.train_more = train_more  # type: ignore[attr-defined]
    elif cache is not None or retrain or train_more is not None:
        raise UsageError(
            f"--cache, --retrain and --train-more apply to the MuJoCo systems only, not {system.name}"
        )


def generate_file(
    system: System,
    output: str | os.PathLike[str],
    n: int | None = None,
    *,
    negatives: int = 0,
    seed: int = 0,
    progress: Progress | None = None,
):
    """``stlgan generate``: :func:`generate_demonstrations` written atomically to ``output``.

    ``n`` None is the system's :data:`DEFAULT_SIZES` entry. ``progress`` first hears the total
    (a ``"generate"`` event ``0 / n + negatives``), then the generation's own events.

    Returns:
        The :class:`stlgan.data.Demonstrations` written.
    """
    size = DEFAULT_SIZES.get(system.name, 100) if n is None else n
    report(progress, "generate", 0, size + negatives)  # the bar's total from the start (not 0/?)
    demos = generate_demonstrations(system, size, negatives=negatives, seed=seed, progress=progress)
    save_demonstrations(output, demos)
    return demos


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
