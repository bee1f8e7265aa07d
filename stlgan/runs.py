"""Run folders written by ``stlgan adversarial`` and ``stlgan finetune``, and how commands find their models.

Layout of an adversarial run folder::

    RUN_DIR/
      run.json          what produced the run: command, system, config, seed, data path and hash
      metrics.jsonl     one JSON line per *complete* iteration (written last: the completion marker)
      iter_000/         formula.stl, model.pt, policy.pt, rollouts.npz (the rollouts it added)
      iter_001/ ...
      best/             the chosen iteration's formula.stl, model.pt, policy.pt + best.json
      .lock             held (``flock``) by the one process working on the folder

A finetune folder holds ``policy.pt``, ``formula.stl``, ``run.json`` (and ``model.pt`` when a model
was part of the objective). Wherever a command takes a model or policy file, such a folder works
too: :func:`resolve_policy_path` / :func:`resolve_model_path` map it to its best file.

:class:`RunFolder` owns a folder while a command works in it: it takes the lock (a second process
gets "RUN is in use by process N"), creates or reopens the folder with its checks, reads
``run.json`` and ``metrics.jsonl`` back field by field (a tampered file is refused naming the file
and the field, never a traceback), appends metrics, keeps ``best/`` in step and cleans up what an
interrupted process left. The module-level functions are the same operations on a path.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import shutil
import zipfile
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from stlgan.artifacts import atomic_write_bytes, atomic_write_json, atomic_write_text
from stlgan.errors import ArtifactError
from stlgan.run_records import LOCK_FILE_NAME, _read_json_text, acquire_lock, check_run_info, with_article
from stlgan.run_records import IterationMetrics as IterationMetrics  # re-exported: the metrics schema

RUN_FILE = "run.json"
METRICS_FILE = "metrics.jsonl"
BEST_DIR = "best"
BEST_FILE = "best.json"
LOCK_FILE = LOCK_FILE_NAME
RUN_FORMAT = "stlgan.run"
#: Files copied from an iteration into ``best/``.
BEST_FILES = ("formula.stl", "model.pt", "policy.pt")
ROLLOUTS_FILE = "rollouts.npz"


# ----------------------------------------------------------------------------- file functions
def iteration_dir(run_dir: str | os.PathLike[str], iteration: int) -> Path:
    """``RUN_DIR/iter_XXX`` of iteration ``iteration`` (0-based)."""
    return Path(run_dir) / f"iter_{iteration:03d}"


def is_run_dir(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a folder with an stlgan ``run.json``."""
    return (Path(path) / RUN_FILE).is_file()


def read_run(run_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """The run's ``run.json``.

    Raises:
        ArtifactError: the folder has none, or it is damaged or of another format.
    """
    source = Path(run_dir) / RUN_FILE
    if not source.is_file():
        raise ArtifactError(f"{run_dir}: not an stlgan run folder (no {RUN_FILE})")
    data = _read_json_text(source, "run file")
    if not isinstance(data, dict) or data.get("format") != RUN_FORMAT:
        raise ArtifactError(f"{source}: not an stlgan run file")
    return data


def write_run(run_dir: str | os.PathLike[str], data: dict[str, Any]) -> None:
    """Write ``run.json`` atomically (adds the format tag)."""
    atomic_write_json(Path(run_dir) / RUN_FILE, {**data, "format": RUN_FORMAT})


def read_metrics(run_dir: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The metrics of the complete iterations, in order (empty when none is complete yet).

    Each line is checked field by field (:meth:`IterationMetrics.from_json`) and returned as
    written.

    Raises:
        ArtifactError: a line is not JSON, lacks a field or has one of the wrong type, or the
            iterations are not numbered 0, 1, 2, ...
    """
    return [record.to_json() for record in read_iteration_metrics(run_dir)]


def read_iteration_metrics(run_dir: str | os.PathLike[str]) -> list[IterationMetrics]:
    """:func:`read_metrics` as :class:`IterationMetrics` records."""
    source = Path(run_dir) / METRICS_FILE
    if not source.is_file():
        return []
    try:
        text = source.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        bad_line = source.read_bytes()[: exc.start].count(b"\n") + 1
        raise ArtifactError(f"{source}, line {bad_line}: damaged metrics line (not UTF-8 text)") from None
    except OSError as exc:
        raise ArtifactError(f"{source}: cannot read the metrics ({exc.strerror or exc})") from None
    records: list[IterationMetrics] = []
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        where = f"{source}, line {number}"
        try:
            data = json.loads(line)
        except RecursionError:
            raise ArtifactError(f"{where}: damaged metrics line (JSON nested too deeply)") from None
        except ValueError:
            raise ArtifactError(f"{where}: damaged metrics line") from None
        if not isinstance(data, dict) or data.get("iteration") != len(records):
            raise ArtifactError(f"{where}: expected the metrics of iteration {len(records)}")
        records.append(IterationMetrics.from_json(data, where))
    return records


def append_metrics(run_dir: str | os.PathLike[str], record: Mapping[str, Any] | IterationMetrics) -> None:
    """Append one iteration's metrics line, atomically (the whole file is rewritten and renamed)."""
    line = record.to_json() if isinstance(record, IterationMetrics) else dict(record)
    source = Path(run_dir) / METRICS_FILE
    existing = source.read_text(encoding="utf-8") if source.is_file() else ""
    if existing and not existing.endswith("\n"):
        existing += "\n"
    atomic_write_text(source, existing + json.dumps(line, sort_keys=True) + "\n")


def _field(record: Any, key: str) -> Any:
    return record[key] if isinstance(record, Mapping) else getattr(record, key)


def best_iteration(records: Sequence[Any], key: str = "dtw_score") -> int | None:
    """Index of the record with the highest ``key`` (the earliest on ties), or None.

    ``records``: metrics dicts or :class:`IterationMetrics`.
    """
    best = None
    for record in records:
        if best is None or _field(record, key) > _field(records[best], key):
            best = _field(record, "iteration")
    return best


def best_damage(run_dir: str | os.PathLike[str], complete: int) -> str | None:
    """What is wrong with ``best/`` of a run with ``complete`` iterations, or None when it is whole.

    ``best/`` is whole when ``best.json`` names a complete iteration and every file of
    :data:`BEST_FILES` that iteration has is in ``best/`` byte for byte. A ``best.json`` that names
    another complete iteration than the one now chosen is a choice, not damage (:func:`sync_best`
    moves it).
    """
    if complete == 0:
        return None
    best_dir = Path(run_dir) / BEST_DIR
    marker = best_dir / BEST_FILE
    if not marker.is_file():
        return f"{marker} is missing"
    try:
        chosen = json.loads(marker.read_text(encoding="utf-8")).get("iteration")
    except (OSError, UnicodeDecodeError, ValueError, RecursionError, AttributeError):
        return f"{marker} is damaged"
    if not isinstance(chosen, int) or isinstance(chosen, bool) or not 0 <= chosen < complete:
        return f"{marker} names no complete iteration"
    source = iteration_dir(run_dir, chosen)
    for name in BEST_FILES:
        if (source / name).is_file():
            copy = best_dir / name
            if not copy.is_file():
                return f"{copy} is missing"
            if copy.read_bytes() != (source / name).read_bytes():
                return f"{copy} differs from {source / name}"
    return None


def sync_best(run_dir: str | os.PathLike[str], records: Sequence[Any], key: str = "dtw_score") -> int | None:
    """Make ``best/`` hold the files of the best complete iteration; ``best.json`` is written last.

    Idempotent, so a run interrupted while copying repairs ``best/`` on resume. Files are copied
    again whenever they differ from the chosen iteration's, so a damaged ``best/`` is restored.
    """
    index = best_iteration(records, key)
    if index is None:
        return None
    best_dir = Path(run_dir) / BEST_DIR
    marker = best_dir / BEST_FILE
    want = {"iteration": index, key: _field(records[index], key)}
    source = iteration_dir(run_dir, index)
    with contextlib.suppress(OSError, UnicodeDecodeError, ValueError, RecursionError):
        if json.loads(marker.read_text(encoding="utf-8")) == want and not _stale_files(source, best_dir):
            return index
    best_dir.mkdir(parents=True, exist_ok=True)
    for name in BEST_FILES:
        if (source / name).is_file():
            atomic_write_bytes(best_dir / name, (source / name).read_bytes())
    atomic_write_json(marker, want)
    return index


def _stale_files(source: Path, best_dir: Path) -> list[str]:
    return [
        name
        for name in BEST_FILES
        if (source / name).is_file()
        and (
            not (best_dir / name).is_file() or (best_dir / name).read_bytes() != (source / name).read_bytes()
        )
    ]


def remove_incomplete(run_dir: str | os.PathLike[str], complete: int) -> None:
    """Delete iteration folders at or past ``complete`` (left by an interrupted iteration)."""
    for child in Path(run_dir).glob("iter_*"):
        suffix = child.name[len("iter_") :]
        if child.is_dir() and suffix.isdigit() and int(suffix) >= complete:
            shutil.rmtree(child)


def remove_temporary_files(run_dir: str | os.PathLike[str]) -> None:
    """Delete the hidden ``.NAME.*.tmp`` files a killed atomic write left in the folder tree."""
    root = Path(run_dir)
    for folder in [root, *(p for p in root.iterdir() if p.is_dir())]:
        for leftover in folder.glob(".*.tmp"):
            with contextlib.suppress(OSError):
                leftover.unlink()


def file_sha256(path: str | os.PathLike[str]) -> str:
    """Hex SHA-256 of a file's bytes (identifies the data a run was trained on)."""
    digest = hashlib.sha256()
    try:
        with open(path, "rb") as handle:
            for chunk in iter(lambda: handle.read(1 << 20), b""):
                digest.update(chunk)
    except OSError as exc:
        raise ArtifactError(f"{path}: cannot read ({exc.strerror or exc})") from None
    return digest.hexdigest()


# --------------------------------------------------------------------------------- RunFolder
class RunFolder:
    """A run folder held by this process: locked, checked, and written through its methods.

    Open one with :meth:`create` (a new run), :meth:`resume` (continue a run) or
    :meth:`for_output` (a finetune output folder); use it as a context manager, or call
    :meth:`close`, to release the lock.
    """

    def __init__(self, path: Path, lock_fd: int | None, info: dict[str, Any] | None = None) -> None:
        self.path = path
        self._lock_fd = lock_fd
        self._created = False  # whether create() made the folder (discard_if_unused may remove it)
        self.info: dict[str, Any] = info or {}

    # ---- opening
    @classmethod
    def create(cls, path: str | os.PathLike[str]) -> RunFolder:
        """A new, empty run folder at ``path`` (made if needed), locked.

        Raises:
            ArtifactError: ``path`` is a file, holds anything already ("pass --resume"), or is
                in use by another process.
        """
        folder = Path(path)
        created = _make_folder(folder)
        lock = acquire_lock(folder)
        run = cls(folder, lock)
        if any(child.name != LOCK_FILE for child in folder.iterdir()):
            run.close()
            raise ArtifactError(f"{folder}: already exists and is not empty; pass --resume to continue it")
        run._created = created
        return run

    @classmethod
    def resume(cls, path: str | os.PathLike[str], kind: str) -> RunFolder:
        """The run at ``path``, locked, with its ``run.json`` checked for a run of ``kind``.

        Temporary files a killed write left behind are deleted.

        Raises:
            ArtifactError: no run there, a run of another kind, a damaged or tampered
                ``run.json`` (naming the field), or the folder is in use.
        """
        folder = Path(path)
        if not is_run_dir(folder):
            read_run(folder)  # raises: not a run folder
        lock = acquire_lock(folder)
        run = cls(folder, lock)
        try:
            info = read_run(folder)
            check_run_info(info, str(folder / RUN_FILE), kind)
        except BaseException:
            run.close()
            raise
        run.info = info
        remove_temporary_files(folder)
        return run

    @classmethod
    def for_output(
        cls, path: str | os.PathLike[str], kind: str, *, source: str | os.PathLike[str]
    ) -> RunFolder:
        """A folder to write a ``kind`` run into (finetune's ``-o``), locked.

        An existing folder is accepted only when it is empty or a previous ``kind`` run (which
        the new one replaces); the folder or file the run reads from (``source``) is refused.

        Raises:
            ArtifactError: ``path`` is a file, the source itself, a run of another kind, a
                folder with other files, or in use.
        """
        folder = Path(path)
        src = Path(source).resolve()
        if folder.resolve() == src or folder.resolve() in src.parents:
            raise ArtifactError(
                f"{folder}: is where the policy is read from ({source}); write to another folder with -o"
            )
        _make_folder(folder)
        lock = acquire_lock(folder)
        run = cls(folder, lock)
        try:
            if is_run_dir(folder):
                found = read_run(folder).get("kind")
                if found != kind:
                    raise ArtifactError(
                        f"{folder}: holds {with_article(str(found))} run, which "
                        f"{with_article(kind)} run would overwrite; write to another folder with -o"
                    )
            elif any(child.name != LOCK_FILE for child in folder.iterdir()):
                raise ArtifactError(
                    f"{folder}: already exists and is not empty; write to another folder with -o"
                )
        except BaseException:
            run.close()
            raise
        return run

    def close(self) -> None:
        """Release the lock (the folder stays)."""
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None

    def discard_if_unused(self) -> None:
        """Remove a folder :meth:`create` made when nothing was written to it (a run that failed to start)."""
        if self._created and not is_run_dir(self.path):
            self.close()
            with contextlib.suppress(OSError):
                (self.path / LOCK_FILE).unlink()
                self.path.rmdir()

    def __enter__(self) -> RunFolder:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # ---- files
    def write_info(self, data: dict[str, Any]) -> None:
        """Write ``run.json`` (``data`` plus the format tag) and keep it as :attr:`info`."""
        write_run(self.path, data)
        self.info = {**data, "format": RUN_FORMAT}

    def iteration_dir(self, iteration: int) -> Path:
        return iteration_dir(self.path, iteration)

    def metrics(self) -> list[IterationMetrics]:
        """The complete iterations' metrics, checked field by field."""
        return read_iteration_metrics(self.path)

    def append(self, record: IterationMetrics) -> None:
        """Append an iteration's metrics line: the completion marker, written after its files."""
        append_metrics(self.path, record)

    def remove_incomplete(self, complete: int) -> None:
        remove_incomplete(self.path, complete)

    def best_damage(self, complete: int) -> str | None:
        return best_damage(self.path, complete)

    def sync_best(self, records: Sequence[Any], key: str) -> int | None:
        return sync_best(self.path, records, key)

    def save_rollouts(self, iteration: int, features: Any) -> None:
        """Write an iteration's rollout features ``[N, T+1, D]`` as ``rollouts.npz`` (no pickles)."""
        buffer = io.BytesIO()
        np.savez(buffer, features=features)
        atomic_write_bytes(self.iteration_dir(iteration) / ROLLOUTS_FILE, buffer.getvalue())

    def load_rollouts(self, iteration: int, shape: tuple[int, int]) -> Any:
        """An iteration's rollout features, checked: float ``[N, *shape]``, finite.

        Raises:
            ArtifactError: naming the file and the field, for a missing, truncated or damaged file.
        """
        source = self.iteration_dir(iteration) / ROLLOUTS_FILE
        try:
            with np.load(source, allow_pickle=False) as data:
                features = np.asarray(data["features"])
        except KeyError:
            raise ArtifactError(f"{source}: damaged rollouts file (no field 'features')") from None
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)[:120]
            raise ArtifactError(f"{source}: damaged rollouts file ({reason})") from None
        if (
            features.ndim != 3
            or tuple(features.shape[1:]) != tuple(shape)
            or features.dtype.kind != "f"
            or not np.isfinite(features).all()
        ):
            raise ArtifactError(
                f"{source}: damaged rollouts file (field 'features': expected finite floats "
                f"[N, {shape[0]}, {shape[1]}], got {features.dtype} {list(features.shape)})"
            )
        return features


def _make_folder(folder: Path) -> bool:
    """Make ``folder`` (and its parents); True when it did not exist."""
    if folder.exists() and not folder.is_dir():
        raise ArtifactError(f"{folder}: exists and is not a folder")
    existed = folder.exists()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ArtifactError(f"{folder}: cannot create the folder ({exc.strerror or exc})") from None
    return not existed


@contextlib.contextmanager
def writing(folder: Path, resume_hint: str) -> Iterator[None]:
    """Turn a failed write (a full disk, a lost permission) into one ArtifactError with ``resume_hint``."""
    try:
        yield
    except ArtifactError:
        raise
    except OSError as exc:
        name = f" {exc.filename}" if exc.filename else ""
        raise ArtifactError(f"{folder}: cannot write{name} ({exc.strerror or exc}); {resume_hint}") from None


# ---------------------------------------------------------------------------------- resolving
def _resolve(path: str | os.PathLike[str], name: str, what: str) -> Path:
    source = Path(path)
    if source.is_file():
        return source
    if source.is_dir():
        for candidate in (source / BEST_DIR / name, source / name):
            if candidate.is_file():
                return candidate
        raise ArtifactError(
            f"{source}: not a run folder with a {what} (expected {BEST_DIR}/{name} or {name} inside; "
            "is the run finished with at least one complete iteration?)"
        )
    raise ArtifactError(f"{source}: no such file or folder (expected a {what} file or a run folder)")


def resolve_policy_path(path: str | os.PathLike[str]) -> Path:
    """A policy file as given, or the best policy of a run/finetune folder."""
    return _resolve(path, "policy.pt", "policy")


def resolve_model_path(path: str | os.PathLike[str]) -> Path:
    """A model file as given, or the best inference model of a run/finetune folder."""
    return _resolve(path, "model.pt", "model")
