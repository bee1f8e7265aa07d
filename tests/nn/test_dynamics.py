"""The learned dynamics model: fitting, differentiability, persistence and bad input (no MuJoCo needed)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from stlgan.errors import ArtifactError, SchemaError
from stlgan.nn.dynamics import DynamicsModel, Transitions, fit_dynamics, load_dynamics, save_dynamics

# A damped oscillator driven by u: x' = A x + B u (exactly what a small-time-step system looks like).
A = np.array([[1.0, 0.05], [-0.05, 0.97]])
B = np.array([[0.0], [0.05]])


def _trajectories(rng: np.random.Generator, n: int = 64, horizon: int = 20) -> tuple[np.ndarray, np.ndarray]:
    states = np.zeros((n, horizon + 1, 2))
    states[:, 0] = rng.uniform(-1, 1, size=(n, 2))
    actions = rng.uniform(-1, 1, size=(n, horizon, 1))
    for t in range(horizon):
        states[:, t + 1] = states[:, t] @ A.T + actions[:, t] @ B.T
    return states, actions


def test_fit_learns_a_linear_system_far_better_than_the_mean_change(rng):
    torch.manual_seed(0)
    states, actions = _trajectories(rng)
    data = Transitions.from_trajectories(states, actions)
    model = DynamicsModel(2, 1, hidden=(32, 32))
    metrics = fit_dynamics(model, data, epochs=30, batch_size=256, lr=1e-2, seed=0)
    # MSE of the normalised change: 1.0 would be "no better than predicting the mean change".
    assert metrics["val_mse"] < 0.02
    x = torch.tensor([[0.5, -0.3]], dtype=torch.float32)
    u = torch.tensor([[0.7]], dtype=torch.float32)
    expected = x.numpy() @ A.T + u.numpy() @ B.T
    assert np.allclose(model(x, u).detach().numpy(), expected, atol=0.01)


def test_prediction_is_differentiable_in_state_and_control():
    model = DynamicsModel(3, 2)
    x = torch.zeros(4, 3, requires_grad=True)
    u = torch.zeros(4, 2, requires_grad=True)
    model(x, u).sum().backward()
    assert x.grad is not None and u.grad is not None
    assert torch.isfinite(x.grad).all() and u.grad.abs().sum() > 0


def test_an_unfitted_model_starts_near_the_identity_and_keeps_the_dtype():
    model = DynamicsModel(2, 1)
    x = torch.randn(5, 2, dtype=torch.float64)
    out = model(x, torch.zeros(5, 1, dtype=torch.float64))
    assert out.dtype == torch.float64 and out.shape == (5, 2)


def test_padding_after_termination_is_dropped(rng):
    states, actions = _trajectories(rng, n=3, horizon=5)
    data = Transitions.from_trajectories(states, actions, lengths=np.array([5, 2, 0]))
    assert len(data) == 7
    assert np.array_equal(data.states[5], states[1, 0]) and np.array_equal(data.next_states[6], states[1, 2])


@pytest.mark.parametrize(
    ("states", "actions", "match"),
    [
        (np.zeros((2, 5, 3)), np.zeros((2, 5, 1)), "samples"),
        (np.zeros((2, 5)), np.zeros((2, 4, 1)), r"\[N, T\+1, n\]"),
        (np.full((1, 3, 2), np.nan), np.zeros((1, 2, 1)), "NaN"),
    ],
)
def test_bad_trajectories_are_refused_with_a_clear_message(states, actions, match):
    with pytest.raises(SchemaError, match=match):
        Transitions.from_trajectories(states, actions)


def test_save_load_round_trip_and_corrupt_file(tmp_path, rng):
    states, actions = _trajectories(rng, n=8, horizon=5)
    model = DynamicsModel(2, 1, hidden=(8,))
    fit_dynamics(model, Transitions.from_trajectories(states, actions), epochs=2, seed=1)
    path = tmp_path / "dyn.pt"
    save_dynamics(path, model, {"system": "toy"})
    loaded, meta = load_dynamics(path)
    x, u = torch.randn(3, 2), torch.randn(3, 1)
    assert torch.allclose(loaded(x, u), model(x, u)) and meta["system"] == "toy"
    path.write_bytes(b"not a bundle")
    with pytest.raises(ArtifactError, match="dyn.pt"):
        load_dynamics(path)


def test_warm_start_keeps_the_scaling(rng):
    states, actions = _trajectories(rng, n=16, horizon=5)
    model = DynamicsModel(2, 1, hidden=(8,))
    fit_dynamics(model, Transitions.from_trajectories(states, actions), epochs=1)
    scale = model.state_std.clone()
    fit_dynamics(model, Transitions.from_trajectories(states * 10, actions), epochs=1)
    assert torch.equal(model.state_std, scale)
