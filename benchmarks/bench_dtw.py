"""The DTW selection score: tslearn's ways of computing it against the batched recursion.

The adversarial loop scores each iteration's policy by ``−Σ_i DTW(x^{i,π}, x^i)`` over the expert
demonstrations (300 navigation pairs of 25 × 3 by default). Each way runs in a fresh process, so
that one-time costs (imports, numba's just-in-time compilation) count as they do in a run:

- ``tslearn import``: ``import tslearn.metrics`` alone (it imports scikit-learn, scipy, numba);
- ``tslearn pytorch, per pair``: what the loop called before (``dtw(x, y, be="pytorch")`` per pair);
- ``tslearn numba, per pair``: ``dtw(x, y)``, compiled on its first call in each process;
- ``tslearn cdist_dtw``: tslearn's one batched call, which computes all N² pairs (numba);
- ``stlgan paired_dtw``: :func:`stlgan.evaluate.paired_dtw`, one anti-diagonal recursion for all
  pairs; its values are compared with tslearn's (bit for bit).

    python benchmarks/bench_dtw.py [--pairs 300] [--length 25] [--dims 3]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

WORKER = r"""
import json, sys, time
t0 = time.process_time()
import numpy as np, torch
torch.set_num_threads(1)
way, n, length, dims = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
rng = np.random.default_rng(0)
a, b = rng.normal(size=(n, length, dims)) * 3, rng.normal(size=(n, length, dims)) * 3
start = time.process_time()
if way == "import":
    import tslearn.metrics
    values = None
elif way == "pytorch":
    from tslearn.metrics import dtw
    at, bt = torch.from_numpy(a), torch.from_numpy(b)
    values = [float(dtw(x, y, be="pytorch")) for x, y in zip(at, bt)]
elif way == "numba":
    from tslearn.metrics import dtw
    values = [float(dtw(x, y)) for x, y in zip(a, b)]
elif way == "cdist":
    from tslearn.metrics import cdist_dtw
    values = np.diag(cdist_dtw(a, b)).tolist()
else:
    from stlgan.evaluate import paired_dtw
    values = paired_dtw(a, b).tolist()
print(json.dumps({"way": way, "cpu_s": time.process_time() - start, "values": values}))
"""

LABELS = {
    "import": "tslearn import",
    "pytorch": "tslearn pytorch, per pair",
    "numba": "tslearn numba, per pair (incl. compilation)",
    "cdist": "tslearn cdist_dtw, all N² pairs (incl. compilation)",
    "stlgan": "stlgan paired_dtw",
}


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--pairs", type=int, default=300)
    parser.add_argument("--length", type=int, default=25)
    parser.add_argument("--dims", type=int, default=3)
    args = parser.parse_args()
    root = Path(__file__).resolve().parents[1]
    results = {}
    for way in LABELS:
        done = subprocess.run(
            [sys.executable, "-c", WORKER, way, str(args.pairs), str(args.length), str(args.dims)],
            capture_output=True,
            text=True,
            check=True,
            cwd=root,
            env={"PYTHONPATH": str(root), "OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"},
        )
        results[way] = json.loads(done.stdout)
    ours = results["stlgan"]["values"]
    for way, label in LABELS.items():
        values = results[way]["values"]
        same = (
            ""
            if values is None
            else f", max |Δ| vs stlgan {max(abs(x - y) for x, y in zip(values, ours, strict=True)):.1e}"
        )
        print(f"{label:55s} {results[way]['cpu_s']:8.3f} s CPU{same}")


if __name__ == "__main__":
    main()
