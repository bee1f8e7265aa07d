"""The demonstrations file: an ``.npz`` archive, saved reproducibly and loaded without pickles.

A demonstrations file is a NumPy ``.npz`` archive (no pickled objects anywhere) with the keys

=================  ==============  ======================================================
key                shape / type    meaning
=================  ==============  ======================================================
``features``       [N, T+1, D]     float; the signals formulas talk about (``v_eg``, ``d_o``)
``feature_names``  [D] str         the name of each feature column (unique)
``labels``         [N] int         +1 (desired, e.g. expert) or −1 (undesired)
``states``         [N, T+1, n]     optional float; the system states behind the features
``state_names``    [n] str         with ``states``: the name of each state column
``actions``        [N, T, m]       optional float; the controls applied at steps 0..T−1
``env``            str             optional; the registered system name (``navigation``)
``meta``           str             optional; JSON object text (seed, generator, ...)
=================  ==============  ======================================================

Every array must be finite. Feature names must be names a formula can use: the grammar's
identifiers (``[A-Za-z_][A-Za-z0-9_]*``) minus its keywords (``and``, ``G``, ``true``, ...), checked
with :func:`stlgan.formula.parser.signal_name_problem`, so ``infer`` can never print a formula that
``fmt`` and ``monitor`` would reject.

Limits (docs/data.md, "Limits"): ``meta`` nests at most :data:`MAX_META_DEPTH` levels and holds
integers of at most 64 bits and finite floats; each text member (names, ``env``, ``meta``) is at
most :data:`MAX_TEXT_MEMBER_BYTES` in the archive.

:func:`load_demonstrations` checks all of this and reports each problem as one
:class:`~stlgan.errors.SchemaError` naming the file and the key (a file that is not a ``.npz``
archive at all is named for what it starts with); :func:`save_demonstrations` writes atomically
and reproducibly (the same content gives the same bytes).
"""

from __future__ import annotations

import io
import json
import os
import stat
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from stlgan.artifacts import atomic_open
from stlgan.data.demonstrations import MAX_META_DEPTH, Demonstrations
from stlgan.errors import SchemaError

__all__ = [
    "KEYS",
    "MAX_TEXT_MEMBER_BYTES",
    "OPTIONAL_KEYS",
    "REQUIRED_KEYS",
    "load_demonstrations",
    "save_demonstrations",
]

REQUIRED_KEYS = ("features", "feature_names", "labels")
OPTIONAL_KEYS = ("states", "state_names", "actions", "env", "meta")
KEYS = REQUIRED_KEYS + OPTIONAL_KEYS

#: A fixed timestamp for every archive member, so that saving is byte-for-byte reproducible.
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)

#: The largest text member (``feature_names``, ``state_names``, ``env``, ``meta``) in an archive.
MAX_TEXT_MEMBER_BYTES = 64 * 2**20
_TEXT_KEYS = ("feature_names", "state_names", "env", "meta")


def save_demonstrations(path: str | os.PathLike[str], demos: Demonstrations) -> None:
    """Write ``demos`` to ``path`` as an ``.npz`` archive, atomically and reproducibly.

    The archive holds only plain arrays (strings as unicode arrays, ``meta`` as JSON text), so it
    loads with ``allow_pickle=False``. Members are stored uncompressed, in a fixed order, with a
    fixed timestamp: the same content always gives the same bytes.

    Raises:
        SchemaError: ``demos`` is empty (N = 0).
    """
    if not isinstance(demos, Demonstrations):
        raise SchemaError(f"expected Demonstrations, got {type(demos).__name__}")
    if len(demos) == 0:
        raise SchemaError(f"{path}: refusing to save an empty set of demonstrations (N = 0)")
    arrays: dict[str, np.ndarray] = {
        "features": demos.features,
        "feature_names": np.array(demos.feature_names, dtype=str),
        "labels": demos.labels.astype(np.int64),
    }
    if demos.states is not None and demos.state_names is not None:
        arrays["states"] = demos.states
        arrays["state_names"] = np.array(demos.state_names, dtype=str)
    if demos.actions is not None:
        arrays["actions"] = demos.actions
    if demos.env is not None:
        arrays["env"] = np.array(demos.env)
    if demos.meta:
        arrays["meta"] = np.array(json.dumps(demos.meta, sort_keys=True, allow_nan=False))
    with atomic_open(path, "wb") as handle, zipfile.ZipFile(handle, "w", zipfile.ZIP_STORED) as archive:
        for key, value in arrays.items():
            buffer = io.BytesIO()
            np.lib.format.write_array(buffer, np.asarray(value, order="C"), allow_pickle=False)
            info = zipfile.ZipInfo(f"{key}.npy", date_time=_ZIP_DATE)
            info.external_attr = 0o644 << 16
            archive.writestr(info, buffer.getvalue())


def load_demonstrations(path: str | os.PathLike[str]) -> Demonstrations:
    """Read and validate a demonstrations ``.npz`` file (never unpickles anything).

    Raises:
        SchemaError: the file is missing, not an ``.npz`` archive, has missing or unknown keys, or
            violates the schema; the message starts with the file name and names the key.
    """
    source = Path(path)
    _check_is_npz(source)
    try:
        archive = np.load(source, allow_pickle=False)
    except Exception as exc:  # np.load raises assorted types for damaged archives
        raise SchemaError(f"{source}: not a demonstrations .npz file ({_first_line(exc)})") from None
    if not isinstance(archive, np.lib.npyio.NpzFile):  # pragma: no cover - _check_is_npz saw a zip
        raise SchemaError(f"{source}: this is a single .npy array, not a demonstrations .npz archive")
    with archive:
        keys = set(archive.files)
        missing = [key for key in REQUIRED_KEYS if key not in keys]
        if missing:
            raise SchemaError(
                f"{source}: missing key{'s' if len(missing) > 1 else ''} {', '.join(map(repr, missing))} "
                f"(the file has: {', '.join(sorted(keys)) or 'nothing'})"
            )
        unknown = sorted(keys - set(KEYS))
        if unknown:
            raise SchemaError(
                f"{source}: unknown key{'s' if len(unknown) > 1 else ''} {', '.join(map(repr, unknown))} "
                f"(the schema's keys are: {', '.join(KEYS)})"
            )
        raw: dict[str, np.ndarray] = {}
        members = archive.zip  # an open NpzFile always has its zip archive
        assert members is not None
        for key in sorted(keys):
            member = f"{key}.npy"
            size = members.getinfo(member).file_size if member in members.namelist() else 0
            if key in _TEXT_KEYS and size > MAX_TEXT_MEMBER_BYTES:
                raise SchemaError(
                    f"{source}: key {key!r} is {size:,} bytes; text keys hold at most "
                    f"{MAX_TEXT_MEMBER_BYTES:,} (docs/data.md, Limits)"
                )
            try:
                raw[key] = archive[key]
            except Exception as exc:  # object arrays (pickles), truncated members, bad headers
                raise SchemaError(f"{source}: key {key!r} cannot be read ({_first_line(exc)})") from None
    try:
        demos = Demonstrations(
            features=raw["features"],
            feature_names=_text_tuple("feature_names", raw["feature_names"]),
            labels=raw["labels"],
            states=raw.get("states"),
            state_names=_text_tuple("state_names", raw["state_names"]) if "state_names" in raw else None,
            actions=raw.get("actions"),
            env=_text_scalar("env", raw["env"]) if "env" in raw else None,
            meta=_meta(raw["meta"]) if "meta" in raw else {},
        )
    except SchemaError as exc:
        raise SchemaError(f"{source}: {exc}") from None
    if len(demos) == 0:
        raise SchemaError(f"{source}: the file holds no trajectories ('features' has N = 0)")
    return demos


def _check_is_npz(source: Path) -> None:
    """Refuse, in words, a path that is not a regular file holding a zip archive.

    Looks at the first bytes only, so a device (``/dev/zero``), a pipe, a text file or a pickle
    is named for what it is instead of reaching numpy (whose message for a text file talks about
    loading pickles unsafely).
    """
    try:
        mode = source.stat().st_mode
    except FileNotFoundError:
        raise SchemaError(f"{source}: no such file (expected a demonstrations .npz file)") from None
    except OSError as exc:
        raise SchemaError(f"{source}: cannot read it ({exc.strerror or exc})") from None
    if stat.S_ISDIR(mode):
        raise SchemaError(f"{source}: is a folder, not a demonstrations .npz file")
    if not stat.S_ISREG(mode):
        raise SchemaError(
            f"{source}: not a regular file (a device, pipe or socket); expected a demonstrations .npz file"
        )
    try:
        with open(source, "rb") as handle:
            head = handle.read(64)
    except OSError as exc:
        raise SchemaError(f"{source}: cannot read it ({exc.strerror or exc})") from None
    if head.startswith((b"PK\x03\x04", b"PK\x05\x06")):
        return
    if head.startswith(b"\x93NUMPY"):
        raise SchemaError(f"{source}: this is a single .npy array, not a demonstrations .npz archive")
    raise SchemaError(f"{source}: not a .npz archive ({_describe_start(head)})")


def _describe_start(head: bytes) -> str:
    """What a file that is not a zip archive starts with, in words."""
    if not head:
        return "the file is empty"
    if head[:1] == b"\x80" and len(head) > 1 and 2 <= head[1] <= 5:
        return "it is a Python pickle, which stlgan never loads"
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError as exc:
        text = head[: exc.start].decode("utf-8") if exc.start >= 8 else ""
    if text and all(char.isprintable() or char in "\t\r\n" for char in text):
        first = text.strip().splitlines()[0] if text.strip() else text
        shown = first[:30] + ("…" if len(first) > 30 else "")
        return f"it starts with text: {shown!r}"
    return f"it starts with the bytes {head[:8].hex(' ')}"


# --------------------------------------------------------------------------------------------
# Reading the text members


def _text_tuple(key: str, array: np.ndarray) -> tuple[str, ...]:
    if array.dtype.kind not in "US" or array.ndim != 1:
        raise SchemaError(
            f"{key!r} must be a 1-D array of strings, got dtype {array.dtype}, shape {list(array.shape)}"
        )
    return tuple(_text(f"{key!r}[{index}]", item) for index, item in enumerate(array.tolist()))


def _text_scalar(key: str, array: np.ndarray) -> str:
    if array.dtype.kind not in "US" or array.ndim != 0:
        raise SchemaError(
            f"{key!r} must be a single string, got dtype {array.dtype}, shape {list(array.shape)}"
        )
    return _text(repr(key), array.item())


def _text(where: str, item: str | bytes) -> str:
    """A string member's item as text: bytes must be UTF-8, and text must be valid Unicode
    (a ``U`` array can hold lone surrogates, which no file or terminal can take)."""
    if isinstance(item, bytes):
        try:
            return item.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise SchemaError(
                f"{where} is stored as bytes that are not UTF-8 text "
                f"(byte {exc.start}: {item[exc.start : exc.start + 1]!r})"
            ) from None
    text = str(item)
    try:
        text.encode("utf-8")
    except UnicodeEncodeError as exc:
        raise SchemaError(f"{where} holds an invalid character {text[exc.start]!r} at {exc.start}") from None
    return text


def _meta(array: np.ndarray) -> dict[str, Any]:
    text = _text_scalar("meta", array)
    try:
        meta = json.loads(text)
    except json.JSONDecodeError as exc:
        raise SchemaError(f"'meta' is not valid JSON ({exc})") from None
    except RecursionError:
        raise SchemaError(f"'meta' nests more than {MAX_META_DEPTH} levels deep") from None
    except ValueError as exc:  # an integer too long for Python's int parser (more than 4300 digits)
        raise SchemaError(f"'meta' holds a number stlgan cannot read ({_first_line(exc)})") from None
    if not isinstance(meta, dict):
        raise SchemaError(f"'meta' must be a JSON object, got a JSON {type(meta).__name__}")
    return meta


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__
