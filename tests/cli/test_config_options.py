"""CLI: -c/--set/--steps/--epochs/--device mean the same on every training command."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
import yaml

from stlgan.data import save_demonstrations
from stlgan.envs import get_system
from tests.cli.support import run_main as run
from tests.configs import tiny_inference, tiny_policy, tiny_run

TINY_POLICY = tiny_policy()
TINY_RUN = tiny_run(inference=tiny_inference(epochs=2), iterations=1)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    root = tmp_path_factory.mktemp("options")
    save_demonstrations(root / "nav.npz", get_system("navigation").expert(10, np.random.default_rng(5)))
    (root / "policy.yaml").write_text(yaml.safe_dump(TINY_POLICY))
    (root / "run.yaml").write_text(yaml.safe_dump(TINY_RUN))
    (root / "bc.yaml").write_text(yaml.safe_dump({"epochs": 3, "hidden_size": 8, "num_layers": 1}))
    return root


def _commands(root) -> dict[str, list[str]]:
    """Every training command, up to (not including) its --set/--device options."""
    nav, out = str(root / "nav.npz"), str(root / "never-written")
    return {
        "infer": ["infer", nav],
        "train-policy": ["train-policy", "--env", "navigation", "--add", "G[0,24] (p_y < 4)", "-o", out],
        "train-bc": ["train-bc", nav, "--env", "navigation", "-o", out],
        "adversarial": ["adversarial", nav, "--env", "navigation", "-o", out],
        "finetune": ["finetune", out, "--env", "navigation", "--add", "G[0,24] (p_y < 4)"],
        "demo": ["demo", "-o", out],
    }


@pytest.mark.parametrize("command", ["infer", "train-policy", "train-bc", "adversarial", "finetune", "demo"])
def test_every_training_command_refuses_an_unknown_set_key(capsys, workdir, command):
    code, _, err = run(capsys, *_commands(workdir)[command], "--set", "nonsense.key=1")
    assert code == 2, err
    assert err.startswith("error: --set nonsense.key: unknown key 'nonsense' in the config; known keys: ")
    assert "Traceback" not in err and len(err.splitlines()) == 1
    assert not (workdir / "never-written").exists()


@pytest.mark.parametrize("command", ["infer", "train-policy", "train-bc", "adversarial", "finetune"])
def test_every_training_command_takes_the_same_device_choice(capsys, workdir, command):
    code, _, err = run(capsys, *_commands(workdir)[command], "--device", "gpu")
    assert code == 2 and "'gpu' is not one of" in err and "cpu" in err and "cuda" in err
    if not torch.cuda.is_available():
        code, _, err = run(capsys, *_commands(workdir)[command], "--device", "cuda")
        assert (code, err) == (2, "error: --device cuda: no CUDA device is available here\n")


def test_bad_values_in_set_and_files_name_the_field(capsys, workdir, tmp_path):
    code, _, err = run(
        capsys, *_commands(workdir)["train-policy"], "--set", "lr=.nan", "--set", "grad_clip=x"
    )
    assert code == 2
    assert err.splitlines() == [
        "error: lr: must be a finite number, got nan",
        "grad_clip: must be a number, got 'x'",
    ]
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(bytes(range(256)))
    code, _, err = run(capsys, *_commands(workdir)["adversarial"], "-c", str(binary))
    assert (
        code == 2 and err.startswith(f"error: {binary}: not a text (UTF-8) file") and "Traceback" not in err
    )
    deep = tmp_path / "deep.yaml"
    deep.write_text("policy: " + "[" * 10_000 + "]" * 10_000 + "\n")
    code, _, err = run(capsys, *_commands(workdir)["adversarial"], "-c", str(deep))
    assert code == 2 and "nested deeper than" in err and "Traceback" not in err
    code, _, err = run(capsys, *_commands(workdir)["infer"], "--set", "n_predicates=100000000")
    assert (code, err) == (2, "error: n_predicates: must be ≤ 4096, got 100000000\n")


def test_steps_and_epochs_are_shortcuts_for_set(capsys, workdir, tmp_path):
    policy = tmp_path / "p.pt"
    code, stdout, err = run(
        capsys, *_commands(workdir)["train-policy"][:-1], str(policy), "-c", str(workdir / "policy.yaml"),
        "--set", "steps=5", "--steps", "2", "--json",
    )  # fmt: skip
    assert code == 0, err
    assert json.loads(stdout)["steps"] == 2  # the shortcut wins over --set, both over the file
    code, stdout, err = run(
        capsys, "finetune", str(policy), "--env", "navigation", "--add", "G[0,24] (p_y < 4)",
        "-c", str(workdir / "policy.yaml"), "--steps", "1", "-o", str(tmp_path / "tuned.pt"), "--json",
    )  # fmt: skip
    assert code == 0, err
    assert json.loads(stdout)["steps"] == 1
    code, stdout, err = run(
        capsys, "train-bc", str(workdir / "nav.npz"), "--env", "navigation", "-c", str(workdir / "bc.yaml"),
        "--epochs", "1", "--set", "val_split=0.3", "-o", str(tmp_path / "bc.pt"), "--json",
    )  # fmt: skip
    assert code == 0, err
    assert json.loads(stdout)["best_epoch"] == 1


def test_adversarial_records_its_overrides_and_leaves_the_file_alone(capsys, workdir, tmp_path):
    config = workdir / "run.yaml"
    before = config.read_text()
    code, _, err = run(
        capsys, "adversarial", str(workdir / "nav.npz"), "--env", "navigation", "-c", str(config),
        "--set", "policy.steps=2", "--set", "inference.epochs=1", "--add", "G[0,24] (p_y < 9)",
        "-o", str(tmp_path / "run"), "--json",
    )  # fmt: skip
    assert code == 0, err
    stored = json.loads((tmp_path / "run" / "run.json").read_text())["config"]
    assert (stored["policy"]["steps"], stored["inference"]["epochs"], stored["rules"]) == (
        2,
        1,
        ["G[0,24] (p_y < 9)"],
    )
    assert config.read_text() == before
    code, _, err = run(
        capsys, "adversarial", str(workdir / "nav.npz"), "--env", "navigation", "--resume",
        "--set", "policy.steps=3", "-o", str(tmp_path / "run"),
    )  # fmt: skip
    assert code == 2 and "--set on --resume" in err
