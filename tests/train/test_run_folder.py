"""Run folders under hostile conditions: a second process, tampered files, a full disk, a broken best/.

The loop's own contract (resume = uninterrupted) is in test_adversarial.py; here every damaged or
contested folder must be refused with one ArtifactError naming the file and the field, or be
continued to exactly the result of a run that never met the fault.
"""

from __future__ import annotations

import errno
import json
import os
import shutil

import numpy as np
import pytest

from stlgan import runs
from stlgan.data import load_demonstrations, save_demonstrations
from stlgan.envs import get_system
from stlgan.errors import ArtifactError
from stlgan.train.adversarial import AdversarialConfig, run_adversarial
from tests.configs import tiny_adversarial


def without_times(records):
    return [{k: v for k, v in r.items() if k != "seconds"} for r in records]


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    path = tmp_path_factory.mktemp("data") / "nav.npz"
    save_demonstrations(path, get_system("navigation").expert(10, np.random.default_rng(11)))
    return load_demonstrations(path)


@pytest.fixture(scope="module")
def straight(tmp_path_factory, demos):
    """An uninterrupted 2-iteration run: what every faulted run must come back to."""
    run_dir = tmp_path_factory.mktemp("straight") / "run"
    result = run_adversarial(get_system("navigation"), demos, run_dir, config=tiny_adversarial(2), seed=5)
    return run_dir, result


def copy_run(straight, tmp_path):
    target = tmp_path / "run"
    shutil.copytree(straight[0], target)
    return target


# ------------------------------------------------------------------------------------- the lock
def test_a_held_run_folder_is_refused_naming_the_process(tmp_path, straight):
    run_dir = copy_run(straight, tmp_path)
    with runs.RunFolder.resume(run_dir, "adversarial"):
        with pytest.raises(ArtifactError, match=f"is in use by process {os.getpid()}"):
            runs.RunFolder.resume(run_dir, "adversarial")
        with pytest.raises(ArtifactError, match="in use by process"):
            runs.RunFolder.create(run_dir)
    with runs.RunFolder.resume(run_dir, "adversarial") as folder:  # released on close
        assert folder.info["seed"] == 5


def test_the_lock_goes_with_the_process(tmp_path):
    """A holder killed with SIGKILL (no clean-up at all) leaves the folder free."""
    import subprocess
    import sys

    folder = tmp_path / "run"
    code = f"import os, sys; from stlgan import runs; runs.RunFolder.create({str(folder)!r}); os._exit(0)"
    subprocess.run([sys.executable, "-c", code], check=True, env={**os.environ})
    assert (folder / runs.LOCK_FILE).is_file()
    runs.RunFolder.create(folder).close()  # the lock file is there, the lock is not


def test_a_new_run_that_cannot_start_leaves_no_folder(tmp_path, demos):
    bad = AdversarialConfig.from_dict(
        {**tiny_adversarial(1).to_dict(), "rules": ["G[0,3] (no_such_signal > 0)"]}
    )
    with pytest.raises(Exception, match="no_such_signal"):
        run_adversarial(get_system("navigation"), demos, tmp_path / "new", config=bad)
    assert not (tmp_path / "new").exists()


# ---------------------------------------------------------------------------- tampered files
def _edit_run_json(run_dir, change):
    path = run_dir / runs.RUN_FILE
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data))


def _deep(depth):
    return "[" * depth + "]" * depth


RUN_JSON_TAMPERINGS = {
    "seed missing": (lambda d: d.pop("seed"), "field 'seed'"),
    "seed null": (lambda d: d.update(seed=None), "field 'seed'"),
    "seed a string": (lambda d: d.update(seed="0"), "field 'seed'"),
    "config missing": (lambda d: d.pop("config"), "field 'config'"),
    "data a list": (lambda d: d.update(data=[1, 2]), "field 'data'"),
    "data a string": (lambda d: d.update(data="x.npz"), "field 'data'"),
    "rules nested 50 deep": (lambda d: d["config"].update(rules=json.loads(_deep(50))), "field 'config'"),
}


@pytest.mark.parametrize("name", list(RUN_JSON_TAMPERINGS))
def test_a_tampered_run_json_is_refused_naming_the_field(tmp_path, straight, demos, name):
    change, field = RUN_JSON_TAMPERINGS[name]
    run_dir = copy_run(straight, tmp_path)
    _edit_run_json(run_dir, change)
    with pytest.raises(ArtifactError) as refused:
        run_adversarial(get_system("navigation"), demos, run_dir, resume=True, iterations=3)
    message = str(refused.value)
    assert "run.json" in message and field in message, message
    assert not runs.iteration_dir(run_dir, 2).exists()


def test_a_run_json_nested_10000_deep_is_refused(tmp_path, straight, demos):
    run_dir = copy_run(straight, tmp_path)
    text = (run_dir / runs.RUN_FILE).read_text()
    (run_dir / runs.RUN_FILE).write_text(text.replace('"rules": []', f'"rules": {_deep(10_000)}'))
    with pytest.raises(ArtifactError, match=r"run\.json: damaged run file \(JSON nested too deeply\)"):
        run_adversarial(get_system("navigation"), demos, run_dir, resume=True)


METRICS_TAMPERINGS = {
    "a missing key": (
        lambda lines: [lines[0].replace('"dtw_score"', '"dtw"'), lines[1]],
        "line 1: field 'dtw_score'",
    ),
    "a key of the wrong type": (
        lambda lines: [lines[0], lines[1].replace('"learned": "', '"learned": 3, "x": "')],
        "line 2: field 'learned'",
    ),
    "binary bytes": (
        lambda lines: [lines[0], "\udcff\udcfe" + lines[1]],
        "line 2: damaged metrics line (not UTF-8",
    ),
    "deep JSON": (
        lambda lines: [lines[0], _deep(5000)],
        "line 2: damaged metrics line (JSON nested too deeply)",
    ),
}


@pytest.mark.parametrize("name", list(METRICS_TAMPERINGS))
def test_a_tampered_metrics_file_is_refused_naming_the_line_and_field(tmp_path, straight, demos, name):
    change, expected = METRICS_TAMPERINGS[name]
    run_dir = copy_run(straight, tmp_path)
    path = run_dir / runs.METRICS_FILE
    lines = change(path.read_text().splitlines())
    path.write_bytes("\n".join(lines).encode("utf-8", "surrogateescape") + b"\n")
    with pytest.raises(ArtifactError) as refused:
        run_adversarial(get_system("navigation"), demos, run_dir, resume=True)
    assert "metrics.jsonl" in str(refused.value) and expected in str(refused.value), str(refused.value)


def test_a_truncated_rollouts_file_is_refused(tmp_path, straight, demos):
    run_dir = copy_run(straight, tmp_path)
    rollouts = runs.iteration_dir(run_dir, 0) / runs.ROLLOUTS_FILE
    rollouts.write_bytes(rollouts.read_bytes()[:200])
    with pytest.raises(ArtifactError, match=r"iter_000/rollouts\.npz: damaged rollouts file"):
        run_adversarial(get_system("navigation"), demos, run_dir, resume=True)
    with np.load(runs.iteration_dir(straight[0], 0) / runs.ROLLOUTS_FILE) as data:
        features = data["features"]
    np.savez(rollouts, features=features[:, :5])  # a whole file of the wrong shape
    with pytest.raises(ArtifactError, match=r"rollouts\.npz: damaged rollouts file \(field 'features'"):
        run_adversarial(get_system("navigation"), demos, run_dir, resume=True)


# --------------------------------------------------------------------------------- best/
def test_resuming_a_finished_run_restores_a_broken_best_and_says_so(tmp_path, straight, demos):
    run_dir = copy_run(straight, tmp_path)
    good = run_dir / "iter_001" / "policy.pt"
    (run_dir / "best" / "policy.pt").write_bytes(b"garbage")
    again = run_adversarial(get_system("navigation"), demos, run_dir, resume=True)
    assert again["best_restored"] and "best/policy.pt" in again["best_restored"]
    assert (run_dir / "best" / "policy.pt").read_bytes() == good.read_bytes()
    assert without_times(again["metrics"]) == without_times(straight[1]["metrics"])
    (run_dir / "best" / runs.BEST_FILE).unlink()
    assert (
        "best.json is missing"
        in run_adversarial(get_system("navigation"), demos, run_dir, resume=True)["best_restored"]
    )
    whole = run_adversarial(get_system("navigation"), demos, run_dir, resume=True)
    assert whole["best_restored"] is None and straight[1]["best_restored"] is None


# ------------------------------------------------------------------------------- a full disk
class FullDisk:
    """``os.fsync`` failing with ENOSPC from the ``fail_at``-th call after :meth:`arm`."""

    def __init__(self, fail_at: int) -> None:
        self.fail_at, self.calls, self.armed = fail_at, 0, False
        self.real = os.fsync

    def arm(self, event) -> None:
        if event.iteration == 1 and event.phase == "inference":
            self.armed = True

    def __call__(self, fd: int) -> None:
        if self.armed:
            self.calls += 1
            if self.calls == self.fail_at:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self.real(fd)


#: writes of an iteration, in order: formula.stl, model.pt, policy.pt, rollouts.npz, metrics.jsonl
#: (the completion marker), then best/: formula.stl, model.pt, policy.pt, best.json
@pytest.mark.parametrize("fail_at", [2, 5, 7])
def test_a_full_disk_mid_iteration_resumes_to_the_uninterrupted_result(
    tmp_path, straight, demos, monkeypatch, fail_at
):
    run_dir = tmp_path / "run"
    disk = FullDisk(fail_at)
    monkeypatch.setattr(os, "fsync", disk)
    with pytest.raises(ArtifactError, match="No space left on device.*--resume"):
        run_adversarial(
            get_system("navigation"), demos, run_dir, config=tiny_adversarial(2), seed=5, progress=disk.arm
        )
    monkeypatch.setattr(os, "fsync", disk.real)
    complete = len(runs.read_metrics(run_dir))
    assert complete == (1 if fail_at <= 5 else 2)  # the metrics line is the 5th write
    assert not list(run_dir.rglob("*.tmp"))  # the failed write left no temporary file
    resumed = run_adversarial(get_system("navigation"), demos, run_dir, resume=True)
    assert without_times(resumed["metrics"]) == without_times(straight[1]["metrics"])
    for name in runs.BEST_FILES:
        assert (run_dir / "best" / name).read_bytes() == (straight[0] / "best" / name).read_bytes()
