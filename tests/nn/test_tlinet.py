"""TLINet layers, network config, projections and loss."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import yaml

from stlgan.config import TLINetSettings, TLINetTraining, load_config
from stlgan.errors import ConfigError, SignalError
from stlgan.nn.config import BooleanLayerConfig, TemporalLayerConfig, TLINetConfig, default_config
from stlgan.nn.tlinet import BooleanLayer, TemporalLayer, TLINet
from stlgan.train.inference import bimodal_regulariser, inference_loss


def _net(seed: int = 0, **kwargs) -> TLINet:
    config = TLINetConfig(**{"n_features": 2, "horizon": 10, **kwargs})
    return TLINet(config, generator=torch.Generator().manual_seed(seed))


# ------------------------------------------------------------------------------------------- config
def test_default_config_follows_the_paper():
    one = default_config(5, 24)
    assert one.predicate_count == 10 and len(one.temporal) == 1
    assert [layer.width for layer in one.boolean] == [1]
    two = default_config(4, 57, boolean_layers=2)
    assert [layer.width for layer in two.boolean] == [2, 1]
    assert two.predicate_coords == [0, 0, 1, 1, 2, 2, 3, 3]


def test_config_yaml_round_trip(tmp_path):
    config = TLINetConfig(
        n_features=3,
        horizon=20,
        temporal=[TemporalLayerConfig("G", 0.5), TemporalLayerConfig()],
        boolean=[BooleanLayerConfig(2, "and"), BooleanLayerConfig(1, "or")],
        beta=3.0,
    )
    path = tmp_path / "net.yaml"
    path.write_text(yaml.safe_dump(config.to_dict(), sort_keys=False))
    assert load_config(path, TLINetConfig) == config
    assert TLINetConfig.from_dict(config.to_dict()) == config


def test_config_file_may_leave_data_sizes_to_the_caller(tmp_path):
    path = tmp_path / "net.yaml"
    path.write_text("boolean:\n  - {width: 2}\n  - {width: 1}\nepochs: 3\n")
    settings = load_config(path, TLINetSettings)
    config = settings.architecture(4, 7)
    assert (config.n_features, config.horizon, len(config.boolean)) == (4, 7, 2)
    assert settings.training().epochs == 3


def test_architecture_and_training_are_apart():
    settings = TLINetSettings(epochs=5, n_predicates=6, lr=0.5)
    config = settings.architecture(3, 10, boolean_layers=2)
    assert "epochs" not in config.to_dict() and "lr" not in config.to_dict()
    assert [layer.width for layer in config.boolean] == [2, 1] and config.predicate_count == 6
    assert settings.training() == TLINetTraining(epochs=5, lr=0.5)


def test_a_bundle_config_of_the_old_format_still_loads():
    # model bundles written before the split stored the training keys beside the architecture
    old = {
        **default_config(2, 10).to_dict(),
        **TLINetTraining().to_dict(),
        "temporal": [{"type": "F", "tau": 1}],
    }
    config = TLINetConfig.from_dict(old)
    assert config.temporal[0].type == "F" and not hasattr(config, "epochs")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("n_features: 2\nhorizon: 5\nlearning_rate: 0.1\n", "learning_rate: unknown key; known keys:"),
        ("n_features: 2\nhorizon: 5\ntemporal: [{type: F, slope: 2}]\n", "temporal[0].slope: unknown key"),
        ("n_features: 2\nhorizon: 5\nboolean: [{width: 2}]\n", "last Boolean layer must have width 1"),
        ("n_features: 2\nhorizon: 5\ntemporal: [{type: X}]\n", "temporal[0].type: must be one of"),
        ("n_features: 2\nhorizon: 5\ntemporal: [{}, {}, {}]\n", "temporal: must have at most 2 item(s)"),
        ("n_features: 2\nhorizon: 5\ncoords: [0, 2]\n", "coords must be feature indices in [0, 1], got 2"),
        ("n_features: 2\n", "horizon: is required"),
        ("n_features: 2\nhorizon: true\n", "horizon: must be an integer, got True"),
        ("n_features: 2\nhorizon: 5\nbeta: '2'\n", "beta: must be a number, got '2'"),
        ("- 1\n- 2\n", "expected a mapping"),
        ("n_features: [\n", "not valid YAML"),
    ],
)
def test_bad_config_files_name_the_problem(tmp_path, text, message):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_config(path, TLINetConfig)
    assert message in str(info.value) and str(info.value).startswith(str(path))


def test_unknown_key_lists_the_allowed_ones():
    with pytest.raises(ConfigError) as info:
        TLINetSettings.from_dict({"betta": 2})
    assert "betta: unknown key" in str(info.value)
    assert "beta" in str(info.value) and "epochs" in str(info.value)


# ------------------------------------------------------------------------------------------- layers
def test_temporal_layer_at_zero_with_hard_window_is_exact_min_and_max(rng):
    layer = TemporalLayer(3, horizon=9, kind="learned", tau=1.0, dtype=torch.float64)
    with torch.no_grad():
        layer.t1.copy_(torch.tensor([0.0, 2.0, 4.0]))
        layer.t2.copy_(torch.tensor([9.0, 5.0, 6.0]))
        layer.kappa.copy_(torch.tensor([1.0, 0.0, 0.9]))
    r = torch.as_tensor(rng.normal(size=(4, 3, 10)))
    out, valid = layer(r, torch.ones(3, 10, dtype=torch.float64), sliding=False, hard=True, beta=2.5, h=1.0)
    expected = torch.stack([r[:, 0].amax(-1), r[:, 1, 2:6].amin(-1), r[:, 2, 4:7].amax(-1)], 1)
    torch.testing.assert_close(out, expected)
    assert valid.tolist() == [1.0, 1.0, 1.0]


def test_sliding_temporal_layer_cuts_windows_at_the_end_and_marks_undefined_steps(rng):
    layer = TemporalLayer(1, horizon=7, kind="G", tau=1.0, dtype=torch.float64)
    with torch.no_grad():
        layer.t1.fill_(2.0)
        layer.t2.fill_(4.0)
    r = torch.as_tensor(rng.normal(size=(2, 1, 8)))
    out, valid = layer(r, torch.ones(1, 8, dtype=torch.float64), sliding=True, hard=True, beta=2.5, h=1.0)
    for i in range(8):
        window = r[:, 0, i + 2 : min(i + 4, 7) + 1]
        if i + 2 <= 7:
            torch.testing.assert_close(out[:, 0, i], window.amin(-1))
    assert valid[0].tolist() == [1, 1, 1, 1, 1, 1, 0, 0]


def test_soft_temporal_layer_tends_to_the_exact_one_at_high_temperature(rng):
    layer = TemporalLayer(2, horizon=9, kind="learned", tau=1.0, dtype=torch.float64)
    with torch.no_grad():
        layer.t1.copy_(torch.tensor([1.0, 3.0]))
        layer.t2.copy_(torch.tensor([6.0, 8.0]))
        layer.kappa.copy_(torch.tensor([1.0, 0.0]))
    r = torch.as_tensor(rng.normal(size=(5, 2, 10)))
    ones = torch.ones(2, 10, dtype=torch.float64)
    exact, _ = layer(r, ones, sliding=True, hard=True, beta=2.5, h=1.0)
    errors = [
        (layer(r, ones, sliding=True, hard=False, beta=beta, h=1.0)[0] - exact)[..., :4].abs().max().item()
        for beta in (2.5, 25.0, 250.0)
    ]
    assert errors[0] > errors[1] > errors[2] and errors[2] < 1e-2


def test_boolean_layer_with_binary_p_is_exact_and_vectorised_over_modules(rng):
    layer = BooleanLayer(4, 3, "learned", torch.float64)
    with torch.no_grad():
        layer.p.copy_(torch.tensor([[1.0, 0.0, 1.0, 0.0], [0.0, 1.0, 1.0, 1.0], [1.0, 1.0, 1.0, 1.0]]))
        layer.kappa.copy_(torch.tensor([1.0, 0.0, 0.0]))
    x = torch.as_tensor(rng.normal(size=(6, 4)))
    soft = layer(x, hard=False)
    hard = layer(x, hard=True)
    expected = torch.stack([x[:, [0, 2]].amax(-1), x[:, [1, 2, 3]].amin(-1), x.amin(-1)], 1)
    torch.testing.assert_close(soft, expected)
    torch.testing.assert_close(hard, expected)


def test_empty_hard_selection_is_true_for_and_false_for_or():
    layer = BooleanLayer(2, 2, "learned", torch.float64)
    with torch.no_grad():
        layer.p.fill_(0.2)
        layer.kappa.copy_(torch.tensor([0.0, 1.0]))
    out = layer(torch.tensor([[1.0, -2.0]], dtype=torch.float64), hard=True)
    assert out.tolist() == [[math.inf, -math.inf]]


# -------------------------------------------------------------------------------------- projections
def test_projection_enforces_window_order_even_when_t2_is_zero():
    net = _net()
    layer = net.temporal[0]
    with torch.no_grad():
        layer.t1.copy_(torch.tensor([-3.0, 5.0, 12.0, 4.0]))
        layer.t2.copy_(torch.tensor([0.0, 2.0, 30.0, 4.5]))
    ref = layer.t1
    net.project_()
    assert layer.t1 is ref  # edited in place: the optimiser still holds the same tensor
    t1, t2 = layer.t1.tolist(), layer.t2.tolist()
    assert all(0 <= a <= b - 1 and b <= 10 for a, b in zip(t1, t2, strict=True))
    assert t2[0] == 1.0 and t1[0] == 0.0


def test_projection_clamps_p_kappa_epsilon_and_revives_dead_rows_in_place():
    net = _net(boolean=[BooleanLayerConfig(2), BooleanLayerConfig(1)])
    layer = net.boolean[0]
    optimiser = torch.optim.Adam(net.parameters(), lr=0.1)
    with torch.no_grad():
        layer.p.copy_(torch.tensor([[-1.0, -0.5, 0.0, -2.0], [2.0, 0.3, -1.0, 0.7]], dtype=torch.float64))
        layer.kappa.copy_(torch.tensor([1.5, -0.2]))
        net.epsilon.fill_(-3.0)
    net.project_(torch.Generator().manual_seed(1))
    assert (layer.p[0] > 0).any() and ((layer.p >= 0) & (layer.p <= 1)).all()
    assert layer.p[1].tolist() == [1.0, 0.3, 0.0, 0.7]
    assert layer.kappa.tolist() == [1.0, 0.0]
    assert net.epsilon.item() == pytest.approx(1e-5)
    assert any(p is layer.p for group in optimiser.param_groups for p in group["params"])


def test_nested_projection_keeps_the_outer_window_readable():
    net = _net(temporal=[TemporalLayerConfig(), TemporalLayerConfig()])
    inner, outer = net.temporal
    with torch.no_grad():
        inner.t1.fill_(8.0)
        inner.t2.fill_(9.0)
        outer.t1.fill_(8.0)
        outer.t2.fill_(10.0)
    net.project_()
    assert ((inner.t1 + outer.t1) <= 9 + 1e-12).all()


def test_coordinate_gains_are_signs_and_linear_directions_unit_vectors():
    net = _net()
    assert net.predicates.a.tolist() == [1.0, -1.0, 1.0, -1.0]
    assert not net.predicates.a.requires_grad
    linear = _net(predicate="linear")
    torch.testing.assert_close(linear.predicates.a.norm(dim=1), torch.ones(4, dtype=torch.float64))


# ------------------------------------------------------------------------------------------ network
@pytest.mark.parametrize("straight_through", [True, False])
def test_gradients_reach_every_learned_parameter(rng, straight_through):
    net = _net(
        temporal=[TemporalLayerConfig(), TemporalLayerConfig()],
        boolean=[BooleanLayerConfig(2), BooleanLayerConfig(1)],
        straight_through=straight_through,
    )
    x = torch.as_tensor(rng.normal(size=(16, 11, 2)))
    net.fit_data(x, torch.Generator().manual_seed(0))
    labels = torch.as_tensor(np.where(rng.random(16) < 0.5, 1.0, -1.0))
    inner, outer = net.temporal
    with torch.no_grad():
        net.epsilon.fill_(10.0)  # every trace violates the margin: ε gets a gradient
        # Windows whose ramps lie inside the readable range (else their gradient is rightly 0).
        inner.t1.fill_(1.3), inner.t2.fill_(2.6), outer.t1.fill_(2.4), outer.t2.fill_(5.5)
        for layer in net.boolean:
            layer.p.uniform_(0.3, 0.9)
    loss, metrics = inference_loss(net, net(x), labels)
    loss.backward()
    for name, parameter in net.named_parameters():
        if parameter.requires_grad:
            assert parameter.grad is not None and parameter.grad.abs().sum() > 0, name
    assert set(metrics) >= {"loss", "hinge", "epsilon", "bimodal", "l2", "accuracy"}


def test_everything_is_float64_by_default_and_float32_on_request(rng):
    x = torch.as_tensor(rng.normal(size=(3, 11, 2)), dtype=torch.float32)
    net = _net()
    assert all(t.dtype == torch.float64 for t in net.state_dict().values() if t.is_floating_point())
    assert net(x).dtype == torch.float64
    net32 = _net(dtype="float32")
    assert all(t.dtype == torch.float32 for t in net32.state_dict().values() if t.is_floating_point())
    assert net32(x).dtype == torch.float32


def test_signals_of_the_wrong_shape_are_refused():
    net = _net()
    with pytest.raises(SignalError, match=r"\[B, 11, 2\]"):
        net(torch.zeros(3, 12, 2))


def test_normalisation_is_fitted_on_the_data_and_undone_in_hard_mode(rng):
    x = torch.as_tensor(rng.normal(loc=50.0, scale=10.0, size=(200, 11, 2)))
    net = _net()
    net.fit_data(x)
    assert abs(net.predicates.offset[0].item() - 50.0) < 2.0
    assert abs(net.predicates.scale[0].item() - 10.0) < 2.0
    sign, theta = net.predicates.real_units()
    hard = net.predicates(x, hard=True)
    soft = net.predicates(x, hard=False)
    torch.testing.assert_close(hard[:, 0], sign[0] * (x[..., 0] - theta[0]))
    assert torch.equal(torch.sign(hard), torch.sign(soft))  # real units only rescale by a positive factor


def test_bimodal_regulariser_is_zero_on_binary_values_and_peaks_at_one_half():
    zero = bimodal_regulariser([torch.tensor([0.0, 1.0]), torch.tensor([1.0])])
    half = bimodal_regulariser([torch.tensor([0.5, 0.5]), torch.tensor([0.5])])
    assert zero.item() == 0.0 and half.item() == pytest.approx((0.5 + 0.25) / 2)


@pytest.mark.parametrize("seed", range(4))
def test_straight_through_output_has_the_sign_of_the_decoded_formula(seed):
    gen = torch.Generator().manual_seed(seed)
    net = _net(
        seed,
        temporal=[TemporalLayerConfig(), TemporalLayerConfig()] if seed % 2 else [TemporalLayerConfig()],
        boolean=[BooleanLayerConfig(3), BooleanLayerConfig(1)],
    )
    x = torch.randn(200, 11, 2, generator=gen, dtype=torch.float64)
    net.fit_data(x, gen)
    with torch.no_grad():  # fractional parameters everywhere; every module selects something
        for layer in net.temporal:
            layer.t1.uniform_(0.0, 5.0, generator=gen)
            layer.t2.uniform_(5.0, 10.0, generator=gen)
        for layer in net.boolean:
            layer.p.uniform_(0.2, 0.95, generator=gen)
            layer.p[:, 0] = 0.9
    net.project_(gen)
    hard = net(x, hard=True).detach()
    soft = net(x).detach()
    decided = hard.abs() > 1e-9
    assert decided.sum() > 150
    assert torch.equal(torch.sign(soft[decided]), torch.sign(hard[decided]))
