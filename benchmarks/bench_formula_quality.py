"""How well a navigation run's learned formula describes the task: size, acceptance, agreement.

For each run folder (an ``stlgan adversarial`` run on ``navigation``, e.g. the trials of
``stlgan sweep examples/sweeps/navigation.yaml``), reads ``best/formula.stl`` and reports:

- its size (top-level conjuncts, predicates);
- the share of fresh expert trajectories it accepts (500, seeded ``40_000 + seed``);
- its agreement with the ground truth: the share of 1200 fresh mixed trajectories (300 expert,
  300 of the system's plausible negatives, 300 random-policy rollouts, 300 rollouts of the run's
  own policy; seeded ``20_000 + seed``) on which its exact robustness has the sign of the ground
  truth's — the measure of docs/benchmarks.md;
- ``--iteration K``: the same for ``iter_K/`` instead of ``best/`` (a run still going);
- with ``--evaluate``: the run's policy's success rate on 1000 fresh episodes (seed ``10_000 +
  seed``), and, where ``RUN/ood`` holds a fine-tune into navigation-ood, that policy's there.

    python benchmarks/bench_formula_quality.py sweeps/navigation/*-seed*/ [--evaluate] [--json]

The seed is the run's own (``run.json``).
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

import numpy as np
import torch


def quality(run: Path, evaluate: bool, iteration: int | None = None) -> dict:
    from stlgan import runs
    from stlgan.envs import get_system
    from stlgan.envs.rollout import random_rollout, rollout, sample_starts
    from stlgan.evaluate import evaluate_policy
    from stlgan.formula import parse_file
    from stlgan.formula.semantics import robustness, satisfied
    from stlgan.formula.size import formula_size
    from stlgan.nn.policy import load_policy

    info = runs.read_run(run)
    seed = int(info["seed"])
    system = get_system(info["env"])
    names = tuple(system.feature_names)
    held = run / "best" if iteration is None else runs.iteration_dir(run, iteration)
    formula = parse_file(str(held / "formula.stl"))
    policy, _ = load_policy(held / "policy.pt")
    expert = np.asarray(system.expert(500, np.random.default_rng(40_000 + seed)).features, np.float64)
    rng = np.random.default_rng(20_000 + seed)
    mixed = [
        system.expert(300, rng).features,
        system.negatives(300, rng).features,
        random_rollout(system, sample_starts(system, 300, rng), rng)[1],
    ]
    starts = sample_starts(system, 300, rng)
    with torch.no_grad():
        mixed.append(rollout(system, policy, starts.x_ag0, starts.env_traj)[2].double().numpy())
    feats = np.concatenate([np.asarray(m, dtype=np.float64) for m in mixed])
    agree = np.sign(robustness(formula, feats, names)) == np.sign(
        robustness(system.true_formula, feats, names)
    )
    size = formula_size(formula)
    result = {
        "run": str(run),
        "seed": seed,
        "iteration": iteration,
        "conjuncts": size.conjuncts,
        "predicates": size.predicates,
        "expert_acceptance": float(satisfied(formula, expert, names).mean()),
        "agreement": float(agree.mean()),
        "formula": str(formula),
    }
    if evaluate:
        result["success_rate"] = evaluate_policy(system, policy, n=1000, seed=10_000 + seed)["success_rate"]
        if (run / "ood" / "policy.pt").is_file():
            ood = get_system("navigation-ood")
            tuned, _ = load_policy(run / "ood" / "policy.pt")
            result["ood_success_rate"] = evaluate_policy(ood, tuned, n=1000, seed=10_000 + seed)[
                "success_rate"
            ]
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--evaluate", action="store_true", help="also the success rates (slower)")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--iteration", type=int, help="judge iteration K (iter_K/) instead of best/")
    args = parser.parse_args()
    torch.set_num_threads(1)
    results = [quality(run, args.evaluate, args.iteration) for run in args.runs]
    if args.json:
        print(json.dumps(results, indent=1))
        return
    keys = ["conjuncts", "predicates", "expert_acceptance", "agreement", "success_rate", "ood_success_rate"]
    for r in results:
        figures = ", ".join(
            f"{k} {r[k]:.3f}" if isinstance(r[k], float) else f"{k} {r[k]}" for k in keys if k in r
        )
        print(f"{r['run']} (seed {r['seed']}): {figures}\n  {r['formula']}")
    if len(results) > 1:
        for k in keys:
            values = [r[k] for r in results if k in r]
            if values:
                middle = statistics.median(values)
                print(f"{k}: median {middle:.3f}, min {min(values):.3f}, max {max(values):.3f}")


if __name__ == "__main__":
    main()
