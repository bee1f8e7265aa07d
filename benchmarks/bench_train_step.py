"""The trainers' inner steps, each change of issue 15 against the code it replaced, in one process.

Each pair runs the same seeded work twice per round, the two ways alternated, and reports the
CPU time (``time.process_time``) of each way per round, with the minimum and the median over
the rounds (on a shared machine only such interleaved ratios are figures):

- ``policy``: ``train_policy`` steps (batch 64, hinge objective on a 5-conjunct navigation formula)
  with the closed-loop step written out — input scaling, the cells, the head, the tanh squash,
  the objective gathering its columns per conjunct (before) — or with the folded weights of
  ``LSTMPolicy.closed_loop_weights`` and the objective reading the features as they are (now).
- ``adam``: the two Adam updates, one call per parameter and operation (before) or one
  ``torch._foreach_*`` call per operation (now), on the policy's parameters.

    python benchmarks/bench_train_step.py --data nav300.npz [--rounds 5] [--steps 40]

Make the data with ``stlgan generate navigation -n 300 --seed 0 -o nav300.npz`` (``--data``).
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from stlgan.nn.threads import apply_thread_policy


def interleave(ways: dict[str, Callable[[], Any]], rounds: int) -> dict[str, list[float]]:
    """CPU seconds of each way per round, the ways alternating (the first one swaps each round)."""
    times: dict[str, list[float]] = {name: [] for name in ways}
    names = list(ways)
    for round_ in range(rounds):
        for name in names if round_ % 2 == 0 else names[::-1]:
            start = time.process_time()
            ways[name]()
            times[name].append(time.process_time() - start)
    return times


def report(label: str, times: dict[str, list[float]]) -> None:
    before, now = times["before"], times["now"]
    ratio = statistics.median(before) / statistics.median(now)
    print(
        f"{label}: before min {min(before):.3f} s, median {statistics.median(before):.3f} s; "
        f"now min {min(now):.3f} s, median {statistics.median(now):.3f} s; "
        f"ratio of medians {ratio:.2f}×, of minima {min(before) / min(now):.2f}×",
        flush=True,
    )


def _written_out_step(policy: Any, x: torch.Tensor, hidden: Any, weights: Any = None) -> Any:
    """The closed-loop step before: scale the input, the cells, the head, the tanh squash."""
    out = (x - policy.input_mean) / policy.input_std
    h_out, c_out = [], []
    for layer, cell in enumerate(policy.lstm.all_weights):
        h, c = torch.lstm_cell(out, (hidden[0][layer], hidden[1][layer]), *cell)
        h_out.append(h)
        c_out.append(c)
        out = h
    return policy.squash(policy.head(out)), (tuple(h_out), tuple(c_out))


def _gathering_forward(objective: Any, features: torch.Tensor) -> torch.Tensor:
    """The objective before: every conjunct gathers its columns."""
    return torch.stack(
        [
            module(features[..., cols])
            for module, cols in zip(objective.conjuncts, objective.columns, strict=True)
        ]
    )


def policy_pair(data: Path, steps: int) -> dict[str, Callable[[], Any]]:
    from stlgan.config import PolicyConfig
    from stlgan.data import load_demonstrations
    from stlgan.envs import get_system
    from stlgan.envs.rollout import split_states
    from stlgan.formula import parse
    from stlgan.nn.policy import LSTMPolicy
    from stlgan.train.policy import Objective, build_objective, train_policy

    system = get_system("navigation")
    demos = load_demonstrations(data)
    agent, env = split_states(system, demos)
    formula = parse(
        "G[0,24] (p_x < 7.02) & G[9,24] (p_y < 4.22) & F[0,10] (d_g1 > 1.39) & F[0,5] (d_g1 < 0.62) "
        "& F[17,22] (d_g2 < 1.97)"
    )
    objective = build_objective(system, formulas=[formula])
    config = PolicyConfig(steps=steps, batch_size=64, objective="hinge", margin=0.1)
    states = np.concatenate([agent, env], axis=-1)
    saved = LSTMPolicy.step, LSTMPolicy.closed_loop_weights, Objective.forward

    def run(before: bool) -> None:
        if before:
            LSTMPolicy.step = _written_out_step  # type: ignore[method-assign]
            LSTMPolicy.closed_loop_weights = lambda self: None  # type: ignore[method-assign]
            Objective.forward = _gathering_forward  # type: ignore[method-assign]
        try:
            _, metrics = train_policy(
                system, objective, config=config, seed=0, env_pool=env, normalisation_states=states
            )
        finally:
            LSTMPolicy.step, LSTMPolicy.closed_loop_weights, Objective.forward = saved  # type: ignore[method-assign]
        print(f"  validation satisfaction {metrics['satisfaction']:.3f}", flush=True)

    return {"before": lambda: run(True), "now": lambda: run(False)}


def adam_pair(updates: int) -> dict[str, Callable[[], Any]]:
    from stlgan.nn.optim import Adam
    from stlgan.nn.policy import LSTMPolicy

    torch.manual_seed(0)
    policy = LSTMPolicy(9, [0.0, -2.0], [1.5, 2.0])
    for parameter in policy.parameters():
        parameter.grad = torch.randn_like(parameter)

    def per_parameter(optimiser: Adam) -> None:
        beta1, beta2 = optimiser.betas
        with torch.no_grad():
            for group in optimiser.param_groups:
                for parameter in group["params"]:
                    state = optimiser.state.setdefault(
                        id(parameter), [0.0, torch.zeros_like(parameter), torch.zeros_like(parameter)]
                    )
                    state[0] += 1.0
                    step, exp_avg, exp_avg_sq = state
                    exp_avg.lerp_(parameter.grad, 1 - beta1)
                    exp_avg_sq.mul_(beta2).addcmul_(parameter.grad, parameter.grad, value=1 - beta2)
                    denom = (exp_avg_sq.sqrt() / (1 - beta2**step) ** 0.5).add_(optimiser.eps)
                    parameter.addcdiv_(exp_avg, denom, value=-group["lr"] / (1 - beta1**step))

    def run(before: bool) -> None:
        optimiser = Adam(policy.parameters(), lr=1e-6)
        for _ in range(updates):
            per_parameter(optimiser) if before else optimiser.step()

    return {"before": lambda: run(True), "now": lambda: run(False)}


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--data", type=Path, required=True, help="navigation demonstrations (.npz)")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=40, help="policy steps per run")
    parser.add_argument("--only", choices=["policy", "adam"], action="append")
    args = parser.parse_args()
    apply_thread_policy()
    wanted = args.only or ["policy", "adam"]
    load = (
        " ".join(Path("/proc/loadavg").read_text().split()[:3]) if Path("/proc/loadavg").exists() else "n/a"
    )
    print(f"load average at the start: {load}", flush=True)
    if "policy" in wanted:
        report(f"policy ({args.steps} steps)", interleave(policy_pair(args.data, args.steps), args.rounds))
    if "adam" in wanted:
        report("adam (1100 updates)", interleave(adam_pair(1100), args.rounds))
    load = (
        " ".join(Path("/proc/loadavg").read_text().split()[:3]) if Path("/proc/loadavg").exists() else "n/a"
    )
    print(f"load average at the end: {load}")


if __name__ == "__main__":
    main()
