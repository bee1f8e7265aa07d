"""The running command's own inputs, so that no output is written over one of them.

Kept apart from :mod:`stlgan.artifacts` (atomic writes, model bundles: hashlib, zipfile, json ...)
because the CLI enters :func:`guard_inputs` for every command, ``stlgan fmt`` included, and a
formula command must not pay for imports it never uses.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

__all__ = ["guard_inputs", "input_named_by", "note_input"]

# The files the running command has read (device, inode) → name; see :func:`guard_inputs`.
_guarded_inputs: list[dict[tuple[int, int], str]] = []


@contextlib.contextmanager
def guard_inputs() -> Iterator[None]:
    """Refuse, inside this block, to write over a file noted with :func:`note_input`.

    The CLI wraps every command in it and notes the files a user named as inputs (demonstrations,
    models, policies, formula files), so ``stlgan infer d.npz -o d.npz`` or ``stlgan
    extract-formula m.pt -o m.pt`` is refused before anything is written. Files the library
    reads for itself (a cached expert it retrains, an iteration it resumes from) are not noted,
    and outside the block nothing is recorded: a program may load a model and save it back.
    """
    _guarded_inputs.append({})
    try:
        yield
    finally:
        _guarded_inputs.pop()


def note_input(path: str | os.PathLike[str]) -> None:
    """Record ``path`` as an input of the running command (a no-op outside :func:`guard_inputs`)."""
    if not _guarded_inputs:
        return
    with contextlib.suppress(OSError):
        info = os.stat(path)
        _guarded_inputs[-1][(info.st_dev, info.st_ino)] = str(path)


def input_named_by(info: os.stat_result) -> str | None:
    """The name under which the running command read the file ``info`` describes; None if it did not."""
    if not _guarded_inputs:
        return None
    return _guarded_inputs[-1].get((info.st_dev, info.st_ino))
