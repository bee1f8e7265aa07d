"""stlgan sweep: the sweep file, trial planning, the summary, and tiny sweeps on an embedded Ray."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from stlgan.data import save_demonstrations
from stlgan.envs import get_system
from stlgan.sweep import (
    SettingSummary,
    SweepError,
    TrialMetrics,
    final_metrics,
    load_sweep,
    markdown_table,
    parse_seeds,
    per_seed_table,
    plan_trials,
    select_metrics,
    summarise,
)
from tests.configs import tiny_inference, tiny_policy, tiny_run
from tests.conftest import run_cli

TINY = tiny_run(inference=tiny_inference(epochs=2), policy=tiny_policy(steps=2), iterations=1)


@pytest.fixture(scope="module")
def sweep_folder(tmp_path_factory) -> Path:
    """Navigation demonstrations, a tiny base config and a 2 settings × 2 seeds sweep file."""
    root = tmp_path_factory.mktemp("sweep")
    save_demonstrations(root / "nav.npz", get_system("navigation").expert(12, np.random.default_rng(3)))
    (root / "tiny.yaml").write_text(yaml.safe_dump(TINY))
    spec = {
        "command": "adversarial",
        "data": "nav.npz",
        "env": "navigation",
        "config": "tiny.yaml",
        "seeds": 2,
        "grid": {"policy.steps": [2, 3]},
    }
    (root / "sweep.yaml").write_text(yaml.safe_dump(spec))
    return root


# ------------------------------------------------------------------------------------------
# The sweep file and the plan (no Ray needed)


def test_seeds_are_counts_ranges_or_lists() -> None:
    assert parse_seeds(3) == (0, 1, 2)
    assert parse_seeds("2-4") == (2, 3, 4)
    assert parse_seeds("0,5") == (0, 5)
    assert parse_seeds([7, 1]) == (7, 1)
    for bad in (0, "5-2", [1, 1], True, "x", [-1]):
        with pytest.raises(SweepError, match="seeds"):
            parse_seeds(bad)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"comand": "infer"}, "unknown key"),
        ({"command": "train"}, "command: must be one of"),
        ({"data": "missing.npz"}, "data: .* does not exist"),
        ({"grid": {"policy.steps": 3}}, "grid.policy.steps: must be a non-empty list"),
        ({"env": None}, "env: the adversarial command needs a system"),
    ],
)
def test_bad_sweep_files_are_refused(sweep_folder, tmp_path, change, message) -> None:
    spec = {**yaml.safe_load((sweep_folder / "sweep.yaml").read_text()), **change}
    spec["data"] = str(sweep_folder / spec["data"]) if spec.get("data") == "nav.npz" else spec.get("data")
    spec["config"] = str(sweep_folder / "tiny.yaml")
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(spec))
    with pytest.raises(SweepError, match=message):
        load_sweep(tmp_path / "bad.yaml")


def test_plan_composes_each_trials_config_and_command_line(sweep_folder, tmp_path) -> None:
    spec = load_sweep(sweep_folder / "sweep.yaml", overrides=["inference.epochs=1"])
    trials = plan_trials(spec, tmp_path / "out")
    assert [t.id for t in trials] == [
        "policy.steps=2-seed0",
        "policy.steps=2-seed1",
        "policy.steps=3-seed0",
        "policy.steps=3-seed1",
    ]
    last = trials[-1]
    assert last.config["policy"]["steps"] == 3 and last.config["inference"]["epochs"] == 1
    assert last.config["policy"]["hidden_size"] == 8  # the base config is kept
    assert last.argv[:4] == ("adversarial", str(sweep_folder / "nav.npz"), "--env", "navigation")
    assert last.argv[last.argv.index("--seed") : last.argv.index("--seed") + 2] == ("--seed", "1")
    assert last.run_dir == (tmp_path / "out" / last.id).resolve()
    assert len({t.fingerprint for t in trials}) == 4
    # a default written out is the same trial; another value is not
    same = plan_trials(
        load_sweep(sweep_folder / "sweep.yaml", overrides=["inference.epochs=1", "policy.lr=0.003"]),
        tmp_path / "out",
    )
    other = plan_trials(
        load_sweep(sweep_folder / "sweep.yaml", overrides=["inference.epochs=1", "policy.lr=0.004"]),
        tmp_path / "out",
    )
    assert [t.fingerprint for t in same] == [t.fingerprint for t in trials]
    assert not {t.fingerprint for t in other} & {t.fingerprint for t in trials}


STUDIES = Path(__file__).resolve().parents[1] / "examples" / "sweeps"


@pytest.mark.parametrize("name", sorted(p.name for p in STUDIES.glob("*.yaml")))
def test_the_studies_sweep_files_plan_valid_trials(name, tmp_path) -> None:
    """examples/sweeps: each file plans trials its command accepts, and its follow-ups' files exist.

    The studies' data are not in the repository (each header says how to generate them): the
    folder is copied with empty stand-ins for them.
    """
    import shutil

    from stlgan.formula import parse_file

    shutil.copytree(STUDIES, tmp_path / "sweeps", ignore=shutil.ignore_patterns("data"))
    shutil.copytree(STUDIES.parent / "configs", tmp_path / "configs")
    raw = yaml.safe_load((STUDIES / name).read_text())
    (tmp_path / "sweeps" / raw["data"]).parent.mkdir(parents=True, exist_ok=True)
    (tmp_path / "sweeps" / raw["data"]).touch()
    trials = plan_trials(load_sweep(tmp_path / "sweeps" / name), tmp_path / "out")
    assert trials and all(t.argv[0] == raw["command"] for t in trials)
    for _, template in trials[0].after:
        step = trials[0].follow_up(template)
        assert step[0] in {"evaluate", "finetune", "monitor", "train-bc", "extract-formula"}
        for part in step:
            if part.endswith(".stl") and "{run}" not in part and str(trials[0].run_dir) not in part:
                parse_file(str(tmp_path / "sweeps" / part))  # relative to the sweep file's folder


@pytest.mark.parametrize(
    ("system", "example"),
    [("driving", "adversarial_driving.yaml"), ("mujoco-reacher", "adversarial_reacher.yaml")],
)
def test_a_systems_defaults_written_out_plan_the_same_trials(system, example, tmp_path) -> None:
    """The system's shipped defaults are part of a trial's effective config: a sweep at the
    defaults and one with the example config they were taken from are the same trials."""
    (tmp_path / "demos.npz").touch()
    spec = {"command": "adversarial", "data": "demos.npz", "env": system, "seeds": 2}
    (tmp_path / "plain.yaml").write_text(yaml.safe_dump(spec))
    config = str(STUDIES.parent / "configs" / example)
    (tmp_path / "spelled.yaml").write_text(yaml.safe_dump({**spec, "config": config}))
    plain = plan_trials(load_sweep(tmp_path / "plain.yaml"), tmp_path / "out")
    spelled = plan_trials(load_sweep(tmp_path / "spelled.yaml"), tmp_path / "out")
    assert [t.fingerprint for t in plain] == [t.fingerprint for t in spelled]
    assert plain[0].config == {} and plain[0].effective == spelled[0].effective
    bare = plan_trials(load_sweep(tmp_path / "plain.yaml", overrides=["iterations=1"]), tmp_path / "out")
    assert bare[0].effective["boolean_layers" if system == "driving" else "random_negatives"] == (
        2 if system == "driving" else 300
    )


def test_final_metrics_and_the_table() -> None:
    record = {
        "status": "ok",
        "seconds": 12.5,
        "result": {
            "best": {"success_rate": 0.5, "val_mcr": 0.1, "iteration": 3, "formula": "G (x < 1) & F (y > 2)"}
        },
        "after": {
            "ood": {
                "success_rate": 0.25,
                "env": "navigation-ood",
                "situations": {"pedestrian": {"success_rate": 1.0, "n": 3}, "none": {"n": 0}},
            }
        },
    }
    assert final_metrics(record) == {
        "success_rate": 0.5,
        "val_mcr": 0.1,
        "conjuncts": 2.0,
        "predicates": 2.0,
        "seconds": 12.5,
        "ood.success_rate": 0.25,
        "ood.situations.pedestrian.success_rate": 1.0,
        "ood.situations.pedestrian.n": 3.0,
        "ood.situations.none.n": 0.0,
    }


def test_metrics_are_chosen_by_name_or_wildcard() -> None:
    metrics = {"success_rate": (0.5, 0.1, 2), "a.success_rate": (1.0, 0.0, 2), "a.n": (9.0, 0.0, 2)}
    summaries = [SettingSummary({}, "base", (0, 1), 0, metrics)]
    assert select_metrics(summaries) == ["success_rate", "a.success_rate", "a.n"]
    assert select_metrics(summaries, ["a.*", "success_rate"]) == ["a.success_rate", "a.n", "success_rate"]
    assert markdown_table(summaries, ["*.n"]).splitlines()[0] == "| setting | seeds | a.n |"
    with pytest.raises(SweepError, match="--metric b.x: matches no metric; the metrics are success_rate"):
        select_metrics(summaries, ["b.x"])
    rows = [
        TrialMetrics("base-seed0", "base", 0, {"a.n": 9.0}),
        TrialMetrics("base-seed1", "base", 1, {"a.n": 7.0, "success_rate": 0.5}),
    ]
    assert per_seed_table(rows).splitlines() == [
        "| setting | seed | a.n | success_rate |",
        "|---|---|---|---|",
        "| base | 0 | 9 |  |",
        "| base | 1 | 7 | 0.5 |",
    ]


# ------------------------------------------------------------------------------------------
# Sweeps on one small embedded Ray cluster (2 CPUs), shared by the tests of this module


@pytest.fixture(scope="module")
def ray_cluster():
    ray = pytest.importorskip("ray")  # the optional extra stlgan[ray]; CI installs it
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
    yield
    ray.shutdown()


pytestmark = pytest.mark.xdist_group("ray")


def _sweep(*args: str):
    from stlgan.cli.app import main

    try:
        main(["sweep", *args])
    except SystemExit as exc:
        return int(exc.code or 0)
    return 0


@pytest.fixture(scope="module")
def finished_sweep(ray_cluster, sweep_folder, tmp_path_factory) -> tuple[Path, str]:
    """The 2 settings × 2 seeds sweep, run once for the tests that read it."""
    import contextlib
    import io

    out = tmp_path_factory.mktemp("finished") / "sweep"
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = _sweep(str(sweep_folder / "sweep.yaml"), "-o", str(out))
    assert code == 0, err.getvalue()
    return out, err.getvalue()


def test_each_trial_is_an_ordinary_run_folder(finished_sweep) -> None:
    out, err = finished_sweep
    assert "4/4 trials finished" in err
    records = [json.loads(p.read_text()) for p in sorted((out / "trials").glob("*.json"))]
    assert [r["status"] for r in records] == ["ok"] * 4
    for record in records:
        run_dir = out / record["id"]
        assert (run_dir / "best" / "policy.pt").is_file()
        assert len((run_dir / "metrics.jsonl").read_text().splitlines()) == 1
        assert run_cli("extract-formula", str(run_dir)).exit_code == 0


def test_running_the_same_sweep_again_trains_nothing(finished_sweep, sweep_folder, capsys) -> None:
    out, _ = finished_sweep
    stamps = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()}
    assert _sweep("run", str(sweep_folder / "sweep.yaml"), "-o", str(out)) == 0
    assert capsys.readouterr().err.count("skipped") == 4
    assert stamps == {p: p.stat().st_mtime_ns for p in stamps}
    assert set(stamps) == {p for p in out.rglob("*") if p.is_file()}


def test_the_summary_is_the_mean_and_std_of_the_trials_metrics(finished_sweep, capsys) -> None:
    out, _ = finished_sweep
    records = [json.loads(p.read_text()) for p in sorted((out / "trials").glob("*.json"))]
    summaries = summarise(out)
    assert [s.label for s in summaries] == ["policy.steps=2", "policy.steps=3"]
    for summary in summaries:
        mine = [r for r in records if r["setting"] == summary.setting]
        for metric in ("success_rate", "dtw_score", "val_mcr"):
            values = [r["result"]["best"][metric] for r in mine]
            mean, std, n = summary.metrics[metric]
            assert (
                n == 2
                and mean == pytest.approx(np.mean(values))
                and std == pytest.approx(np.std(values, ddof=1))
            )
        assert "conjuncts" in summary.metrics and "seconds" in summary.metrics
    table = markdown_table(summaries)
    assert table.splitlines()[0].startswith("| setting | seeds | success_rate |")
    assert _sweep("summarise", str(out), "--json") == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["settings"][0]["metrics"]["success_rate"]["n"] == 2
    assert _sweep("summarise", str(out), "--plot", str(out.parent / "curves.png")) == 0
    assert (out.parent / "curves.png").stat().st_size > 0


def test_a_trial_matches_the_same_run_started_alone(finished_sweep, sweep_folder, tmp_path) -> None:
    out, _ = finished_sweep
    trial = out / "policy.steps=3-seed1"
    alone = tmp_path / "alone"
    result = run_cli(
        "adversarial", str(sweep_folder / "nav.npz"), "--env", "navigation",
        "-c", str(out / "trials" / "policy.steps=3-seed1.yaml"), "--seed", "1", "-o", str(alone),
    )  # fmt: skip
    assert result.exit_code == 0, result.stderr

    def metrics(run_dir: Path) -> list[dict]:
        return [
            {k: v for k, v in json.loads(line).items() if k != "seconds"}
            for line in (run_dir / "metrics.jsonl").open()
        ]

    assert metrics(trial) == metrics(alone)


def test_new_follow_ups_run_without_the_command_in_the_sweep_files_folder(
    ray_cluster, sweep_folder, tmp_path, capsys
) -> None:
    """A follow-up added to (or changed in, or failed in) a finished sweep: only follow-ups run."""
    (sweep_folder / "goal.stl").write_text("F[0,24] (d_g2 < 0.5)\n")
    spec = yaml.safe_load((sweep_folder / "sweep.yaml").read_text())
    spec.update(seeds=1, grid={"policy.steps": [2]})
    file = sweep_folder / "follow.yaml"
    file.write_text(yaml.safe_dump(spec))
    out = tmp_path / "sweep"
    assert _sweep(str(file), "-o", str(out)) == 0
    run_dir, record_path = out / "policy.steps=2-seed0", out / "trials" / "policy.steps=2-seed0.json"
    trained = {p: p.stat().st_mtime_ns for p in run_dir.rglob("*") if p.is_file()}
    first = json.loads(record_path.read_text())
    evaluate = ["evaluate", "{run}", "--env", "navigation", "-n", "4", "--json"]

    def rerun(follow_ups: dict) -> dict:
        file.write_text(yaml.safe_dump({**spec, "after": follow_ups}, sort_keys=False))  # in order
        capsys.readouterr()
        _sweep(str(file), "-o", str(out))
        return json.loads(record_path.read_text())

    broken = rerun({"goal": [*evaluate, "--formula", "missing.stl"]})  # exit 2: reported, kept
    assert broken["status"] == "failed" and "after.goal" in broken["error"]
    assert broken["result"] == first["result"]
    record = rerun({"goal": [*evaluate, "--formula", "goal.stl"]})  # relative to the sweep file
    assert "follow-ups only" in capsys.readouterr().err
    assert record["status"] == "ok" and record["result"] == first["result"]
    assert record["after"]["goal"]["formula"] == "F[0,24] (d_g2 < 0.5)"
    before = record
    follow_ups = {"goal": [*evaluate, "--formula", "goal.stl"], "all": evaluate}  # not in sorted order
    record = rerun(follow_ups)
    assert record["after_seconds"]["goal"] == before["after_seconds"]["goal"]  # kept, not re-run
    assert set(record["after"]) == {"goal", "all"} and record["after"]["all"]["n"] == 4
    assert [name for name, _ in record["after_argv"]] == ["goal", "all"]
    assert rerun(follow_ups) == record and "skipped" in capsys.readouterr().err  # now complete
    assert trained == {p: p.stat().st_mtime_ns for p in trained}  # the run was not touched
    assert summarise(out)[0].metrics["goal.success_rate"][2] == 1


def test_a_bad_config_key_is_refused_before_any_trial_runs(sweep_folder, tmp_path, capsys) -> None:
    out = tmp_path / "sweep"
    code = _sweep(str(sweep_folder / "sweep.yaml"), "-o", str(out), "--seeds", "1", "--set", "policy.stepz=3")
    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "stepz" in err and "Traceback" not in err
    assert not out.exists()  # nothing was written, no Ray was started


def test_a_killed_sweep_finishes_on_rerun_without_training_twice(sweep_folder, tmp_path) -> None:
    """SIGKILL the whole sweep while the first trials run, then run the same command again."""
    pytest.importorskip("ray")
    spec = yaml.safe_load((sweep_folder / "sweep.yaml").read_text())
    spec.update(data=str(sweep_folder / "nav.npz"), config=str(sweep_folder / "tiny.yaml"), seeds=1)
    spec["set"] = {"iterations": 2}
    spec["grid"] = {"policy.steps": [2]}
    (tmp_path / "long.yaml").write_text(yaml.safe_dump(spec))
    out = tmp_path / "sweep"
    argv = [
        sys.executable,
        "-m",
        "stlgan",
        "sweep",
        str(tmp_path / "long.yaml"),
        "-o",
        str(out),
        "--cpus",
        "2",
    ]
    env = {**os.environ, "STLGAN_DEBUG": "0"}
    process = subprocess.Popen(
        argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    deadline = time.monotonic() + 240
    metrics = list(out.glob("*/metrics.jsonl"))
    while time.monotonic() < deadline and not any(p.read_text().strip() for p in metrics):
        time.sleep(0.5)
        metrics = list(out.glob("*/metrics.jsonl"))
    assert process.poll() is None, "the sweep ended before it could be interrupted"
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    time.sleep(1.0)
    completed = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=600)
    assert completed.returncode == 0, completed.stderr
    iterations = [
        json.loads(line)["iteration"] for line in (out / "policy.steps=2-seed0" / "metrics.jsonl").open()
    ]
    assert iterations == [0, 1]  # every iteration once: none trained twice, none missing
