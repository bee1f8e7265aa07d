"""stlgan.nn.optim.Adam gives bit for bit the parameters torch.optim.Adam gives."""

from __future__ import annotations

import pytest
import torch

from stlgan.nn.optim import Adam


def _model(dtype: torch.dtype) -> torch.nn.Module:
    torch.manual_seed(0)
    return torch.nn.Sequential(torch.nn.Linear(5, 7), torch.nn.Tanh(), torch.nn.Linear(7, 2)).to(dtype)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_same_parameters_as_torch_adam_over_many_steps_and_two_groups(dtype):
    ours, theirs = _model(dtype), _model(dtype)
    frozen = torch.nn.Parameter(torch.ones(3, dtype=dtype))  # never gets a gradient

    def groups(model: torch.nn.Module) -> list[dict]:
        first, second = list(model[0].parameters()), list(model[2].parameters())
        return [{"params": first + [frozen], "lr": 0.05}, {"params": second, "lr": 0.005}]

    mine = Adam(groups(ours), lr=0.05)
    reference = torch.optim.Adam(groups(theirs), lr=0.05)
    data = torch.Generator().manual_seed(1)
    for _ in range(40):
        x = torch.randn(16, 5, generator=data, dtype=dtype)
        for model, optimiser in ((ours, mine), (theirs, reference)):
            optimiser.zero_grad()
            model(x).square().mean().backward()
            optimiser.step()
    for a, b in zip(ours.parameters(), theirs.parameters(), strict=True):
        assert torch.equal(a, b)
    assert frozen.grad is None and torch.equal(frozen, torch.ones(3, dtype=dtype))


def test_a_single_iterable_and_a_bad_rate():
    parameter = torch.nn.Parameter(torch.tensor([1.0, -2.0]))
    optimiser = Adam([parameter], lr=0.1)
    parameter.sum().backward()
    optimiser.step()
    assert torch.allclose(parameter.detach(), torch.tensor([0.9, -2.1]))  # the first step is ±lr
    optimiser.zero_grad()
    assert parameter.grad is None
    with pytest.raises(ValueError, match="learning rate"):
        Adam([parameter], lr=0.0)
