"""Decoding TLINet into formulas: exactness against the exact monitor, known formulas, pruning."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from stlgan.formula.ast import FALSE, Always, And, Eventually, Interval, Predicate
from stlgan.formula.semantics import robustness
from stlgan.nn.config import BooleanLayerConfig, TemporalLayerConfig, TLINetConfig, default_config
from stlgan.nn.decode import decode_tlinet, greedy_prune, misclassified
from stlgan.nn.tlinet import TLINet

NAMES = ("x", "y", "z")

STRUCTURES = [
    # (predicate kind, temporal layers, Boolean widths)
    ("coordinate", ["learned"], [1]),
    ("coordinate", ["learned"], [2, 1]),
    ("coordinate", ["learned", "learned"], [1]),
    ("coordinate", ["F", "G"], [3, 1]),
    ("linear", ["learned"], [2, 1]),
    ("linear", ["G", "learned"], [2, 2, 1]),
]


def _random_network(seed: int, kind: str, temporal: list[str], widths: list[int]):
    """A network with arbitrary (projected) parameters and a batch of traces to run it on."""
    gen = torch.Generator().manual_seed(seed)
    rng = np.random.default_rng(seed)
    horizon = int(rng.integers(2, 22))
    config = TLINetConfig(
        n_features=3,
        horizon=horizon,
        predicate=kind,
        temporal=[TemporalLayerConfig(t, tau=float(rng.choice([0.5, 1.0, 2.0]))) for t in temporal],
        boolean=[BooleanLayerConfig(w) for w in widths],
    )
    net = TLINet(config, generator=gen)
    signals = torch.as_tensor(rng.normal(size=(32, horizon + 1, 3)) * rng.uniform(0.5, 5.0, size=3))
    net.fit_data(signals, gen)
    with torch.no_grad():  # arbitrary parameters, then the projection, as during training
        for layer in net.temporal:
            layer.t1.uniform_(-2.0, horizon + 2.0, generator=gen)
            layer.t2.uniform_(-2.0, horizon + 2.0, generator=gen)
            layer.kappa.copy_(torch.rand(layer.kappa.shape, generator=gen, dtype=torch.float64))
        for layer in net.boolean:
            layer.p.uniform_(-0.2, 1.2, generator=gen)
            layer.kappa.copy_(torch.rand(layer.kappa.shape, generator=gen, dtype=torch.float64))
    net.project_(gen)
    return net, signals


@pytest.mark.parametrize("structure", STRUCTURES, ids=lambda s: f"{s[0]}-{'.'.join(s[1])}-{s[2]}")
@pytest.mark.parametrize("seed", range(12))
def test_hard_network_equals_exact_robustness_of_the_decoded_formula(structure, seed):
    net, signals = _random_network(seed, *structure)
    formula = decode_tlinet(net, NAMES)
    hard = net(signals, hard=True).detach().numpy()
    exact = robustness(formula, signals.numpy(), NAMES)
    assert np.array_equal(np.isinf(hard), np.isinf(exact)), str(formula)
    finite = np.isfinite(exact)
    assert np.all(hard[~finite] == exact[~finite]), str(formula)
    np.testing.assert_allclose(hard[finite], exact[finite], rtol=0, atol=1e-6, err_msg=str(formula))


@pytest.mark.parametrize("allow_improvement", [False, True])
@pytest.mark.parametrize("seed", range(6))
def test_pruned_formula_keeps_the_training_mcr(seed, allow_improvement):
    net, signals = _random_network(seed, "coordinate", ["learned"], [2, 1])
    labels = torch.as_tensor(np.where(np.random.default_rng(seed).random(len(signals)) < 0.5, 1, -1))
    before = decode_tlinet(net, NAMES)
    masks = greedy_prune(net, signals, labels, allow_improvement=allow_improvement)
    after = decode_tlinet(net, NAMES, masks)
    r_before = torch.as_tensor(robustness(before, signals.numpy(), NAMES))
    r_after = torch.as_tensor(robustness(after, signals.numpy(), NAMES))
    if allow_improvement:
        assert misclassified(r_after, labels) <= misclassified(r_before, labels)
    else:
        assert misclassified(r_before, labels) == misclassified(r_after, labels)
    assert sum(int(m.sum()) for m in masks) <= sum(int(m.sum()) for m in net.hard_masks())
    np.testing.assert_allclose(net(signals, hard=True, masks=masks).detach().numpy(), r_after.numpy())


def _set_network(net: TLINet, windows, kappas, p_rows, b_kappa):
    with torch.no_grad():
        layer = net.temporal[0]
        layer.t1.copy_(torch.tensor([w[0] for w in windows], dtype=torch.float64))
        layer.t2.copy_(torch.tensor([w[1] for w in windows], dtype=torch.float64))
        layer.kappa.copy_(torch.tensor(kappas, dtype=torch.float64))
        net.boolean[0].p.copy_(torch.tensor(p_rows, dtype=torch.float64))
        net.boolean[0].kappa.copy_(torch.tensor(b_kappa, dtype=torch.float64))


def test_a_network_set_to_a_known_formula_decodes_to_it():
    # predicates: x > θ, x < θ, y > θ, y < θ (default coordinate layout, signs +, −, +, −);
    # τ = 1, so integer bounds are the decoded interval exactly
    net = TLINet(default_config(2, 10, temporal=[TemporalLayerConfig(tau=1.0)]))
    with torch.no_grad():
        net.predicates.b.copy_(torch.tensor([1.0, -2.0, 0.5, -0.25], dtype=torch.float64))
    _set_network(net, [(0, 5), (1, 2), (2, 8), (3, 9)], [0.0, 0.0, 1.0, 1.0], [[1.0, 0.0, 0.0, 1.0]], [0.0])
    expected = And(
        (
            Always(Predicate(((1.0, "x"),), ">", 1.0), Interval(0, 5)),
            Eventually(Predicate(((1.0, "y"),), "<", 0.25), Interval(3, 9)),
        )
    )
    assert decode_tlinet(net, ("x", "y")) == expected


def test_thresholds_come_back_in_real_units():
    net = TLINet(default_config(1, 4))
    with torch.no_grad():
        net.predicates.offset.fill_(10.0)
        net.predicates.scale.fill_(2.0)
        net.predicates.b.copy_(torch.tensor([0.5, 0.5], dtype=torch.float64))  # ŷ > 0.5, −ŷ > 0.5
    _set_network(net, [(0, 4), (0, 4)], [0.0, 0.0], [[1.0, 1.0]], [0.0])
    formula = decode_tlinet(net, ("speed",))
    assert formula == And(
        (
            Always(Predicate(((1.0, "speed"),), ">", 11.0), Interval(0, 4)),
            Always(Predicate(((1.0, "speed"),), "<", 9.0), Interval(0, 4)),
        )
    )


def test_nested_outer_window_is_cut_where_the_inner_operator_is_defined():
    temporal = [TemporalLayerConfig("F", tau=1.0), TemporalLayerConfig("G", tau=1.0)]
    config = TLINetConfig(n_features=1, horizon=10, temporal=temporal)
    net = TLINet(config)
    with torch.no_grad():
        net.temporal[0].t1.fill_(3.0)
        net.temporal[0].t2.fill_(4.0)
        net.temporal[1].t1.fill_(2.0)
        net.temporal[1].t2.fill_(10.0)
        net.boolean[0].p.copy_(torch.tensor([[1.0, 0.0]], dtype=torch.float64))
    formula = decode_tlinet(net, ("x",))
    assert isinstance(formula, Always) and formula.interval == Interval(2, 7)
    assert formula.child.interval == Interval(3, 4)


def test_inactive_modules_are_pruned_and_an_empty_network_is_still_a_formula():
    net = TLINet(default_config(2, 6, boolean_layers=2))
    with torch.no_grad():
        net.boolean[0].p.copy_(torch.tensor([[1.0, 0, 0, 0], [0, 0, 0, 0]], dtype=torch.float64))
        net.boolean[0].kappa.copy_(torch.tensor([0.0, 1.0], dtype=torch.float64))  # ∧, ∨ (empty ∨ = false)
        net.boolean[1].p.copy_(torch.tensor([[1.0, 1.0]], dtype=torch.float64))
        net.boolean[1].kappa.fill_(1.0)  # (x-branch) ∨ false
    formula = decode_tlinet(net, ("x", "y"))
    assert isinstance(formula, (Always, Eventually))  # the empty ∨ vanished from the disjunction
    with torch.no_grad():
        net.boolean[1].p.zero_()
    assert decode_tlinet(net, ("x", "y")) == FALSE  # an empty top-level ∨


def test_greedy_prune_drops_a_redundant_conjunct(rng):
    config = TLINetConfig(
        n_features=1,
        horizon=4,
        coords=[0, 0, 0],
        temporal=[TemporalLayerConfig("G", tau=1.0)],
        boolean=[BooleanLayerConfig(1, "and")],
    )
    net = TLINet(config)  # predicates x > θ0, x < θ1, x > θ2
    with torch.no_grad():
        net.predicates.b.copy_(torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64))
        net.temporal[0].t1.fill_(0.0)
        net.temporal[0].t2.fill_(4.0)
        net.boolean[0].p.copy_(torch.tensor([[1.0, 0.0, 1.0]], dtype=torch.float64))
    assert decode_tlinet(net, ("x",)) == And(
        (
            Always(Predicate(((1.0, "x"),), ">", 1.0), Interval(0, 4)),
            Always(Predicate(((1.0, "x"),), ">", 0.0), Interval(0, 4)),
        )
    )
    signals = torch.as_tensor(rng.uniform(-1.0, 3.0, size=(200, 5, 1)))
    labels = torch.where(signals[..., 0].amin(1) > 1.0, 1, -1)
    masks = greedy_prune(net, signals, labels)
    assert masks[0].tolist() == [[True, False, False]]
    assert decode_tlinet(net, ("x",), masks) == Always(Predicate(((1.0, "x"),), ">", 1.0), Interval(0, 4))


def test_relaxed_conjuncts_accept_the_positives_and_stay_exactly_decodable(rng):
    from stlgan.nn.decode import relax_conjuncts_

    net = TLINet(default_config(2, 10, temporal=[TemporalLayerConfig(tau=1.0)]))
    with torch.no_grad():
        net.predicates.b.copy_(torch.tensor([1.0, -2.0, 0.5, -0.25], dtype=torch.float64))
    # G[0,5](x > 1) ∧ F[3,9](y < 0.25); the branches x < 2 and y > 0.5 are not selected
    _set_network(net, [(0, 5), (1, 2), (2, 8), (3, 9)], [0.0, 0.0, 1.0, 1.0], [[1.0, 0.0, 0.0, 1.0]], [0.0])
    positives = torch.as_tensor(rng.normal(loc=[1.5, 1.0], scale=0.4, size=(200, 11, 2)))
    before = decode_tlinet(net, ("x", "y"))
    assert (robustness(before, positives.numpy(), ("x", "y")) <= 0).mean() > 0.5
    assert relax_conjuncts_(net, positives, coverage=1.0) == 2
    after = decode_tlinet(net, ("x", "y"))
    exact = robustness(after, positives.numpy(), ("x", "y"))
    assert (exact > 0).all()
    # loosened, not rewritten: same structure, thresholds moved outwards onto the 2-digit grid
    (always, eventually) = after.operands
    assert always.interval == Interval(0, 5) and eventually.interval == Interval(3, 9)
    assert always.child.bound < 1.0 and eventually.child.bound > 0.25
    assert round(always.child.bound, 2) == always.child.bound
    torch.testing.assert_close(net(positives, hard=True), torch.as_tensor(exact))
    assert relax_conjuncts_(net, positives, coverage=1.0) == 0  # already accepts them all


def test_tightened_conjuncts_hug_the_positives_envelope(rng):
    from stlgan.nn.decode import fit_conjuncts_

    net = TLINet(default_config(2, 10, temporal=[TemporalLayerConfig(tau=1.0)]))
    with torch.no_grad():
        net.predicates.b.copy_(torch.tensor([1.0, -2.0, 0.5, -0.25], dtype=torch.float64))
    # G[0,5](x > 1) ∧ F[3,9](y < 0.25) on positives far inside both: x ≈ 3, y ≈ −1
    _set_network(net, [(0, 5), (1, 2), (2, 8), (3, 9)], [0.0, 0.0, 1.0, 1.0], [[1.0, 0.0, 0.0, 1.0]], [0.0])
    positives = torch.as_tensor(rng.normal(loc=[3.0, -1.0], scale=0.1, size=(400, 11, 2)))
    assert fit_conjuncts_(net, positives, coverage=0.95) == (0, 0)  # loosening only: nothing to do
    assert fit_conjuncts_(net, positives, coverage=0.95, tighten=True) == (0, 2)
    always, eventually = decode_tlinet(net, ("x", "y")).operands
    assert 2.5 < always.child.bound < 3.0 and -1.2 < eventually.child.bound < -0.9
    for conjunct in (always, eventually):
        accepted = (robustness(conjunct, positives.numpy(), ("x", "y")) > 0).mean()
        assert 0.95 <= accepted < 0.995  # the envelope, rounded outwards
    assert fit_conjuncts_(net, positives, coverage=0.95, tighten=True) == (0, 0)  # a fixed point


def test_relaxing_leaves_a_disjunction_alone(rng):
    from stlgan.nn.decode import relax_conjuncts_

    net = TLINet(default_config(2, 10, temporal=[TemporalLayerConfig(tau=1.0)]))
    _set_network(net, [(0, 5), (1, 2), (2, 8), (3, 9)], [0.0, 0.0, 1.0, 1.0], [[1.0, 0.0, 0.0, 1.0]], [1.0])
    before = decode_tlinet(net, ("x", "y"))
    assert relax_conjuncts_(net, torch.as_tensor(rng.normal(size=(50, 11, 2)))) == 0
    assert decode_tlinet(net, ("x", "y")) == before
