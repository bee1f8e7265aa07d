"""Training the inference model: a small planted formula, checkpoints, seeds, warm start, bad data."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from stlgan.config import TLINetTraining
from stlgan.errors import SchemaError, StlganError
from stlgan.formula import parse
from stlgan.formula.semantics import robustness
from stlgan.nn.config import default_config
from stlgan.nn.inference_model import InferenceModel
from stlgan.train.inference import train_inference

NAMES = ("x", "y")
PLANTED = parse("G[0,8] (x < 1)")
NO_EPOCHS = TLINetTraining(epochs=0)


def planted_data(rng: np.random.Generator, n: int = 100) -> tuple[np.ndarray, np.ndarray]:
    """Positives keep x below 1 throughout; each negative exceeds it at one random step."""
    pos = rng.uniform(-2.0, 0.8, size=(n, 9, 2))
    neg = rng.uniform(-2.0, 0.8, size=(n, 9, 2))
    neg[np.arange(n), rng.integers(0, 9, n), 0] = rng.uniform(1.2, 3.0, n)
    return pos, neg


def test_learns_a_planted_formula(rng):
    pos, neg = planted_data(rng)
    seen = []
    model, metrics = train_inference(
        default_config(2, 8),
        pos,
        neg,
        NAMES,
        training=TLINetTraining(epochs=10, eval_every=5, batch_size=16),
        seed=0,
        progress=seen.append,
    )
    assert metrics["train_mcr"] <= 0.05 and metrics["val_mcr"] <= 0.1, (metrics, str(model.decode()))
    assert set(metrics) >= {"train_mcr", "val_mcr", "margin", "epochs", "best_epoch"}
    assert {e.phase for e in seen} == {"inference"} and seen[-1].iteration is None
    assert [e.done for e in seen] == list(range(1, 11)) and seen[-1].total == 10
    assert "decoded_train_mcr" in seen[-1].metrics and "decoded_val_mcr" in seen[-1].metrics
    # The reported MCR is the decoded formula's, by the exact monitor.
    fresh_pos, fresh_neg = planted_data(np.random.default_rng(7), 200)
    formula = model.decode()
    agree = np.concatenate(
        [robustness(formula, fresh_pos, NAMES) > 0, robustness(formula, fresh_neg, NAMES) <= 0]
    )
    assert agree.mean() >= 0.9, str(formula)
    assert robustness(PLANTED, fresh_pos, NAMES).min() > 0  # the data really is planted


def test_same_seed_same_model_and_different_seed_different_start(rng):
    pos, neg = planted_data(rng, 40)
    config, training = default_config(2, 8), TLINetTraining(epochs=3)
    a, ma = train_inference(config, pos, neg, NAMES, training=training, seed=3)
    b, mb = train_inference(config, pos, neg, NAMES, training=training, seed=3)
    c, _ = train_inference(config, pos, neg, NAMES, training=training, seed=4)
    assert ma == mb
    for key, value in a.tlinet.state_dict().items():
        assert torch.equal(value, b.tlinet.state_dict()[key]), key
    assert not torch.equal(a.tlinet.predicates.b, c.tlinet.predicates.b)


def test_warm_start_continues_from_the_given_model(rng):
    pos, neg = planted_data(rng, 40)
    model, _ = train_inference(
        default_config(2, 8), pos, neg, NAMES, training=TLINetTraining(epochs=4), seed=0
    )
    offset = model.tlinet.predicates.offset.clone()
    same, metrics = train_inference(
        model, pos, neg, NAMES, training=TLINetTraining(epochs=0), seed=1, round_thresholds=False
    )
    assert same is model and metrics["epochs"] == 0
    assert torch.equal(model.tlinet.predicates.offset, offset)  # normalisation kept, not refitted
    with pytest.raises(StlganError, match="reads features"):
        train_inference(model, pos, neg, ("a", "b"), training=TLINetTraining(epochs=1))


def test_checkpoint_with_the_best_decoded_accuracy_is_kept(rng):
    pos, neg = planted_data(rng, 60)
    model, metrics = train_inference(
        default_config(2, 8), pos, neg, NAMES, training=TLINetTraining(epochs=12, eval_every=3), seed=2
    )
    assert metrics["best_epoch"] in (0, 3, 6, 9, 12)
    x = torch.as_tensor(np.concatenate([pos, neg]))
    labels = np.r_[np.ones(60), -np.ones(60)]
    exact = robustness(model.decode(), x.numpy(), NAMES)
    np.testing.assert_allclose(model(x, hard=True).detach().numpy(), exact, atol=1e-9)
    assert np.mean(np.where(exact > 0, 1, -1) != labels) <= 0.5


def test_rules_are_trained_with_and_reported_in_the_formula(rng):
    pos, neg = planted_data(rng, 40)
    rule = parse("G[0,8] (y < 5)")
    model, _ = train_inference(
        default_config(2, 8), pos, neg, NAMES, training=TLINetTraining(epochs=2), rules=[rule], seed=0
    )
    assert isinstance(model, InferenceModel) and model.rule_formulas == (rule,)
    assert rule in model.decode().children() or model.decode() == rule


def test_only_positives_is_a_clear_error(rng):
    pos, _ = planted_data(rng, 10)
    with pytest.raises(StlganError, match="needs negative trajectories"):
        train_inference(None, pos, np.zeros((0, 9, 2)), NAMES, training=TLINetTraining(epochs=1))


@pytest.mark.parametrize(
    ("pos", "neg", "message"),
    [
        (np.zeros((4, 9)), np.zeros((4, 9, 2)), r"shape \[N, T\+1, D\]"),
        (np.full((4, 9, 2), np.nan), np.zeros((4, 9, 2)), "NaN"),
        (np.zeros((4, 9, 2)), np.zeros((4, 7, 2)), "negatives"),
        (np.zeros((4, 9, 3)), np.zeros((4, 9, 3)), "feature names"),
    ],
)
def test_bad_arrays_are_refused_with_one_message(pos, neg, message):
    with pytest.raises((SchemaError, StlganError), match=message):
        train_inference(None, pos, neg, NAMES, training=TLINetTraining(epochs=1))


def test_search_initialisation_alone_places_the_planted_conjunct(rng):
    pos, neg = planted_data(rng)
    model, metrics = train_inference(default_config(2, 8), pos, neg, NAMES, training=NO_EPOCHS, seed=0)
    assert metrics["train_mcr"] <= 0.05, str(model.decode())
    random, random_metrics = train_inference(
        default_config(2, 8, init="random"), pos, neg, NAMES, training=NO_EPOCHS
    )
    assert random_metrics["train_mcr"] > metrics["train_mcr"]


def test_search_initialisation_finds_a_disjunction(rng):
    """Positives: x stays above 1, or y drops below −1 at some point; negatives: neither."""
    n = 120
    pos_a = rng.uniform(1.2, 3.0, size=(n // 2, 9, 2))
    pos_b = rng.uniform(-0.8, 0.8, size=(n // 2, 9, 2))
    pos_b[np.arange(n // 2), rng.integers(0, 9, n // 2), 1] = rng.uniform(-3.0, -1.2, n // 2)
    neg = rng.uniform(-0.8, 0.8, size=(n, 9, 2))
    neg[: n // 2, :, 0] = rng.uniform(1.2, 3.0, size=(n // 2, 9))
    neg[np.arange(n // 2), rng.integers(0, 9, n // 2), 0] = rng.uniform(-0.5, 0.5, n // 2)
    pos = np.concatenate([pos_a, pos_b])
    config = default_config(2, 8, boolean_layers=2, n_predicates=8)
    model, metrics = train_inference(config, pos, neg, NAMES, training=NO_EPOCHS, seed=0)
    assert metrics["train_mcr"] <= 0.05, str(model.decode())
    assert "|" in str(model.decode())


def test_patience_stops_once_validation_and_margin_stop_improving(rng):
    pos, neg = planted_data(rng, 60)
    config = default_config(2, 8)
    base = TLINetTraining(epochs=60, eval_every=2, batch_size=16)
    full, full_metrics = train_inference(config, pos, neg, NAMES, seed=0, training=base.replace(patience=0))
    seen: list[tuple[int, int]] = []
    early, metrics = train_inference(
        config, pos, neg, NAMES, seed=0, training=base.replace(patience=4),
        progress=lambda event: seen.append((event.done, event.total)),
    )  # fmt: skip
    assert full_metrics["epochs_run"] == 60 and metrics["epochs"] == 60
    # The planted formula is found within a few epochs; four epochs without progress end training.
    assert metrics["epochs_run"] < 60 and metrics["epochs_run"] % 2 == 0
    assert metrics["best_epoch"] <= metrics["epochs_run"] - 4 or metrics["best_epoch"] == 0
    assert seen[-1] == (60, 60)  # the progress bar completes
    assert metrics["val_mcr"] <= full_metrics["val_mcr"] + 0.05
    # The same run, cut at the same epoch, is the same training: early stopping changes nothing else.
    cut, cut_metrics = train_inference(
        config, pos, neg, NAMES, seed=0, training=base.replace(patience=0, epochs=metrics["epochs_run"])
    )
    assert str(cut.decode()) == str(early.decode())
    assert cut_metrics["val_mcr"] == metrics["val_mcr"] and cut_metrics["margin"] == metrics["margin"]


def test_patience_is_a_training_setting_and_is_validated():
    from stlgan.config import AdversarialConfig, TLINetSettings
    from stlgan.errors import ConfigError

    assert TLINetTraining().patience > 0  # on by default for `stlgan infer`
    assert TLINetSettings().training().patience > 0 and TLINetSettings(patience=0).training().patience == 0
    # the adversarial loop trains every epoch unless its inference section sets a patience
    assert AdversarialConfig().inference.training(default_patience=0).patience == 0
    assert AdversarialConfig(inference={"patience": 7}).inference.training(default_patience=0).patience == 7
    with pytest.raises(ConfigError, match="patience"):
        TLINetTraining(patience=-1)
