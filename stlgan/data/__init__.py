"""Demonstrations: labelled trajectories (:mod:`stlgan.data.demonstrations`) and their ``.npz``
file format (:mod:`stlgan.data.npz`).

``from stlgan.data import Demonstrations, load_demonstrations, save_demonstrations, concatenate``
is the public way in; the submodules hold the type with its checks, and the file with its limits.
"""

from __future__ import annotations

from stlgan.data.demonstrations import MAX_META_DEPTH, MAX_META_INT, Demonstrations, concatenate
from stlgan.data.npz import (
    KEYS,
    MAX_TEXT_MEMBER_BYTES,
    OPTIONAL_KEYS,
    REQUIRED_KEYS,
    load_demonstrations,
    save_demonstrations,
)

__all__ = [
    "KEYS",
    "MAX_META_DEPTH",
    "MAX_META_INT",
    "MAX_TEXT_MEMBER_BYTES",
    "OPTIONAL_KEYS",
    "REQUIRED_KEYS",
    "Demonstrations",
    "concatenate",
    "load_demonstrations",
    "save_demonstrations",
]
