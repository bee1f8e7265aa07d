"""``--env`` may be left out when the demonstrations file names its system; ``plot --env`` redraws
the same episodes in another system's layout (navigation-ood's moved regions)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import yaml

from stlgan.data import save_demonstrations
from stlgan.envs import get_system
from tests.cli.support import run_main


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    root = tmp_path_factory.mktemp("env-option")
    demos = get_system("navigation").expert(4, np.random.default_rng(1))
    save_demonstrations(root / "nav.npz", demos)
    save_demonstrations(root / "anonymous.npz", dataclasses.replace(demos, env=None))
    (root / "bc.yaml").write_text(yaml.safe_dump({"epochs": 1, "hidden_size": 8, "num_layers": 1}))
    (root / "policy.yaml").write_text(
        yaml.safe_dump({"steps": 2, "batch_size": 4, "hidden_size": 8, "num_layers": 1, "eval_every": 0})
    )
    return root


def test_train_bc_and_train_policy_take_the_system_from_the_file(capsys, files, tmp_path):
    code, out, err = run_main(
        capsys,
        "train-bc",
        str(files / "nav.npz"),
        "-c",
        str(files / "bc.yaml"),
        "-o",
        str(tmp_path / "bc.pt"),
        "--json",
    )
    assert code == 0, err
    from stlgan.nn.policy import load_policy

    assert load_policy(tmp_path / "bc.pt")[1]["system"] == "navigation"
    code, out, err = run_main(
        capsys, "train-policy", "--data", str(files / "nav.npz"), "--add", "G[0,24] (p_y < 4)",
        "-c", str(files / "policy.yaml"), "-o", str(tmp_path / "p.pt"), "--json",
    )  # fmt: skip
    assert code == 0, err
    assert json.loads(out)["policy"] == str(tmp_path / "p.pt")
    assert load_policy(tmp_path / "p.pt")[1]["system"] == "navigation"


def test_without_env_or_a_named_system_one_clear_error(capsys, files, tmp_path):
    for args in (
        ("train-bc", str(files / "anonymous.npz"), "-o", str(tmp_path / "bc.pt")),
        ("adversarial", str(files / "anonymous.npz"), "-o", str(tmp_path / "run")),
    ):
        code, _, err = run_main(capsys, *args)
        assert code == 2 and "names no system; pass --env SYSTEM" in err and "Traceback" not in err, args
    code, _, err = run_main(
        capsys, "train-policy", "--add", "G[0,24] (p_y < 4)", "-o", str(tmp_path / "p.pt")
    )
    assert code == 2 and "--env SYSTEM is required" in err
    assert not (tmp_path / "run").exists() and not (tmp_path / "bc.pt").exists()


def test_plot_env_names_the_system_of_a_file_that_names_none(capsys, files, tmp_path):
    pytest.importorskip("matplotlib")
    from stlgan.envs.rollout import policy_input_size
    from stlgan.nn.policy import LSTMPolicy, save_policy

    system = get_system("navigation")
    policy = LSTMPolicy(policy_input_size(system), system.control_low, system.control_high, hidden_size=8)
    save_policy(tmp_path / "p.pt", policy, {"system": "navigation", "state_names": list(system.state_names)})
    args = ("plot", str(files / "anonymous.npz"), "--policy", str(tmp_path / "p.pt"), "-n", "2")
    code, _, err = run_main(capsys, *args, "-o", str(tmp_path / "x.png"))
    assert code == 2 and "names no system" in err and "--env SYSTEM" in err
    assert not (tmp_path / "x.png").exists()
    for env in ("navigation", "navigation-ood"):  # the OOD variant shares the states
        code, _, err = run_main(capsys, *args, "--env", env, "-o", str(tmp_path / f"{env}.png"))
        assert code == 0, err
        assert (tmp_path / f"{env}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    code, _, err = run_main(capsys, *args, "--env", "driving", "-o", str(tmp_path / "d.png"))
    assert code == 2 and "Traceback" not in err and not (tmp_path / "d.png").exists()
