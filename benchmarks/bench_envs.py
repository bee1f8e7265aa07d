"""Case-study systems: expert quality on fresh episodes and generation time of the default data sets.

Prints, for ``navigation`` and ``navigation-ood``, the optimisation expert's success rate (exact
robustness of the ground truth > 0) and robustness mean ± std on N fresh episodes, and the
wall-clock time of ``stlgan generate`` at the default sizes (1000 navigation experts, 800 mixed
driving episodes), checking on the full sets that every positive satisfies its formula and every
negative violates it.

Run: ``python benchmarks/bench_envs.py [--episodes 1000] [--threads 1]``
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np
import torch

from stlgan.envs import get_system
from stlgan.envs.generate import generate_demonstrations
from stlgan.formula.semantics import robustness, satisfied


def expert_quality(name: str, episodes: int, seed: int) -> None:
    system = get_system(name)
    start = time.perf_counter()
    demos = system.expert(episodes, np.random.default_rng(seed))
    elapsed = time.perf_counter() - start
    rob = robustness(system.true_formula, demos.features, demos.feature_names)
    print(
        f"{name:16s} expert on {episodes} fresh episodes: success {np.mean(rob > 0):.1%}, "
        f"robustness {rob.mean():.3f} ± {rob.std():.3f} (min {rob.min():.3f}), {elapsed:.1f} s"
    )


def generation(name: str, n: int, negatives: int) -> None:
    system = get_system(name)
    start = time.perf_counter()
    demos = generate_demonstrations(system, n, negatives=negatives, seed=0)
    elapsed = time.perf_counter() - start
    ok = satisfied(system.true_formula, demos.features, demos.feature_names)
    positives = demos.labels == 1
    right = np.all(ok == positives)
    print(
        f"{name:16s} generate -n {n}"
        + (f" --negatives {negatives}" if negatives else "")
        + f": {elapsed:.1f} s; {positives.sum()} positives all satisfy and {(~positives).sum()} negatives "
        f"all violate the {'ground truth' if name != 'driving' else 'expert rules'}: {right}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    machine = platform.processor() or platform.machine()
    print(f"machine: {machine}, torch {torch.__version__}, threads {args.threads}")
    for name in ("navigation", "navigation-ood"):
        expert_quality(name, args.episodes, seed=12345)
    generation("navigation", 1000, 0)
    generation("navigation", 1000, 1000)
    generation("driving", 800, 0)


if __name__ == "__main__":
    main()
