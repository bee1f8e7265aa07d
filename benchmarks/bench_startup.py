"""Start-up time of ``stlgan fmt`` against ``python -c pass``, and in-process parse/print speed.

``stlgan fmt`` must not import torch, so a shell pipeline of formula commands starts fast. This
prints the median wall time (and the spread) of each command over ``--runs`` fresh processes, run
round-robin so that a burst of load on the machine hits every command alike.

Run when the machine is quiet::

    python benchmarks/bench_startup.py --runs 15
"""

from __future__ import annotations

import argparse
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DRIVING = ROOT / "examples" / "formulas" / "driving.stl"


def commands() -> dict[str, list[str]]:
    python = sys.executable
    return {
        "python -c pass": [python, "-c", "pass"],
        "stlgan --help (CLI alone)": [python, "-m", "stlgan", "--help"],
        "stlgan fmt driving.stl": [python, "-m", "stlgan", "fmt", str(DRIVING)],
        "stlgan edit driving.stl --simplify": [python, "-m", "stlgan", "edit", str(DRIVING), "--simplify"],
        "python -c 'import torch' (reference)": [python, "-c", "import torch"],
    }


def time_processes(runs: int) -> dict[str, list[float]]:
    timings: dict[str, list[float]] = {name: [] for name in commands()}
    for _ in range(runs):
        for name, argv in commands().items():
            start = time.perf_counter()
            subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, cwd=ROOT)
            timings[name].append(time.perf_counter() - start)
    return timings


def time_in_process(repeats: int) -> tuple[float, float]:
    """Seconds per parse and per ascii print of the driving formula (after the parser is built)."""
    from stlgan.formula import parse, to_string

    text = DRIVING.read_text()
    formula = parse(text)  # builds and caches the LALR tables
    start = time.perf_counter()
    for _ in range(repeats):
        parse(text)
    per_parse = (time.perf_counter() - start) / repeats
    start = time.perf_counter()
    for _ in range(repeats):
        to_string(formula)
    per_print = (time.perf_counter() - start) / repeats
    return per_parse, per_print


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=15, help="fresh processes per command (>= 10)")
    parser.add_argument("--repeats", type=int, default=2000, help="in-process parse/print repetitions")
    args = parser.parse_args()

    print(
        f"machine: {platform.machine()}, {platform.processor() or 'cpu'}, Python {platform.python_version()}"
    )
    timings = time_processes(args.runs)
    baseline = statistics.median(timings["python -c pass"])
    print(f"\n{'command':40s} {'median ms':>10s} {'min ms':>8s} {'max ms':>8s} {'- baseline':>11s}")
    for name, values in timings.items():
        median = statistics.median(values)
        print(
            f"{name:40s} {median * 1e3:10.1f} {min(values) * 1e3:8.1f} {max(values) * 1e3:8.1f} "
            f"{(median - baseline) * 1e3:+10.1f}"
        )
    per_parse, per_print = time_in_process(args.repeats)
    print(
        f"\nin process, driving formula: parse {per_parse * 1e6:.0f} µs, ascii print {per_print * 1e6:.0f} µs"
    )


if __name__ == "__main__":
    main()
