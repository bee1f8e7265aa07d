"""Adam for the small networks here, with torch.optim.Adam's arithmetic and none of its start-up.

``torch.optim.Adam`` imports ``torch._dynamo`` the first time an optimiser is built (1.6–2.9 s
per process, measured on the adversarial loop, which builds two per iteration and nothing else
that needs it), and wraps every step in profiling and graph-capture hooks that cost more than
the update itself on networks of a few thousand parameters. :class:`Adam` is the same update —
torch's default single-tensor CPU path (no weight decay, no AMSGrad), operation for operation,
run over all the parameters of a group at once with ``torch._foreach_*`` (one call per
operation instead of one per parameter and operation) — so training gives bit-for-bit the
parameters ``torch.optim.Adam`` gives (a test checks it)::

    m ← lerp(m, g, 1 − β1)                 v ← β2·v + (1 − β2)·g²
    θ ← θ − (lr / (1 − β1^t)) · m / (√v / √(1 − β2^t) + ε)
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import torch


class Adam:
    """Adam over parameter groups (``[{"params": [...], "lr": ...}, ...]`` or one iterable).

    Args:
        params: parameters, or groups of them each with its own ``"lr"``.
        lr: the learning rate of groups that give none.
        betas: ``(β1, β2)``.
        eps: ``ε``.
    """

    def __init__(
        self,
        params: Iterable[torch.Tensor] | Iterable[dict[str, Any]],
        lr: float = 1e-3,
        betas: tuple[float, float] = (0.9, 0.999),
        eps: float = 1e-8,
    ) -> None:
        items: list[Any] = list(params)
        raw_groups: list[dict[str, Any]] = (
            items if items and isinstance(items[0], dict) else [{"params": items}]
        )
        self.betas = (float(betas[0]), float(betas[1]))
        self.eps = float(eps)
        self.param_groups: list[dict[str, Any]] = []
        for group in raw_groups:
            group_lr = float(group.get("lr", lr))
            if not group_lr > 0:
                raise ValueError(f"Adam: the learning rate must be positive, got {group_lr}")
            self.param_groups.append({"params": list(group["params"]), "lr": group_lr})
        # per parameter: [step count, first moment m, second moment v]
        self.state: dict[int, list[Any]] = {}

    def zero_grad(self) -> None:
        """Forget every parameter's gradient (``grad = None``, as ``set_to_none=True`` does)."""
        for group in self.param_groups:
            for parameter in group["params"]:
                parameter.grad = None

    @torch.no_grad()
    def step(self) -> None:
        """One update of every parameter that has a gradient.

        The parameters of a group that have taken as many steps update together through
        torch's ``_foreach_`` operations: on the CPU each is one C++ loop over the parameters
        running the per-tensor kernel the single-tensor update runs, so the arithmetic (and the
        result) is the same, without a Python round trip per parameter and operation.
        """
        beta1, beta2 = self.betas
        for group in self.param_groups:
            lr = group["lr"]
            buckets: dict[float, tuple[list[torch.Tensor], ...]] = {}
            for parameter in group["params"]:
                grad = parameter.grad
                if grad is None:
                    continue
                state = self.state.get(id(parameter))
                if state is None:
                    state = [0.0, torch.zeros_like(parameter), torch.zeros_like(parameter)]
                    self.state[id(parameter)] = state
                state[0] += 1.0
                bucket = buckets.setdefault(state[0], ([], [], [], []))
                for items, tensor in zip(bucket, (parameter, grad, state[1], state[2]), strict=True):
                    items.append(tensor)
            for step, (params, grads, exp_avgs, exp_avg_sqs) in buckets.items():
                torch._foreach_lerp_(exp_avgs, grads, 1 - beta1)
                torch._foreach_mul_(exp_avg_sqs, beta2)
                torch._foreach_addcmul_(exp_avg_sqs, grads, grads, value=1 - beta2)
                step_size = lr / (1 - beta1**step)
                bias_correction2_sqrt = (1 - beta2**step) ** 0.5
                denom = torch._foreach_sqrt(exp_avg_sqs)
                torch._foreach_div_(denom, bias_correction2_sqrt)
                torch._foreach_add_(denom, self.eps)
                torch._foreach_addcdiv_(params, exp_avgs, denom, value=-step_size)
