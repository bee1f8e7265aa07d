"""Paper Table 2 for a finished MuJoCo sweep: ours beside GAIL and the PPO expert (needs stlgan[mujoco]).

"Ours" is a sweep (examples/sweeps/pendulum.yaml, examples/sweeps/reacher.yaml: ``stlgan
adversarial`` at the system's defaults, one trial per seed, each policy evaluated by the
follow-up ``stlgan evaluate … -n 1000 --seed 1000000`` in the real simulator). What the sweep
cannot run is the baselines, and this step adds them on the same episodes:

- **GAIL** (:func:`stlgan.train.gail.train_gail`), trained per seed of the sweep on the sweep's
  own demonstrations, cached as ``SWEEP_DIR/baselines/gail-seed<S>.json`` (a re-run reuses it);
- **the PPO expert** that made the demonstrations (the cached expert, ``$STLGAN_CACHE``).

It prints the rewards per seed and pooled over every episode of every seed (mean ± std, as the
paper pools its initialisations), the learned formulas' sizes, and writes it all as JSON::

    stlgan sweep examples/sweeps/pendulum.yaml -o sweeps/pendulum --cpus 2
    python benchmarks/bench_mujoco.py sweeps/pendulum [--gail-steps N] [--json-out table.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np


def pooled(rows: list[dict[str, float]]) -> tuple[float, float]:
    """Mean and std over all episodes of rows ``{"reward_mean", "reward_std", "n"}`` (population std)."""
    n = np.array([r["n"] for r in rows], dtype=np.float64)
    mean = np.array([r["reward_mean"] for r in rows])
    std = np.array([r["reward_std"] for r in rows])
    total = float((n * mean).sum() / n.sum())
    second = float((n * (std**2 + mean**2)).sum() / n.sum())
    return total, float(np.sqrt(max(second - total**2, 0.0)))


def _trials(sweep_dir: Path) -> list[dict[str, Any]]:
    """The sweep's finished trials: seed, system, data, our evaluation and formula size."""
    from stlgan.sweep import trial_metrics

    trials = []
    for trial in trial_metrics(sweep_dir):
        record = json.loads((sweep_dir / "trials" / f"{trial.id}.json").read_text())
        argv = record["argv"]
        evaluation = (record.get("after") or {}).get("eval") or {}
        if "reward_mean" not in evaluation:
            print(f"{trial.id}: no eval follow-up with a reward, skipped", file=sys.stderr)
            continue
        trials.append(
            {
                "id": trial.id,
                "seed": trial.seed,
                "system": argv[argv.index("--env") + 1],
                "data": argv[1],
                "ours": {k: evaluation[k] for k in ("n", "reward_mean", "reward_std")},
                "conjuncts": trial.metrics.get("conjuncts"),
                "predicates": trial.metrics.get("predicates"),
                "formula": ((record.get("result") or {}).get("best") or {}).get("formula"),
            }
        )
    return trials


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("sweep_dir", type=Path, help="a finished pendulum or reacher sweep")
    parser.add_argument("--episodes", type=int, default=1000, help="as the sweep's eval follow-up")
    parser.add_argument("--eval-seed", type=int, default=1_000_000, help="as the sweep's eval follow-up")
    parser.add_argument("--gail-steps", type=int, default=None, help="default: GAIL_TIMESTEPS")
    parser.add_argument("--no-gail", action="store_true", help="only ours and the expert")
    parser.add_argument("--json-out", type=Path, default=None)
    args = parser.parse_args()

    import torch

    from stlgan.data import load_demonstrations
    from stlgan.envs import get_system
    from stlgan.envs.mujoco_expert import expert_episodes
    from stlgan.envs.mujoco_expert_cache import get_expert
    from stlgan.train.gail import train_gail

    torch.set_num_threads(1)
    trials = _trials(args.sweep_dir)
    if not trials:
        raise SystemExit(f"error: {args.sweep_dir}: no finished trial with an eval follow-up")
    name = trials[0]["system"]
    system = get_system(name)
    expert, _ = get_expert(name)
    returns = expert_episodes(expert, args.episodes, system.horizon, args.eval_seed).returns
    expert_row = {"n": len(returns), "reward_mean": float(returns.mean()), "reward_std": float(returns.std())}
    cache = args.sweep_dir / "baselines"
    for trial in trials:
        trial["expert"] = expert_row  # the same episodes for every seed, as the sweep's evaluation
        if args.no_gail:
            continue
        path = cache / f"gail-seed{trial['seed']}.json"
        if path.is_file():
            trial["gail"] = json.loads(path.read_text())
            continue
        started = time.perf_counter()
        demos = load_demonstrations(trial["data"])
        policy, metrics = train_gail(system, demos, timesteps=args.gail_steps, seed=trial["seed"])
        rewards = expert_episodes(policy, args.episodes, system.horizon, args.eval_seed).returns
        trial["gail"] = {
            "n": len(rewards),
            "reward_mean": float(rewards.mean()),
            "reward_std": float(rewards.std()),
            "timesteps": metrics["timesteps"],
            "train_seconds": round(time.perf_counter() - started, 1),
        }
        cache.mkdir(exist_ok=True)
        path.write_text(json.dumps(trial["gail"], indent=1) + "\n")
        print(f"{trial['id']}: GAIL {trial['gail']['reward_mean']:.2f}", file=sys.stderr)

    methods = [m for m in ("ours", "gail", "expert") if all(m in t for t in trials)]
    print(f"{name}: reward over {system.horizon} steps, {args.episodes} episodes per seed")
    print("| | " + " | ".join(f"seed {t['seed']}" for t in trials) + " | pooled (mean ± std) |")
    print("|---|" + "---|" * (len(trials) + 1))
    for method in methods:
        mean, std = pooled([t[method] for t in trials])
        cells = " | ".join(f"{t[method]['reward_mean']:.2f}" for t in trials)
        print(f"| {method} | {cells} | {mean:.2f} ± {std:.2f} |")
    sizes = " | ".join(f"{t['conjuncts']:.0f} / {t['predicates']:.0f}" for t in trials)
    print(f"| ours: conjuncts / predicates | {sizes} | |")
    for trial in trials:
        print(f"- seed {trial['seed']}: `{trial['formula']}`")
    if args.json_out:
        table = {m: dict(zip(("mean", "std"), pooled([t[m] for t in trials]), strict=True)) for m in methods}
        args.json_out.write_text(json.dumps({"system": name, "trials": trials, "pooled": table}, indent=1))


if __name__ == "__main__":
    main()
