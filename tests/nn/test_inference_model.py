"""The inference model: TLINet ∧ frozen rules, files (safe loading), compile/decode round trip."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import torch

from stlgan.errors import ArtifactError
from stlgan.formula import parse
from stlgan.formula.semantics import robustness
from stlgan.nn.compile import compile_formula
from stlgan.nn.config import TemporalLayerConfig, default_config
from stlgan.nn.inference_model import InferenceModel

NAMES = ("x", "y")
TAU1 = [TemporalLayerConfig(tau=1.0)]  # integer window bounds decode to themselves
FRAGMENT = "G[0,5] (x > 1) & F[3,9] (y < 0.25)"


def _represent_fragment(model: InferenceModel) -> None:
    """Set the network (default layout: x>, x<, y>, y<) to represent FRAGMENT."""
    net = model.tlinet
    with torch.no_grad():
        net.predicates.offset.zero_()
        net.predicates.scale.fill_(1.0)
        net.predicates.b.copy_(torch.tensor([1.0, 0.0, 0.0, -0.25], dtype=torch.float64))
        layer = net.temporal[0]
        layer.t1.copy_(torch.tensor([0.0, 0.0, 0.0, 3.0], dtype=torch.float64))
        layer.t2.copy_(torch.tensor([5.0, 10.0, 10.0, 9.0], dtype=torch.float64))
        layer.kappa.copy_(torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=torch.float64))
        net.boolean[0].p.copy_(torch.tensor([[1.0, 0.0, 0.0, 1.0]], dtype=torch.float64))
        net.boolean[0].kappa.fill_(0.0)


@pytest.fixture
def signals(rng) -> torch.Tensor:
    return torch.as_tensor(rng.normal(scale=2.0, size=(64, 11, 2)))


def test_decoding_a_network_set_to_a_fragment_formula_gives_it_back():
    model = InferenceModel(default_config(2, 10, temporal=TAU1), NAMES)
    _represent_fragment(model)
    assert model.decode() == parse(FRAGMENT)


def test_compiled_fragment_formula_agrees_with_the_network_that_represents_it(signals):
    model = InferenceModel(default_config(2, 10, temporal=TAU1), NAMES)
    _represent_fragment(model)
    compiled = compile_formula(parse(FRAGMENT), NAMES)
    torch.testing.assert_close(model(signals, hard=True), compiled(signals, hard=True))
    exact = torch.as_tensor(robustness(parse(FRAGMENT), signals.numpy(), NAMES))
    decided = exact.abs() > 1e-6
    assert decided.sum() > 50
    assert torch.equal(torch.sign(model(signals)[decided]), torch.sign(exact[decided]))
    assert torch.equal(torch.sign(compiled(signals)[decided]), torch.sign(exact[decided]))
    assert compile_formula(model.decode(), NAMES).formula == compiled.formula


def test_rules_are_frozen_and_conjoined(signals):
    rule = parse("G[0,10] (y < 3)")
    model = InferenceModel(default_config(2, 10, temporal=TAU1), NAMES, [rule])
    _represent_fragment(model)
    assert all(not p.requires_grad for p in model.rules.parameters())
    assert model.decode() == parse(f"{FRAGMENT} & G[0,10] (y < 3)")
    exact = robustness(model.decode(), signals.numpy(), NAMES)
    np.testing.assert_allclose(model(signals, hard=True).detach().numpy(), exact, atol=1e-9)
    soft = model(signals)
    decided = np.abs(exact) > 1e-6
    assert np.array_equal(np.sign(soft.detach().numpy()[decided]), np.sign(exact[decided]))
    soft.sum().backward()
    assert model.tlinet.predicates.b.grad is not None
    trainable = {name for name, p in model.named_parameters() if p.requires_grad}
    assert trainable and all(name.startswith("tlinet.") for name in trainable)


def test_a_true_rule_is_neutral_and_keeps_gradients_finite(signals):
    plain = InferenceModel(default_config(2, 10, temporal=TAU1), NAMES, [parse("G[0,10] (y < 3)")])
    with_true = InferenceModel(
        default_config(2, 10, temporal=TAU1), NAMES, [parse("G[0,10] (y < 3)"), parse("true")]
    )
    for model in (plain, with_true):
        _represent_fragment(model)
    assert with_true.decode() == plain.decode()
    soft = with_true(signals)
    torch.testing.assert_close(soft, plain(signals))
    soft.sum().backward()
    assert torch.isfinite(with_true.tlinet.predicates.b.grad).all()


def test_save_and_load_round_trip(tmp_path, signals):
    model = InferenceModel(default_config(2, 10, boolean_layers=2), NAMES, [parse("G[0,10] (y < 3)")])
    model.tlinet.fit_data(signals)
    model.decode_masks = [m.clone() for m in model.tlinet.hard_masks()]
    model.decode_masks[0][0, 0] = not bool(model.decode_masks[0][0, 0])
    path = tmp_path / "model.pt"
    model.save(path, {"metrics": {"train_mcr": 0.25}})
    loaded = InferenceModel.load(path)
    assert loaded.decode() == model.decode()
    torch.testing.assert_close(loaded(signals, hard=True), model(signals, hard=True))
    torch.testing.assert_close(loaded(signals), model(signals))
    assert loaded.meta["metrics"] == {"train_mcr": 0.25}
    assert loaded.meta["feature_names"] == list(NAMES)
    assert loaded.meta["rules"] == ["G[0,10] (y < 3)"]
    assert parse(loaded.meta["formula"]) == model.decode()
    assert set(loaded.meta["normalisation"]) == {"offset", "scale"}
    assert loaded.config == model.config


def test_corrupt_and_foreign_files_are_refused(tmp_path):
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"\x80\x04 definitely not a model" * 10)
    with pytest.raises(ArtifactError, match="corrupt.pt"):
        InferenceModel.load(corrupt)
    json_file = tmp_path / "model.json"
    json_file.write_text('{"format": "stlgan.tlinet"}')
    with pytest.raises(ArtifactError):
        InferenceModel.load(json_file)
    from stlgan.artifacts import save_bundle

    foreign = tmp_path / "policy.pt"
    save_bundle(foreign, "stlgan.policy", {"w": torch.zeros(2)}, {})
    with pytest.raises(ArtifactError, match="stlgan.policy"):
        InferenceModel.load(foreign)
    mismatched = tmp_path / "mismatch.pt"
    model = InferenceModel(default_config(2, 10, temporal=TAU1), NAMES)
    model.save(mismatched)
    from stlgan.artifacts import load_bundle

    state, meta = load_bundle(mismatched, "stlgan.tlinet")
    meta["config"]["boolean"] = [{"width": 2, "type": "learned"}, {"width": 1, "type": "learned"}]
    save_bundle(mismatched, "stlgan.tlinet", state, meta)
    with pytest.raises(ArtifactError, match="do not match"):
        InferenceModel.load(mismatched)


class _Hostile:
    """Unpickling this would create the marker file: proof that code ran."""

    marker = ""

    def __reduce__(self):
        return (open, (self.marker, "w"))


def test_hostile_pickle_is_refused_without_running_its_code(tmp_path):
    marker = tmp_path / "pwned"
    _Hostile.marker = str(marker)
    path = tmp_path / "hostile.pt"
    torch.save({"format": "stlgan.tlinet", "version": 1, "meta": "{}", "state": {"x": _Hostile()}}, path)
    with pytest.raises(ArtifactError):
        InferenceModel.load(path)
    assert not marker.exists()
    plain = tmp_path / "hostile.pkl"
    plain.write_bytes(pickle.dumps(_Hostile()))
    with pytest.raises(ArtifactError):
        InferenceModel.load(plain)
    assert not marker.exists()
