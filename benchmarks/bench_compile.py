"""Forward+backward throughput of compiled formulas, side by side with stlcg++ in one run.

For each formula, both implementations evaluate the smooth robustness at t = 0 of the same traces,
and backpropagate ``sum(r̃)`` to the signals (the gradient a policy climbs). Figures are traces per
second (best of ``--repeats`` timed passes over all traces, after one warm-up pass). It also checks
that both agree exactly in hard mode (stlcg++ ``approx_method="true"``) and reports how often each
smooth value has the sign of the exact robustness (stlgan's is sound: always).

stlcg++ evaluates one signal ``[T, D]`` at a time; it is batched here with ``torch.func.vmap``, as
its documentation suggests. Its smooth max is ``softmax(temperature·x)·x`` (not scale-normalised);
we give it ``temperature = β`` of stlgan's sparse softmax.

Usage::

    python benchmarks/bench_compile.py                 # N = 10,000, 58 steps, 4 signals, 1 thread
    python benchmarks/bench_compile.py --n 1000 --repeats 1 --threads 2
"""

from __future__ import annotations

import argparse
import platform
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from stlgan.formula.ast import Always, And, Eventually, Formula, Not, Or, Predicate, Until
from stlgan.formula.parser import parse, parse_file
from stlgan.formula.semantics import robustness
from stlgan.nn.compile import compile_formula

FEATURES = ("v_eg", "v_ot", "d_ped", "a_eg")
ROOT = Path(__file__).resolve().parents[1]


def make_traces(n: int, length: int, seed: int) -> np.ndarray:
    """Smooth random-walk speeds around 0..6 (both verdicts of both formulas occur), ``[n, length, 4]``."""
    rng = np.random.default_rng(seed)
    start = rng.uniform(0.0, 6.0, size=(n, 1, len(FEATURES)))
    steps = rng.normal(0.0, 0.3, size=(n, length, len(FEATURES)))
    return start + np.cumsum(steps, axis=1)


def to_stlcgpp(formula: Formula, names: tuple[str, ...]):
    """The same formula built from stlcg++'s classes (linear predicates, binary ∧/∨ folded)."""
    import stlcgpp.formula as S

    column = {name: i for i, name in enumerate(names)}

    def build(node: Formula):
        match node:
            case Predicate(terms=terms, bound=bound):
                pairs = [(float(c), column[name]) for c, name in terms]
                label = " + ".join(f"{c}*{names[i]}" for c, i in pairs)
                pred = S.Predicate(label, lambda s, pairs=pairs: sum(c * s[..., i] for c, i in pairs))
                return S.GreaterThan(pred, bound) if node.is_greater else S.LessThan(pred, bound)
            case Not(child=child):
                return S.Negation(build(child))
            case And(operands=ops) | Or(operands=ops):
                kind = S.And if isinstance(node, And) else S.Or
                result = build(ops[0])
                for op in ops[1:]:
                    result = kind(result, build(op))
                return result
            case Always(child=child, interval=i) | Eventually(child=child, interval=i):
                kind = S.Always if isinstance(node, Always) else S.Eventually
                return kind(build(child), interval=None if i is None else [i.start, i.end])
            case Until(left=left, right=right, interval=i):
                return S.Until(build(left), build(right), interval=None if i is None else [i.start, i.end])
        raise TypeError(f"not supported in this benchmark: {type(node).__name__}")

    return build(formula)


def throughput(
    evaluate: Callable[[torch.Tensor], torch.Tensor], traces: torch.Tensor, chunks: list[int], repeats: int
) -> tuple[float, float, int, torch.Tensor]:
    """Forward + backward (gradient w.r.t. the signals) over all traces, at its best chunk size.

    Returns:
        ``(wall traces/s, CPU traces/s, best chunk, values)``: the best of ``repeats`` timed passes
        (after one warm-up pass) at each chunk size, and the best chunk size by wall time. CPU
        time (this process only) is less sensitive to other load on a shared machine.
    """

    def one_pass(chunk: int) -> torch.Tensor:
        values = []
        for begin in range(0, len(traces), chunk):
            x = traces[begin : begin + chunk].clone().requires_grad_(True)
            out = evaluate(x)
            out.sum().backward()
            if x.grad is None or not torch.isfinite(x.grad).all():
                raise RuntimeError("no finite gradient reached the signals")
            values.append(out.detach())
        return torch.cat(values)

    best_wall, best_cpu, best_chunk = float("inf"), float("inf"), chunks[0]
    values = one_pass(chunks[0])
    for chunk in chunks:
        one_pass(chunk)  # warm-up at this size
        for _ in range(repeats):
            wall, cpu = time.perf_counter(), time.process_time()
            one_pass(chunk)
            wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
            if wall < best_wall:
                best_wall, best_chunk = wall, chunk
            best_cpu = min(best_cpu, cpu)
    return len(traces) / best_wall, len(traces) / best_cpu, best_chunk, values


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=10_000, help="number of traces")
    parser.add_argument("--length", type=int, default=58, help="samples per trace (T+1)")
    parser.add_argument(
        "--chunks", default="250,1000", help="traces per forward/backward call; each side gets its best"
    )
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--beta", type=float, default=2.5, help="stlgan β (and stlcg++ temperature)")
    parser.add_argument("--dtype", choices=["float32", "float64"], default="float32")
    args = parser.parse_args()

    torch.set_num_threads(args.threads)
    dtype = getattr(torch, args.dtype)
    # stlcg++ builds its masks with torch.ones(...) in the default dtype: make that the run's dtype.
    torch.set_default_dtype(dtype)
    traces_np = make_traces(args.n, args.length, seed=0)
    traces = torch.tensor(traces_np, dtype=dtype)
    formulas = {
        "driving.stl": parse_file(ROOT / "examples" / "formulas" / "driving.stl"),
        "G[0,40] F[0,10] (v_eg > 1)": parse("G[0,40] F[0,10] (v_eg > 1)"),
    }
    try:
        import stlcgpp

        stlcgpp_version = getattr(stlcgpp, "__version__", None) or _dist_version("stlcgpp")
    except ImportError:
        stlcgpp_version = None

    print(
        f"machine: {platform.machine()} {platform.processor() or ''}, torch {torch.__version__}, "
        f"{args.threads} thread(s), {args.dtype}; stlcg++ {stlcgpp_version or 'not installed'}"
    )
    chunks = [int(c) for c in args.chunks.split(",")]
    print(
        f"traces: N={args.n}, {args.length} samples x {len(FEATURES)} signals; chunk sizes {chunks} "
        f"(each side at its best), best of {args.repeats} passes"
    )
    print(
        f"{'formula':28} {'stlgan tr/s':>11} {'stlcg++ tr/s':>12} {'speed-up':>8} {'CPU-time':>8} "
        f"{'hard equal':>10} {'sign ok: stlgan':>15} {'stlcg++':>7}"
    )
    for label, formula in formulas.items():
        exact = robustness(formula, traces_np.astype(np.float64), FEATURES)
        decided = np.abs(exact) > 1e-6
        compiled = compile_formula(formula, FEATURES, beta=args.beta, dtype=dtype)
        ours, ours_cpu, ours_chunk, ours_values = throughput(compiled, traces, chunks, args.repeats)
        ours_sign = np.mean(np.sign(ours_values.numpy()[decided]) == np.sign(exact[decided]))
        hard_ours = compiled(traces, hard=True).detach().numpy()
        if stlcgpp_version is None:
            print(f"{label:28} {ours:11.0f} {'-':>12}   (stlcg++ not installed)")
            continue
        phi = to_stlcgpp(formula, FEATURES)

        def smooth(x, phi=phi):
            return torch.func.vmap(lambda s: phi(s, approx_method="softmax", temperature=args.beta)[0])(x)

        def hard(x, phi=phi):
            return torch.func.vmap(lambda s: phi(s, approx_method="true")[0])(x)

        theirs, theirs_cpu, theirs_chunk, theirs_values = throughput(smooth, traces, chunks, args.repeats)
        theirs_sign = np.mean(np.sign(theirs_values.numpy()[decided]) == np.sign(exact[decided]))
        with torch.no_grad():
            hard_theirs = torch.cat([hard(traces[i : i + 1000]) for i in range(0, len(traces), 1000)]).numpy()
        tol = 1e-4 if dtype == torch.float32 else 1e-9
        equal = np.allclose(hard_ours, exact, atol=tol) and np.allclose(hard_theirs, exact, atol=tol)
        print(
            f"{label:28} {ours:11.0f} {theirs:12.0f} {ours / theirs:7.1f}x {ours_cpu / theirs_cpu:7.1f}x "
            f"{str(equal):>10} {ours_sign:15.4f} {theirs_sign:7.4f}"
        )
        print(f"{'':28} {f'(chunk {ours_chunk})':>11} {f'(chunk {theirs_chunk})':>12}")


def _dist_version(name: str) -> str | None:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(name)
    except PackageNotFoundError:
        return None


if __name__ == "__main__":
    main()
