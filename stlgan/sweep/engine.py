"""Running a sweep's trials on Ray: each a separate stlgan process, retried once if it crashes."""

from __future__ import annotations

import contextlib
import ctypes
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import yaml

from stlgan.artifacts import atomic_write_json, atomic_write_text
from stlgan.sweep.spec import OUTPUT_FILE, RESUMABLE, SweepError, SweepSpec, Trial, first_line, plan_trials

# --------------------------------------------------------------------------------------------
# Running


@dataclass(frozen=True)
class SweepEvent:
    """One line of a sweep's progress: a trial finished, was skipped, failed or is retried."""

    kind: Literal["skipped", "finished", "failed"]
    trial: Trial
    done: int
    total: int
    seconds: float | None = None
    message: str = ""


class _TrialCrashed(Exception):
    """A trial's process died or failed unexpectedly: Ray retries the task once."""


def run_sweep(
    spec: SweepSpec,
    sweep_dir: str | os.PathLike[str],
    *,
    cpus: int | None = None,
    address: str | None = None,
    on_event: Callable[[SweepEvent], None] | None = None,
) -> list[dict[str, Any]]:
    """Run every unfinished trial of ``spec`` on Ray; return every trial's record.

    Args:
        spec: the sweep (:func:`load_sweep`).
        sweep_dir: the sweep folder (created); trial folders go inside it.
        cpus: cap of the embedded local Ray (default: every core); ignored with ``address``.
        address: ``None`` for an embedded local Ray, else ``"auto"`` or ``"ray://HOST:PORT"``.
        on_event: called once per trial as it is skipped, finishes or fails.

    Raises:
        SweepError: Ray is not installed, a trial folder was made by other settings, or Ray
            cannot start or connect.
    """
    ray = _import_ray()
    root = Path(sweep_dir).resolve()
    trials = plan_trials(spec, root)
    _check_folder(root, spec, trials)
    notify = on_event or (lambda event: None)
    done = 0
    pending: list[Trial] = []
    for trial in trials:
        record = _read_record(trial)
        if record is not None and _is_complete(trial, record):
            done += 1
            notify(SweepEvent("skipped", trial, done, len(trials), record.get("seconds"), "already finished"))
        else:  # a finished command whose follow-ups changed keeps its result (see _run_trial)
            pending.append(trial)
    for trial in pending:
        trial.config_path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(trial.config_path, yaml.safe_dump(trial.config, sort_keys=False))
    if not pending:
        return [_read_record(t) or {} for t in trials]
    started_here = _start_ray(ray, cpus=cpus, address=address)
    try:
        task = ray.remote(num_cpus=1, max_retries=1, retry_exceptions=[_TrialCrashed])(_run_trial)
        futures = {task.remote(trial): trial for trial in pending}
        while futures:
            ready, _ = ray.wait(list(futures), num_returns=1)
            trial = futures.pop(ready[0])
            done += 1
            try:
                record = ray.get(ready[0])
            except Exception as exc:  # the retry failed too: report, keep going
                record = _failure_record(trial, f"crashed twice: {first_line(exc)}")
                with contextlib.suppress(SweepError):  # keep what the tries recorded
                    tried = _read_record(trial)
                    if tried is not None and tried.get("fingerprint") == trial.fingerprint:
                        record = {**tried, **record, "argv": tried.get("argv", record["argv"])}
                atomic_write_json(trial.record_path, record)
            kind: Literal["finished", "failed"] = "finished" if record["status"] == "ok" else "failed"
            message = record.get("error", "")
            if kind == "finished" and record.get("reused_command"):
                message = "its command had finished: follow-ups only"
            notify(SweepEvent(kind, trial, done, len(trials), record.get("seconds"), message))
    finally:
        if started_here:
            ray.shutdown()
    return [_read_record(t) or {} for t in trials]


def _import_ray() -> Any:
    try:
        import ray  # heavy optional dependency: only a sweep needs it
    except ImportError:
        raise SweepError("stlgan sweep needs Ray: pip install 'stlgan[ray]'") from None
    return ray


def _start_ray(ray: Any, *, cpus: int | None, address: str | None) -> bool:
    """Start (or join) Ray unless this process already did; True when we must shut it down."""
    if ray.is_initialized():
        return False
    if cpus is not None and cpus < 1:
        raise SweepError(f"--cpus must be ≥ 1, got {cpus}")
    settings: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "logging_level": "ERROR"}
    if address is None:
        settings["num_cpus"] = cpus or os.cpu_count() or 1
    try:
        ray.init(address=address, **settings)
    except Exception as exc:
        where = address or "an embedded local Ray"
        raise SweepError(f"cannot start {where}: {first_line(exc)}") from None
    return True


def _check_folder(root: Path, spec: SweepSpec, trials: Sequence[Trial]) -> None:
    """Refuse a folder whose trials were run with other settings (their ids clash)."""
    if root.exists() and not root.is_dir():
        raise SweepError(f"{root}: exists and is not a folder")
    for trial in trials:
        record = _read_record(trial)
        if record is not None and record.get("fingerprint") != trial.fingerprint:
            raise SweepError(
                f"{trial.record_path}: trial {trial.id} was run with other settings (another config, "
                "data or command line); write this sweep to a new folder with -o"
            )
    root.mkdir(parents=True, exist_ok=True)
    manifest = {"format": "stlgan.sweep", "command": spec.command, "trials": [t.id for t in trials]}
    path = root / "sweep.json"
    with contextlib.suppress(OSError, ValueError):
        if json.loads(path.read_text(encoding="utf-8")) == manifest:
            return  # unchanged: a re-run writes nothing
    atomic_write_json(path, manifest)


def _read_record(trial: Trial) -> dict[str, Any] | None:
    try:
        record = json.loads(trial.record_path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, ValueError, RecursionError) as exc:
        raise SweepError(
            f"{trial.record_path}: damaged trial record ({first_line(exc)}); delete it to rerun"
        ) from None
    if not isinstance(record, dict):
        raise SweepError(f"{trial.record_path}: damaged trial record (not a JSON object); delete it to rerun")
    return record


def _after_templates(trial: Trial) -> list[list[Any]]:
    """The follow-ups as ``[name, template]`` pairs, in order (a record keeps them so: its JSON
    objects are written with sorted keys)."""
    return [[name, list(template)] for name, template in trial.after]


def _recorded_templates(record: dict[str, Any]) -> dict[str, list[str]]:
    """A record's follow-up templates by name (pairs; an object in records of earlier versions)."""
    recorded = record.get("after_argv")
    if isinstance(recorded, dict):
        return recorded
    if isinstance(recorded, list):
        return {pair[0]: pair[1] for pair in recorded if isinstance(pair, list) and len(pair) == 2}
    return {}


def _is_complete(trial: Trial, record: dict[str, Any] | None) -> bool:
    """Finished, with the follow-ups the sweep file names now (in the same order)."""
    if record is None or record.get("status") != "ok":
        return False
    return record.get("after_argv") == _after_templates(trial)


def _reusable(trial: Trial, previous: dict[str, Any]) -> bool:
    """Whether ``previous`` holds this trial's finished command (only follow-ups are left)."""
    return (
        previous.get("fingerprint") == trial.fingerprint
        and isinstance(previous.get("result"), dict)
        and isinstance(previous.get("argv"), list)
    )


def _run_trial(trial: Trial) -> dict[str, Any]:
    """Run one trial's command (resuming where it can) and its follow-ups; write its record.

    Runs inside a Ray worker, in the sweep file's folder (relative paths in follow-ups are the
    sweep file's). When the trial's record already holds the command's finished result,
    the command is not run again: only the follow-ups from the first one that is new or changed
    on (later ones may read what it writes). Exit code 2 (bad input) is final; any other failure
    raises :class:`_TrialCrashed` so that Ray retries the task once.
    """
    previous = _read_record(trial)  # read here, so that Ray's retry sees what the first try wrote
    templates = {name: template for name, template in _after_templates(trial)}
    after: dict[str, Any] = {}
    after_argv: dict[str, list[str]] = {}
    after_seconds: dict[str, float] = {}
    if previous is not None and _reusable(trial, previous):
        argv, result = list(previous["argv"]), previous["result"]
        command_seconds = float(previous.get("command_seconds", previous.get("seconds", 0.0)))
        recorded = _recorded_templates(previous)
        for name, template in templates.items():  # the unchanged leading follow-ups are kept
            if recorded.get(name) != template or name not in previous.get("after", {}):
                break
            after[name], after_argv[name] = previous["after"][name], template
            after_seconds[name] = float((previous.get("after_seconds") or {}).get(name, 0.0))
        reused = True
    else:
        started = time.monotonic()
        argv = list(trial.argv)
        if trial.argv[0] in RESUMABLE and (trial.run_dir / "run.json").exists():
            argv.append("--resume")
        elif trial.argv[0] not in OUTPUT_FILE and trial.run_dir.exists():
            shutil.rmtree(trial.run_dir)  # an unfinished run without resume: start it again
        if trial.argv[0] in OUTPUT_FILE:
            trial.run_dir.mkdir(parents=True, exist_ok=True)
        code, stdout, stderr = _stlgan(argv, trial.folder)
        if code != 0:
            record = _failure_record(trial, _last_line(stderr) or f"exit {code}")
            record["exit_code"] = code
            atomic_write_json(trial.record_path, record)
            if code == 2:
                return record
            raise _TrialCrashed(record["error"])
        result, command_seconds, reused = _json_output(stdout), time.monotonic() - started, False
    record = {
        "status": "ok",
        "id": trial.id,
        "setting": dict(trial.setting),
        "seed": trial.seed,
        "argv": argv,
        "fingerprint": trial.fingerprint,
        "command_seconds": round(command_seconds, 3),
        "result": result,
    }
    for name, template in templates.items():
        if name in after:
            continue
        started = time.monotonic()
        step_code, step_out, step_err = _stlgan(trial.follow_up(template), trial.folder)
        if step_code not in (0, 1):  # 1 is a verdict (monitor), not a failure
            failed = _failure_record(trial, f"after.{name}: {_last_line(step_err) or f'exit {step_code}'}")
            # the command's result and the follow-ups before this one stay: a re-run starts here
            failed.update({k: record[k] for k in ("argv", "command_seconds", "result")})
            failed.update(after=after, after_argv=[[k, v] for k, v in after_argv.items()])
            failed["after_seconds"] = after_seconds
            failed["exit_code"] = step_code
            atomic_write_json(trial.record_path, failed)
            if step_code == 2:  # bad input: retrying cannot help
                return failed
            raise _TrialCrashed(failed["error"])
        after[name], after_argv[name] = _json_output(step_out), template
        after_seconds[name] = round(time.monotonic() - started, 3)
    record.update(
        seconds=round(command_seconds + sum(after_seconds.values()), 3),
        after=after,
        after_argv=[[name, template] for name, template in after_argv.items()],
        after_seconds=after_seconds,
        reused_command=reused,
    )
    atomic_write_json(trial.record_path, record)
    return record


def _last_line(text: str) -> str:
    lines = text.strip().splitlines()
    return lines[-1] if lines else ""


def _stlgan(argv: Sequence[str], cwd: Path | None = None) -> tuple[int, str, str]:
    """``python -m stlgan ARGV`` in ``cwd`` with one torch thread; the child dies with its worker."""
    env = {**os.environ, "STLGAN_TORCH_THREADS": "1", "OMP_NUM_THREADS": "1", "STLGAN_DEBUG": "0"}
    completed = subprocess.run(
        [sys.executable, "-m", "stlgan", *argv],
        capture_output=True,
        text=True,
        env=env,
        stdin=subprocess.DEVNULL,
        cwd=cwd,
        preexec_fn=_die_with_parent,
    )
    return completed.returncode, completed.stdout, completed.stderr


def _die_with_parent() -> None:
    """Linux: SIGKILL the child when the Ray worker that started it dies (a killed sweep)."""
    with contextlib.suppress(OSError, AttributeError):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


def _json_output(stdout: str) -> dict[str, Any]:
    try:
        value = json.loads(stdout)
    except ValueError:
        return {}
    return value if isinstance(value, dict) else {}


def _failure_record(trial: Trial, error: str) -> dict[str, Any]:
    return {
        "status": "failed",
        "id": trial.id,
        "setting": dict(trial.setting),
        "seed": trial.seed,
        "argv": list(trial.argv),
        "fingerprint": trial.fingerprint,
        "error": error,
    }
