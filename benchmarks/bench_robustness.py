"""Exact robustness throughput: stlgan's vectorised monitor against rtamt, side by side.

Two formulas from issue 2, each on the same N seeded random traces of 58 steps and 4 signals
(``p_eg, v_eg, p_ot, v_ot``):

- the self-driving formula of the paper's appendix (``examples/formulas/driving.stl``);
- a nested one, ``G[0,40] F[0,10] (v_eg > 1)``.

stlgan evaluates all N traces in one call (median of several repeats). rtamt, an interpreter over
Python lists, is timed on the first ``--rtamt-n`` traces (one ``evaluate`` per trace, the spec
parsed once), and its values there are compared with stlgan's to 1e-9.

Both wall-clock and CPU (process) time are measured: on a shared machine other processes inflate
wall time, while CPU time counts only the cycles this process used. The load average at the start
is printed so that the figures can be judged.

Usage::

    python benchmarks/bench_robustness.py            # N = 10,000, rtamt on 300
    python benchmarks/bench_robustness.py --n 2000 --rtamt-n 50 --repeats 5   # quick
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from stlgan.formula import parse, parse_file, to_string
from stlgan.formula.robustness import robustness

NAMES = ("p_eg", "v_eg", "p_ot", "v_ot")
STEPS = 58
ROOT = Path(__file__).resolve().parent.parent


def random_traces(n: int, seed: int = 0) -> np.ndarray:
    """``[n, 58, 4]`` float64: positions integrate speeds; speeds are random walks around 0..6."""
    rng = np.random.default_rng(seed)
    speeds = np.clip(
        rng.uniform(0.0, 6.0, size=(n, 1, 2)) + np.cumsum(rng.normal(0, 0.3, (n, STEPS, 2)), 1), -1, 8
    )
    positions = np.cumsum(speeds * 0.1, axis=1) + rng.uniform(0.0, 20.0, size=(n, 1, 2))
    return np.stack([positions[..., 0], speeds[..., 0], positions[..., 1], speeds[..., 1]], axis=-1)


def time_stlgan(formula, signals: np.ndarray, repeats: int) -> tuple[float, float, np.ndarray]:
    """Median wall and CPU seconds of one batched call over all traces, and its result."""
    values = robustness(formula, signals, NAMES)  # warm-up
    wall, cpu = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        robustness(formula, signals, NAMES)
        cpu.append(time.process_time() - start_cpu)
        wall.append(time.perf_counter() - start)
    return statistics.median(wall), statistics.median(cpu), values


def time_rtamt(formula, signals: np.ndarray) -> tuple[float, float, np.ndarray]:
    """Wall and CPU seconds for rtamt to evaluate every trace (spec parsed once), and its values."""
    import rtamt

    spec = rtamt.StlDiscreteTimeSpecification()
    for name in NAMES:
        spec.declare_var(name, "float")
    spec.spec = to_string(formula, "rtamt")
    spec.parse()
    steps = list(range(signals.shape[1]))
    datasets = [
        {"time": steps, **{name: trace[:, d].tolist() for d, name in enumerate(NAMES)}} for trace in signals
    ]
    values = []
    start, start_cpu = time.perf_counter(), time.process_time()
    for dataset in datasets:
        values.append(spec.evaluate(dataset)[0][1])
    cpu = time.process_time() - start_cpu
    return time.perf_counter() - start, cpu, np.array(values, dtype=float)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=10_000, help="traces for stlgan (default 10,000)")
    parser.add_argument("--rtamt-n", type=int, default=300, help="traces for rtamt (default 300)")
    parser.add_argument("--repeats", type=int, default=15, help="timed repeats for stlgan (median)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    args = parser.parse_args()

    signals = random_traces(args.n, args.seed)
    formulas = {
        "driving (appendix)": parse_file(ROOT / "examples" / "formulas" / "driving.stl"),
        "nested G[0,40] F[0,10]": parse("G[0,40] F[0,10] (v_eg > 1)"),
    }
    load = os.getloadavg()[0]
    rows = []
    for label, formula in formulas.items():
        ours_wall, ours_cpu, ours = time_stlgan(formula, signals, args.repeats)
        rtamt_wall, rtamt_cpu, theirs = time_rtamt(formula, signals[: args.rtamt_n])
        deviation = float(np.max(np.abs(ours[: args.rtamt_n] - theirs)))
        rows.append(
            {
                "formula": label,
                "stlgan_traces_per_s": args.n / ours_wall,
                "stlgan_traces_per_cpu_s": args.n / ours_cpu,
                "stlgan_ms_per_call": ours_wall * 1e3,
                "rtamt_traces_per_s": args.rtamt_n / rtamt_wall,
                "rtamt_traces_per_cpu_s": args.rtamt_n / rtamt_cpu,
                "speedup_wall": (args.n / ours_wall) / (args.rtamt_n / rtamt_wall),
                "speedup_cpu": (args.n / ours_cpu) / (args.rtamt_n / rtamt_cpu),
                "max_abs_difference": deviation,
                "agree_1e-9": deviation <= 1e-9,
                "satisfied_fraction": float(np.mean(ours > 0)),
            }
        )
    python = f"Python {platform.python_version()}, numpy {np.__version__}"
    machine = f"{platform.machine()}, {os.cpu_count()} CPUs, {python}"
    if args.json:
        report = {
            "n": args.n,
            "rtamt_n": args.rtamt_n,
            "machine": machine,
            "load_average": load,
            "rows": rows,
        }
        print(json.dumps(report, indent=2))
        return
    print(f"N = {args.n} traces x {STEPS} steps x {len(NAMES)} signals; rtamt on {args.rtamt_n} traces")
    print(f"{machine}; load average {load:.2f} at start")
    print(
        f"{'formula':<24} {'stlgan/s wall':>14} {'stlgan/s cpu':>13} "
        f"{'rtamt/s wall':>13} {'rtamt/s cpu':>12} "
        f"{'ratio wall':>11} {'ratio cpu':>10} {'max |diff|':>10}"
    )
    for row in rows:
        print(
            f"{row['formula']:<24} {row['stlgan_traces_per_s']:>14,.0f} "
            f"{row['stlgan_traces_per_cpu_s']:>13,.0f} "
            f"{row['rtamt_traces_per_s']:>13,.0f} {row['rtamt_traces_per_cpu_s']:>12,.0f} "
            f"{row['speedup_wall']:>10,.0f}x {row['speedup_cpu']:>9,.0f}x {row['max_abs_difference']:>10.1e}"
        )


if __name__ == "__main__":
    main()
