"""Files stlgan writes and reads back: atomic writes, safe model bundles, run folders.

Every write goes to a temporary file in the destination folder and is renamed over the target
(``os.replace`` is atomic on POSIX), so an interrupted process never leaves a half-written file:
the reader sees either the old content or the new one.

Model bundles are a single ``.pt`` file written by :func:`save_bundle`: a dict of tensors
(``state``) plus a JSON string (``meta``). They are read back with ``torch.load(weights_only=True)``,
which refuses pickled code, and checked for the expected ``format`` tag.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import tempfile
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from stlgan.errors import ArtifactError

BUNDLE_VERSION = 1


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary sibling of ``path`` for writing; rename it over ``path`` on success.

    On an exception (including KeyboardInterrupt) the temporary file is removed and ``path`` is
    left as it was.
    """
    if mode not in ("w", "wb"):
        raise ValueError("atomic_open writes only ('w' or 'wb')")
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        handle: IO[Any]
        with os.fdopen(fd, mode, encoding="utf-8" if mode == "w" else None) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        # mkstemp creates owner-only files; give the result the permissions a plain open() would.
        os.chmod(tmp_name, 0o666 & ~_current_umask())
        os.replace(tmp_name, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp_name)
        raise


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` atomically (UTF-8)."""
    with atomic_open(path, "w") as handle:
        handle.write(text)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_open(path, "wb") as handle:
        handle.write(data)


def atomic_write_json(path: str | os.PathLike[str], obj: Any) -> None:
    """Write ``obj`` as indented JSON to ``path`` atomically."""
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=True) + "\n")


def save_bundle(path: str | os.PathLike[str], kind: str, state: dict[str, Any], meta: dict) -> None:
    """Save tensors and JSON metadata as one safely loadable file, atomically.

    Args:
        path: destination (conventionally ``.pt``).
        kind: the bundle's format tag, e.g. ``"stlgan.tlinet"`` or ``"stlgan.policy"``.
        state: a flat dict of tensors (a module's ``state_dict()``).
        meta: JSON-serialisable metadata (config, feature names, metrics, formula text ...).
    """
    import torch

    payload = {
        "format": kind,
        "version": BUNDLE_VERSION,
        "meta": json.dumps(meta, sort_keys=True),
        "state": {name: tensor.detach().cpu() for name, tensor in state.items()},
    }
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    atomic_write_bytes(path, buffer.getvalue())


def load_bundle(path: str | os.PathLike[str], kind: str) -> tuple[dict[str, Any], dict]:
    """Load a file written by :func:`save_bundle`, refusing anything else.

    Returns:
        ``(state, meta)``: the dict of tensors and the decoded metadata.

    Raises:
        ArtifactError: the file is missing, not a bundle, of another kind, corrupt, or contains
            pickled objects other than tensors (``weights_only=True`` refuses to run their code).
    """
    import pickle
    import zipfile

    import torch

    source = Path(path)
    if not source.is_file():
        raise ArtifactError(f"{source}: no such file (expected a {kind} file)")
    try:
        with warnings.catch_warnings():
            # A foreign pickle (protocol > 2) makes torch warn before refusing it; the refusal is
            # what the user sees, as one clear error.
            warnings.simplefilter("ignore", UserWarning)
            payload = torch.load(source, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, zipfile.BadZipFile, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ArtifactError(
            f"{source}: not a loadable {kind} file (corrupt, of another format, or containing "
            f"objects that are not plain tensors, which stlgan refuses to unpickle): {first}"
        ) from None
    except Exception as exc:  # torch raises assorted types for garbage input
        raise ArtifactError(f"{source}: not a loadable {kind} file: {type(exc).__name__}") from None
    if not isinstance(payload, dict) or "format" not in payload:
        raise ArtifactError(f"{source}: not an stlgan file (expected a {kind} file)")
    if payload["format"] != kind:
        raise ArtifactError(f"{source}: this is a {payload['format']} file, expected a {kind} file")
    if payload.get("version") != BUNDLE_VERSION:
        raise ArtifactError(
            f"{source}: bundle version {payload.get('version')} is not supported "
            f"(this stlgan reads version {BUNDLE_VERSION})"
        )
    try:
        meta = json.loads(payload["meta"])
        state = dict(payload["state"])
    except (KeyError, TypeError, json.JSONDecodeError) as exc:
        raise ArtifactError(f"{source}: damaged metadata ({exc})") from None
    if not all(isinstance(value, torch.Tensor) for value in state.values()):
        raise ArtifactError(f"{source}: damaged state (expected only tensors)")
    return state, meta
