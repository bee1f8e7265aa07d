"""Files stlgan writes and reads back: atomic writes, safe model bundles, run folders.

Every write goes to a temporary file in the destination folder and is renamed over the target
(``os.replace`` is atomic on POSIX), so an interrupted process never leaves a half-written file:
the reader sees either the old content or the new one. The writer writes regular files only (a
directory, a device, a FIFO, a file with other hard links or the running command's own input is
refused), keeps an overwritten file's permissions, writes through a symbolic link to the file it
names, removes the temporaries that killed writers left, and turns every OS failure into one
:class:`~stlgan.errors.OutputError` naming the path and the reason (see :func:`atomic_open`).

Model bundles are a single ``.pt`` file written by :func:`save_bundle`: a dict of tensors
(``state``) plus a JSON string (``meta``) and a SHA-256 of both. They are read back with
``torch.load(weights_only=True)``, which refuses pickled code, checked for the expected ``format``
tag and the checksum, and their metadata bounded in size and depth; each kind's loader then
checks the contents against its schema before building anything."""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import pickle  # for pickle.UnpicklingError only: nothing here unpickles
import secrets
import stat
import warnings
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from stlgan.errors import ArtifactError, OutputError
from stlgan.input_guard import input_named_by

BUNDLE_VERSION = 2
"""Version 2 adds the ``sha256`` checksum; version 1 bundles (without it) still load."""
SUPPORTED_BUNDLE_VERSIONS = (1, 2)
MAX_META_CHARS = 16 * 2**20
"""A bundle's metadata is at most this many characters of JSON (stlgan's own are a few KB)."""
MAX_META_DEPTH = 32
"""... and nested at most this deep (stlgan's own are 4 levels deep)."""


# ------------------------------------------------------------------------------ atomic writes
#
# Temporary files are named ``.<name>.stlgan-<pid>-<token>.tmp`` beside the target, so a later
# write can recognise the ones a killed process left (SIGKILL runs no cleanup) and remove them:
# only files of exactly this pattern, owned by this user, whose process is gone (or started after
# the file was written, that is the PID was reused).
_TEMP_MARK = ".stlgan-"
_TEMP_SUFFIX = ".tmp"
# A file name may have at most 255 bytes; the temporary's own part takes at most 36 of them.
_TEMP_PREFIX_BYTES = 200


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary sibling of ``path`` for writing; rename it over ``path`` on success.

    What the target may be:

    - nothing yet, or a regular file with one link: the file is replaced, keeping its permission
      bits (and, where the caller may, its owner and group); a new file gets ``0666 & ~umask``;
    - a symbolic link: written *through*, to the regular file it names (the link stays a link), as
      the shell's ``> link`` does. A link that is not safe to follow is refused: one in a sticky,
      world-writable folder such as ``/tmp`` that is owned neither by the caller nor by the
      folder's owner (the kernel's ``protected_symlinks`` rule), or a loop;
    - a directory, a device, a FIFO or a socket: refused (stlgan writes regular files only);
    - a file with other hard links: refused, since replacing it would silently split the links
      (the other names would keep the old content) and writing into it could not be atomic;
    - a file the running command has read (see :func:`stlgan.input_guard.guard_inputs`): refused.

    On any exception (KeyboardInterrupt included) the temporary file is removed and ``path`` is
    left as it was. Stale temporaries of earlier, killed writers are removed first.

    Raises:
        ArtifactError: the target is refused.
        OutputError: the OS refused to write it (no permission, a full disk, a file-size limit, a
            name too long ...): a StlganError (and an OSError) naming the path and the reason.
    """
    if mode not in ("w", "wb"):
        raise ValueError("atomic_open writes only ('w' or 'wb')")
    target = _writable_target(Path(path))
    tmp_name: str | None = None
    try:
        existing = _regular_file_info(target)
        target.parent.mkdir(parents=True, exist_ok=True)
        _remove_stale_temporaries(target)
        fd, tmp_name = _create_temporary(target)
        handle: IO[Any]
        with os.fdopen(fd, mode, encoding="utf-8" if mode == "w" else None) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        _copy_permissions(tmp_name, existing)
        os.replace(tmp_name, target)
        tmp_name = None
    except OSError as exc:
        if isinstance(exc, OutputError):
            raise
        raise _output_error(target, exc) from exc
    finally:
        if tmp_name is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp_name)


def check_output_target(path: str | os.PathLike[str]) -> None:
    """Raise the ArtifactError :func:`atomic_open` would raise for ``path``'s target, writing nothing.

    A command that works for minutes before it writes calls this first, so a refused ``-o`` (a
    directory, a device, a hard link, the command's own input) fails at once.
    """
    _regular_file_info(_writable_target(Path(path)))


def _writable_target(target: Path) -> Path:
    """The file a write to ``target`` lands in (symbolic links followed), after the checks."""
    if str(target) in ("", "-") or target.name in ("", ".", ".."):
        raise ArtifactError(f"{target}: not a file name (expected a path to a file)")
    try:
        info = os.lstat(target)
    except FileNotFoundError:
        return target
    except OSError as exc:
        raise _output_error(target, exc) from None
    if not stat.S_ISLNK(info.st_mode):
        return target
    _check_link_is_safe(target, info)
    try:
        return Path(os.path.realpath(target, strict=True))
    except FileNotFoundError:  # a dangling link: create the file it names, as `>` does
        return Path(os.path.realpath(target))
    except OSError as exc:
        raise ArtifactError(f"{target}: cannot follow the symbolic link ({_os_reason(exc)})") from None


def _check_link_is_safe(link: Path, info: os.stat_result) -> None:
    try:
        folder = os.stat(link.parent)
    except OSError:
        return
    sticky_shared = folder.st_mode & stat.S_ISVTX and folder.st_mode & stat.S_IWOTH
    if sticky_shared and info.st_uid not in (os.geteuid(), folder.st_uid):
        raise ArtifactError(
            f"{link}: a symbolic link owned by another user in a shared folder; stlgan does not "
            "write through it (remove it or choose another name)"
        )


def _regular_file_info(target: Path) -> os.stat_result | None:
    """``stat`` of an existing target that may be replaced, None when there is none."""
    try:
        info = os.stat(target)
    except FileNotFoundError:
        return None
    if stat.S_ISDIR(info.st_mode):
        raise ArtifactError(f"{target}: is a directory (expected a file name)")
    if not stat.S_ISREG(info.st_mode):
        raise ArtifactError(
            f"{target}: is a {_file_kind(info.st_mode)}, not a regular file; stlgan writes only regular files"
        )
    if info.st_nlink > 1:
        raise ArtifactError(
            f"{target}: has {info.st_nlink} hard links; replacing it would leave the other names "
            "with the old content (remove it first or choose another name)"
        )
    source = input_named_by(info)
    if source is not None:
        raise ArtifactError(
            f"{target}: is this command's input ({source}); writing there would destroy it "
            "(choose another output name)"
        )
    return info


def _file_kind(mode: int) -> str:
    if stat.S_ISCHR(mode):
        return "character device"
    if stat.S_ISBLK(mode):
        return "block device"
    if stat.S_ISFIFO(mode):
        return "FIFO"
    if stat.S_ISSOCK(mode):
        return "socket"
    return "special file"


def _temporary_prefix(target: Path) -> str:
    """``.<name>.stlgan-``, the name shortened so the whole temporary name stays ≤ 255 bytes."""
    name = target.name
    while len(os.fsencode(name)) > _TEMP_PREFIX_BYTES:
        name = name[:-1]
    return f".{name}{_TEMP_MARK}"


def _create_temporary(target: Path) -> tuple[int, str]:
    prefix = _temporary_prefix(target)
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
    while True:
        name = str(target.parent / f"{prefix}{os.getpid()}-{secrets.token_hex(4)}{_TEMP_SUFFIX}")
        try:
            return os.open(name, flags, 0o600), name
        except FileExistsError:
            continue


def _remove_stale_temporaries(target: Path) -> None:
    """Delete the temporaries that killed writers left beside ``target`` (see the module notes)."""
    prefix = _temporary_prefix(target)
    try:
        entries = list(os.scandir(target.parent))
    except OSError:
        return
    for entry in entries:
        name = entry.name
        if not (name.startswith(prefix) and name.endswith(_TEMP_SUFFIX)):
            continue
        pid_text, _, token = name[len(prefix) : -len(_TEMP_SUFFIX)].partition("-")
        if not (pid_text.isdigit() and len(token) == 8 and all(c in "0123456789abcdef" for c in token)):
            continue
        with contextlib.suppress(OSError):
            info = entry.stat(follow_symlinks=False)
            if not stat.S_ISREG(info.st_mode) or os.geteuid() not in (0, info.st_uid):
                continue
            if _writer_is_gone(int(pid_text), info.st_mtime):
                os.unlink(entry.path)


def _writer_is_gone(pid: int, written_at: float) -> bool:
    """Whether process ``pid`` cannot be the one still writing a file last modified at ``written_at``."""
    if pid == os.getpid():
        started = _process_start_time(pid)
        return started is not None and written_at < started - 1.0
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:  # alive, another user's
        pass
    except (OverflowError, OSError):
        return False
    started = _process_start_time(pid)
    return started is not None and written_at < started - 1.0


def _process_start_time(pid: int) -> float | None:
    """When process ``pid`` started (seconds since the epoch), from Linux's /proc; else None."""
    try:
        with open("/proc/stat", encoding="ascii") as handle:
            boot = next(float(line.split()[1]) for line in handle if line.startswith("btime "))
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as handle:
            fields = handle.read().rsplit(")", 1)[1].split()
        return boot + int(fields[19]) / os.sysconf("SC_CLK_TCK")
    except (OSError, StopIteration, IndexError, ValueError):
        return None


def _copy_permissions(tmp_name: str, existing: os.stat_result | None) -> None:
    """Give the new file the old one's permission bits (and owner where allowed), else the umask's."""
    if existing is None:
        # mkstemp-style files are owner-only; give the result the permissions a plain open() would.
        os.chmod(tmp_name, 0o666 & ~_current_umask())
        return
    if (existing.st_uid, existing.st_gid) != (os.geteuid(), os.getegid()):
        with contextlib.suppress(PermissionError):
            os.chown(tmp_name, existing.st_uid, existing.st_gid)
    os.chmod(tmp_name, stat.S_IMODE(existing.st_mode) & 0o777)


def _output_error(target: Path, exc: OSError) -> OutputError:
    reason = _os_reason(exc)
    return OutputError(
        f"{target}: cannot write ({reason})", errno=exc.errno, strerror=reason, filename=str(target)
    )


def _os_reason(exc: OSError) -> str:
    """The OS's reason, e.g. ``Permission denied``, ``No space left on device``."""
    if exc.errno is not None:
        return os.strerror(exc.errno)
    return exc.strerror or str(exc) or type(exc).__name__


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

    The file holds ``{"format": kind, "version": 2, "meta": JSON text, "state": {name: tensor},
    "sha256": digest}``, the digest being :func:`bundle_digest` of everything else, so a damaged
    file (a flipped bit in a weight, a truncated metadata string) is refused on load instead of
    silently giving another model.

    Args:
        path: destination (conventionally ``.pt``).
        kind: the bundle's format tag, e.g. ``"stlgan.tlinet"`` or ``"stlgan.policy"``.
        state: a flat dict of tensors (a module's ``state_dict()``).
        meta: JSON-serialisable metadata (config, feature names, metrics, formula text ...).
    """
    import torch  # deferred: data files and run folders use this module without torch

    meta_text = json.dumps(meta, sort_keys=True)
    tensors = {name: tensor.detach().cpu() for name, tensor in state.items()}
    payload = {
        "format": kind,
        "version": BUNDLE_VERSION,
        "meta": meta_text,
        "state": tensors,
        "sha256": bundle_digest(kind, BUNDLE_VERSION, meta_text, tensors),
    }
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    atomic_write_bytes(path, buffer.getvalue())


def bundle_digest(kind: str, version: int, meta_text: str, state: dict[str, Any]) -> str:
    """SHA-256 (hex) of a bundle's format tag, version, metadata text and tensors.

    Each tensor contributes its name, dtype, shape and raw bytes (C order), in name order, each
    part length-prefixed so that no two different bundles hash the same byte stream.
    """
    import torch  # deferred: data files and run folders use this module without torch

    digest = hashlib.sha256()

    def part(data: bytes) -> None:
        digest.update(len(data).to_bytes(8, "little"))
        digest.update(data)

    part(kind.encode())
    part(str(version).encode())
    part(meta_text.encode("utf-8", "surrogatepass"))
    for name in sorted(state):
        tensor: torch.Tensor = state[name]
        part(name.encode("utf-8", "surrogatepass"))
        part(f"{tensor.dtype}{tuple(tensor.shape)}".encode())
        flat = tensor.detach().cpu().contiguous().reshape(-1)
        part(flat.view(torch.uint8).numpy().tobytes() if flat.numel() else b"")
    return digest.hexdigest()


def load_bundle(path: str | os.PathLike[str], kind: str) -> tuple[dict[str, Any], dict]:
    """Load a file written by :func:`save_bundle`, refusing anything else.

    Version 2 bundles (written since the checksum was added) must carry a matching ``sha256``;
    version 1 bundles, written before, have none and load unchecked. The metadata must be a JSON
    object of at most :data:`MAX_META_CHARS` characters nested at most :data:`MAX_META_DEPTH`
    deep (the bundle's own loader checks its fields).

    Returns:
        ``(state, meta)``: the dict of tensors and the decoded metadata.

    Raises:
        ArtifactError: the file is missing, not a bundle, of another kind, damaged (checksum
            mismatch, bad metadata), or contains pickled objects other than tensors
            (``weights_only=True`` refuses to run their code).
    """
    import torch  # deferred: data files and run folders use this module without torch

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
        first = str(exc).strip().splitlines()[0][:200] if str(exc).strip() else type(exc).__name__
        raise ArtifactError(
            f"{source}: not a loadable {kind} file (corrupt, of another format, or containing "
            f"objects that are not plain tensors, which stlgan refuses to unpickle): {first}"
        ) from None
    except OSError as exc:
        raise ArtifactError(f"{source}: cannot read ({_os_reason(exc)})") from None
    except Exception as exc:  # torch raises assorted types for garbage input
        raise ArtifactError(f"{source}: not a loadable {kind} file: {type(exc).__name__}") from None
    if not isinstance(payload, dict) or "format" not in payload:
        raise ArtifactError(f"{source}: not an stlgan file (expected a {kind} file)")
    found = payload["format"]
    if found != kind:
        shown = found if isinstance(found, str) and len(found) <= 64 else "different"
        raise ArtifactError(f"{source}: this is a {shown} file, expected a {kind} file")
    version = payload.get("version")
    if type(version) is not int or version not in SUPPORTED_BUNDLE_VERSIONS:
        shown_version = version if type(version) is int and abs(version) < 10**6 else "unknown"
        raise ArtifactError(
            f"{source}: bundle version {shown_version} is not supported "
            f"(this stlgan reads versions {', '.join(map(str, SUPPORTED_BUNDLE_VERSIONS))})"
        )
    meta_text, state = payload.get("meta"), payload.get("state")
    if not isinstance(meta_text, str) or not isinstance(state, dict):
        raise ArtifactError(f"{source}: damaged bundle (its metadata or its tensors are missing)")
    if not all(isinstance(name, str) and isinstance(value, torch.Tensor) for name, value in state.items()):
        raise ArtifactError(f"{source}: damaged state (expected only named tensors)")
    if version >= 2:
        stored = payload.get("sha256")
        if not isinstance(stored, str) or stored != bundle_digest(kind, version, meta_text, state):
            raise ArtifactError(
                f"{source}: damaged file: its contents do not match the SHA-256 checksum stored in "
                "it (the file was changed or corrupted after stlgan wrote it)"
            )
    return dict(state), _decode_meta(source, meta_text)


def _decode_meta(source: Path, text: str) -> dict[str, Any]:
    if len(text) > MAX_META_CHARS:
        raise ArtifactError(
            f"{source}: damaged metadata ({len(text)} characters, at most {MAX_META_CHARS} expected)"
        )
    try:
        meta = json.loads(text)
    except (json.JSONDecodeError, ValueError) as exc:  # ValueError: an integer of > 4300 digits
        raise ArtifactError(f"{source}: damaged metadata (not valid JSON: {str(exc)[:200]})") from None
    except RecursionError:
        raise ArtifactError(
            f"{source}: damaged metadata (nested deeper than {MAX_META_DEPTH} levels)"
        ) from None
    if not isinstance(meta, dict):
        raise ArtifactError(f"{source}: damaged metadata (expected a JSON object, got {type(meta).__name__})")
    if json_depth(meta) > MAX_META_DEPTH:
        raise ArtifactError(f"{source}: damaged metadata (nested deeper than {MAX_META_DEPTH} levels)")
    return meta


def json_depth(value: Any) -> int:
    """Nesting depth of a decoded JSON value (a scalar is 0, ``[]`` and ``{}`` are 1), iteratively."""
    deepest = 0
    pending = [(value, 0)]
    while pending:
        item, depth = pending.pop()
        if isinstance(item, dict):
            children: Any = item.values()
        elif isinstance(item, list):
            children = item
        else:
            deepest = max(deepest, depth)
            continue
        deepest = max(deepest, depth + 1)
        pending.extend((child, depth + 1) for child in children)
    return deepest
