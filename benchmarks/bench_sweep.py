"""What a sweep costs and what it buys: Ray's overhead, and the speed-up of 2 workers over 1.

1. **Overhead.** The same tiny navigation trials run (a) one after another in this process through
   ``stlgan.cli.main`` and (b) as ``stlgan sweep --cpus 1`` (an embedded Ray started by the
   command, one process per trial). Reported: Ray's start-up (``ray.init`` alone, timed in a fresh
   process) and the per-trial overhead ``((b) − (a) − start-up) / trials``.
2. **Speed-up.** Four navigation trials at the example config (1 iteration, 300 demonstrations)
   as ``stlgan sweep --cpus 1`` and ``--cpus 2``: wall-time ratio (aim ≥ 1.7× on 2 cores).

Both are whole-command wall times, so run this on a quiet machine and quote the load average it
prints::

    python benchmarks/bench_sweep.py --out scratch/bench_sweep
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
TINY = {
    "iterations": 1,
    "inference": {"epochs": 2, "batch_size": 16},
    "policy": {
        "steps": 2,
        "batch_size": 8,
        "hidden_size": 8,
        "num_layers": 1,
        "eval_every": 0,
        "eval_size": 8,
    },
}


def _write_sweep(folder: Path, data: Path, config: Path | dict, seeds: int, name: str) -> Path:
    if isinstance(config, dict):
        config_path = folder / f"{name}-config.yaml"
        config_path.write_text(yaml.safe_dump(config))
    else:
        config_path = config
    spec = {
        "command": "adversarial",
        "data": str(data),
        "env": "navigation",
        "config": str(config_path),
        "seeds": seeds,
        "set": {"iterations": 1},
    }
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(spec))
    return path


def _sweep_seconds(sweep_file: Path, out: Path, cpus: int) -> float:
    shutil.rmtree(out, ignore_errors=True)
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "stlgan", "sweep", str(sweep_file), "-o", str(out), "--cpus", str(cpus)],
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    return time.perf_counter() - start


def _in_process_seconds(data: Path, config: Path, seeds: int, out: Path) -> float:
    from stlgan.cli.app import main

    shutil.rmtree(out, ignore_errors=True)
    start = time.perf_counter()
    for seed in range(seeds):
        argv = ["adversarial", str(data), "--env", "navigation", "-c", str(config), "--seed", str(seed)]
        with contextlib.redirect_stderr(io.StringIO()), contextlib.suppress(SystemExit):
            main([*argv, "-o", str(out / f"seed{seed}")])
    return time.perf_counter() - start


def _ray_start_seconds() -> float:
    code = (
        "import time; t = time.perf_counter(); import ray; "
        "ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False, logging_level='ERROR'); "
        "print(time.perf_counter() - t); ray.shutdown()"
    )
    completed = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    return float(completed.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", type=Path, default=ROOT / "scratch" / "bench_sweep")
    parser.add_argument("--tiny-trials", type=int, default=4)
    parser.add_argument("--demos", type=int, default=300)
    args = parser.parse_args()
    os.environ.setdefault("STLGAN_TORCH_THREADS", "1")
    args.out.mkdir(parents=True, exist_ok=True)

    from stlgan.data import save_demonstrations
    from stlgan.envs import get_system

    tiny_data, data = args.out / "nav12.npz", args.out / f"nav{args.demos}.npz"
    save_demonstrations(tiny_data, get_system("navigation").expert(12, np.random.default_rng(3)))
    save_demonstrations(data, get_system("navigation").expert(args.demos, np.random.default_rng(0)))
    load_before = os.getloadavg()

    tiny_config = args.out / "tiny-config.yaml"
    tiny_config.write_text(yaml.safe_dump(TINY))
    tiny_sweep = _write_sweep(args.out, tiny_data, tiny_config, args.tiny_trials, "tiny")
    ray_start = _ray_start_seconds()
    sequential = _in_process_seconds(tiny_data, tiny_config, args.tiny_trials, args.out / "inproc")
    swept = _sweep_seconds(tiny_sweep, args.out / "tiny-sweep", cpus=1)
    per_trial = (swept - sequential - ray_start) / args.tiny_trials

    example = ROOT / "examples" / "configs" / "adversarial_navigation.yaml"
    nav_sweep = _write_sweep(args.out, data, example, 4, "nav4")
    one_worker = _sweep_seconds(nav_sweep, args.out / "nav-1cpu", cpus=1)
    two_workers = _sweep_seconds(nav_sweep, args.out / "nav-2cpu", cpus=2)

    result = {
        "machine": f"{os.cpu_count()} cores",
        "load_average_before": [round(x, 2) for x in load_before],
        "load_average_after": [round(x, 2) for x in os.getloadavg()],
        "ray_start_s": round(ray_start, 2),
        "tiny_trials": args.tiny_trials,
        "tiny_in_process_s": round(sequential, 2),
        "tiny_sweep_1cpu_s": round(swept, 2),
        "per_trial_overhead_s": round(per_trial, 2),
        "nav4_1cpu_s": round(one_worker, 1),
        "nav4_2cpu_s": round(two_workers, 1),
        "speedup_2_over_1": round(one_worker / two_workers, 2),
    }
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
