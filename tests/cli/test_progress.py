"""Progress in pipes: long commands print a line per tenth of their work on stderr, not stdout."""

from __future__ import annotations

import json

import numpy as np
import yaml

from stlgan.cli._progress import _ProgressLines
from stlgan.data import save_demonstrations
from stlgan.envs import get_system
from tests.cli.support import run_main


def test_progress_lines_print_one_line_per_tenth(capsys):
    update = _ProgressLines("training policy")
    for step in range(1, 101):
        update(step, 100, f"robustness {step / 100:+.2f}")
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 10
    assert lines[0].startswith("training policy: 10/100 (10%), robustness +0.10, ")
    assert "s left" in lines[0] and "s elapsed" in lines[0]
    assert (
        lines[-1].startswith("training policy: 100/100 (100%), robustness +1.00") and "left" not in lines[-1]
    )
    few = _ProgressLines("behavioural cloning")
    for epoch in range(1, 4):  # fewer steps than blocks: a line for each
        few(epoch, 3)
    assert [line.split(",")[0] for line in capsys.readouterr().err.splitlines()] == [
        "behavioural cloning: 1/3 (33%)",
        "behavioural cloning: 2/3 (67%)",
        "behavioural cloning: 3/3 (100%)",
    ]


def test_train_bc_in_a_pipe_reports_progress_on_stderr_and_json_on_stdout(capsys, tmp_path):
    demos = tmp_path / "nav.npz"
    save_demonstrations(demos, get_system("navigation").expert(6, np.random.default_rng(0)))
    config = tmp_path / "bc.yaml"
    config.write_text(yaml.safe_dump({"epochs": 4, "hidden_size": 8, "num_layers": 1}))
    code, out, err = run_main(
        capsys,
        "train-bc",
        str(demos),
        "--env",
        "navigation",
        "-c",
        str(config),
        "-o",
        str(tmp_path / "bc.pt"),
        "--json",
    )
    assert code == 0, err
    assert json.loads(out)["policy"] == str(tmp_path / "bc.pt")  # stdout is the JSON alone
    progress = [line for line in err.splitlines() if line.startswith("behavioural cloning: ")]
    assert [line.split(",")[0] for line in progress] == [
        f"behavioural cloning: {e}/4 ({e / 4:.0%})" for e in range(1, 5)
    ]
