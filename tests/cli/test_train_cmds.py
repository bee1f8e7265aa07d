"""CLI: train-policy, adversarial (kill + resume), finetune, evaluate, train-bc, and their bad inputs.

Most commands run in-process through the real entry point (:func:`stlgan.cli.app.main`, the same
error boundary as the console script) to spare a torch import per call; the kill-and-resume test
runs real subprocesses because it must kill one.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from stlgan.cli.app import main
from stlgan.data import save_demonstrations
from stlgan.envs import get_system
from tests.cli.support import run_main as run
from tests.configs import tiny_policy, tiny_run

TINY_POLICY = tiny_policy()
TINY_RUN = tiny_run()


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    """A demonstrations file and tiny configs, shared by the tests."""
    root = tmp_path_factory.mktemp("cli")
    save_demonstrations(root / "nav.npz", get_system("navigation").expert(10, np.random.default_rng(5)))
    (root / "policy.yaml").write_text(yaml.safe_dump(TINY_POLICY))
    (root / "bc.yaml").write_text(yaml.safe_dump({"epochs": 2, "hidden_size": 8, "num_layers": 1}))
    return root


def test_train_policy_then_evaluate_with_json(capsys, workdir, tmp_path):
    out = tmp_path / "p.pt"
    policy_cfg = str(workdir / "policy.yaml")
    code, stdout, err = run(
        capsys, "train-policy", "--env", "driving", "--add", "G[0,57] (v_eg <= 10)", "-c", policy_cfg,
        "-o", str(out), "--seed", "1", "--json",
    )  # fmt: skip
    assert code == 0, err
    assert json.loads(stdout)["objective"] == "G[0,57] (v_eg <= 10)" and out.is_file()
    code, stdout, err = run(capsys, "evaluate", str(out), "--env", "driving", "-n", "30", "--json")
    assert code == 0, err
    report = json.loads(stdout)
    assert report["n"] == 30 and 0.0 <= report["success_rate"] <= 1.0
    assert {"robustness_mean", "robustness_std"} <= set(report)
    assert report["size"]["predicates"] >= 1  # the size of the formula it was judged by
    assert set(report["situations"]) == {"pedestrian", "none"}
    code, stdout, _ = run(capsys, "evaluate", str(out), "--env", "driving", "-n", "10")
    assert code == 0 and "pedestrian" in stdout and "success" in stdout


def test_bad_inputs_exit_2_with_one_clear_line(capsys, workdir, tmp_path):
    code, _, err = run(capsys, "train-policy", "--env", "navigation", "--add", "G[0,5] (v_eg <= 4)",
                       "-o", str(tmp_path / "x.pt"))  # fmt: skip
    assert code == 2 and "v_eg" in err and "Traceback" not in err
    assert not (tmp_path / "x.pt").exists()
    code, _, err = run(capsys, "train-policy", "--env", "navigation")
    assert code == 2 and "objective" in err
    not_a_run = tmp_path / "empty"
    not_a_run.mkdir()
    for command in ("evaluate", "finetune"):
        code, _, err = run(capsys, command, str(not_a_run), "--env", "navigation")
        assert code == 2 and "not a run folder" in err, err
    bad_config = tmp_path / "bad.yaml"
    bad_config.write_text("stepz: 3\n")
    code, _, err = run(
        capsys, "train-policy", "--env", "navigation", "--add", "F[0,5] (p_x > 2)", "-c", str(bad_config)
    )
    assert code == 2 and "stepz" in err
    code, _, err = run(
        capsys, "adversarial", str(tmp_path / "missing.npz"), "--env", "navigation", "-o", str(tmp_path / "r")
    )
    assert code == 2 and "missing.npz" in err


def test_the_expert_objective_is_calibrated_on_data_and_refused_without(capsys, workdir, tmp_path):
    expert_cfg = tmp_path / "expert.yaml"
    expert_cfg.write_text(yaml.safe_dump({**TINY_POLICY, "objective": "expert"}))
    demos, out = str(workdir / "nav.npz"), tmp_path / "p.pt"
    goal = ("--add", "F[0,24] (p_x > 2)", "-c", str(expert_cfg))
    code, _, err = run(capsys, "train-policy", "--env", "navigation", *goal, "-o", str(out))
    assert code == 2 and "--data" in err and "Traceback" not in err
    assert not out.exists()
    code, _, err = run(capsys, "train-policy", "--env", "driving", "--add", "G[0,57] (v_eg <= 10)",
                       "-c", str(expert_cfg), "--data", demos, "-o", str(out))  # fmt: skip
    assert code == 2 and "nav.npz" in err and not out.exists()
    code, _, err = run(capsys, "train-policy", "--env", "navigation", *goal, "--data", demos, "-o", str(out))
    assert code == 0, err
    tuned = tmp_path / "tuned.pt"
    before = out.read_bytes()
    code, _, err = run(
        capsys, "finetune", str(out), "--env", "navigation-ood", *goal, "--data", demos, "-o", str(out)
    )
    assert code == 2 and "is the policy being fine-tuned" in err and out.read_bytes() == before
    code, _, err = run(capsys, "finetune", str(out), "--env", "navigation-ood", *goal, "-o", str(tuned))
    assert code == 2 and "--data" in err and not tuned.exists()
    code, _, err = run(
        capsys, "finetune", str(out), "--env", "navigation-ood", *goal, "--data", demos, "-o", str(tuned)
    )
    assert code == 0, err
    assert tuned.is_file()


def test_train_bc_and_a_policy_for_another_system_is_refused(capsys, workdir, tmp_path):
    out = tmp_path / "bc.pt"
    demos = str(workdir / "nav.npz")
    code, stdout, err = run(capsys, "train-bc", demos, "--env", "navigation", "-o", str(out),
                            "-c", str(workdir / "bc.yaml"), "--json")  # fmt: skip
    assert code == 0, err
    assert "train_mse" in json.loads(stdout)
    code, _, err = run(capsys, "evaluate", str(out), "--env", "driving", "-n", "5")
    assert code == 2 and "a policy for the navigation system" in err
    code, _, err = run(capsys, "evaluate", str(out), "--env", "navigation-ood", "-n", "5", "--json")
    assert code == 0, err  # the same states and controls: a navigation policy runs in the OOD layout


def test_a_policy_reading_other_inputs_is_refused(capsys, tmp_path):
    from stlgan.nn.policy import LSTMPolicy, save_policy

    system = get_system("navigation")
    wrong = LSTMPolicy(len(system.state_names) + 1, system.control_low, system.control_high, hidden_size=4)
    save_policy(tmp_path / "p.pt", wrong, {"system": "navigation"})
    code, _, err = run(capsys, "evaluate", str(tmp_path / "p.pt"), "--env", "navigation", "-n", "5")
    assert code == 2 and "Traceback" not in err
    assert f"the policy reads {len(system.state_names) + 1} inputs" in err


def test_adversarial_killed_mid_run_resumes_then_its_folder_serves_as_model_and_policy(
    cli, capsys, workdir, tmp_path
):
    run_dir = tmp_path / "run"
    config = tmp_path / "three.yaml"
    config.write_text(yaml.safe_dump({"iterations": 3, **TINY_RUN}))
    args = [sys.executable, "-m", "stlgan", "adversarial", str(workdir / "nav.npz"), "--env", "navigation"]
    process = subprocess.Popen([*args, "-c", str(config), "-o", str(run_dir), "--seed", "2"],
                               env={**os.environ, "STLGAN_DEBUG": "0"},
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    metrics = run_dir / "metrics.jsonl"
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and process.poll() is None:
        if metrics.is_file() and metrics.read_text().count("\n") >= 1:
            break
        time.sleep(0.02)
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert 1 <= metrics.read_text().count("\n") <= 3
    code, _, err = run(
        capsys, "adversarial", str(workdir / "nav.npz"), "--env", "navigation", "-o", str(run_dir)
    )
    assert code == 2 and "--resume" in err
    code, stdout, err = run(capsys, "adversarial", str(workdir / "nav.npz"), "--env", "navigation",
                            "-o", str(run_dir), "--resume", "--json")  # fmt: skip
    assert code == 0, err
    report = json.loads(stdout)
    assert [r["iteration"] for r in report["metrics"]] == [0, 1, 2]
    assert (run_dir / "best" / "policy.pt").is_file() and (run_dir / "iter_002" / "model.pt").is_file()
    # A tampered copy is refused naming the file and the field; a broken best/ is restored, and said so.
    tampered = tmp_path / "tampered"
    shutil.copytree(run_dir, tampered)
    info = json.loads((tampered / "run.json").read_text())
    (tampered / "run.json").write_text(json.dumps({**info, "seed": None}))
    code, _, err = run(capsys, "adversarial", str(workdir / "nav.npz"), "--env", "navigation",
                       "-o", str(tampered), "--resume")  # fmt: skip
    assert code == 2 and "run.json: field 'seed'" in err and "Traceback" not in err
    (tampered / "run.json").write_text(json.dumps(info))
    (tampered / "best" / "policy.pt").write_bytes(b"broken")
    code, _, err = run(capsys, "adversarial", str(workdir / "nav.npz"), "--env", "navigation",
                       "-o", str(tampered), "--resume")  # fmt: skip
    assert code == 0 and "best/ was damaged" in err and "best/policy.pt" in err, err
    assert "3 iterations; best/ holds iteration 2, the last iteration (selection: last" in err
    assert (tampered / "best" / "policy.pt").read_bytes() == (
        tampered / "iter_002" / "policy.pt"
    ).read_bytes()
    # The run folder works wherever a model or a policy is taken.
    tuned = tmp_path / "tuned"
    policy_cfg = str(workdir / "policy.yaml")
    before = (run_dir / "run.json").read_bytes()
    code, _, err = run(capsys, "finetune", str(run_dir), "--env", "navigation-ood", "-c", policy_cfg,
                       "-o", str(run_dir))  # fmt: skip
    assert (
        code == 2 and "where the policy is read from" in err and (run_dir / "run.json").read_bytes() == before
    )
    code, stdout, err = run(capsys, "finetune", str(run_dir), "--env", "navigation-ood", "-c", policy_cfg,
                            "-o", str(tuned), "--json")  # fmt: skip
    assert code == 0, err
    assert (tuned / "policy.pt").is_file() and (tuned / "formula.stl").is_file()
    # the fine-tune continues on the run's inference model (not on the minimised best/formula.stl)
    from stlgan.formula import parse, to_string
    from stlgan.nn.inference_model import InferenceModel

    learned = InferenceModel.load(str(run_dir / "best" / "model.pt")).decode()
    assert parse(json.loads(stdout)["objective"]) == parse(to_string(learned))
    assert InferenceModel.load(str(tuned / "model.pt")).decode() == learned
    code, _, err = run(capsys, "finetune", str(tuned), "--env", "navigation-ood", "-c", policy_cfg,
                       "-o", str(tampered))  # fmt: skip
    assert code == 2 and "holds a adversarial run" not in err and "an adversarial run" in err, err
    code, _, err = run(capsys, "evaluate", str(tuned), "--env", "navigation-ood", "-n", "5")
    assert code == 0, err
    code, _, err = run(capsys, "train-policy", "--env", "navigation", "--model", str(run_dir),
                       "-c", policy_cfg,
                       "-o", str(tmp_path / "again.pt"))  # fmt: skip
    assert code == 0, err


def test_demo_end_to_end_with_tiny_settings(capsys, monkeypatch, tmp_path):
    from stlgan.pipelines import demo as demo_pipeline

    tiny = {"demos": 8, "config": {"iterations": 1, **TINY_RUN}}
    monkeypatch.setattr(demo_pipeline, "DEMO_QUICK", tiny)
    monkeypatch.setattr(demo_pipeline, "DEMO_EVAL_EPISODES", (20, 8))
    code, stdout, err = run(capsys, "demo", "-o", str(tmp_path / "demo"), "--json")
    assert code == 0, err
    summary = json.loads(stdout)
    assert 0.0 <= summary["policy_success_rate"] <= 1.0 and summary["expert_success_rate"] == 1.0
    assert 0.0 <= summary["expert_acceptance"] <= 1.0
    assert summary["size"]["conjuncts"] >= 1 and summary["true_size"]["conjuncts"] == 5
    assert summary["formula_english"] and summary["true_formula"]
    metrics = (tmp_path / "demo" / "run" / "metrics.jsonl").read_text().splitlines()
    assert json.loads(metrics[0])["size"]["predicates"] >= 1  # every metrics line carries the size
    assert (tmp_path / "demo" / "navigation.png").stat().st_size > 0
    assert (tmp_path / "demo" / "run" / "best" / "policy.pt").is_file()
    assert "[2/4] adversarial training" in err


def test_two_processes_on_one_run_folder_one_proceeds_the_other_exits_2(capsys, workdir, tmp_path):
    """Started together (forked, released by one barrier): one trains, the other is refused with the
    first one's process id; the folder, interrupted, then resumes to the uninterrupted run's metrics."""
    import multiprocessing

    config = tmp_path / "three.yaml"
    config.write_text(yaml.safe_dump({"iterations": 3, **TINY_RUN}))
    args = ["adversarial", str(workdir / "nav.npz"), "--env", "navigation", "-c", str(config), "--seed", "4"]
    run_dir = tmp_path / "run"
    context = multiprocessing.get_context("fork")
    barrier = context.Barrier(2)

    def child(index: int) -> None:
        sys.stderr = open(tmp_path / f"err{index}.txt", "w", buffering=1)  # noqa: SIM115
        barrier.wait()
        main([*args, "-o", str(run_dir)])

    processes = [context.Process(target=child, args=(i,)) for i in range(2)]
    for process in processes:
        process.start()
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and all(p.exitcode is None for p in processes):
        time.sleep(0.02)
    (loser,) = [p for p in processes if p.exitcode is not None]
    (winner,) = [p for p in processes if p is not loser]
    assert loser.exitcode == 2
    message = (tmp_path / f"err{processes.index(loser)}.txt").read_text()
    assert f"{run_dir} is in use by process {winner.pid}" in message and "Traceback" not in message
    metrics = run_dir / "metrics.jsonl"
    while time.monotonic() < deadline and winner.exitcode is None:
        if metrics.is_file() and metrics.read_text().count("\n") >= 1:
            break
        time.sleep(0.02)
    winner.kill()
    winner.join()
    code, stdout, err = run(capsys, *args, "-o", str(run_dir), "--resume", "--json")
    assert code == 0, err
    code, whole, err = run(capsys, *args, "-o", str(tmp_path / "whole"), "--json")
    assert code == 0, err

    def without_times(report):
        return [{k: v for k, v in r.items() if k != "seconds"} for r in json.loads(report)["metrics"]]

    assert without_times(stdout) == without_times(whole)
    assert len(without_times(whole)) == 3
