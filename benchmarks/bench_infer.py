"""`stlgan infer` at the size of the naval-surveillance benchmark: 1,600 traces × 61 steps × 2 signals.

The data is a seeded planted-formula set made with the project's own code (labels by the exact
monitor, :func:`stlgan.formula.robustness`), written with
:func:`stlgan.data.save_demonstrations`: vessels ``(x, y)`` approach a harbour from the open sea;
the planted rule is ::

    G[0,60] (y > 1) & F[30,60] (x < 2)        "stay north of the shoal; be in port by the end"

Positives satisfy it; negatives break it (cross the shoal, arrive late or never), 800 of each.
Each run is ``python -m stlgan infer DATA --json`` at default settings in a fresh process with
``PYTHONPATH`` set to a code tree; with ``--old`` the two trees run interleaved (ratios are the
figure on a shared machine). ``--busy K`` starts K CPU-bound processes (``yes > /dev/null``)
beside every run, as the issue's "two CPU-bound processes" condition.

    python benchmarks/bench_infer.py                        # this tree, quiet machine
    python benchmarks/bench_infer.py --old /path/to/old/tree --rounds 2
    python benchmarks/bench_infer.py --busy 2               # two CPU-bound processes beside it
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

import numpy as np

NAMES = ("x", "y")
HORIZON = 60
PLANTED = "G[0,60] (y > 1) & F[30,60] (x < 2)"


def vessel_traces(rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` smooth tracks ``[n, 61, 2]``: x from the open sea towards 0, y drifting around the shoal."""
    t = np.arange(HORIZON + 1)
    start_x = rng.uniform(8.0, 10.0, size=(n, 1))
    speed = rng.uniform(0.08, 0.3, size=(n, 1))
    x = np.maximum(start_x - speed * t, 0.0) + 0.05 * np.cumsum(rng.normal(size=(n, HORIZON + 1)), 1)
    start_y = rng.uniform(0.8, 4.0, size=(n, 1))
    drift = rng.uniform(-0.04, 0.03, size=(n, 1))
    y = start_y + drift * t + 0.04 * np.cumsum(rng.normal(size=(n, HORIZON + 1)), 1)
    return np.stack([x, y], axis=-1)


def planted_data(seed: int, per_class: int = 800):
    """``(positives, negatives)`` ``[per_class, 61, 2]`` each, labelled by the exact monitor."""
    from stlgan.formula import parse
    from stlgan.formula.semantics import robustness

    formula = parse(PLANTED)
    rng = np.random.default_rng(seed)
    pos: list[np.ndarray] = []
    neg: list[np.ndarray] = []
    while sum(map(len, pos)) < per_class or sum(map(len, neg)) < per_class:
        batch = vessel_traces(rng, 2 * per_class)
        r = robustness(formula, batch, NAMES)
        pos.append(batch[r > 0])
        neg.append(batch[r < 0])
    return np.concatenate(pos)[:per_class], np.concatenate(neg)[:per_class]


def write_data(path: Path, seed: int) -> None:
    from stlgan.data import Demonstrations, save_demonstrations

    pos, neg = planted_data(seed)
    features = np.concatenate([pos, neg])
    labels = np.concatenate([np.ones(len(pos)), -np.ones(len(neg))]).astype(np.int64)
    save_demonstrations(path, Demonstrations(features=features, feature_names=NAMES, labels=labels))


def load_average() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "n/a"


def run_infer(tree: Path, data: Path, busy: int, extra: list[str]) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    env.pop("STLGAN_TORCH_THREADS", None)
    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):  # the command's own thread policy decides
        env.pop(name, None)
    hogs = [subprocess.Popen(["yes"], stdout=subprocess.DEVNULL) for _ in range(busy)]
    try:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        load = load_average()
        start = time.perf_counter()
        done = subprocess.run(
            [sys.executable, "-m", "stlgan", "infer", str(data), "--json", *extra],
            env=env,
            cwd=tree,
            capture_output=True,
            text=True,
            check=False,
        )
        wall = time.perf_counter() - start
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(f"{tree}: exit {done.returncode}\n{done.stderr[-2000:]}")
    result = json.loads(done.stdout)
    return {
        "tree": str(tree),
        "wall_s": round(wall, 2),
        "cpu_s": round(after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime, 2),
        "val_mcr": result["val_mcr"],
        "train_mcr": result["train_mcr"],
        "epochs_run": result.get("epochs_run", result.get("epochs")),
        "best_epoch": result.get("best_epoch"),
        "formula": result["formula"],
        "load_before": load,
        "load_after": load_average(),
        "busy": busy,
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--new", type=Path, default=Path(__file__).resolve().parents[1], help="code tree")
    parser.add_argument("--old", type=Path, help="a second code tree to run interleaved with --new")
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--busy", type=int, default=0, help="CPU-bound processes beside each run")
    parser.add_argument("--seed", type=int, default=0, help="seed of the data")
    parser.add_argument("--data", type=Path, help="write (or reuse) the data here")
    parser.add_argument("--json", type=Path, help="also write every run's record here")
    parser.add_argument("infer_args", nargs="*", help="more `stlgan infer` options (after --)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        data = args.data or Path(scratch) / "vessels.npz"
        if not data.is_file():
            write_data(data, args.seed)
        trees = [("new", args.new)] + ([("old", args.old)] if args.old else [])
        runs = []
        for round_ in range(args.rounds):
            order = trees if round_ % 2 == 0 else trees[::-1]
            for label, tree in order:
                record = {"label": label, **run_infer(tree.resolve(), data, args.busy, args.infer_args)}
                runs.append(record)
                print(
                    f"round {round_} {label}: wall {record['wall_s']:.1f} s, cpu {record['cpu_s']:.1f} s, "
                    f"val MCR {100 * record['val_mcr']:.2f} %, train MCR {100 * record['train_mcr']:.2f} %, "
                    f"epochs {record['epochs_run']} (best {record['best_epoch']}), busy {args.busy}, "
                    f"load {record['load_before']} → {record['load_after']}: {record['formula']}",
                    flush=True,
                )
    if args.old:
        for key in ("wall_s", "cpu_s"):
            old = sum(r[key] for r in runs if r["label"] == "old")
            new = sum(r[key] for r in runs if r["label"] == "new")
            print(f"{key}: old {old:.1f}, new {new:.1f}, ratio old/new {old / new:.2f}")
    if args.json:
        args.json.write_text(json.dumps(runs, indent=1))


if __name__ == "__main__":
    main()
