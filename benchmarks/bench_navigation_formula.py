"""Navigation, follow-up to bench_navigation.py: fine-tune the best policy on its *decoded* formula.

    python benchmarks/bench_navigation_formula.py --seed 0 --out scratch/F/nav

Reads a finished ``bench_navigation.py`` seed folder, compiles the run's decoded formula
(``best/formula.stl``) and fine-tunes the best policy on it — in ``navigation`` and in
``navigation-ood`` — with no expert data (``stlgan finetune RUN --formula RUN/best/formula.stl``),
then evaluates on the same 1000 episodes as bench_navigation.py.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="scratch/bench_nav")
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--episodes", type=int, default=1000)
    args = parser.parse_args()
    torch.set_num_threads(1)

    from stlgan.envs import get_system
    from stlgan.evaluate import evaluate_policy
    from stlgan.formula import parse_file
    from stlgan.nn.policy import load_policy
    from stlgan.train.finetune import finetune_policy
    from stlgan.train.policy import PolicyConfig, build_objective

    run = Path(args.out) / f"seed_{args.seed}" / "run"
    formula = parse_file(str(run / "best" / "formula.stl"))
    policy, _ = load_policy(run / "best" / "policy.pt")
    result = {"seed": args.seed, "formula": str(formula), "steps": args.steps}
    for name in ("navigation", "navigation-ood"):
        system = get_system(name)
        t = time.perf_counter()
        tuned, _ = finetune_policy(
            system, policy, build_objective(system, formulas=[formula]),
            config=PolicyConfig(steps=args.steps, batch_size=64), seed=args.seed,
        )  # fmt: skip
        result[name] = evaluate_policy(system, tuned, n=args.episodes, seed=10_000 + args.seed)
        result[name]["seconds"] = round(time.perf_counter() - t, 1)
    (Path(args.out) / f"formula_seed_{args.seed}.json").write_text(json.dumps(result, indent=1))
    print(json.dumps({k: (v["success_rate"] if isinstance(v, dict) else v) for k, v in result.items()}))


if __name__ == "__main__":
    main()
