"""Start-up time of ``stlgan fmt`` against ``python -c pass``, and in-process parse/print speed.

``stlgan fmt`` must not import torch, so a shell pipeline of formula commands starts fast. This
prints, for each command over ``--runs`` fresh processes run round-robin (so that a burst of load
on the machine hits every command alike), the median wall time and the median CPU time of the
child process (user + system, the kernel's accounting of that one process through ``wait4``, to
the microsecond: on a shared machine it counts only the cycles the process got), each also as a
multiple of ``python -c pass``.

With ``--against DIR`` (repeatable) the stlgan commands also run with ``PYTHONPATH=DIR`` (another
checkout, e.g. the code before a change), interleaved with this tree's.

Run when the machine is quiet::

    python benchmarks/bench_startup.py --runs 15 --against ../base
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DRIVING = ROOT / "examples" / "formulas" / "driving.stl"
NEUTRAL = Path(tempfile.gettempdir())  # a folder with no stlgan package in it


def commands(against: Sequence[Path] = ()) -> dict[str, tuple[list[str], dict[str, str]]]:
    """Label → (argv, environment) of every timed command.

    They run from a neutral folder: ``python -m`` puts the current folder first on ``sys.path``,
    which would shadow ``PYTHONPATH``. Each checkout of ``against`` is labelled by its folder's
    name (``[base]``).
    """
    python = sys.executable
    here = {**os.environ, "PYTHONPATH": str(ROOT)}
    stlgan = {
        "stlgan --help (CLI alone)": [python, "-m", "stlgan", "--help"],
        "stlgan fmt driving.stl": [python, "-m", "stlgan", "fmt", str(DRIVING)],
        "stlgan edit driving.stl --simplify": [python, "-m", "stlgan", "edit", str(DRIVING), "--simplify"],
    }
    table = {"python -c pass": ([python, "-c", "pass"], here)}
    for label, argv in stlgan.items():
        table[label] = (argv, here)
        for other in against:
            table[f"{label} [{other.name}]"] = (argv, {**os.environ, "PYTHONPATH": str(other)})
    table["python -c 'import torch' (reference)"] = ([python, "-c", "import torch"], here)
    return table


def compile_bytecode(trees: Sequence[Path]) -> None:
    """Write the ``.pyc`` files of every tree's ``stlgan`` package, as ``pip install`` does.

    Without them (a checkout run under ``PYTHONDONTWRITEBYTECODE``, as some shells and containers
    set) every start compiles stlgan's sources again, about 40 ms that no installed copy pays.
    """
    for tree in trees:
        subprocess.run([sys.executable, "-m", "compileall", "-q", str(tree / "stlgan")], check=True)


def time_processes(runs: int, against: Sequence[Path] = ()) -> dict[str, list[tuple[float, float]]]:
    """Label → [(wall seconds, child CPU seconds)] over ``runs`` round-robin rounds."""
    table = commands(against)
    timings: dict[str, list[tuple[float, float]]] = {name: [] for name in table}
    for _ in range(runs):
        for name, (argv, env) in table.items():
            start = time.perf_counter()
            child = subprocess.Popen(argv, stdout=subprocess.DEVNULL, cwd=NEUTRAL, env=env)
            _, status, usage = os.wait4(child.pid, 0)  # this child's own CPU time, in microseconds
            wall = time.perf_counter() - start
            child.returncode = os.waitstatus_to_exitcode(status)
            if child.returncode:
                raise subprocess.CalledProcessError(child.returncode, argv)
            timings[name].append((wall, usage.ru_utime + usage.ru_stime))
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
    parser.add_argument(
        "--against",
        type=Path,
        action="append",
        default=[],
        help="another stlgan checkout, timed interleaved (repeatable; labelled by its folder's name)",
    )
    args = parser.parse_args()

    print(
        f"machine: {platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}; "
        f"load average {os.getloadavg()[0]:.2f} at start"
    )
    trees = [path.resolve() for path in args.against]
    compile_bytecode([ROOT, *trees])
    timings = time_processes(args.runs, trees)
    base_wall = statistics.median(w for w, _ in timings["python -c pass"])
    base_cpu = statistics.median(c for _, c in timings["python -c pass"])
    print(
        f"\n{'command':48s} {'wall ms':>8s} {'min':>6s} {'max':>6s} {'× pass':>7s} "
        f"{'cpu ms':>7s} {'× pass':>7s}"
    )
    for name, values in timings.items():
        walls, cpus = [w for w, _ in values], [c for _, c in values]
        wall, cpu = statistics.median(walls), statistics.median(cpus)
        print(
            f"{name:48s} {wall * 1e3:8.0f} {min(walls) * 1e3:6.0f} {max(walls) * 1e3:6.0f} "
            f"{wall / base_wall:7.2f} {cpu * 1e3:7.0f} {cpu / base_cpu:7.2f}"
        )
    print(f"load average {os.getloadavg()[0]:.2f} at end")
    per_parse, per_print = time_in_process(args.repeats)
    print(
        f"\nin process, driving formula: parse {per_parse * 1e6:.0f} µs, ascii print {per_print * 1e6:.0f} µs"
    )


if __name__ == "__main__":
    main()
