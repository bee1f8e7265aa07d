"""Unit tests of the smooth max/min operators and the time windows (stlgan.nn.smooth)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from stlgan.nn.smooth import (
    averaged_max,
    averaged_min,
    binary_softmax_max,
    hard_window,
    masked_sliding_windows,
    minimum_beta_h,
    sliding_windows,
    sparse_bound,
    sparse_softmax_max,
    sparse_softmax_min,
    time_window,
    window_mask,
)


def ssm_reference(x: np.ndarray, w: np.ndarray, beta: float, h: float) -> float:
    """TLINET.md §5.1 written out in numpy for one row, with the in-window normaliser."""
    w_hat = w / w.sum()
    u = w_hat * x
    m = abs(u[w > 0].max()) or 1.0
    z = h * u / m
    s = np.exp(beta * z) / np.exp(beta * z).sum()
    return float((s * w_hat * x).sum() / (s * w_hat).sum())


def adversarial(n: int, beta_h: float) -> torch.Tensor:
    """The worst window for SSM's sign: one entry 1, the others at −1/(βh)."""
    x = torch.full((n,), -1.0 / beta_h, dtype=torch.float64)
    x[0] = 1.0
    return x


# --- sparse softmax -------------------------------------------------------------------------------


def test_ssm_matches_the_closed_form(rng):
    for _ in range(20):
        n = int(rng.integers(2, 12))
        x = rng.normal(0, 3, n)
        w = rng.uniform(0, 1, n) * (rng.uniform(size=n) < 0.7)
        w[int(rng.integers(n))] = 0.8  # at least one entry in window
        got = sparse_softmax_max(torch.tensor(x), torch.tensor(w), beta=1.7, h=0.9)
        assert got.item() == pytest.approx(ssm_reference(x, w, 1.7, 0.9), rel=1e-12, abs=1e-12)


def test_ssm_of_a_single_entry_is_that_entry():
    x = torch.tensor([3.0, -7.0, 2.0], dtype=torch.float64)
    w = torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64)
    assert sparse_softmax_max(x, w).item() == pytest.approx(-7.0)
    assert sparse_softmax_min(x, w).item() == pytest.approx(-7.0)


def test_out_of_window_entries_have_no_influence(rng):
    x = torch.tensor(rng.normal(size=(5, 8)))
    w = torch.tensor([1, 1, 0, 1, 0, 0, 1, 1], dtype=torch.float64)
    changed = x.clone()
    changed[:, w == 0] = torch.tensor(rng.normal(0, 100, size=(5, 3)))
    torch.testing.assert_close(sparse_softmax_max(x, w), sparse_softmax_max(changed, w), rtol=0, atol=0)


def test_in_window_normaliser_gives_the_top_entry_exponent_minus_h():
    # All in-window values negative inside a longer signal: the reference would take m from the
    # zero-weight entries (m = 0 → 1); here m comes from the window, so the value is scale-free.
    x = torch.tensor([5.0, -0.003, -0.5, -1.2, 9.0], dtype=torch.float64)
    w = torch.tensor([0.0, 1.0, 1.0, 1.0, 0.0], dtype=torch.float64)
    inside = np.array([-0.003, -0.5, -1.2])
    expected = ssm_reference(inside, np.ones(3), 2.5, 1.0)
    assert sparse_softmax_max(x, w).item() == pytest.approx(expected, rel=1e-12)
    # Scale invariance: SSM(c·x) = c·SSM(x) for c > 0.
    assert sparse_softmax_max(1e-3 * x, w).item() == pytest.approx(1e-3 * expected, rel=1e-10)


def test_ssm_lies_between_the_window_mean_and_max(rng):
    x = torch.tensor(rng.normal(size=(200, 10)))
    w = torch.ones(10, dtype=torch.float64)
    got = sparse_softmax_max(x, w)
    assert torch.all(got <= x.amax(-1) + 1e-12)
    assert torch.all(got >= x.mean(-1) - 1e-12)


def test_ssm_tends_to_the_exact_max_as_beta_grows(rng):
    x = torch.tensor(rng.normal(size=(50, 9)))
    w = torch.tensor([0, 1, 1, 1, 1, 1, 0, 1, 1], dtype=torch.float64)
    exact = x[:, w > 0].amax(-1)
    errors = [(sparse_softmax_max(x, w, beta=b) - exact).abs().max().item() for b in (2.5, 10, 100, 1000)]
    assert errors == sorted(errors, reverse=True)
    assert errors[-1] < 1e-3
    # Huge temperatures do not overflow.
    huge = sparse_softmax_max(x, w, beta=1e6)
    assert torch.isfinite(huge).all()
    torch.testing.assert_close(huge, exact, rtol=0, atol=1e-9)


def test_empty_window_returns_zero_without_nan():
    x = torch.tensor([[1.0, -2.0, 3.0]], dtype=torch.float64, requires_grad=True)
    w = torch.zeros(3, dtype=torch.float64)
    out = sparse_softmax_max(x, w)
    assert out.item() == 0.0
    out.sum().backward()
    assert torch.equal(x.grad, torch.zeros_like(x))


def test_tiny_values_keep_finite_gradients():
    for dtype in (torch.float32, torch.float64):
        tiny = torch.finfo(dtype).tiny
        x = torch.tensor([[tiny * 4, -tiny, -1.0], [0.0, -2.0, -3.0]], dtype=dtype, requires_grad=True)
        for out in (sparse_softmax_max(x, 1.0), binary_softmax_max(x)):
            (grad,) = torch.autograd.grad(out.sum(), x)
            assert torch.isfinite(out).all() and torch.isfinite(grad).all()
            assert out[0].item() > 0 and out[1].item() < 0


def test_ssm_sign_is_exact_within_the_bound(rng):
    # β = 2.5, h = 1: windows of up to 83 binary entries, values of mixed sign and scale.
    for n in (2, 5, 20, 60, 83):
        x = torch.tensor(rng.normal(0, 1, size=(400, n)) * rng.choice([1e-3, 1.0, 1e3], size=(400, 1)))
        x[:100] -= x[:100].amax(-1, keepdim=True) * 1.01 * (x[:100].amax(-1, keepdim=True) > 0)  # negatives
        w = torch.ones(n, dtype=torch.float64)
        assert torch.equal(torch.sign(sparse_softmax_max(x, w)), torch.sign(x.amax(-1)))
        assert torch.equal(torch.sign(sparse_softmax_min(x, w)), torch.sign(x.amin(-1)))


def test_the_bound_is_tight_on_the_adversarial_input():
    beta_h = 2.5
    assert math.floor(sparse_bound(beta_h)) == 83
    assert sparse_softmax_max(adversarial(83, beta_h), 1.0, beta=2.5, h=1.0).item() > 0
    assert sparse_softmax_max(adversarial(84, beta_h), 1.0, beta=2.5, h=1.0).item() < 0


@pytest.mark.parametrize("n", [2, 3, 10, 84, 500, 10_000])
def test_minimum_beta_h_is_the_threshold(n):
    c = minimum_beta_h(n)
    assert c * math.exp(1 + c) == pytest.approx(n - 1, rel=1e-9)
    # Just above the threshold the worst input keeps its sign; just below it flips.
    above, below = c * 1.01, c * 0.99
    assert sparse_softmax_max(adversarial(n, above), 1.0, beta=above, h=1.0).item() > 0
    assert sparse_softmax_max(adversarial(n, below), 1.0, beta=below, h=1.0).item() < 0


def test_minimum_beta_h_small_windows_and_monotonicity():
    assert minimum_beta_h(0) == 0.0
    assert minimum_beta_h(1) == 0.0
    values = [minimum_beta_h(n) for n in range(2, 200)]
    assert values == sorted(values)
    assert minimum_beta_h(83) < 2.5 < minimum_beta_h(84)


def test_ssm_dtype_and_dim():
    x32 = torch.randn(4, 6, 3, generator=torch.Generator().manual_seed(0))
    w64 = torch.ones(6, 1, dtype=torch.float64)
    out = sparse_softmax_max(x32, w64, dim=1)
    assert out.dtype == torch.float32 and out.shape == (4, 3)
    torch.testing.assert_close(out, sparse_softmax_max(x32.transpose(1, 2), w64[:, 0]))
    with pytest.raises(TypeError):
        sparse_softmax_max(torch.arange(3), 1.0)


def test_ssm_gradcheck():
    gen = torch.Generator().manual_seed(1)
    x = torch.randn(3, 5, dtype=torch.float64, generator=gen, requires_grad=True)
    # Strictly positive weights: at w_i = 0 the window membership (and the function) jumps.
    w = torch.tensor([0.2, 1.0, 1.0, 0.4, 0.7], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda a, b: sparse_softmax_max(a, b, beta=1.5), (x, w))
    binary = torch.tensor([0.0, 1.0, 1.0, 0.0, 1.0], dtype=torch.float64)
    assert torch.autograd.gradcheck(lambda a: sparse_softmax_min(a, binary, beta=3.0), (x,))


def test_binary_softmax_max_is_ssm_with_binary_weights(rng):
    x = torch.tensor(rng.normal(0, 2, size=(30, 7)), requires_grad=True)
    mask = torch.tensor(rng.uniform(size=(30, 7)) < 0.6)
    mask[:, 3] = True  # every row has an in-window entry
    for m in (None, mask):
        weights = torch.ones(7, dtype=torch.float64) if m is None else m.to(torch.float64)
        fast = binary_softmax_max(x, m, beta_h=2.0 * 1.5)
        reference = sparse_softmax_max(x, weights, beta=2.0, h=1.5)
        torch.testing.assert_close(fast, reference, rtol=1e-12, atol=1e-12)
        (g_fast,) = torch.autograd.grad(fast.sum(), x)
        (g_ref,) = torch.autograd.grad(reference.sum(), x)
        torch.testing.assert_close(g_fast, g_ref, rtol=1e-10, atol=1e-12)
    assert binary_softmax_max(x.detach().float(), mask, dim=-1).dtype == torch.float32


def test_binary_softmax_max_gradcheck_along_any_axis():
    gen = torch.Generator().manual_seed(4)
    x = torch.randn(5, 3, dtype=torch.float64, generator=gen, requires_grad=True)
    mask = torch.tensor([[True], [False], [True], [True], [False]])  # along dim 0, broadcast over columns
    assert torch.autograd.gradcheck(lambda a: binary_softmax_max(a, mask, 2.0, dim=0), (x,))
    assert torch.autograd.gradcheck(lambda a: binary_softmax_max(a, None, 0.7), (x,))
    reference = sparse_softmax_max(x, mask.to(torch.float64), beta=2.0, dim=0)
    torch.testing.assert_close(binary_softmax_max(x, mask, 2.0, dim=0), reference)


# --- averaged max -------------------------------------------------------------------------------


def test_averaged_max_with_binary_p_is_the_masked_max(rng):
    x = torch.tensor(rng.normal(size=(100, 7)))
    for _ in range(10):
        p = torch.tensor((rng.uniform(size=7) < 0.5).astype(float))
        expected = x[:, p > 0].amax(-1) if p.any() else torch.zeros(100, dtype=torch.float64)
        torch.testing.assert_close(averaged_max(x, p), expected, rtol=0, atol=1e-12)
        expected_min = x[:, p > 0].amin(-1) if p.any() else torch.zeros(100, dtype=torch.float64)
        torch.testing.assert_close(averaged_min(x, p), expected_min, rtol=0, atol=1e-12)


def test_averaged_max_closed_form_and_empty():
    x = torch.tensor([1.0, -5.0], dtype=torch.float64)
    assert averaged_max(x, torch.tensor([0.1, 1.0], dtype=torch.float64)).item() == pytest.approx(-4.4)
    assert averaged_max(x, torch.zeros(2, dtype=torch.float64)).item() == 0.0
    # Expected max over random subsets, by enumeration, for fractional p.
    x3 = np.array([0.5, 2.0, -1.0])
    p3 = np.array([0.3, 0.6, 0.9])
    expected = 0.0
    for mask in range(1, 8):
        chosen = [(mask >> i) & 1 for i in range(3)]
        prob = np.prod([p3[i] if chosen[i] else 1 - p3[i] for i in range(3)])
        expected += prob * max(x3[i] for i in range(3) if chosen[i])
    assert averaged_max(torch.tensor(x3), torch.tensor(p3)).item() == pytest.approx(expected, rel=1e-12)


def test_averaged_max_batches_over_modules(rng):
    x = torch.tensor(rng.normal(size=(6, 5)))
    p = torch.tensor(rng.uniform(size=(4, 5)))
    batched = averaged_max(x.unsqueeze(1), p)
    assert batched.shape == (6, 4)
    for j in range(4):
        torch.testing.assert_close(batched[:, j], averaged_max(x, p[j]))
    assert averaged_max(x.float().unsqueeze(1), p).dtype == torch.float32


def test_averaged_max_gradcheck():
    gen = torch.Generator().manual_seed(2)
    x = torch.randn(3, 4, dtype=torch.float64, generator=gen, requires_grad=True)
    p = torch.rand(4, dtype=torch.float64, generator=gen, requires_grad=True)
    assert torch.autograd.gradcheck(averaged_max, (x, p))


# --- time windows ---------------------------------------------------------------------------------


def test_time_window_closed_form():
    t1 = torch.tensor([2.0, 3.4, 0.0], dtype=torch.float64)
    t2 = torch.tensor([5.0, 10.6, 0.0], dtype=torch.float64)
    w = time_window(t1, t2, 14)
    assert w.shape == (3, 14) and w.dtype == torch.float64
    assert torch.equal(w[0], torch.tensor([0, 0, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0], dtype=torch.float64))
    assert torch.nonzero(w[1]).flatten().tolist() == list(range(3, 12))
    assert w[1, 3].item() == pytest.approx(0.6) and w[1, 11].item() == pytest.approx(0.6)
    assert torch.all(w[1, 4:11] == 1)
    assert torch.nonzero(w[2]).flatten().tolist() == [0]
    k = torch.arange(14, dtype=torch.float64)
    tau = 2.0
    expected = torch.minimum(((k - 3.4) / tau + 1).clamp(0, 1), ((10.6 - k) / tau + 1).clamp(0, 1))
    torch.testing.assert_close(time_window(3.4, 10.6, 14, tau), expected)


def test_hard_window_and_gradients():
    t1 = torch.tensor([3.4], dtype=torch.float64, requires_grad=True)
    t2 = torch.tensor([10.6], dtype=torch.float64, requires_grad=True)
    assert torch.nonzero(hard_window(t1, t2, 14)[0]).flatten().tolist() == list(range(3, 12))
    time_window(t1, t2, 14).sum().backward()
    assert t1.grad.item() != 0 and t2.grad.item() != 0
    assert time_window(1, 2, 4, dtype=torch.float32).dtype == torch.float32
    with pytest.raises(ValueError):
        time_window(1.0, 2.0, 4, tau=0.0)


# --- sliding windows ------------------------------------------------------------------------------


def test_sliding_windows_rows_and_padding():
    r = torch.arange(5, dtype=torch.float64).reshape(1, 5)
    win = sliding_windows(r, 3, -9.0)
    assert win.shape == (1, 5, 3)
    assert win[0].tolist() == [[0, 1, 2], [1, 2, 3], [2, 3, 4], [3, 4, -9], [4, -9, -9]]
    per_sample = torch.tensor([[-1.0], [-2.0]], dtype=torch.float64)
    win2 = sliding_windows(torch.zeros(2, 3, dtype=torch.float64), 2, per_sample)
    assert win2[:, -1, -1].tolist() == [-1.0, -2.0]
    assert sliding_windows(r, 1, 0.0).shape == (1, 5, 1)


def test_masked_windows_cut_at_the_signal_end(rng):
    r = torch.tensor(rng.normal(size=(3, 9)))
    windows, weights = masked_sliding_windows(r, 4)
    assert weights.shape == (9, 4)
    assert weights[-1].tolist() == [1, 0, 0, 0] and weights[0].tolist() == [1, 1, 1, 1]
    hard = averaged_max(windows, weights)
    brute = torch.stack([r[:, i : i + 4].amax(-1) for i in range(9)], dim=-1)
    torch.testing.assert_close(hard, brute, rtol=0, atol=0)
    smooth = sparse_softmax_max(windows, weights, beta=1e6)
    torch.testing.assert_close(smooth, brute, rtol=0, atol=1e-9)
    # Per-module weights: a window [1, 2] inside the 4 samples.
    module_w = torch.tensor([[0, 1, 1, 0], [1, 1, 1, 1]], dtype=torch.float64)
    assert window_mask(9, 4, module_w, like=r).shape == (2, 9, 4)
