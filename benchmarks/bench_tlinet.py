"""TLINet's own benchmark (periodic signals) and the training speed of the vectorised network.

1. ``sine``: the TLINet paper's periodic-signal task — period-20 vs period-40 sines, 60 samples,
   1000 per class, amplitude U[1, 5], random phase, 80/20 split — with the reference structure
   (predicates on x → a sliding temporal layer → a temporal layer at t = 0 → one Boolean module,
   all types learned). Reports the decoded formula's validation MCR.
2. ``speed``: seconds per training epoch (N = 2000 traces, 58 samples, D = 4, batch 64) of the
   driving structure (8 predicates → temporal at t = 0 → Boolean 2 → Boolean 1), and of the nested
   sine structure, side by side with a *straightforward reference implementation written here*
   (``LoopTLINet`` below: the same math with Python loops over modules and over time windows, as
   the public reference code does). Both use Adam on the same data.

    python benchmarks/bench_tlinet.py sine
    python benchmarks/bench_tlinet.py speed
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np
import torch
from torch import nn

from stlgan.config import TLINetTraining
from stlgan.formula import to_string
from stlgan.nn.config import BooleanLayerConfig, TemporalLayerConfig, TLINetConfig, default_config
from stlgan.nn.smooth import averaged_max, time_window
from stlgan.nn.tlinet import TLINet
from stlgan.train.inference import inference_loss, train_inference


# --------------------------------------------------------------------------------------- sine task
def sine_data(rng: np.random.Generator, per_class: int = 1000, length: int = 60):
    """Positives: period 20; negatives: period 40; amplitude U[1,5], phase U{0..59}."""
    t = np.arange(length)

    def make(period: int) -> np.ndarray:
        amplitude = rng.uniform(1, 5, size=(per_class, 1))
        phase = rng.integers(0, 60, size=(per_class, 1))
        return (amplitude * np.sin(2 * np.pi * (t + phase) / period))[..., None]

    return make(20), make(40)


def sine_config() -> TLINetConfig:
    return TLINetConfig(
        n_features=1,
        horizon=59,
        n_predicates=3,
        temporal=[TemporalLayerConfig(), TemporalLayerConfig()],
        boolean=[BooleanLayerConfig(1)],
    )


def bench_sine(seeds: int, epochs: int) -> None:
    print(f"# sine task: 1000 per class, 60 samples, 80/20 split, {epochs} epochs, batch 64")
    mcrs = []
    for seed in range(seeds):
        pos, neg = sine_data(np.random.default_rng(seed))
        start = time.perf_counter()
        training = TLINetTraining(epochs=epochs, batch_size=64, val_split=0.2)
        model, metrics = train_inference(sine_config(), pos, neg, ("x",), training=training, seed=seed)
        mcrs.append(metrics["val_mcr"])
        print(
            f"seed {seed}: validation MCR {100 * metrics['val_mcr']:.2f}%  train MCR "
            f"{100 * metrics['train_mcr']:.2f}%  ({time.perf_counter() - start:.0f} s)  "
            f"{to_string(model.decode())}",
            flush=True,
        )
    print(f"mean validation MCR {100 * np.mean(mcrs):.2f}%")


# -------------------------------------------------------------------------- reference (loops) net
class LoopTLINet(nn.Module):
    """REFERENCE FOR TIMING ONLY: TLINet written straightforwardly, as the public code does.

    Same parameters and math as :class:`stlgan.nn.tlinet.TLINet` in soft mode (without the
    straight-through estimator), but a Python loop over predicate, temporal and Boolean modules,
    and — for a nested temporal layer — over every start time of the sliding window.
    """

    def __init__(self, net: TLINet):
        super().__init__()
        self.net = net  # borrow the parameters (a, b, t1, t2, κ, p)

    @staticmethod
    def _ssm(x: torch.Tensor, w: torch.Tensor, beta: float, h: float) -> torch.Tensor:
        w_hat = w / w.sum().clamp_min(1e-12)
        u = w_hat * x
        m = torch.where(w > 0, u, torch.full_like(u, -torch.inf)).max(dim=-1, keepdim=True).values.abs()
        m = torch.where(m > 0, m, torch.ones_like(m))
        s = torch.softmax(beta * h * u / m, dim=-1)
        return (s * w_hat * x).sum(-1) / (s * w_hat).sum(-1).clamp_min(1e-12)

    def _temporal(self, layer, r: torch.Tensor, valid: torch.Tensor, sliding: bool):
        length = r.shape[-1]
        beta, h = self.net.beta, self.net.h
        outs, valids = [], []
        for i in range(r.shape[1]):  # loop over modules
            w = time_window(layer.t1[i], layer.t2[i], length, layer.tau)
            k = layer.kappa[i]
            if not sliding:
                x, ww = r[:, i], w * valid[i]
                outs.append(k * self._ssm(x, ww, beta, h) - (1 - k) * self._ssm(-x, ww, beta, h))
                continue
            trace, valid_i = [], []
            for start in range(length):  # loop over time windows
                x = torch.cat([r[:, i, start:], r[:, i, -1:].expand(-1, start)], dim=-1)
                ww = w * torch.cat([valid[i, start:], valid.new_zeros(start)])
                trace.append(k * self._ssm(x, ww, beta, h) - (1 - k) * self._ssm(-x, ww, beta, h))
                valid_i.append(ww.sum().clamp(max=1.0))
            outs.append(torch.stack(trace, -1))
            valids.append(torch.stack(valid_i))
        return torch.stack(outs, 1), (torch.stack(valids) if sliding else None)

    def forward(self, signals: torch.Tensor) -> torch.Tensor:
        net = self.net
        pred = net.predicates
        y = (signals - pred.offset) / pred.scale
        r = torch.stack([pred.a[i] * y[..., c] - pred.b[i] for i, c in enumerate(pred.coords.tolist())], 1)
        last = len(net.temporal) - 1
        valid = torch.ones(r.shape[1:], dtype=r.dtype)
        for j, layer in enumerate(net.temporal):
            r, valid = self._temporal(layer, r, valid, sliding=j < last)
        for layer in net.boolean:
            outs = []
            for j in range(layer.p.shape[0]):  # loop over Boolean modules, one sort each
                k = layer.kappa[j]
                outs.append(k * averaged_max(r, layer.p[j]) - (1 - k) * averaged_max(-r, layer.p[j]))
            r = torch.stack(outs, -1)
        return r[:, 0]


def _epoch_seconds(model: nn.Module, net: TLINet, x: torch.Tensor, y: torch.Tensor, batch: int) -> float:
    optimiser = torch.optim.Adam([p for p in net.parameters() if p.requires_grad], lr=0.1)
    order = torch.randperm(len(x), generator=torch.Generator().manual_seed(0))
    start = time.perf_counter()
    for s in range(0, len(x), batch):
        index = order[s : s + batch]
        net.project_()
        loss, _ = inference_loss(net, model(x[index]), y[index])
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    return time.perf_counter() - start


def bench_speed(repeats: int) -> None:
    rng = np.random.default_rng(0)
    cases = {
        "driving structure (8 pred → T@0 → B2 → B1), N=2000, 58 samples, D=4": (
            default_config(4, 57, boolean_layers=2, straight_through=False),
            rng.normal(size=(2000, 58, 4)),
        ),
        "nested sine structure (3 pred → T sliding → T@0 → B1), N=2000, 58 samples, D=4": (
            TLINetConfig(
                n_features=4,
                horizon=57,
                n_predicates=3,
                temporal=[TemporalLayerConfig(), TemporalLayerConfig()],
                straight_through=False,
            ),
            rng.normal(size=(2000, 58, 4)),
        ),
    }
    threads = torch.get_num_threads()
    print(f"# speed: seconds per training epoch (batch 64), best of {repeats}; {threads} thread(s)")
    for name, (config, data) in cases.items():
        x = torch.as_tensor(data)
        y = torch.as_tensor(np.where(rng.random(len(x)) < 0.5, 1.0, -1.0))
        net = TLINet(config, generator=torch.Generator().manual_seed(0))
        net.fit_data(x)
        ours = min(_epoch_seconds(net, net, x, y, 64) for _ in range(repeats))
        loop_net = TLINet(config, generator=torch.Generator().manual_seed(0))
        loop_net.fit_data(x)
        reference = LoopTLINet(loop_net)
        with torch.no_grad():  # same numbers from both (checks the reference is the same math)
            diff = (reference(x[:32]) - loop_net(x[:32])).abs().max().item()
        theirs = min(_epoch_seconds(reference, loop_net, x, y, 64) for _ in range(repeats))
        print(
            f"{name}\n  stlgan (vectorised): {ours:.3f} s/epoch   loop reference: {theirs:.3f} s/epoch   "
            f"speed-up {theirs / ours:.1f}x   (max |Δ output| {diff:.1e})",
            flush=True,
        )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("what", choices=("sine", "speed"))
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--epochs", type=int, default=60)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    print(f"# {platform.processor() or platform.machine()}, torch {torch.__version__}")
    if args.what == "sine":
        bench_sine(args.seeds, args.epochs)
    else:
        bench_speed(args.repeats)


if __name__ == "__main__":
    main()
