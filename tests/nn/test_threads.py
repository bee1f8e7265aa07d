"""The torch thread policy: one thread unless STLGAN_TORCH_THREADS asks for more."""

from __future__ import annotations

import pytest
import torch

from stlgan.errors import ConfigError
from stlgan.nn.threads import THREADS_ENV, apply_thread_policy, thread_policy, torch_threads


def test_one_thread_by_default_and_the_variable_sets_more(monkeypatch):
    monkeypatch.delenv(THREADS_ENV, raising=False)
    assert torch_threads() == 1
    monkeypatch.setenv(THREADS_ENV, " 2 ")
    assert torch_threads() == 2


@pytest.mark.parametrize("value", ["0", "-1", "two", "1.5", "1025", "9" * 30, "9" * 5000])
def test_a_bad_value_is_one_clear_short_error(monkeypatch, value):
    monkeypatch.setenv(THREADS_ENV, value)
    with pytest.raises(ConfigError, match=f"{THREADS_ENV} must be an integer from 1 to 1024") as raised:
        torch_threads()
    assert len(str(raised.value)) < 160  # a 5,000-digit value is not echoed whole


def test_apply_sets_torch_and_the_context_restores_it(monkeypatch):
    previous = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        monkeypatch.delenv(THREADS_ENV, raising=False)
        with thread_policy() as threads:
            assert threads == 1 and torch.get_num_threads() == 1
        assert torch.get_num_threads() == 2
        assert apply_thread_policy() == 1 and torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(previous)
