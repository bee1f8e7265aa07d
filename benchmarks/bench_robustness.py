"""Exact robustness: throughput against rtamt, against the memory-bandwidth bound, and on long traces.

Three measurements, each a mode of this script:

``rtamt`` (default)
    Every formula of :data:`FORMULAS` on the same N seeded random traces of 58 steps and 4
    signals (``p_eg, v_eg, p_ot, v_ot``). stlgan evaluates all N traces in one call (median of
    several repeats); rtamt, an interpreter over Python lists, is timed on the first ``--rtamt-n``
    traces (one ``evaluate`` per trace, the spec parsed once), and its values there are compared
    with stlgan's.

``bandwidth``
    Every formula on 10⁶ traces (1.86 GB of float64), against the memory-bandwidth bound measured
    here, on this machine, in the same process. The bytes a call must move: it reads at least the
    part of the input its value at ``t = 0`` depends on, once (the steps it reads, times all 4
    signals, since the signals of one step share cache lines: 32 bytes per step and trace), and
    writes its result (8 bytes per trace). The streaming bandwidth: the best rate, in bytes per
    CPU second, of numpy moving the same input: reading all of it (``np.max``, ``np.sum``) and
    copying a quarter of it into a buffer allocated and touched beforehand (a copy's read and
    written bytes both counted, as STREAM does). The bound is the longer of the bytes read at the
    best read rate and all the bytes at the copy's rate; the fraction is the bound's time over
    the call's CPU time. ``fraction_cpu_at_copy_rate`` prices every byte at the copy's rate
    instead (about twice the read rate here: reads and writes overlap in a copy, which a
    read-only stream cannot use), a stricter figure reported beside it. The rates and the calls are
    timed in alternating rounds and each takes its best round, so a burst of load on the shared
    machine moves neither alone.

``faults``
    Every formula on one batch of 2,048 traces, called repeatedly: the minor page faults per call
    (after a warm-up call), i.e. fresh memory the call had the kernel map in.

``long``
    Until, bounded and unbounded, on 1,000 traces of 50,001 steps and 4 signals (1.6 GB): the
    peak resident memory of a fresh process that makes the input (in blocks) and calls the
    monitor, as a multiple of the input, and the throughput (median over the calls, the first
    included). ``--against-n`` gives the other checkout fewer traces where its memory would not
    fit (its peak is a fixed multiple of the input, as all its work is one chunk).

Every measurement runs in a fresh subprocess per formula. With ``--against DIR`` each one also
runs with ``PYTHONPATH=DIR`` (another checkout of stlgan, e.g. the code before a change),
interleaved with this tree's, so that both see the same load; the ratios are the figures.
Both wall-clock and CPU (process) time are measured: on a shared machine other processes inflate
wall time, while CPU time counts only the cycles this process got. The load average is printed.

Usage::

    python benchmarks/bench_robustness.py                                   # vs rtamt, N = 10,000
    python benchmarks/bench_robustness.py --mode bandwidth --against ../base
    python benchmarks/bench_robustness.py --mode long --against ../base
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

NAMES = ("p_eg", "v_eg", "p_ot", "v_ot")
STEPS = 58
LONG_STEPS = 50_001
ROOT = Path(__file__).resolve().parent.parent

#: The exact-monitor cases: label → formula text (``@driving`` = examples/formulas/driving.stl).
FORMULAS = {
    "driving (appendix)": "@driving",
    "nested G[0,40] F[0,10]": "G[0,40] F[0,10] (v_eg > 1)",
    "linear, 2 signals": "G[0,50] (p_eg - p_ot > -30) | F[5,40] (v_eg - 0.5*v_ot < 1)",
    "until, bounded": "(v_eg > 0.5) U[5,30] (p_eg - p_ot > 3)",
    "until, unbounded": "(v_eg > 0.5) U (p_eg > 15)",
}
LONG_FORMULAS = {
    "until, bounded [0,1000]": "(v_eg > 0.5) U[0,1000] (p_eg > 15)",
    "until, bounded [10,40000]": "(v_eg > 0.5) U[10,40000] (p_eg > 15)",
    "until, unbounded": "(v_eg > 0.5) U (p_eg > 15)",
}


def random_traces(n: int, seed: int = 0, steps: int = STEPS) -> np.ndarray:
    """``[n, steps, 4]`` float64: positions integrate speeds; speeds are random walks around 0..6.

    Filled in blocks of traces, so that making the input never needs much more memory than it.
    """
    rng = np.random.default_rng(seed)
    out = np.empty((n, steps, 4))
    block = max(1, (1 << 22) // steps)
    for first in range(0, n, block):
        m = min(block, n - first)
        speeds = rng.uniform(0.0, 6.0, size=(m, 1, 2)) + np.cumsum(rng.normal(0, 0.3, (m, steps, 2)), 1)
        speeds = np.clip(speeds, -1, 8)
        positions = np.cumsum(speeds * 0.1, axis=1) + rng.uniform(0.0, 20.0, size=(m, 1, 2))
        out[first : first + m] = np.stack(
            [positions[..., 0], speeds[..., 0], positions[..., 1], speeds[..., 1]], axis=-1
        )
    return out


def load_formula(text: str):
    from stlgan.formula import parse, parse_file

    if text == "@driving":
        return parse_file(ROOT / "examples" / "formulas" / "driving.stl")
    return parse(text)


def steps_read(formula, steps: int) -> int:
    """How many steps of the input the value at t = 0 depends on (first to last step read).

    Computed by this tree's planner in the parent process (a property of the formula, the same
    for every checkout measured).
    """
    from stlgan.formula.evaluator import Needs
    from stlgan.formula.semantics import _plan

    needs = Needs()
    _plan(formula, 0, 0, steps - 1, needs, strict=True)
    reads = needs.reads.values()
    return max(final for _, final in reads) - min(first for first, _ in reads) + 1


def timed_calls(formula, signals: np.ndarray, repeats: int) -> tuple[float, float, np.ndarray]:
    """Median wall and CPU seconds of one call over all traces (after a warm-up), and its result."""
    from stlgan.formula import robustness  # the function in every checkout, before and after

    values = robustness(formula, signals, NAMES)  # warm-up
    wall, cpu = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        robustness(formula, signals, NAMES)
        cpu.append(time.process_time() - start_cpu)
        wall.append(time.perf_counter() - start)
    return statistics.median(wall), statistics.median(cpu), values


class Streaming:
    """The streaming rates of numpy on ``signals``, in bytes per CPU second, best of the rounds.

    ``read``: ``np.max`` and ``np.sum`` over all of ``signals`` (its bytes); ``copy``: a quarter of
    it copied into a buffer allocated and touched here (read and written bytes, as STREAM counts).
    """

    def __init__(self, signals: np.ndarray) -> None:
        self.signals = signals
        flat = signals.reshape(-1)
        self.part = flat[: flat.size // 4]
        self.target = np.empty_like(self.part)
        np.copyto(self.target, self.part)  # page-faulted in here, not in a timed round
        self.rates = {"read_max": 0.0, "read_sum": 0.0, "copy": 0.0}

    def round(self) -> None:
        for name, run, moved in (
            ("read_max", lambda: np.max(self.signals), self.signals.nbytes),
            ("read_sum", lambda: np.sum(self.signals), self.signals.nbytes),
            ("copy", lambda: np.copyto(self.target, self.part), 2 * self.part.nbytes),
        ):
            start = time.process_time()
            run()
            self.rates[name] = max(self.rates[name], moved / max(time.process_time() - start, 1e-9))


def time_rtamt(formula, signals: np.ndarray) -> tuple[float, float, np.ndarray]:
    """Wall and CPU seconds for rtamt to evaluate every trace (spec parsed once), and its values."""
    import rtamt

    from stlgan.formula import to_string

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


# --------------------------------------------------------------------------------------------
# Workers: one measurement in a fresh process


def worker(job: dict) -> dict:
    formula = load_formula(job["formula"])
    if job["mode"] == "rtamt":
        signals = random_traces(job["n"], job["seed"])
        wall, cpu, ours = timed_calls(formula, signals, job["repeats"])
        rtamt_wall, rtamt_cpu, theirs = time_rtamt(formula, signals[: job["rtamt_n"]])
        return {
            "traces_per_s": job["n"] / wall,
            "traces_per_cpu_s": job["n"] / cpu,
            "rtamt_traces_per_s": job["rtamt_n"] / rtamt_wall,
            "rtamt_traces_per_cpu_s": job["rtamt_n"] / rtamt_cpu,
            "max_abs_difference": float(np.max(np.abs(ours[: job["rtamt_n"]] - theirs))),
        }
    if job["mode"] == "bandwidth":
        from stlgan.formula import robustness

        signals = random_traces(job["n"], job["seed"])
        streaming = Streaming(signals)
        robustness(formula, signals, NAMES)  # warm-up
        cpu = wall = math.inf
        for _ in range(job["repeats"]):  # alternating rounds; each quantity takes its best
            streaming.round()
            start, start_cpu = time.perf_counter(), time.process_time()
            robustness(formula, signals, NAMES)
            cpu = min(cpu, time.process_time() - start_cpu)
            wall = min(wall, time.perf_counter() - start)
        read = job["n"] * job["steps_read"] * len(NAMES) * 8
        written = job["n"] * 8
        rates = streaming.rates
        # The call can be no faster than reading its bytes at the best read rate, nor than moving
        # all of its bytes at the copy's rate (read + written bytes per second).
        bound = max(read / max(rates["read_max"], rates["read_sum"]), (read + written) / rates["copy"])
        # Stricter still, and not a rate a read-only stream reached: every byte at the copy's rate.
        copy_bound = (read + written) / rates["copy"]
        return {
            **{f"{name}_GB_per_cpu_s": rate / 1e9 for name, rate in rates.items()},
            "bytes_read": read,
            "bytes_written": written,
            "bound_cpu_ms": bound * 1e3,
            "ms_per_call": wall * 1e3,
            "cpu_ms_per_call": cpu * 1e3,
            "fraction_cpu": bound / cpu,
            "fraction_cpu_at_copy_rate": copy_bound / cpu,
        }
    if job["mode"] == "faults":
        import resource

        from stlgan.formula import robustness

        signals = random_traces(job["n"], job["seed"])
        robustness(formula, signals, NAMES)  # warm-up
        before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        for _ in range(job["repeats"]):
            robustness(formula, signals, NAMES)
        faults = (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / job["repeats"]
        return {"minor_faults_per_call": faults, "faulted_bytes_over_input": faults * 4096 / signals.nbytes}
    # long: peak memory (the process's peak resident size: the input is made in blocks, so before
    # the call it holds little more than the input), then the throughput
    import resource

    from stlgan.formula import robustness

    signals = random_traces(job["n"], job["seed"], LONG_STEPS)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    walls, cpus = [], []
    for repeat in range(max(job["repeats"], 1)):
        start, start_cpu = time.perf_counter(), time.process_time()
        robustness(formula, signals, NAMES, trace=job["trace"])
        cpus.append(time.process_time() - start_cpu)
        walls.append(time.perf_counter() - start)
        if repeat == 0:
            peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    return {
        "input_GB": signals.nbytes / 1e9,
        "peak_rss_over_input_before_call": before / signals.nbytes,
        "peak_rss_over_input": peak / signals.nbytes,
        "traces_per_s": job["n"] / statistics.median(walls),
        "traces_per_cpu_s": job["n"] / statistics.median(cpus),
    }


def run_worker(job: dict, tree: Path | None) -> dict:
    env = dict(os.environ)
    if tree is not None:
        env["PYTHONPATH"] = str(tree)
    out = subprocess.run(
        [sys.executable, __file__, "--worker", json.dumps(job)],
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    if out.returncode != 0:
        raise SystemExit(f"worker failed ({tree or 'this tree'}): {out.stderr.strip()}")
    return json.loads(out.stdout)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mode", choices=("rtamt", "bandwidth", "long", "faults"), default="rtamt")
    parser.add_argument("--n", type=int, help="traces (default 10,000; bandwidth 10^6; long 1,000)")
    parser.add_argument("--rtamt-n", type=int, default=300, help="traces for rtamt (default 300)")
    parser.add_argument(
        "--repeats",
        type=int,
        help="timed repeats (rtamt 15, median; bandwidth 7 rounds, best; long 2; faults 20)",
    )
    parser.add_argument("--trace", action="store_true", help="long mode: the value at every step")
    parser.add_argument("--against", type=Path, help="another stlgan checkout, measured interleaved")
    parser.add_argument("--against-n", type=int, help="traces for the other checkout (default: --n)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        print(json.dumps(worker(json.loads(args.worker))))
        return

    n = args.n or {"rtamt": 10_000, "bandwidth": 1_000_000, "long": 1_000, "faults": 2_048}[args.mode]
    repeats = args.repeats or {"rtamt": 15, "bandwidth": 7, "long": 2, "faults": 20}[args.mode]
    formulas = LONG_FORMULAS if args.mode == "long" else FORMULAS
    trees: dict[str, Path | None] = {"this tree": None}
    if args.against:
        trees["against"] = args.against.resolve()
    load_start = os.getloadavg()
    rows = []
    for label, text in formulas.items():
        job = {
            "mode": args.mode,
            "formula": text,
            "n": n,
            "rtamt_n": args.rtamt_n,
            "repeats": repeats,
            "seed": args.seed,
            "trace": args.trace,
            "steps_read": steps_read(load_formula(text), STEPS),
        }
        row = {"formula": label}
        for name, tree in trees.items():
            row[name] = run_worker({**job, "n": args.against_n or n} if tree else job, tree)
        rows.append(row)
    load_end = os.getloadavg()
    python = f"Python {platform.python_version()}, numpy {np.__version__}"
    machine = f"{platform.machine()}, {os.cpu_count()} CPUs, {python}"
    report = {
        "mode": args.mode,
        "n": n,
        "trees": {name: str(tree or ROOT) for name, tree in trees.items()},
        "machine": machine,
        "load_average_start": load_start,
        "load_average_end": load_end,
        "rows": rows,
    }
    if args.json:
        print(json.dumps(report, indent=2))
        return
    print(f"mode {args.mode}, N = {n}; {machine}")
    print(f"load average {load_start[0]:.2f} at start, {load_end[0]:.2f} at end")
    for name, tree in report["trees"].items():
        print(f"  {name}: {tree}")
    for row in rows:
        print(row["formula"])
        for name in trees:
            cells = ", ".join(
                f"{key} {value:,.3g}" if isinstance(value, float) else f"{key} {value}"
                for key, value in row[name].items()
            )
            print(f"  {name:10s} {cells}")


if __name__ == "__main__":
    main()
