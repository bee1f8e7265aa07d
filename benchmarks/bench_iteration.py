"""Time adversarial iterations of two code trees side by side, interleaved (issue 15, point 1).

Each round runs ``python -m stlgan adversarial`` once per tree (the navigation example config by
default, 300 demonstrations), in alternating order, with ``PYTHONPATH`` set to the tree, and
records the wall time, the CPU time of the child process, the loop's own ``seconds`` per
iteration (from ``metrics.jsonl``) and the load average before and after. On a shared machine
only the ratios of one run are figures; the metrics of both trees are printed so that equal
seeds can be compared.

    python benchmarks/bench_iteration.py --old /path/to/old/tree --new . \\
        --data demos.npz --iterations 1 --rounds 2 --seed 0

Make the data with ``stlgan generate navigation -n 300 --seed 0 -o demos.npz``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def load_average() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "n/a"


def run_once(tree: Path, args: argparse.Namespace, out: Path) -> dict:
    """One ``stlgan adversarial`` run of ``tree``: wall and CPU seconds, per-iteration seconds, metrics."""
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    command = [
        sys.executable, "-m", "stlgan", "adversarial", str(args.data), "--env", args.env,
        "-c", str(args.config), "--iterations", str(args.iterations), "--seed", str(args.seed),
        "-o", str(out), "--json",
    ]  # fmt: skip
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    load_before = load_average()
    start = time.perf_counter()
    done = subprocess.run(command, env=env, cwd=tree, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(f"{tree}: exit {done.returncode}\n{done.stderr[-2000:]}")
    records = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines() if line]
    return {
        "tree": str(tree),
        "wall_s": round(wall, 2),
        "cpu_s": round(after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime, 2),
        "iteration_s": [r["seconds"] for r in records],
        "load_before": load_before,
        "load_after": load_average(),
        "metrics": records,
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--old", type=Path, required=True, help="the code tree to compare against")
    parser.add_argument("--new", type=Path, default=Path(__file__).resolve().parents[1])
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--env", default="navigation")
    parser.add_argument(
        "--config",
        type=Path,
        default=Path(__file__).resolve().parents[1] / "examples/configs/adversarial_navigation.yaml",
    )
    parser.add_argument("--iterations", type=int, default=1)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, help="also write every run's record here")
    args = parser.parse_args()
    args.data, args.config = args.data.resolve(), args.config.resolve()
    runs: list[dict] = []
    with tempfile.TemporaryDirectory() as scratch:
        for round_ in range(args.rounds):
            trees = [("old", args.old), ("new", args.new)]
            if round_ % 2:
                trees.reverse()  # alternate who goes first
            for label, tree in trees:
                record = run_once(tree.resolve(), args, Path(scratch) / f"{label}_{round_}")
                record["label"] = label
                runs.append(record)
                print(
                    f"round {round_} {label}: wall {record['wall_s']:.1f} s, cpu {record['cpu_s']:.1f} s, "
                    f"iterations {record['iteration_s']} s, "
                    f"load {record['load_before']} → {record['load_after']}",
                    flush=True,
                )
    for key in ("wall_s", "cpu_s"):
        old = sum(r[key] for r in runs if r["label"] == "old")
        new = sum(r[key] for r in runs if r["label"] == "new")
        print(f"{key}: old {old:.1f}, new {new:.1f}, ratio old/new {old / new:.2f}")
    old_iter = sum(sum(r["iteration_s"]) for r in runs if r["label"] == "old")
    new_iter = sum(sum(r["iteration_s"]) for r in runs if r["label"] == "new")
    print(
        f"iteration seconds: old {old_iter:.1f}, new {new_iter:.1f}, ratio old/new {old_iter / new_iter:.2f}"
    )
    keys = ("formula", "train_mcr", "val_mcr", "margin", "policy_satisfaction", "success_rate", "dtw_score")
    for label in ("old", "new"):
        last = next(r for r in reversed(runs) if r["label"] == label)
        for record in last["metrics"]:
            print(label, json.dumps({k: record.get(k) for k in ("iteration", *keys)}))
    if args.json:
        args.json.write_text(json.dumps(runs, indent=1))


if __name__ == "__main__":
    main()
