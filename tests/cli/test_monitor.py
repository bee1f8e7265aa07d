"""`stlgan monitor`: the verdict (labels or --expect satisfied), exit codes, --json, --trace, no torch.

Exit 0: every trace is as expected; 1: some trace is not; 2: bad input or any failure. A crash and
a closed pipe never give 1.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from stlgan.data import Demonstrations, save_demonstrations
from stlgan.formula.ast import Always, Interval, Predicate
from stlgan.formula.semantics import robustness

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


def test_labelled_data_passes_when_the_formula_separates_the_labels(cli, tmp_path, demos_file) -> None:
    path, demos = demos_file
    rule = formula_file(tmp_path, "G[0,57] (v_eg <= 4)")  # positives satisfy, negatives violate
    result = cli("monitor", rule, str(path), "--json")
    assert result.exit_code == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["n"] == 6 and report["satisfied"] == 3 and report["violated"] == 3
    assert (report["expect"], report["passed"], report["misclassified"]) == ("labels", True, 0)
    assert report["mcr"] == 0.0  # the rule separates the labels exactly
    expected = robustness(
        Always(Predicate(((1.0, "v_eg"),), "<=", 4.0), Interval(0, 57)), demos.features, NAMES
    )
    assert report["robustness"] == pytest.approx(expected.tolist(), abs=1e-12)  # file order
    assert report["verdicts"] == [True, True, True, False, False, False]
    table = cli("monitor", rule, str(path))
    assert table.exit_code == 0 and "3 (50.0%)" in table.stdout
    assert "verdict: pass (positives satisfy the formula and negatives violate it)" in table.stdout
    demanding = cli("monitor", rule, str(path), "--expect", "satisfied")  # every trace must satisfy
    assert demanding.exit_code == 1
    assert (
        "verdict: FAIL (3 traces violate it; expected: every trace satisfies the formula)" in demanding.stdout
    )


def test_a_misclassified_trace_exits_1(cli, tmp_path, demos_file) -> None:
    path, _ = demos_file
    too_loose = cli("monitor", formula_file(tmp_path, "G[0,57] (v_eg <= 10)"), str(path))  # negatives pass
    assert too_loose.exit_code == 1, too_loose.stderr
    assert "verdict: FAIL (3 negatives satisfy it; expected: positives satisfy" in too_loose.stdout
    assert "MCR" in too_loose.stdout  # both classes present
    everyone = cli(
        "monitor", formula_file(tmp_path, "G[0,57] (v_eg <= 10)"), str(path), "--expect", "satisfied"
    )
    assert everyone.exit_code == 0 and "6 (100.0%)" in everyone.stdout
    too_tight = cli("monitor", formula_file(tmp_path, "G[0,57] (v_eg <= 2.5)"), str(path), "--json")
    report = json.loads(too_tight.stdout)
    assert too_tight.exit_code == 1 and not report["passed"]
    assert report["misclassified"] == 3 - report["positives_satisfied"] > 0  # positives that violate


def test_unlabelled_data_keeps_the_rule_every_trace_satisfies(cli, tmp_path, demos_file) -> None:
    path, demos = demos_file
    positives = tmp_path / "positives.npz"
    save_demonstrations(positives, demos.positives())
    result = cli("monitor", formula_file(tmp_path, "F[0,10] (v_eg > 2.5)"), str(positives), "--json")
    report = json.loads(result.stdout)
    assert report["mcr"] is None and report["n"] == 3
    assert result.exit_code == (1 if report["violated"] else 0)
    assert report["misclassified"] == report["violated"]
    satisfied = cli("monitor", formula_file(tmp_path, "v_eg > 0"), str(positives))
    assert satisfied.exit_code == 0 and "MCR" not in satisfied.stdout
    assert "verdict: pass (every trace satisfies the formula)" in satisfied.stdout
    violated = cli("monitor", formula_file(tmp_path, "v_eg > 100"), str(positives))
    assert violated.exit_code == 1 and "verdict: FAIL (3 traces violate it" in violated.stdout


def test_a_crash_is_never_the_verdict_violated(tmp_path, demos_file, monkeypatch, capsys) -> None:
    """Exit 1 means "violated"; an unexpected failure exits 2 with one error line instead."""
    import stlgan.evaluate as evaluate  # monitor's verdict computes robustness there
    from stlgan.cli import main

    path, _ = demos_file

    def broken(*args, **kwargs):
        raise IndexError("index 7 is out of bounds")

    monkeypatch.setattr(evaluate, "robustness", broken)
    monkeypatch.delenv("STLGAN_DEBUG", raising=False)
    with pytest.raises(SystemExit) as exit_info:
        main(["monitor", formula_file(tmp_path, "v_eg > 0"), str(path)])
    captured = capsys.readouterr()
    assert exit_info.value.code == 2
    assert captured.err.startswith(
        "error: monitor failed unexpectedly (IndexError: index 7 is out of bounds)"
    )
    assert "Traceback" not in captured.err and captured.out == ""


def test_a_closed_pipe_keeps_the_verdict(tmp_path, rng) -> None:
    """`stlgan monitor f.stl big.npz --trace | head -1`: the reader leaves early, the exit code stays 0."""
    features = rng.uniform(1.0, 2.0, size=(3000, 30, 1))
    big = tmp_path / "big.npz"
    save_demonstrations(big, Demonstrations.from_arrays(features, ["x"]))
    rule = formula_file(tmp_path, "G[0,29] (x > 0)")
    process = subprocess.Popen(
        [sys.executable, "-m", "stlgan", "monitor", rule, str(big), "--trace"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert process.stdout is not None and process.stdout.readline().startswith(b"formula: ")
    process.stdout.close()  # like `head -1`: the rest of the output has nowhere to go
    _, stderr = process.communicate(timeout=300)
    assert process.returncode == 0, stderr
    assert stderr == b""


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
    result = cli("monitor", "-", str(path), "--json", "--expect", "satisfied", stdin="v_ot >= 0")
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
        f"try:\n    main(['monitor', {rule!r}, {str(path)!r}, '--json', '--trace', '--expect=satisfied'])\n"
        "except SystemExit as exit:\n    code = exit.code\n"
        "print('torch' in sys.modules, code, file=sys.stderr)\n"
    )
    completed = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert completed.stderr.strip().splitlines()[-1] == "False 0"
