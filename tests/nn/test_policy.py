"""The LSTM policy: box-constrained output, closed loop = open loop, files round-trip safely."""

from __future__ import annotations

import pytest
import torch

from stlgan.errors import ArtifactError
from stlgan.nn.policy import LSTMPolicy, load_policy, save_policy


def small_policy(seed: int = 0) -> LSTMPolicy:
    torch.manual_seed(seed)
    return LSTMPolicy(4, [0.0, -2.0], [1.5, 2.0], hidden_size=8, num_layers=2)


def test_actions_stay_in_the_box_even_for_huge_weights():
    policy = small_policy()
    with torch.no_grad():
        policy.head.weight.mul_(1e4)
        policy.head.bias.fill_(50.0)
    actions = policy(torch.randn(16, 10, 4) * 100)
    assert actions.shape == (16, 10, 2)
    assert bool((actions[..., 0] >= 0.0).all() and (actions[..., 0] <= 1.5).all())
    assert bool((actions[..., 1] >= -2.0).all() and (actions[..., 1] <= 2.0).all())


def test_squash_maps_zero_to_the_middle_of_the_box():
    policy = small_policy()
    middle = policy.squash(torch.zeros(1, 2))
    assert torch.allclose(middle, torch.tensor([[0.75, 0.0]]))


def test_stepwise_closed_loop_equals_open_loop_on_the_same_states():
    policy = small_policy()
    states = torch.randn(3, 6, 4)
    open_loop = policy(states)
    hidden = policy.initial_hidden(3)
    steps = []
    for t in range(6):
        u, hidden = policy.step(states[:, t], hidden)
        steps.append(u)
    assert torch.allclose(torch.stack(steps, dim=1), open_loop, atol=1e-6)


def _unfolded_step(policy, x, hidden):
    """The closed-loop step written out: scale the input, the cells, the head, the tanh squash."""
    out = (x - policy.input_mean) / policy.input_std
    h_out, c_out = [], []
    for layer, weights in enumerate(policy.lstm.all_weights):
        h, c = torch.lstm_cell(out, (hidden[0][layer], hidden[1][layer]), *weights)
        h_out.append(h)
        c_out.append(c)
        out = h
    return policy.squash(policy.head(out)), (tuple(h_out), tuple(c_out))


def test_folded_step_equals_the_written_out_step_with_its_gradients():
    policy = small_policy(3)
    policy.set_normalisation(torch.randn(40, 4) * torch.tensor([1.0, 5.0, 0.2, 2.0]) + 3.0)
    states = torch.randn(5, 7, 4) * 3.0 + 3.0

    def run(step):
        for parameter in policy.parameters():
            parameter.grad = None
        hidden = policy.initial_hidden(5)
        actions = []
        for t in range(7):
            u, hidden = step(states[:, t], hidden)
            actions.append(u)
        actions = torch.stack(actions, dim=1)
        (actions.sin().sum() + hidden[0][-1].sum()).backward()
        return actions.detach(), [p.grad.clone() for p in policy.parameters()]

    weights = policy.closed_loop_weights()
    folded, folded_grads = run(lambda x, h: policy.step(x, h, weights))
    written, written_grads = run(lambda x, h: _unfolded_step(policy, x, h))
    torch.testing.assert_close(folded, written, rtol=1e-5, atol=1e-6)
    for got, expected in zip(folded_grads, written_grads, strict=True):
        torch.testing.assert_close(got, expected, rtol=1e-4, atol=1e-5)
    # without weights, step builds them itself: the same actions
    per_step, _ = run(policy.step)
    assert torch.equal(per_step, folded)


def test_normalisation_is_fitted_and_constant_inputs_are_not_divided_by_zero():
    policy = small_policy()
    states = torch.randn(50, 4) * torch.tensor([1.0, 10.0, 0.1, 0.0]) + torch.tensor([0.0, 5.0, 0.0, 3.0])
    policy.set_normalisation(states)
    assert torch.allclose(policy.input_mean, states.mean(0), atol=1e-5)
    assert policy.input_std[3] == 1.0
    assert torch.isfinite(policy(states[None])).all()


def test_invalid_box_is_refused():
    with pytest.raises(ValueError, match="high must exceed"):
        LSTMPolicy(2, [1.0], [1.0])
    with pytest.raises(ValueError, match="differ"):
        LSTMPolicy(2, [0.0, 0.0], [1.0])


def test_save_and_load_round_trip(tmp_path):
    policy = small_policy()
    policy.set_normalisation(torch.randn(20, 4) * 3)
    path = tmp_path / "policy.pt"
    save_policy(path, policy, {"system": "toy"})
    loaded, meta = load_policy(path)
    assert meta["system"] == "toy"
    assert (loaded.hidden_size, loaded.num_layers) == (8, 2)
    states = torch.randn(2, 5, 4)
    assert torch.equal(loaded(states), policy(states))


def test_load_refuses_other_bundles_and_garbage(tmp_path):
    from stlgan.artifacts import save_bundle

    other = tmp_path / "model.pt"
    save_bundle(other, "stlgan.tlinet", {}, {})
    with pytest.raises(ArtifactError, match="expected a stlgan.policy file"):
        load_policy(other)
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a policy")
    with pytest.raises(ArtifactError):
        load_policy(garbage)
    damaged = tmp_path / "damaged.pt"
    save_bundle(damaged, "stlgan.policy", {"head.weight": torch.zeros(1)}, {"policy": {"n_inputs": 4}})
    with pytest.raises(ArtifactError, match="damaged policy"):
        load_policy(damaged)
