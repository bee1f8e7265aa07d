"""Paper Table 2: rewards of ours, GAIL and the PPO expert on the MuJoCo tasks (needs stlgan[mujoco]).

For each system: the cached PPO expert's 1000 demonstrations (generated with seed 0, or read from
``--demos``), then for each seed

- **ours**: the adversarial loop through the learned dynamics
  (:func:`stlgan.train.learned_dynamics.run_with_learned_dynamics`), its best policy (by DTW of
  real-simulator trajectories to the demonstrations; no reward is used) evaluated in the real
  simulator;
- **GAIL**: :func:`stlgan.train.gail.train_gail` on the same demonstrations;
- **expert**: the PPO expert itself;

each over ``--episodes`` real episodes of 50 steps (the same episode seeds for all three). It
prints the table (mean ± std over all episodes of all seeds, as the paper pools its 5
initialisations), the per-seed means, every learned formula and the wall time of each run, and
writes them as JSON (``--json-out``).

Example (docs/benchmarks.md records the exact commands of each table, one process per seed for
the reacher)::

    python benchmarks/bench_mujoco.py --systems mujoco-pendulum --seeds 0 1 2 --iterations 2 --rounds 2
    python benchmarks/bench_mujoco.py --systems mujoco-reacher --seeds 0 --loop accumulate \
        --iterations 1 --rounds 8 --policy-steps 300 --control-weight 1 --objective mean
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

#: ``--loop``: the paper's adversarial loop, or the counterexample-guided one (docs/training.md)
LOOPS: dict[str, dict[str, Any]] = {
    "paper": {"accumulate_formulas": False, "selection": "dtw", "policy_objective": "network"},
    "accumulate": {"accumulate_formulas": True, "selection": "last", "policy_objective": "formula"},
}


def _stats(values: list[float] | np.ndarray) -> str:
    values = np.asarray(values, dtype=np.float64)
    return f"{values.mean():.2f} ± {values.std():.2f}"


def _demos(system: Any, path: str | None, n: int) -> Any:
    from stlgan.data import load_demonstrations, save_demonstrations
    from stlgan.envs.generate import generate_demonstrations

    if path and Path(path).exists():
        return load_demonstrations(path)
    demos = generate_demonstrations(system, n, seed=0)
    if path:
        save_demonstrations(path, demos)
    return demos


def run_system(name: str, args: argparse.Namespace) -> dict[str, Any]:
    from stlgan.config import LearnedDynamicsConfig
    from stlgan.envs import get_system
    from stlgan.envs.mujoco_expert import expert_episodes
    from stlgan.envs.mujoco_expert_cache import get_expert
    from stlgan.nn.policy import load_policy
    from stlgan.runs import iteration_dir
    from stlgan.train.adversarial import AdversarialConfig
    from stlgan.train.gail import train_gail
    from stlgan.train.learned_dynamics import run_with_learned_dynamics

    system = get_system(name)
    demos_path = None if args.demos_dir is None else str(Path(args.demos_dir) / f"{name}.npz")
    demos = _demos(system, demos_path, args.n_demos)
    expert, _ = get_expert(name)
    config = AdversarialConfig(
        iterations=args.iterations,
        inference={"epochs": args.tlinet_epochs},
        policy={
            "steps": args.policy_steps,
            "batch_size": args.batch_size,
            "control_weight": args.control_weight,
            "objective": args.objective,
            "margin": args.margin,
            "expert_quantile": args.expert_quantile,
        },
        conjunct_coverage=args.conjunct_coverage,
        tighten_conjuncts=args.tighten_conjuncts,
        rollouts_per_iteration=args.rollouts,
        random_negatives=args.rollouts,
        **LOOPS[args.loop],
    )
    out: dict[str, Any] = {"system": name, "seeds": {}, "config": config.to_dict()}
    pooled: dict[str, list[float]] = {"ours": [], "gail": [], "expert": []}
    for seed in args.seeds:
        torch.manual_seed(seed)
        eval_seed = 1_000_000 + 10_000 * seed
        row: dict[str, Any] = {}
        if "ours" in args.methods:
            started = time.perf_counter()
            fresh = get_system(name)  # its own dynamics model per seed
            with tempfile.TemporaryDirectory(prefix="bench-mujoco-") as tmp:
                run_dir = Path(args.runs_dir or tmp) / f"{name}-seed{seed}"
                result = run_with_learned_dynamics(
                    fresh,
                    demos,
                    run_dir,
                    config=config,
                    seed=seed,
                    settings=LearnedDynamicsConfig(
                        rounds=args.rounds,
                        real_rollouts=args.real_rollouts,
                        dynamics_epochs=args.dynamics_epochs,
                        selection_episodes=args.selection_episodes,
                        exploration_episodes=args.exploration_episodes,
                    ),
                )
                best = result["best_iteration"]
                policy, _ = load_policy(iteration_dir(run_dir, best) / "policy.pt")
            train_seconds = time.perf_counter() - started
            rewards, _, _ = fresh.evaluate_in_simulator(policy, args.episodes, eval_seed)
            row["ours"] = {
                "reward_mean": float(rewards.mean()),
                "reward_std": float(rewards.std()),
                "formula": result["best"]["formula"],
                "best_iteration": best,
                "train_seconds": round(train_seconds, 1),
                "dynamics": result["dynamics"],
                "simulator_selection": result["simulator_selection"],
            }
            pooled["ours"] += rewards.tolist()
        if "gail" in args.methods:
            started = time.perf_counter()
            gail_policy, metrics = train_gail(system, demos, timesteps=args.gail_steps, seed=seed)
            rewards = expert_episodes(gail_policy, args.episodes, system.horizon, eval_seed).returns
            row["gail"] = {
                "reward_mean": float(rewards.mean()),
                "reward_std": float(rewards.std()),
                "timesteps": metrics["timesteps"],
                "train_seconds": round(time.perf_counter() - started, 1),
            }
            pooled["gail"] += rewards.tolist()
        rewards = expert_episodes(expert, args.episodes, system.horizon, eval_seed).returns
        row["expert"] = {"reward_mean": float(rewards.mean()), "reward_std": float(rewards.std())}
        pooled["expert"] += rewards.tolist()
        out["seeds"][str(seed)] = row
        out["table"] = {k: _stats(v) for k, v in pooled.items() if v}
        if args.json_out:  # partial results survive an interrupted benchmark
            Path(args.json_out).with_suffix(f".{name}.partial.json").write_text(
                json.dumps(out, indent=2) + "\n"
            )
        print(
            f"[{name} seed {seed}] " + json.dumps({k: v.get("reward_mean") for k, v in row.items()}),
            flush=True,
        )
    out["table"] = {k: _stats(v) for k, v in pooled.items() if v}
    out["expert_info"] = expert.info
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--systems", nargs="+", default=["mujoco-pendulum", "mujoco-reacher"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--methods", nargs="+", default=["ours", "gail"], choices=["ours", "gail"])
    parser.add_argument("--episodes", type=int, default=1000, help="evaluation episodes per seed")
    parser.add_argument("--n-demos", type=int, default=1000)
    parser.add_argument("--demos-dir", default=None, help="read/write the demonstrations here")
    parser.add_argument("--iterations", type=int, default=2, help="adversarial iterations per round")
    parser.add_argument("--rounds", type=int, default=2, help="dynamics refits (rounds)")
    parser.add_argument("--loop", choices=sorted(LOOPS), default="paper")
    parser.add_argument("--tlinet-epochs", type=int, default=100)
    parser.add_argument("--policy-steps", type=int, default=150)
    parser.add_argument("--batch-size", type=int, default=128)
    parser.add_argument("--control-weight", type=float, default=0.0, help="policy.control_weight")
    parser.add_argument(
        "--objective", choices=["hinge", "mean", "expert"], default="hinge", help="policy.objective"
    )
    parser.add_argument("--expert-quantile", type=float, default=0.5, help="policy.expert_quantile")
    parser.add_argument("--margin", type=float, default=0.1, help="policy.margin (hinge)")
    parser.add_argument("--conjunct-coverage", type=float, default=None, help="conjunct_coverage")
    parser.add_argument("--tighten-conjuncts", action="store_true", help="tighten_conjuncts")
    parser.add_argument("--rollouts", type=int, default=500, help="negatives added per iteration")
    parser.add_argument("--real-rollouts", type=int, default=200)
    parser.add_argument("--dynamics-epochs", type=int, default=30)
    parser.add_argument(
        "--exploration-episodes",
        type=int,
        default=200,
        help="random-control real episodes in every dynamics fit",
    )
    parser.add_argument(
        "--selection-episodes",
        type=int,
        default=200,
        help="choose the best iteration by real-simulator DTW from this many demonstrations' "
        "first states (0: the loop's DTW through the learned model)",
    )
    parser.add_argument(
        "--gail-steps", type=int, default=None, help="default: stlgan.train.gail.GAIL_TIMESTEPS"
    )
    parser.add_argument(
        "--runs-dir", default=None, help="keep ours' run folders here (default: a temporary folder)"
    )
    parser.add_argument("--json-out", default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)

    results = []
    for name in args.systems:
        started = time.perf_counter()
        result = run_system(name, args)
        result["wall_seconds"] = round(time.perf_counter() - started, 1)
        results.append(result)
        if args.json_out:
            Path(args.json_out).write_text(json.dumps(results, indent=2) + "\n")

    print("\nTable 2 (reward over 50 steps, mean ± std over all episodes of all seeds)")
    print(f"{'task':<18}{'ours':>18}{'GAIL':>18}{'expert':>18}")
    for result in results:
        t = result["table"]
        cells = "".join(f"{t.get(k, '-'):>18}" for k in ("ours", "gail", "expert"))
        print(f"{result['system']:<18}{cells}")
    for result in results:
        print(f"\n{result['system']} (wall {result['wall_seconds']} s)")
        for seed, row in result["seeds"].items():
            parts = [
                f"{k} {v['reward_mean']:.2f}" + (f" ({v['train_seconds']} s)" if "train_seconds" in v else "")
                for k, v in row.items()
            ]
            print(f"  seed {seed}: " + ", ".join(parts))
            if "ours" in row:
                print(f"    formula: {row['ours']['formula']}")


if __name__ == "__main__":
    main()
