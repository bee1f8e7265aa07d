"""Run-folder helpers: metrics lines as completion markers, best/ repair, path resolution."""

from __future__ import annotations

import json

import pytest

from stlgan import runs
from stlgan.errors import ArtifactError


def make_iteration(run_dir, k: int, text: str) -> None:
    folder = runs.iteration_dir(run_dir, k)
    folder.mkdir(parents=True)
    for name in runs.BEST_FILES:
        (folder / name).write_text(f"{text} {name}")


def record(k: int, score: float = -1.0) -> runs.IterationMetrics:
    """A complete metrics line of iteration ``k``."""
    return runs.IterationMetrics(
        iteration=k, formula="F[0,3] (x > 1)", learned="F[0,3] (x > 1)", train_mcr=0.0, val_mcr=None,
        margin=0.1, negatives=4, pool=4, counterexamples=None, policy_robustness=0.2,
        policy_satisfaction=1.0, dtw_score=score, seconds=1.5,
    )  # fmt: skip


def test_metrics_append_read_and_refuse_damage(tmp_path):
    assert runs.read_metrics(tmp_path) == []
    runs.append_metrics(tmp_path, record(0, -3.0))
    runs.append_metrics(tmp_path, record(1, -1.0).to_json())
    assert [r["iteration"] for r in runs.read_metrics(tmp_path)] == [0, 1]
    assert runs.read_iteration_metrics(tmp_path) == [record(0, -3.0), record(1, -1.0)]
    line = json.dumps(record(0).to_json())
    (tmp_path / runs.METRICS_FILE).write_text(line + '\n{"iteration": 2}\n')
    with pytest.raises(ArtifactError, match="line 2: expected the metrics of iteration 1"):
        runs.read_metrics(tmp_path)
    (tmp_path / runs.METRICS_FILE).write_text('{"iteration": 0\n')
    with pytest.raises(ArtifactError, match="damaged metrics line"):
        runs.read_metrics(tmp_path)


def test_sync_best_copies_the_best_iteration_and_repairs_a_stale_best(tmp_path):
    records = [{"iteration": 0, "dtw_score": -5.0}, {"iteration": 1, "dtw_score": -2.0}]
    make_iteration(tmp_path, 0, "zero")
    make_iteration(tmp_path, 1, "one")
    assert runs.sync_best(tmp_path, records) == 1
    assert (tmp_path / "best" / "policy.pt").read_text() == "one policy.pt"
    # A crash left best/ half-updated with another iteration's file: the next sync repairs it.
    (tmp_path / "best" / "policy.pt").write_text("zero policy.pt")
    (tmp_path / "best" / runs.BEST_FILE).write_text(json.dumps({"iteration": 0}))
    runs.sync_best(tmp_path, records)
    assert (tmp_path / "best" / "policy.pt").read_text() == "one policy.pt"
    assert runs.best_iteration([{"iteration": 0, "dtw_score": 1.0}, {"iteration": 1, "dtw_score": 1.0}]) == 0


def test_remove_incomplete_and_resolve_paths(tmp_path):
    make_iteration(tmp_path, 0, "zero")
    make_iteration(tmp_path, 1, "one")
    runs.remove_incomplete(tmp_path, 1)
    assert runs.iteration_dir(tmp_path, 0).is_dir() and not runs.iteration_dir(tmp_path, 1).exists()
    with pytest.raises(ArtifactError, match="not a run folder with a policy"):
        runs.resolve_policy_path(tmp_path)
    runs.sync_best(tmp_path, [{"iteration": 0, "dtw_score": 0.0}])
    assert runs.resolve_policy_path(tmp_path) == tmp_path / "best" / "policy.pt"
    assert runs.resolve_model_path(tmp_path / "best" / "model.pt") == tmp_path / "best" / "model.pt"
    with pytest.raises(ArtifactError, match="no such file or folder"):
        runs.resolve_model_path(tmp_path / "nothing")
    with pytest.raises(ArtifactError, match="not an stlgan run folder"):
        runs.read_run(tmp_path)
    runs.write_run(tmp_path, {"kind": "adversarial"})
    assert runs.read_run(tmp_path)["kind"] == "adversarial" and runs.is_run_dir(tmp_path)
