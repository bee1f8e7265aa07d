"""Hostile input for the formula, data and monitor commands (issue 18, items 4, 5, 9, 11, 12, 13).

Every run of a command must end with exit 0, 1, 2 or 130, print no traceback, leave no temporary
file, and leave an output file unchanged unless it succeeded. The commands run in-process through
the real entry point (:func:`stlgan.cli.main`, streams captured), so the suite takes seconds; a few
cases that need a real process (a closed pipe, a closed standard input) run one.

One test per family, hand-written, plus hypothesis fuzzing that throws deep, wide and damaged
formulas at ``fmt``, ``fmt --check``, ``edit`` and ``monitor``.
"""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stlgan.cli import main
from stlgan.data import Demonstrations, save_demonstrations
from stlgan.formula.ast import MAX_DEPTH
from stlgan.formula.parser import MAX_FORMULA_BYTES

SENTINEL = "# an earlier output that a failed command must leave as it is\nx > 0\n"


@dataclass
class Run:
    code: int
    out: str
    err: str


def run(*args: str, stdin: bytes | str | None = "", env: dict[str, str] | None = None) -> Run:
    """``stlgan ARGS`` in-process: the real entry point, its exit code and captured streams.

    ``stdin=None`` runs with standard input closed (``sys.stdin is None``, as after ``<&-``).
    """
    out, err = io.StringIO(), io.StringIO()
    if isinstance(stdin, bytes):
        stream: io.TextIOBase | None = io.TextIOWrapper(io.BytesIO(stdin), encoding="utf-8")
    elif isinstance(stdin, str):
        stream = io.StringIO(stdin)
    else:
        stream = None
    saved_stdin, saved_env = sys.stdin, dict(os.environ)
    os.environ.pop("STLGAN_DEBUG", None)
    os.environ.update(env or {})
    sys.stdin = stream  # type: ignore[assignment]
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                main(list(args))
                code = 0
            except SystemExit as exit_:
                code = exit_.code if isinstance(exit_.code, int) else (0 if exit_.code is None else 2)
    finally:
        sys.stdin = saved_stdin
        os.environ.clear()
        os.environ.update(saved_env)
    return Run(code, out.getvalue(), err.getvalue())


def check(result: Run, folder: Path, before: set[str], *, output: Path | None = None) -> None:
    """The suite's invariants for one run in ``folder`` (whose names were ``before``)."""
    assert result.code in (0, 1, 2, 130), result
    assert "Traceback" not in result.err and "Traceback" not in result.out, result.err[-2000:]
    if result.code == 2:
        assert result.err.startswith(("error: ", "Usage: ")), result.err[:500]
        assert len(result.err) < 5000, "an error message is one short message, whatever the input"
    left = {path.name for path in folder.iterdir()} - before
    if output is not None:
        left.discard(output.name)
        if result.code != 0:
            assert output.read_text() == SENTINEL, "a failed command changed its output file"
    assert not left, f"left behind: {sorted(left)}"


@pytest.fixture
def demos(tmp_path: Path) -> Path:
    """A small labelled file: x in [1, 2] for the positives, [-2, -1] for the negatives."""
    rng = np.random.default_rng(18)
    features = rng.uniform(1.0, 2.0, size=(6, 12, 2))
    features[3:, :, 0] *= -1
    path = tmp_path / "demos.npz"
    save_demonstrations(path, Demonstrations.from_arrays(features, ("x", "y"), [1, 1, 1, -1, -1, -1]))
    return path


def commands(formula: Path, demos: Path, output: Path) -> list[list[str]]:
    """The formula family's commands on one formula file."""
    return [
        ["fmt", str(formula)],
        ["fmt", str(formula), "--check"],
        ["fmt", str(formula), "--style", "latex"],
        ["fmt", str(formula), "--style", "english"],
        ["edit", str(formula), "--simplify", "-o", str(output)],
        ["edit", str(formula), "--add", "y > 0", "--remove", "y > 0", "-o", str(output)],
        ["monitor", str(formula), str(demos), "--json"],
    ]


def run_all(tmp_path: Path, demos: Path, text: str | bytes) -> list[Run]:
    formula = tmp_path / "hostile.stl"
    if isinstance(text, bytes):
        formula.write_bytes(text)
    else:
        formula.write_text(text)
    output = tmp_path / "out.stl"
    results = []
    for args in commands(formula, demos, output):
        output.write_text(SENTINEL)
        before = {path.name for path in tmp_path.iterdir()}
        result = run(*args)
        check(result, tmp_path, before, output=output)
        results.append(result)
    return results


# -- family 4: deep formulas --------------------------------------------------------------------


@pytest.mark.parametrize(
    "text",
    [
        "G[0,1] " * 350 + "(x > 1)",
        "(" * 250 + "x > 1" + " & (y > 1))" * 250,
        " -> ".join(["(x > 1)"] * 501),
        "!" * 5000 + "(x > 1)",
    ],
    ids=["G x350", "& x250 in parentheses", "-> x500", "! x5000"],
)
def test_deep_formulas_are_refused_by_every_command(tmp_path, demos, text) -> None:
    for result in run_all(tmp_path, demos, text):
        assert result.code == 2 and "operators nested more than 100 deep" in result.err, result


def test_formulas_at_the_limit_work_everywhere(tmp_path, demos) -> None:
    text = "G[0,1] " * (MAX_DEPTH - 1) + "!(x > 0)"  # depth exactly 100
    codes = [result.code for result in run_all(tmp_path, demos, text)]
    # --check: not canonical (no final newline); --add: one level more is 101; monitor: violated
    assert codes == [0, 1, 0, 0, 0, 2, 1]


def test_an_edit_that_would_nest_too_deep_is_refused_and_writes_nothing(tmp_path) -> None:
    formula = tmp_path / "f.stl"
    formula.write_text("G[0,1] " * 60 + "(x > 1)\n")
    output = tmp_path / "out.stl"
    output.write_text(SENTINEL)
    before = {path.name for path in tmp_path.iterdir()}
    result = run("edit", str(formula), "--replace", "x > 1", "G[0,1] " * 60 + "(x > 2)", "-o", str(output))
    check(result, tmp_path, before, output=output)
    assert (
        result.err == "error: --replace: the formula is nested 101 operators deep; at most 100 are allowed\n"
    )


def test_wide_formulas_work_and_stay_whole(tmp_path, demos) -> None:
    conjuncts = [f"(x > -{i})" for i in range(1000)]
    text = " & ".join(conjuncts) + " & " + " & ".join(conjuncts[:100]) + "\n"  # 100 repeated
    fmt, check_, latex, english, simplified, add_remove, monitored = run_all(tmp_path, demos, text)
    assert fmt.code == 0 and fmt.out.count("\n  & ") == 1099  # one operand per line
    assert check_.code == 1 and "more diff lines" in check_.err
    assert latex.code == english.code == simplified.code == add_remove.code == 0
    assert monitored.code == 0  # positives (x >= 1) satisfy every conjunct, negatives violate x > -0
    assert '"misclassified": 0' in monitored.out


def test_a_failed_edit_on_a_wide_formula_names_the_closest_quickly(tmp_path) -> None:
    formula = tmp_path / "wide.stl"
    formula.write_text(" & ".join(f"(x_{i % 7} < {i})" for i in range(5000)) + "\n")
    result = run("edit", str(formula), "--remove", "x_3 < 5.5")
    assert result.code == 2
    assert "cannot remove 'x_3 < 5.5': it is not in the formula; closest subformulas present:" in result.err
    assert len(result.err) < 300


# -- family 9 and 13: formula input --------------------------------------------------------------


def test_formula_input_that_is_not_a_formula_file(tmp_path, demos) -> None:
    before = {path.name for path in tmp_path.iterdir()}
    cases = {
        "stdin closed": (run("fmt", "-", stdin=None), "standard input is closed"),
        "/dev/zero": (run("fmt", "/dev/zero"), "/dev/zero: larger than 2,097,152 bytes"),
        "a folder": (run("fmt", str(tmp_path)), "formula path is a folder"),
        "missing": (run("monitor", str(tmp_path / "no.stl"), str(demos)), "formula file not found"),
        "stdin not UTF-8": (run("fmt", "-", stdin=b"x > \xff"), "standard input is not UTF-8 text (byte 4)"),
        "stdin too large": (run("fmt", "-", stdin="x" * (MAX_FORMULA_BYTES + 1)), "<stdin>: larger than"),
    }
    for name, (result, message) in cases.items():
        check(result, tmp_path, before)
        assert result.code == 2 and message in result.err, (name, result)


def test_an_oversized_file_is_refused_without_being_parsed(tmp_path, demos) -> None:
    big = tmp_path / "big.stl"
    conjunct = "(x > 1) & "
    big.write_text(conjunct * (MAX_FORMULA_BYTES // len(conjunct)) + "(x > 1)\n")
    assert big.stat().st_size > MAX_FORMULA_BYTES
    for result in run_all(tmp_path, demos, big.read_text()):
        assert result.code == 2 and "the most a formula may hold" in result.err


def test_one_bad_character_in_a_long_line_gives_a_short_message(tmp_path, demos) -> None:
    text = " & ".join(["(x > 1)"] * 30 + ["(x @ 1)"] + ["(x > 1)"] * 100_000) + "\n"  # 1 MB on one line
    for result in run_all(tmp_path, demos, text):
        assert result.code == 2 and "unknown character '@'" in result.err
        excerpt = result.err.splitlines()[1:]
        assert len(excerpt) == 2 and excerpt[0].startswith("  …") and len(excerpt[0]) < 110
        assert excerpt[1].index("^") == excerpt[0].index("@")  # the caret still points at it


@pytest.mark.parametrize(
    "content",
    [b"x > 1\r\n", b"\xef\xbb\xbfx > 1\n", b"# comment\r\nG[0,5] (x > 1)\r\n"],
    ids=["CRLF", "BOM", "CRLF with a comment"],
)
def test_crlf_and_bom_files_read_but_are_not_canonical(tmp_path, demos, content) -> None:
    fmt, check_, *_ = run_all(tmp_path, demos, content)
    assert fmt.code == 0 and "\r" not in fmt.out and "\ufeff" not in fmt.out
    assert check_.code == 1 and ("CR LF" in check_.err or "byte-order mark" in check_.err)


# -- family 5 and 12: demonstration files --------------------------------------------------------


def _npz(path: Path, **changes) -> Path:
    arrays = {
        "features": np.ones((2, 5, 2)),
        "feature_names": np.array(["x", "y"]),
        "labels": np.array([1, -1]),
        "meta": np.array('{"seed": 1}'),
    }
    arrays.update(changes)
    np.savez(path, **arrays)
    return path


def test_hostile_demonstration_files_each_give_one_message(tmp_path) -> None:
    formula = tmp_path / "f.stl"
    formula.write_text("G (x > 0)\n")
    text = tmp_path / "text.npz"
    text.write_text("p_x,p_y\n1,2\n")
    cases = {
        "deep meta": (
            _npz(tmp_path / "a.npz", meta=np.array("[" * 10_000 + "]" * 10_000)),
            "nests more than 32",
        ),
        "5000 digits": (
            _npz(tmp_path / "b.npz", meta=np.array('{"n": ' + "7" * 5000 + "}")),
            "holds a number",
        ),
        "bytes names": (_npz(tmp_path / "c.npz", feature_names=np.array([b"x", b"\xc3("])), "not UTF-8 text"),
        "keyword name": (
            _npz(tmp_path / "d.npz", feature_names=np.array(["x", "and"])),
            "'and' is a keyword",
        ),
        "Cyrillic name": (_npz(tmp_path / "e.npz", feature_names=np.array(["x", "у"])), "'у' is not a name"),
        "text as npz": (text, "not a .npz archive (it starts with text: 'p_x,p_y')"),
        "/dev/zero": (Path("/dev/zero"), "/dev/zero: not a regular file"),
        "a folder": (tmp_path, "is a folder"),
    }
    before = {path.name for path in tmp_path.iterdir()}
    for name, (path, message) in cases.items():
        result = run("monitor", str(formula), str(path))
        check(result, tmp_path, before)
        assert result.code == 2 and message in result.err and result.err.count("\n") == 1, (name, result)


# -- family 11: monitor's exit codes -------------------------------------------------------------


def test_monitor_exit_codes_are_only_the_verdict(tmp_path, demos, monkeypatch) -> None:
    formula = tmp_path / "f.stl"
    formula.write_text("G (x > 0)\n")  # separates the labels exactly
    assert run("monitor", str(formula), str(demos)).code == 0
    assert run("monitor", str(formula), str(demos), "--expect", "satisfied").code == 1
    import stlgan.evaluate as evaluate  # monitor's verdict computes robustness there

    def out_of_memory(*args, **kwargs):
        raise MemoryError

    monkeypatch.setattr(evaluate, "robustness", out_of_memory)
    crashed = run("monitor", str(formula), str(demos))
    assert crashed.code == 2 and crashed.err.startswith("error: monitor ran out of memory")


# -- family 13: options and the environment ------------------------------------------------------


def test_bad_seeds_and_thread_counts_are_usage_errors(tmp_path) -> None:
    before = {path.name for path in tmp_path.iterdir()}
    seed = run("generate", "navigation", "--seed", "-1", "-o", str(tmp_path / "d.npz"))
    check(seed, tmp_path, before)
    assert seed.code == 2 and "--seed" in seed.err
    for value in ("abc", "0", "-3"):
        threads = run(
            "train-policy",
            "--env",
            "navigation",
            "-o",
            str(tmp_path / "p.pt"),
            env={"STLGAN_TORCH_THREADS": value},
        )
        check(threads, tmp_path, before)
        assert threads.code == 2 and "STLGAN_TORCH_THREADS must be an integer from 1 to 1024" in threads.err


# -- real processes: a closed pipe and a closed standard input -----------------------------------


def _process(*args: str, **kwargs) -> subprocess.Popen:
    env = {**os.environ, "STLGAN_DEBUG": "0"}
    return subprocess.Popen([sys.executable, "-m", "stlgan", *args], env=env, **kwargs)


def test_real_processes_closed_pipe_and_closed_stdin(tmp_path) -> None:
    rng = np.random.default_rng(0)
    big = tmp_path / "big.npz"
    save_demonstrations(big, Demonstrations.from_arrays(rng.uniform(1, 2, size=(2000, 40, 1)), ["x"]))
    rule = tmp_path / "rule.stl"
    rule.write_text("G[0,39] (x > 0.5)\n")
    wide = tmp_path / "wide.stl"
    wide.write_text(" & ".join(f"F[0,{i % 40}] (x > {i})" for i in range(5000)) + "\n")  # 120 KB from fmt
    for args in (["monitor", str(rule), str(big), "--trace"], ["fmt", str(wide)]):
        process = _process(*args, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        assert process.stdout is not None
        process.stdout.read(10)
        process.stdout.close()  # `| head -c 10`: more output than a pipe buffer has nowhere to go
        _, stderr = process.communicate(timeout=300)
        assert process.returncode == 0 and stderr == b"", (args, stderr)
    closed = subprocess.run(
        ["bash", "-c", f"{sys.executable} -m stlgan fmt - <&-"],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "STLGAN_DEBUG": "0"},
    )
    assert closed.returncode == 2, closed.stderr
    assert closed.stderr == "error: standard input is closed; give a formula file instead of '-'\n"


# -- fuzzing: deep, wide and damaged formulas ----------------------------------------------------

_ATOMS = ["(x > 1)", "(y <= -2.5)", "(2*x - y >= 0)", "true", "false", "(x > 1e308)"]
_PREFIXES = ["G[0,3] ", "F[1,2] ", "!", "G ", "F[0,1000000000000000000] "]
_BINARY = [" & ", " | ", " -> ", " U[0,2] ", " U "]
_DAMAGE = ["", "\x00", "\ufeff", "\r", "(", ")", "[", "]", "@", "у", "9" * 400, "1e999", "[0,-1]", "#\n"]


@st.composite
def hostile_formulas(draw) -> str:
    """A formula built from random nesting (up to past the limit), width and one spot of damage."""
    text = draw(st.sampled_from(_ATOMS))
    for _ in range(draw(st.integers(0, MAX_DEPTH + 20))):
        if draw(st.booleans()):
            text = draw(st.sampled_from(_PREFIXES)) + text
        else:
            text = f"({text}{draw(st.sampled_from(_BINARY))}{draw(st.sampled_from(_ATOMS))})"
    width = draw(st.integers(1, 4))
    text = " & ".join([text] * width)
    damage = draw(st.sampled_from(_DAMAGE))
    position = draw(st.integers(0, len(text)))
    return text[:position] + damage + text[position:] + draw(st.sampled_from(["", "\n", "\r\n"]))


@settings(
    max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large]
)
@given(text=hostile_formulas())
def test_fuzzed_hostile_formulas_keep_every_invariant(tmp_path_factory, text) -> None:
    folder = tmp_path_factory.mktemp("fuzz")
    rng = np.random.default_rng(1)
    demos = folder / "demos.npz"
    save_demonstrations(demos, Demonstrations.from_arrays(rng.normal(size=(3, 8, 2)), ("x", "y"), [1, -1, 1]))
    results = run_all(folder, demos, text)
    fmt = results[0]
    if fmt.code == 0:  # what fmt prints is canonical and means the same
        again = folder / "again.stl"
        again.write_text(fmt.out)
        assert run("fmt", str(again), "--check").code == 0
        again.unlink()
