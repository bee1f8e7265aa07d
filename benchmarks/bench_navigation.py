"""Navigation results (paper Table 1): ours vs BC vs expert, in distribution and OOD after fine-tuning.

One seed per call (so seeds can run side by side or on other machines); ``--summarise`` reads the
per-seed JSON files and prints the Markdown table of docs/benchmarks.md.

    python benchmarks/bench_navigation.py --seed 0 --out scratch/nav          # one seed
    python benchmarks/bench_navigation.py --summarise scratch/nav/seed_*.json

Per seed: generate expert demonstrations (seeded), run the adversarial loop, evaluate the best
policy on fresh episodes against the true formula, train BC on the same data and evaluate it, then
fine-tune our policy in ``navigation-ood`` with the learned inference model (no expert data) and
evaluate ours and BC there. Also: the learned formula's agreement with the ground truth (same sign of
exact robustness) on fresh mixed trajectories (expert, system negatives, random-policy rollouts).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
import yaml


def run_seed(args: argparse.Namespace) -> dict:
    from stlgan.data import save_demonstrations
    from stlgan.envs import get_system
    from stlgan.envs.rollout import random_rollout, sample_starts
    from stlgan.evaluate import evaluate_features, evaluate_policy
    from stlgan.formula import parse_file, to_string
    from stlgan.formula.semantics import robustness
    from stlgan.nn.inference_model import InferenceModel
    from stlgan.nn.policy import load_policy
    from stlgan.train.adversarial import AdversarialConfig, run_adversarial
    from stlgan.train.bc import BCConfig, train_bc
    from stlgan.train.finetune import finetune_policy
    from stlgan.train.policy import PolicyConfig, build_objective

    out = Path(args.out) / f"seed_{args.seed}"
    out.mkdir(parents=True, exist_ok=True)
    system, ood = get_system("navigation"), get_system("navigation-ood")
    config = yaml.safe_load(Path(args.config).read_text()) if args.config else {}
    cfg = AdversarialConfig.from_dict(config)
    if args.iterations:
        cfg.iterations = args.iterations
    times: dict[str, float] = {}
    result: dict = {"seed": args.seed, "demos": args.demos, "config": cfg.to_dict()}

    t = time.perf_counter()
    if (out / "demos.npz").is_file():  # resuming: the run's own data (its hash is checked)
        from stlgan.data import load_demonstrations

        demos = load_demonstrations(out / "demos.npz")
    else:
        demos = system.expert(args.demos, np.random.default_rng(1000 + args.seed))
        save_demonstrations(out / "demos.npz", demos)
    times["generate"] = time.perf_counter() - t

    t = time.perf_counter()
    run = run_adversarial(
        system, demos, out / "run", config=cfg, seed=args.seed, data_path=str(out / "demos.npz"),
        resume=(out / "run" / "run.json").is_file(),
        progress=lambda e: e.phase == "done" and print(json.dumps(e.record.to_json()), flush=True),
    )  # fmt: skip
    times["adversarial"] = time.perf_counter() - t
    result["iterations"] = run["metrics"]
    result["best_iteration"] = run["best_iteration"]
    policy, _ = load_policy(out / "run" / "best" / "policy.pt")
    learned = parse_file(str(out / "run" / "best" / "formula.stl"))
    result["formula"] = to_string(learned)
    result["formula_unicode"] = to_string(learned, "unicode")
    n, eval_seed = args.episodes, 10_000 + args.seed
    result["ours"] = evaluate_policy(system, policy, n=n, seed=eval_seed)

    # Agreement of the learned formula with the ground truth on fresh mixed trajectories.
    rng = np.random.default_rng(20_000 + args.seed)
    mixed = [
        system.expert(300, rng).features,
        system.negatives(300, rng).features,
        random_rollout(system, sample_starts(system, 300, rng), rng)[1],
    ]
    with torch.no_grad():
        from stlgan.envs.rollout import rollout

        starts = sample_starts(system, 300, rng)
        mixed.append(rollout(system, policy, starts.x_ag0, starts.env_traj)[2].double().numpy())
    feats = np.concatenate([np.asarray(m, dtype=np.float64) for m in mixed])
    names = tuple(system.feature_names)
    agree = np.sign(robustness(learned, feats, names)) == np.sign(
        robustness(system.true_formula, feats, names)
    )
    result["agreement"] = float(agree.mean())
    result["agreement_n"] = int(agree.size)

    t = time.perf_counter()
    bc_cfg = BCConfig(epochs=args.bc_epochs)
    bc, bc_metrics = train_bc(system, demos, config=bc_cfg, seed=args.seed)
    times["bc"] = time.perf_counter() - t
    result["bc"] = evaluate_policy(system, bc, n=n, seed=eval_seed)
    result["bc"]["train"] = bc_metrics
    expert_eval = system.expert(n, np.random.default_rng(30_000 + args.seed))
    result["expert"] = evaluate_features(
        system, system.true_formula, np.asarray(expert_eval.features, np.float64)
    )

    t = time.perf_counter()
    model = InferenceModel.load(out / "run" / "best" / "model.pt")
    objective = build_objective(ood, models=[model])
    tune_config = PolicyConfig(**{**cfg.policy_config().to_dict(), "steps": args.ood_steps})
    tuned, tune_metrics = finetune_policy(ood, policy, objective, config=tune_config, seed=args.seed)
    times["finetune_ood"] = time.perf_counter() - t
    result["ours_ood_before_finetune"] = evaluate_policy(ood, policy, n=n, seed=eval_seed)
    result["ours_ood"] = evaluate_policy(ood, tuned, n=n, seed=eval_seed)
    result["bc_ood"] = evaluate_policy(ood, bc, n=n, seed=eval_seed)
    result["seconds"] = {k: round(v, 1) for k, v in times.items()}
    result["seconds_per_iteration"] = round(times["adversarial"] / max(1, len(run["metrics"])), 1)
    (out.parent / f"seed_{args.seed}.json").write_text(json.dumps(result, indent=1, sort_keys=True))
    return result


def _expert_acceptance(results: list[dict], n: int = 500) -> list[float]:
    """Per result: the share of ``n`` fresh expert trajectories (seeded by its seed) its formula accepts."""
    from stlgan.envs import get_system
    from stlgan.formula import parse
    from stlgan.formula.semantics import robustness

    system = get_system("navigation")
    names = tuple(system.feature_names)
    shares = []
    for r in results:
        expert = system.expert(n, np.random.default_rng(40_000 + r["seed"])).features
        shares.append(float((robustness(parse(r["formula"]), expert, names) > 0).mean()))
    return shares


def summarise(paths: list[str]) -> None:
    results = [json.loads(Path(p).read_text()) for p in paths]

    def cell(key: str, field: str, pct: bool) -> str:
        values = np.array([r[key][field] for r in results])
        scale = 100.0 if pct else 1.0
        return f"{scale * values.mean():.{1 if pct else 2}f} ± {scale * values.std():.{1 if pct else 2}f}" + (
            " %" if pct else ""
        )

    cols = [
        ("ours", "Ours"),
        ("bc", "BC"),
        ("expert", "Expert"),
        ("ours_ood", "Ours (OOD)"),
        ("bc_ood", "BC (OOD)"),
    ]
    print("| | " + " | ".join(c for _, c in cols) + " |")
    print("|---|" + "---|" * len(cols))
    print("| Robustness | " + " | ".join(cell(k, "robustness_mean", False) for k, _ in cols) + " |")
    print("| Success rate | " + " | ".join(cell(k, "success_rate", True) for k, _ in cols) + " |")
    print()
    print(f"seeds: {[r['seed'] for r in results]}, episodes per seed: {results[0]['ours']['n']}")
    accepted = _expert_acceptance(results)
    for r, share in zip(results, accepted, strict=True):
        seconds = r["seconds"]
        print(
            f"- seed {r['seed']}: best iteration {r['best_iteration']}, "
            f"agreement {100 * r['agreement']:.1f} % (n={r['agreement_n']}), "
            f"accepts {100 * share:.1f} % of fresh expert trajectories, "
            f"adversarial {seconds['adversarial']:.0f} s ({r['seconds_per_iteration']:.0f} s/iteration), "
            f"OOD fine-tune {seconds['finetune_ood']:.0f} s, BC {seconds['bc']:.0f} s; "
            f"formula `{r['formula']}`"
        )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="scratch/bench_nav")
    parser.add_argument("--config", default="examples/configs/adversarial_navigation.yaml")
    parser.add_argument("--demos", type=int, default=1000)
    parser.add_argument("--iterations", type=int, default=0)
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--bc-epochs", type=int, default=100)
    parser.add_argument("--ood-steps", type=int, default=300)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--summarise", nargs="*")
    args = parser.parse_args()
    if args.summarise:
        summarise(args.summarise)
        return
    torch.set_num_threads(args.threads)
    result = run_seed(args)
    print(json.dumps({k: result[k] for k in ("formula", "agreement", "seconds")}))
    for key in ("ours", "bc", "expert", "ours_ood_before_finetune", "ours_ood", "bc_ood"):
        summary = result[key]
        print(
            f"{key:>26}: success {summary['success_rate']:.3f}  robustness {summary['robustness_mean']:+.3f}"
        )


if __name__ == "__main__":
    main()
