"""`stlgan infer` and `stlgan extract-formula` through the real entry point."""

from __future__ import annotations

import json
import pickle
from dataclasses import dataclass

import numpy as np
import pytest

from stlgan.data import Demonstrations, save_demonstrations
from stlgan.formula import parse
from stlgan.formula.semantics import robustness
from stlgan.formula.size import formula_size

NAMES = ("x", "y")


@dataclass
class Result:
    exit_code: int
    stdout: str
    stderr: str


@pytest.fixture
def run(capsys):
    """Run the CLI in-process through :func:`stlgan.cli.app.main` (the real error boundary) — the
    subprocess runner is used once below; starting Python and torch per call is slow."""
    from stlgan.cli.app import main

    def invoke(*args: str) -> Result:
        capsys.readouterr()
        with pytest.raises(SystemExit) as info:
            main(list(args))
        out = capsys.readouterr()
        return Result(int(info.value.code or 0), out.out, out.err)

    return invoke


@pytest.fixture(scope="module")
def demos_file(tmp_path_factory) -> str:
    """200 traces of the planted formula G[0,8] (x < 1): 100 satisfy it, 100 exceed 1 once."""
    rng = np.random.default_rng(11)
    pos = rng.uniform(-2.0, 0.8, size=(100, 9, 2))
    neg = rng.uniform(-2.0, 0.8, size=(100, 9, 2))
    neg[np.arange(100), rng.integers(0, 9, 100), 0] = rng.uniform(1.2, 3.0, 100)
    labels = np.r_[np.ones(100, dtype=np.int64), -np.ones(100, dtype=np.int64)]
    path = tmp_path_factory.mktemp("demos") / "planted.npz"
    save_demonstrations(path, Demonstrations.from_arrays(np.concatenate([pos, neg]), NAMES, labels))
    return str(path)


@pytest.fixture(scope="module")
def trained(demos_file, tmp_path_factory):
    """One small `infer` run (seconds) shared by the tests below."""
    from tests.conftest import run_cli

    folder = tmp_path_factory.mktemp("model")
    config = folder / "net.yaml"
    config.write_text("batch_size: 16\neval_every: 5\n")
    model = folder / "model.pt"
    result = run_cli("infer", demos_file, "-c", str(config), "-o", str(model), "--epochs", "5", "--json")
    return result, model


def test_infer_learns_the_planted_formula_and_reports_json(trained, demos_file):
    result, model = trained
    assert result.exit_code == 0, result.stderr
    report = json.loads(result.stdout)
    assert {"formula", "size", "train_mcr", "val_mcr", "margin"} <= set(report)
    assert report["train_mcr"] <= 0.05 and report["val_mcr"] <= 0.1, report
    assert model.is_file()
    formula = parse(report["formula"])
    assert report["size"] == formula_size(formula).as_dict()
    with np.load(demos_file) as data:
        features, labels = data["features"], data["labels"]
    predicted = np.where(robustness(formula, features, NAMES) > 0, 1, -1)
    assert np.mean(predicted != labels) <= 0.1


def test_extract_formula_prints_and_writes_the_model_formula(trained, run, tmp_path):
    result, model = trained
    report = json.loads(result.stdout)
    ascii_out = run("extract-formula", str(model))
    assert ascii_out.exit_code == 0 and ascii_out.stdout.strip() == report["formula"]
    latex = run("extract-formula", str(model), "--style", "latex")
    assert latex.exit_code == 0 and "\\" in latex.stdout
    target = tmp_path / "learned.stl"
    written = run("extract-formula", str(model), "-o", str(target))
    assert written.exit_code == 0 and written.stdout == ""
    assert parse(target.read_text()) == parse(report["formula"])
    as_json = run("extract-formula", str(model), "--json")
    assert as_json.exit_code == 0, as_json.stderr
    assert json.loads(as_json.stdout) == {"formula": report["formula"], "size": report["size"]}
    bad_style = run("extract-formula", str(model), "--style", "klingon")
    assert bad_style.exit_code == 2 and "'klingon'" in bad_style.stderr and "--style" in bad_style.stderr


def test_infer_text_output_is_a_formula_file_with_a_comment(demos_file, run):
    result = run("infer", demos_file, "--epochs", "2", "--add", "G[0,8] (y < 5)")
    assert result.exit_code == 0, result.stderr
    first, *rest = result.stdout.splitlines()
    assert first.startswith("# train MCR") and "validation MCR" in first
    formula = parse(result.stdout)  # the comment line is a comment of the formula language
    assert parse("G[0,8] (y < 5)") in formula.children() or formula == parse("G[0,8] (y < 5)")


def test_infer_without_negatives_says_they_are_needed(run, tmp_path):
    path = tmp_path / "positives.npz"
    save_demonstrations(path, Demonstrations.from_arrays(np.zeros((5, 4, 2)), NAMES))
    result = run("infer", str(path), "--epochs", "1")
    assert result.exit_code == 2
    assert "needs negative trajectories" in result.stderr and "Traceback" not in result.stderr


def test_infer_bad_config_key_is_a_clear_error(demos_file, run, tmp_path):
    config = tmp_path / "bad.yaml"
    config.write_text("epohcs: 3\n")
    result = run("infer", demos_file, "-c", str(config))
    assert result.exit_code == 2
    assert "epohcs: unknown key; known keys:" in result.stderr and "Traceback" not in result.stderr


class _Hostile:
    marker = ""

    def __reduce__(self):
        return (open, (self.marker, "w"))


def test_bad_model_files_are_refused_with_exit_2(run, tmp_path):
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"PK\x03\x04 garbage" * 20)
    as_json = tmp_path / "model.json"
    as_json.write_text('{"formula": "G[0,1] (x > 0)"}')
    marker = tmp_path / "pwned"
    _Hostile.marker = str(marker)
    hostile = tmp_path / "hostile.pt"
    hostile.write_bytes(pickle.dumps({"format": "stlgan.tlinet", "state": _Hostile()}))
    for path in (corrupt, as_json, hostile, tmp_path / "missing.pt"):
        result = run("extract-formula", str(path))
        assert result.exit_code == 2, path
        assert result.stderr.startswith("error: ") and str(path) in result.stderr
        assert "Traceback" not in result.stderr
    assert not marker.exists()


def test_infer_patience_option_and_thread_variable(demos_file, run, monkeypatch):
    result = run("infer", demos_file, "--epochs", "30", "--patience", "10", "--json")
    assert result.exit_code == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["epochs"] == 30 and report["epochs_run"] <= 30
    assert run("infer", demos_file, "--patience", "-1").exit_code == 2
    monkeypatch.setenv("STLGAN_TORCH_THREADS", "lots")
    bad = run("infer", demos_file, "--epochs", "1")
    assert bad.exit_code == 2 and "STLGAN_TORCH_THREADS must be an integer from 1 to 1024" in bad.stderr
    assert "Traceback" not in bad.stderr
