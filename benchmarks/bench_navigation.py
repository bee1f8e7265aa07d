"""Navigation (paper Table 1): what the sweep's follow-ups cannot say — agreement with the ground truth.

The study itself is a sweep (examples/sweeps/navigation.yaml: the loop at the system's defaults,
6 seeds; its follow-ups evaluate each policy in distribution, fine-tune it into
``navigation-ood`` and evaluate it there, train and evaluate BC on the same data, and monitor the
learned formula on fresh expert trajectories). This step reads the finished sweep folder and adds,
per trial, the learned formula's **agreement with the ground truth**: the share of fresh mixed
trajectories on which the two formulas' exact robustness has the same sign — 300 expert
trajectories, 300 plausible negatives, 300 random-policy rollouts and 300 rollouts of the trial's
own policy (seeded by the trial's seed, ``20000 + seed``). Then it prints one row per seed and
the mean ± std, with the sweep's own numbers beside it::

    stlgan sweep examples/sweeps/navigation.yaml -o sweeps/navigation --cpus 2
    python benchmarks/bench_navigation.py sweeps/navigation [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

#: (column, metric of the sweep's records, as a percentage)
COLUMNS = (
    ("success", "eval.success_rate", True),
    ("OOD after fine-tune", "ood_eval.success_rate", True),
    ("BC", "bc_eval.success_rate", True),
    ("BC (OOD)", "bc_ood_eval.success_rate", True),
    ("conjuncts", "conjuncts", False),
    ("predicates", "predicates", False),
)


def agreement(run_dir: Path, seed: int, n: int = 300) -> float:
    """Share of ``4 n`` fresh mixed trajectories on which the run's formula and the ground truth agree."""
    import torch

    from stlgan.envs import get_system
    from stlgan.envs.rollout import random_rollout, rollout, sample_starts
    from stlgan.formula import parse_file, robustness
    from stlgan.nn.policy import load_policy

    system = get_system("navigation")
    learned = parse_file(str(run_dir / "best" / "formula.stl"))
    policy, _ = load_policy(run_dir / "best" / "policy.pt")
    rng = np.random.default_rng(20_000 + seed)
    mixed = [
        system.expert(n, rng).features,
        system.negatives(n, rng).features,
        random_rollout(system, sample_starts(system, n, rng), rng)[1],
    ]
    starts = sample_starts(system, n, rng)
    with torch.no_grad():
        mixed.append(rollout(system, policy, starts.x_ag0, starts.env_traj)[2].double().numpy())
    features = np.concatenate([np.asarray(m, dtype=np.float64) for m in mixed])
    names = tuple(system.feature_names)
    same = np.sign(robustness(learned, features, names)) == np.sign(
        robustness(system.true_formula, features, names)
    )
    return float(same.mean())


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("sweep_dir", type=Path, help="a finished examples/sweeps/navigation.yaml sweep")
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    args = parser.parse_args()

    import torch

    from stlgan.sweep import trial_metrics

    torch.set_num_threads(1)
    rows = []
    for trial in trial_metrics(args.sweep_dir):
        label, seed, metrics, run_dir = trial.label, trial.seed, trial.metrics, args.sweep_dir / trial.id
        if not (run_dir / "best" / "formula.stl").is_file():
            print(f"{run_dir}: no best/formula.stl, skipped", file=sys.stderr)
            continue
        accepted = metrics.get("accepts.satisfied"), metrics.get("accepts.n")
        row = {
            "setting": label,
            "seed": seed,
            **{key: metrics.get(key) for _, key, _ in COLUMNS},
            "expert_acceptance": accepted[0] / accepted[1] if None not in accepted else None,
            "agreement": agreement(run_dir, seed),
        }
        rows.append(row)
        print(f"{label} seed {seed}: agreement {row['agreement']:.3f}", file=sys.stderr)
    if args.json:
        print(json.dumps(rows, indent=1))
        return
    keys = [(name, key, pct) for name, key, pct in COLUMNS]
    keys += [("accepts fresh experts", "expert_acceptance", True), ("agreement", "agreement", True)]

    def cell(value: float | None, pct: bool) -> str:
        return "" if value is None else (f"{100 * value:.1f} %" if pct else f"{value:.0f}")

    print("| seed | " + " | ".join(name for name, _, _ in keys) + " |")
    print("|---|" + "---|" * len(keys))
    for row in rows:
        print(f"| {row['seed']} | " + " | ".join(cell(row[key], pct) for _, key, pct in keys) + " |")
    cells = []
    for _, key, pct in keys:
        values = np.array([row[key] for row in rows if row[key] is not None], dtype=np.float64)
        scale = 100.0 if pct else 1.0
        std = values.std(ddof=1) if values.size > 1 else 0.0
        cells.append(f"{scale * values.mean():.1f} ± {scale * std:.1f}" if values.size else "")
    print("| mean ± std | " + " | ".join(cells) + " |")
    sizes = [row["conjuncts"] for row in rows if row["conjuncts"] is not None]
    if sizes:
        print(f"\nconjuncts: median {np.median(sizes):.1f}, largest {max(sizes):.0f}")


if __name__ == "__main__":
    main()
