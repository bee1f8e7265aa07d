"""Wide formulas: parse and ``edit.simplify`` time of one code tree against another, side by side.

Each measurement runs in a fresh process (``PYTHONPATH`` set to the tree), the two trees
alternating, so a burst of load on the machine hits both alike. The formula is a conjunction of
``--conjuncts`` predicates ``(x_k < i)``; the old ``simplify`` kept its operands in a list and was
quadratic in their number, the new one is linear.

    python benchmarks/bench_formula_edits.py --old /work/wt/base --new . --conjuncts 2000 --rounds 3
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

_MEASURE = r"""
import json, sys, time
from stlgan.formula.parser import parse
from stlgan.formula.edit import simplify
parse("true")  # the parser tables, built once, are not what is measured
text = " & ".join(f"(x_{i % 7} < {i})" for i in range(int(sys.argv[1])))
started = time.perf_counter(); formula = parse(text); parsed = time.perf_counter()
simplify(formula); done = time.perf_counter()
import stlgan
print(json.dumps({"parse": parsed - started, "simplify": done - parsed, "tree": stlgan.__file__}))
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old", type=Path, required=True, help="the tree to compare against")
    parser.add_argument("--new", type=Path, default=Path(__file__).resolve().parents[1])
    parser.add_argument("--conjuncts", type=int, default=2000)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    results: dict[str, list[dict[str, float]]] = {"old": [], "new": []}
    for _ in range(args.rounds):
        for name, tree in (("old", args.old), ("new", args.new)):
            env = {**os.environ, "PYTHONPATH": str(tree.resolve()), "OMP_NUM_THREADS": "1"}
            done = subprocess.run(
                [sys.executable, "-c", _MEASURE, str(args.conjuncts)],
                capture_output=True,
                text=True,
                env=env,
                cwd=tree,  # `python -c` imports from its working folder first
                check=True,
            )
            results[name].append(json.loads(done.stdout))
    print(f"{args.conjuncts} conjuncts, {args.rounds} rounds; load average {os.getloadavg()[0]:.1f}")
    for name, rows in results.items():
        parse_times = ", ".join(f"{row['parse']:.2f}" for row in rows)
        simplify_times = ", ".join(f"{row['simplify']:.4f}" for row in rows)
        print(f"{name} ({rows[0]['tree']}): parse {parse_times} s; simplify {simplify_times} s")


if __name__ == "__main__":
    main()
