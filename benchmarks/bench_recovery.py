"""Planted-formula recovery: can TLINet find a known formula again from labelled traces?

Two seeded synthetic cases (no simulator needed):

- ``navigation``: the paper's navigation formula over ``p_x, p_y, d_g1, d_g2, d_o`` (T = 24)::

      G[0,24] (p_y < 4) & G[0,24] (p_y > 0) & F[0,8] (d_g1 < 0.5) & F[8,24] (d_g2 < 0.5)
      & G[0,24] (d_o > 0.5)

  Positives are smooth paths start → goal 1 (by step 8) → goal 2 (after step 8) that keep clear
  of an obstacle; each negative breaks one conjunct (goal 1 late, goal 2 missed, obstacle hit,
  leaving the corridor). Labels come from the exact monitor.
- ``disjunction``: a formula with an ``|`` over speeds ``v_eg, v_ot`` (T = 30)::

      (G[0,30] (v_eg > 1) & F[20,30] (v_ot > 3)) | F[10,30] (v_eg < 0.1)

  ("keep moving while the other car speeds up later, or stop"), learned with two Boolean layers.
  Traces are random smooth speed profiles; labels come from the exact monitor, classes balanced.

Reported: held-out MCR (a validation split the model never saw) and the *agreement* — the fraction
of fresh traces (a new sample of the same generators) on which the decoded formula and the planted
one have the same verdict (sign of exact robustness). Bars: held-out MCR ≤ 2 %, agreement ≥ 95 %.

    python benchmarks/bench_recovery.py                  # both cases, 3 seeds
    python benchmarks/bench_recovery.py --case navigation --seeds 1 --epochs 40
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np
import torch
import yaml

from stlgan.config import TLINetSettings
from stlgan.formula import parse, to_string
from stlgan.formula.semantics import robustness
from stlgan.train.inference import train_inference

NAV_NAMES = ("p_x", "p_y", "d_g1", "d_g2", "d_o")
NAV_FORMULA = parse(
    "G[0,24] (p_y < 4) & G[0,24] (p_y > 0) & F[0,8] (d_g1 < 0.5) & F[8,24] (d_g2 < 0.5) & G[0,24] (d_o > 0.5)"
)
DIS_NAMES = ("v_eg", "v_ot")
DIS_FORMULA = parse("(G[0,30] (v_eg > 1) & F[20,30] (v_ot > 3)) | F[10,30] (v_eg < 0.1)")


# ----------------------------------------------------------------------------------- navigation
def _path(rng: np.random.Generator, points: list[np.ndarray], times: list[int], horizon: int) -> np.ndarray:
    """A piecewise-linear path through ``points`` at ``times`` (then resting), with smooth noise."""
    t = np.arange(horizon + 1)
    xy = np.stack([np.interp(t, times, [p[i] for p in points]) for i in range(2)], axis=1)
    noise = np.cumsum(rng.normal(scale=0.02, size=(horizon + 1, 2)), axis=0)
    return xy + noise - noise.mean(axis=0)


def navigation_traces(rng: np.random.Generator, n: int, kind: str) -> np.ndarray:
    """``n`` feature traces ``[n, 25, 5]`` of one kind: ``good`` or a way of failing."""
    horizon = 24
    out = np.empty((n, horizon + 1, 5))
    for i in range(n):
        start = np.array([rng.uniform(0, 1), rng.uniform(0.8, 3.2)])
        g1 = np.array([rng.uniform(2, 3.5), rng.uniform(0.8, 3.2)])
        g2 = np.array([rng.uniform(5, 7), rng.uniform(0.8, 3.2)])
        t1, t2 = int(rng.integers(3, 8)), int(rng.integers(12, 22))
        if kind == "late_goal1":
            t1 = int(rng.integers(11, 15))
        end = g2
        if kind == "miss_goal2":
            end = g1 + rng.uniform(0.3, 0.7) * (g2 - g1)
        xy = _path(rng, [start, g1, g1, end], [0, t1, t1 + 1, t2], horizon)
        if kind == "corridor":
            bump = np.exp(-0.5 * ((np.arange(horizon + 1) - rng.integers(4, 21)) / 1.5) ** 2)
            xy[:, 1] += (
                bump * (rng.uniform(4.3, 5.0) - xy[:, 1].max())
                if rng.random() < 0.5
                else -bump * (xy[:, 1].min() + rng.uniform(0.3, 1.0))
            )
        if kind == "obstacle":
            obstacle = xy[int(rng.integers(2, horizon - 1))] + rng.normal(scale=0.15, size=2)
        else:  # somewhere off the path
            for _ in range(100):
                obstacle = np.array([rng.uniform(0, 7), rng.uniform(0, 4)])
                if np.linalg.norm(xy - obstacle, axis=1).min() > 0.8:
                    break
        out[i, :, :2] = xy
        out[i, :, 2] = np.linalg.norm(xy - g1, axis=1)
        out[i, :, 3] = np.linalg.norm(xy - g2, axis=1)
        out[i, :, 4] = np.linalg.norm(xy - obstacle, axis=1)
    return out


def navigation_data(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` positives and ``n`` negatives (a quarter of each failure kind), labelled by the monitor."""
    kinds = ("late_goal1", "miss_goal2", "obstacle", "corridor")
    pos = _labelled(lambda m: navigation_traces(rng, m, "good"), n, +1, NAV_FORMULA, NAV_NAMES)
    neg = np.concatenate(
        [
            _labelled(lambda m, k=k: navigation_traces(rng, m, k), n // 4, -1, NAV_FORMULA, NAV_NAMES)
            for k in kinds
        ]
    )
    return pos, neg


# ---------------------------------------------------------------------------------- disjunction
def speed_traces(rng: np.random.Generator, n: int) -> np.ndarray:
    """Random smooth speed profiles ``[n, 31, 2]``: cruise, optional stop, the other car's speed."""
    horizon = 30
    t = np.arange(horizon + 1)
    cruise = rng.uniform(0.3, 3.0, size=(n, 1))
    stop_at = rng.integers(5, 35, size=(n, 1))  # ≥ 31: never stops
    ramp = np.clip((t - stop_at) / rng.uniform(2, 6, size=(n, 1)) + 1, 0, 1)
    wander = 0.02 * np.cumsum(rng.normal(size=(n, horizon + 1)), 1)
    v_eg = cruise * (1 - ramp) + 0.02 * rng.random((n, 1)) + wander
    v_eg = np.abs(v_eg) * (1 - ramp) + ramp * rng.uniform(0, 0.3, size=(n, 1))
    base = rng.uniform(1.0, 4.5, size=(n, 1))
    change = rng.uniform(-2, 2, size=(n, 1)) * np.clip((t - rng.integers(5, 30, size=(n, 1))) / 5, 0, 1)
    v_ot = base + change + 0.05 * np.cumsum(rng.normal(size=(n, horizon + 1)), 1)
    return np.stack([v_eg, v_ot], axis=-1)


def disjunction_data(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    pool = speed_traces(rng, 8 * n)
    r = robustness(DIS_FORMULA, pool, DIS_NAMES)
    pos, neg = pool[r > 0], pool[r < 0]
    if len(pos) < n or len(neg) < n:
        raise RuntimeError(f"generator too unbalanced: {len(pos)} positives, {len(neg)} negatives")
    return pos[:n], neg[:n]


# ----------------------------------------------------------------------------------------- common
def _labelled(make, n: int, label: int, formula, names) -> np.ndarray:
    """Draw traces until ``n`` of them have the wanted monitor verdict."""
    kept: list[np.ndarray] = []
    while sum(len(k) for k in kept) < n:
        batch = make(max(n, 16))
        r = robustness(formula, batch, names)
        kept.append(batch[(r > 0) if label > 0 else (r < 0)])
    return np.concatenate(kept)[:n]


def agreement(decoded, planted, traces: np.ndarray, names) -> float:
    """Fraction of traces on which both formulas give the same verdict (sign of robustness)."""
    a = robustness(decoded, traces, names) > 0
    b = robustness(planted, traces, names) > 0
    return float(np.mean(a == b))


def run_case(case: str, seed: int, n: int, epochs: int, overrides: dict | None = None) -> dict:
    rng = np.random.default_rng(seed)
    keys = {"epochs": epochs, "batch_size": 32, "val_split": 0.2}
    if case == "navigation":
        names, planted, make = NAV_NAMES, NAV_FORMULA, navigation_data
        settings = TLINetSettings.from_dict({**keys, **(overrides or {})})
        config = settings.architecture(5, 24)
    else:
        names, planted, make = DIS_NAMES, DIS_FORMULA, disjunction_data
        # each feature and direction twice, so a disjunct may reuse a feature
        structure = {"n_predicates": 8, "boolean": [{"width": 2}, {"width": 1}]}
        settings = TLINetSettings.from_dict({**keys, **structure, **(overrides or {})})
        config = settings.architecture(2, 30)
    pos, neg = make(rng, n)
    start = time.perf_counter()
    model, metrics = train_inference(config, pos, neg, names, training=settings.training(), seed=seed)
    seconds = time.perf_counter() - start
    fresh_pos, fresh_neg = make(np.random.default_rng(10_000 + seed), n)
    fresh = np.concatenate([fresh_pos, fresh_neg])
    return {
        "case": case,
        "seed": seed,
        "val_mcr": metrics["val_mcr"],
        "train_mcr": metrics["train_mcr"],
        "agreement": agreement(model.decode(), planted, fresh, names),
        "seconds": seconds,
        "formula": to_string(model.decode()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--case", choices=("navigation", "disjunction", "all"), default="all")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--n", type=int, default=500, help="positives (and negatives) per run")
    parser.add_argument("--epochs", type=int, default=60)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--set", action="append", default=[], help="config override KEY=VALUE (YAML value)")
    args = parser.parse_args()
    overrides = {k: yaml.safe_load(v) for k, v in (item.split("=", 1) for item in args.set)}
    torch.set_num_threads(args.threads)
    cases = ("navigation", "disjunction") if args.case == "all" else (args.case,)
    machine = platform.processor() or platform.machine()
    print(f"# {machine}, torch {torch.__version__}, {args.threads} thread(s), overrides {overrides}")
    print(f"# n = {args.n} per class (80/20 split), {args.epochs} epochs, batch 32")
    for case in cases:
        rows = [run_case(case, seed, args.n, args.epochs, overrides) for seed in range(args.seeds)]
        for row in rows:
            print(
                f"{case:12s} seed {row['seed']}: held-out MCR {100 * row['val_mcr']:5.2f}%  "
                f"agreement {100 * row['agreement']:6.2f}%  ({row['seconds']:.0f} s)  {row['formula']}",
                flush=True,
            )
        print(
            f"{case:12s} mean: held-out MCR {100 * np.mean([r['val_mcr'] for r in rows]):.2f}%  "
            f"agreement {100 * np.mean([r['agreement'] for r in rows]):.2f}%"
        )


if __name__ == "__main__":
    main()
