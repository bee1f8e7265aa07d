"""Run folders written by ``stlgan adversarial`` and ``stlgan finetune``, and how commands find their models.

Layout of an adversarial run folder::

    RUN_DIR/
      run.json          what produced the run: command, system, config, seed, data path and hash
      metrics.jsonl     one JSON line per *complete* iteration (written last: the completion marker)
      iter_000/         formula.stl, model.pt, policy.pt, rollouts.npz (the rollouts it added)
      iter_001/ ...
      best/             the highest-scoring iteration's formula.stl, model.pt, policy.pt + best.json

A finetune folder holds ``policy.pt``, ``formula.stl``, ``run.json`` (and ``model.pt`` when a model
was part of the objective). Wherever a command takes a model or policy file, such a folder works
too: :func:`resolve_policy_path` / :func:`resolve_model_path` map it to its best file.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path
from typing import Any

from stlgan.artifacts import atomic_write_bytes, atomic_write_json, atomic_write_text
from stlgan.errors import ArtifactError

RUN_FILE = "run.json"
METRICS_FILE = "metrics.jsonl"
BEST_DIR = "best"
BEST_FILE = "best.json"
RUN_FORMAT = "stlgan.run"
#: Files copied from an iteration into ``best/``.
BEST_FILES = ("formula.stl", "model.pt", "policy.pt")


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
    try:
        data = json.loads(source.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ArtifactError(f"{source}: damaged run file ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != RUN_FORMAT:
        raise ArtifactError(f"{source}: not an stlgan run file")
    return data


def write_run(run_dir: str | os.PathLike[str], data: dict[str, Any]) -> None:
    """Write ``run.json`` atomically (adds the format tag)."""
    atomic_write_json(Path(run_dir) / RUN_FILE, {**data, "format": RUN_FORMAT})


def read_metrics(run_dir: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The metrics of the complete iterations, in order (empty when none is complete yet).

    Raises:
        ArtifactError: a line is not JSON, or the iterations are not numbered 0, 1, 2, ...
    """
    source = Path(run_dir) / METRICS_FILE
    if not source.is_file():
        return []
    records: list[dict[str, Any]] = []
    for number, line in enumerate(source.read_text(encoding="utf-8").splitlines(), start=1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            raise ArtifactError(f"{source}, line {number}: damaged metrics line") from None
        if not isinstance(record, dict) or record.get("iteration") != len(records):
            raise ArtifactError(f"{source}, line {number}: expected the metrics of iteration {len(records)}")
        records.append(record)
    return records


def append_metrics(run_dir: str | os.PathLike[str], record: dict[str, Any]) -> None:
    """Append one iteration's metrics line, atomically (the whole file is rewritten and renamed)."""
    source = Path(run_dir) / METRICS_FILE
    existing = source.read_text(encoding="utf-8") if source.is_file() else ""
    if existing and not existing.endswith("\n"):
        existing += "\n"
    atomic_write_text(source, existing + json.dumps(record, sort_keys=True) + "\n")


def best_iteration(records: list[dict[str, Any]], key: str = "dtw_score") -> int | None:
    """Index of the record with the highest ``key`` (the earliest on ties), or None."""
    best = None
    for record in records:
        if best is None or record[key] > records[best][key]:
            best = record["iteration"]
    return best


def sync_best(
    run_dir: str | os.PathLike[str], records: list[dict[str, Any]], key: str = "dtw_score"
) -> int | None:
    """Make ``best/`` hold the files of the best complete iteration; ``best.json`` is written last.

    Idempotent, so a run interrupted while copying repairs ``best/`` on resume.
    """
    index = best_iteration(records, key)
    if index is None:
        return None
    best_dir = Path(run_dir) / BEST_DIR
    marker = best_dir / BEST_FILE
    want = {"iteration": index, key: records[index][key]}
    if marker.is_file():
        try:
            if json.loads(marker.read_text(encoding="utf-8")) == want:
                return index
        except (OSError, json.JSONDecodeError):
            pass
    source = iteration_dir(run_dir, index)
    best_dir.mkdir(parents=True, exist_ok=True)
    for name in BEST_FILES:
        if (source / name).is_file():
            atomic_write_bytes(best_dir / name, (source / name).read_bytes())
    atomic_write_json(marker, want)
    return index


def remove_incomplete(run_dir: str | os.PathLike[str], complete: int) -> None:
    """Delete iteration folders at or past ``complete`` (left by an interrupted iteration)."""
    for child in Path(run_dir).glob("iter_*"):
        suffix = child.name[len("iter_") :]
        if child.is_dir() and suffix.isdigit() and int(suffix) >= complete:
            shutil.rmtree(child)


def file_sha256(path: str | os.PathLike[str]) -> str:
    """Hex SHA-256 of a file's bytes (identifies the data a run was trained on)."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for chunk in iter(lambda: handle.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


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
