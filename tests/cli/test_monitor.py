"""`stlgan monitor`: exit codes (0 all satisfy, 1 any violates, 2 bad input), --json, --trace, no torch."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from stlgan.data import Demonstrations, save_demonstrations
from stlgan.formula.ast import Always, Interval, Predicate
from stlgan.formula.robustness import robustness

NAMES = ("p_eg", "v_eg", "p_ot", "v_ot")


@pytest.fixture
def demos_file(tmp_path, rng):
    """Six driving-like traces (T = 57): three +1 with v_eg in [2, 3], three -1 with v_eg in [5, 6]."""
    features = rng.uniform(0.0, 1.0, size=(6, 58, 4))
    features[:3, :, 1] += 2.0
    features[3:, :, 1] += 5.0
    demos = Demonstrations.from_arrays(features, NAMES, [1, 1, 1, -1, -1, -1])
    path = tmp_path / "demos.npz"
    save_demonstrations(path, demos)
    return path, demos


def formula_file(tmp_path, text: str):
    path = tmp_path / "rule.stl"
    path.write_text(f"# a rule\n{text}\n")
    return str(path)


def test_all_satisfied_exits_0(cli, tmp_path, demos_file) -> None:
    path, _ = demos_file
    result = cli("monitor", formula_file(tmp_path, "G[0,57] (v_eg <= 10)"), str(path))
    assert result.exit_code == 0, result.stderr
    assert "satisfied" in result.stdout and "6 (100.0%)" in result.stdout
    assert "MCR" in result.stdout  # both classes present


def test_any_violation_exits_1_and_reports_mcr(cli, tmp_path, demos_file) -> None:
    path, demos = demos_file
    rule = formula_file(tmp_path, "G[0,57] (v_eg <= 4)")
    result = cli("monitor", rule, str(path), "--json")
    assert result.exit_code == 1, result.stderr
    report = json.loads(result.stdout)
    assert report["n"] == 6 and report["satisfied"] == 3 and report["violated"] == 3
    assert report["mcr"] == 0.0  # the rule separates the labels exactly
    expected = robustness(
        Always(Predicate(((1.0, "v_eg"),), "<=", 4.0), Interval(0, 57)), demos.features, NAMES
    )
    assert report["robustness"] == pytest.approx(expected.tolist(), abs=1e-12)  # file order
    assert report["verdicts"] == [True, True, True, False, False, False]
    table = cli("monitor", rule, str(path))
    assert table.exit_code == 1 and "violated" in table.stdout and "3 (50.0%)" in table.stdout


def test_mcr_is_null_with_one_class(cli, tmp_path, demos_file) -> None:
    path, demos = demos_file
    positives = tmp_path / "positives.npz"
    save_demonstrations(positives, demos.positives())
    result = cli("monitor", formula_file(tmp_path, "F[0,10] (v_eg > 2.5)"), str(positives), "--json")
    report = json.loads(result.stdout)
    assert report["mcr"] is None and report["n"] == 3
    assert result.exit_code == (1 if report["violated"] else 0)
    assert "MCR" not in cli("monitor", formula_file(tmp_path, "v_eg > 0"), str(positives)).stdout


def test_trace_gives_every_step_with_null_where_undefined(cli, tmp_path, demos_file) -> None:
    path, demos = demos_file
    result = cli(
        "monitor", formula_file(tmp_path, "G[0,50] F[5,10] (v_ot > 0.5)"), str(path), "--json", "--trace"
    )
    report = json.loads(result.stdout)
    assert len(report["trace"]) == 6 and all(len(row) == 58 for row in report["trace"])
    assert [row[0] for row in report["trace"]] == report["robustness"]
    # F[5,10] has no samples from step 53 on, so G at step t needs it up to t+50: undefined from t = 3
    assert all(v is not None for v in report["trace"][0][:3])
    assert all(v is None for v in report["trace"][0][3:])
    text = cli("monitor", formula_file(tmp_path, "v_eg > 0"), str(path), "--trace")
    lines = [line for line in text.stdout.splitlines() if line.startswith(("0 ", "5 "))]
    assert lines[0].startswith("0 +1 sat ") and lines[1].startswith("5 -1 sat ")
    assert len(lines[0].split()) == 3 + 58


def test_formula_from_stdin(cli, demos_file) -> None:
    path, _ = demos_file
    result = cli("monitor", "-", str(path), "--json", stdin="v_ot >= 0")
    assert result.exit_code == 0 and json.loads(result.stdout)["satisfied"] == 6


@pytest.mark.parametrize(
    ("formula", "message"),
    [
        ("G[0,10] (d_o > 0.5)", "unknown signal d_o; the signals are: p_eg, v_eg, p_ot, v_ot"),
        ("G[0,10 (v_eg > 0.5)", "line 2, column"),  # a syntax error (line 1 is a comment)
        ("G[60,70] (v_eg > 0.5)", "past the end of the signal (58 samples"),
    ],
)
def test_bad_formula_exits_2_with_one_message(cli, tmp_path, demos_file, formula, message) -> None:
    path, _ = demos_file
    result = cli("monitor", formula_file(tmp_path, formula), str(path))
    assert result.exit_code == 2
    assert message in result.stderr and "Traceback" not in result.stderr
    assert result.stdout == ""


def test_bad_demonstrations_file_exits_2(cli, tmp_path) -> None:
    rule = formula_file(tmp_path, "v_eg > 0")
    missing = cli("monitor", rule, str(tmp_path / "none.npz"))
    assert missing.exit_code == 2 and "no such file" in missing.stderr
    broken = tmp_path / "broken.npz"
    np.savez(broken, features=np.zeros((2, 3, 1)), feature_names=np.array(["v_eg"]), labels=np.array([1, 3]))
    result = cli("monitor", rule, str(broken))
    assert result.exit_code == 2 and "'labels' must be +1 or -1" in result.stderr
    assert "Traceback" not in result.stderr
    no_formula = cli("monitor", str(tmp_path / "none.stl"), str(broken))
    assert no_formula.exit_code == 2 and "formula file not found" in no_formula.stderr


def test_monitor_does_not_import_torch(tmp_path, demos_file) -> None:
    path, _ = demos_file
    rule = formula_file(tmp_path, "G[0,57] (v_eg <= 10)")
    code = (
        "import sys\n"
        "from stlgan.cli import main\n"
        f"try:\n    main(['monitor', {rule!r}, {str(path)!r}, '--json', '--trace'])\n"
        "except SystemExit as exit:\n    code = exit.code\n"
        "print('torch' in sys.modules, code, file=sys.stderr)\n"
    )
    completed = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert completed.stderr.strip().splitlines()[-1] == "False 0"
