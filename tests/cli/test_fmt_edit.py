"""``stlgan fmt`` and ``stlgan edit`` through the real entry point (subprocesses)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from stlgan.formula import parse

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "formulas"

SPEED = "# speed rule\nG[0,57] ((v_eg <= 10) & (v_eg > -1))\n"


@pytest.fixture
def speed_file(tmp_path: Path) -> Path:
    path = tmp_path / "speed.stl"
    path.write_text(SPEED)
    return path


def assert_clean_error(result, *words: str) -> None:
    """Exit 2, one `error:` message containing ``words``, no traceback."""
    assert result.exit_code == 2, result
    assert result.stderr.startswith("error: "), result.stderr
    assert "Traceback" not in result.stderr
    for word in words:
        assert word in result.stderr, result.stderr


# -- fmt ---------------------------------------------------------------------------------------


def test_fmt_prints_the_canonical_form_and_keeps_the_header(cli, tmp_path):
    messy = tmp_path / "messy.stl"
    messy.write_text("# header line\n\n  always[0:57] (v_eg<=10 and v_eg>-1)   # trailing comment\n")
    result = cli("fmt", str(messy))
    assert result.exit_code == 0, result.stderr
    assert result.stdout == "# header line\n\nG[0,57] ((v_eg <= 10) & (v_eg > -1))\n"


def test_fmt_wraps_a_long_formula_like_the_driving_example(cli):
    result = cli("fmt", str(EXAMPLES / "driving.stl"))
    assert result.exit_code == 0
    assert result.stdout == (EXAMPLES / "driving.stl").read_text()


@pytest.mark.parametrize(
    ("style", "expected"),
    [
        ("unicode", "# speed rule\n□[0,57] ((v_eg ≤ 10) ∧ (v_eg > -1))\n"),
        ("latex", "\\square_{[0,57]} ((v_{eg} \\leq 10) \\land (v_{eg} > -1))\n"),
        ("rtamt", "always[0:57] ((v_eg <= 10) and (v_eg > -1))\n"),
        ("english", "always between steps 0 and 57, (v_eg is at most 10, and v_eg is above -1)\n"),
    ],
)
def test_fmt_styles(cli, speed_file, style, expected):
    result = cli("fmt", str(speed_file), "--style", style)
    assert result.exit_code == 0, result.stderr
    assert result.stdout == expected


def test_fmt_reads_stdin(cli):
    result = cli("fmt", "-", stdin="F[0,8](d_g1<0.5)&G[0,24](p_y<4)")
    assert result.exit_code == 0
    assert result.stdout == "F[0,8] (d_g1 < 0.5) & G[0,24] (p_y < 4)\n"


def test_fmt_check(cli, speed_file, tmp_path):
    ok = cli("fmt", str(speed_file), "--check")
    assert (ok.exit_code, ok.stdout, ok.stderr) == (0, "", "")
    messy = tmp_path / "messy.stl"
    messy.write_text("# speed rule\nG[0,57]((v_eg<=10) & (v_eg>-1))\n")
    bad = cli("fmt", str(messy), "--check")
    assert bad.exit_code == 1
    assert bad.stdout == ""
    assert bad.stderr == (
        f"error: {messy} is not in canonical ascii form (run `stlgan fmt {messy}` to see it):\n"
        f"--- {messy}\n"
        f"+++ {messy} (canonical)\n"
        "@@ -1,2 +1,2 @@\n"
        " # speed rule\n"
        "-G[0,57]((v_eg<=10) & (v_eg>-1))\n"
        "+G[0,57] ((v_eg <= 10) & (v_eg > -1))\n"
    )
    assert messy.read_text() == "# speed rule\nG[0,57]((v_eg<=10) & (v_eg>-1))\n"  # --check never writes


@pytest.mark.parametrize(
    ("content", "note"),
    [
        (SPEED.replace("\n", "\r\n").encode(), "its lines end with CR LF (Windows)"),
        (b"\xef\xbb\xbf" + SPEED.encode(), "it starts with a byte-order mark (U+FEFF)"),
        (SPEED.rstrip("\n").encode(), "its last line has no line end"),
    ],
)
def test_fmt_check_sees_what_a_diff_cannot_show(cli, tmp_path, content, note):
    path = tmp_path / "invisible.stl"
    path.write_bytes(content)
    result = cli("fmt", str(path), "--check")
    assert result.exit_code == 1, result
    assert note in result.stderr and "---" not in result.stderr  # the lines themselves are canonical
    fixed = cli("fmt", str(path))  # fmt itself reads the file fine and prints it canonically
    assert (fixed.exit_code, fixed.stdout) == (0, SPEED)


def test_files_stlgan_writes_pass_fmt_check(cli, tmp_path):
    """The writer every command uses (printer.file_text) is the canonical printer: one story."""
    from stlgan.formula.printer import file_text

    long = parse(" & ".join(f"G[0,{i}] (x_{i} < {i + 0.5})" for i in range(12)))  # wrapped: > 100 chars
    for formula in (long, parse("x > 1"), parse("(x > 1) | (y < 2 & z > 3)")):
        path = tmp_path / "written.stl"
        path.write_text(file_text(formula))
        checked = cli("fmt", str(path), "--check")
        assert (checked.exit_code, checked.stderr) == (0, ""), checked.stderr
    edited = cli(
        "edit", str(path), "--add", " & ".join(f"F[0,{i}] (w > {i})" for i in range(10)), "-o", str(path)
    )
    assert edited.exit_code == 0 and "\n  & " in path.read_text()  # long: one operand per line
    assert cli("fmt", str(path), "--check").exit_code == 0


def test_fmt_check_diff_is_cut_to_a_screenful(cli, tmp_path):
    path = tmp_path / "long.stl"
    path.write_text(
        "".join(f"# {i}\n" for i in range(3)) + " &\n".join(f"x{i}>{i}" for i in range(200)) + "\n"
    )
    result = cli("fmt", str(path), "--check")
    assert result.exit_code == 1
    assert result.stderr.count("\n") < 70 and "more diff lines" in result.stderr


def test_fmt_output_is_a_fixed_point(cli, tmp_path):
    from stlgan.formula.parser import leading_comments
    from stlgan.formula.printer import file_text

    for example in sorted(EXAMPLES.glob("*.stl")):  # the library function fmt prints
        text = example.read_text()
        once = file_text(parse(text), "ascii", leading_comments(text))
        assert file_text(parse(once), "ascii", leading_comments(once)) == once
        assert parse(once) == parse(text)
    first = cli("fmt", str(EXAMPLES / "navigation.stl"))
    again = tmp_path / "navigation.stl"
    again.write_text(first.stdout)
    assert cli("fmt", str(again), "--check").exit_code == 0


def test_fmt_malformed_formula_reports_line_and_column(cli, tmp_path):
    broken = tmp_path / "broken.stl"
    broken.write_text("# rule\nG[0,57 (v_eg <= 10)\n")
    result = cli("fmt", str(broken))
    assert_clean_error(result, "line 2, column 8", "broken.stl", "expected ']' to close the interval")
    assert "  G[0,57 (v_eg <= 10)\n         ^" in result.stderr
    assert result.stdout == ""


def test_fmt_bad_files_and_styles(cli, tmp_path):
    assert_clean_error(cli("fmt", str(tmp_path / "nope.stl")), "formula file not found")
    assert_clean_error(cli("fmt", "-", stdin="x > 1 &"), "line 1, column 8", "expected a formula")
    constant = cli("fmt", "-", "--style", "rtamt", stdin="true & x > 1")
    assert_clean_error(constant, "rtamt has no Boolean constants")
    unknown_style = cli("fmt", "-", "--style", "fancy", stdin="x > 1")
    assert unknown_style.exit_code == 2 and "fancy" in unknown_style.stderr


# -- edit --------------------------------------------------------------------------------------


def test_edit_applies_add_replace_remove_simplify_to_stdout(cli, speed_file):
    result = cli(
        "edit",
        str(speed_file),
        "--add",
        "G[0,57](v_eg<=4)",
        "--add",
        "F[0,10] (d_o > 1)",
        "--replace",
        "v_eg<=10",
        "v_eg<=4",
        "--replace",
        "v_eg > -1",
        "v_eg >= 0",
        "--remove",
        "F[0,10] (d_o > 1)",
        "--simplify",
    )
    assert result.exit_code == 0, result.stderr
    # --simplify drops the added G[0,57] (v_eg <= 4): the edited rule implies it
    assert result.stdout == "# speed rule\nG[0,57] ((v_eg <= 4) & (v_eg >= 0))\n"
    assert speed_file.read_text() == SPEED  # stdout only: the file is untouched


def test_edit_applies_the_edits_in_command_line_order(cli, tmp_path):
    path = tmp_path / "two.stl"
    path.write_text("x > 1 & y < 2\n")
    remove_then_add = cli("edit", str(path), "--remove", "y < 2", "--add", "y < 2")
    add_then_remove = cli("edit", str(path), "--add", "y < 2", "--remove", "y < 2")
    assert (remove_then_add.stdout, add_then_remove.stdout) == ("(x > 1) & (y < 2)\n", "x > 1\n")
    simplify_first = cli("edit", str(path), "--simplify", "--add", "true", "--replace", "x > 1", "x > 2")
    assert simplify_first.stdout == "(x > 2) & (y < 2) & true\n"


def test_edit_reads_stdin_and_writes_styles(cli):
    result = cli("edit", "-", "--add", "y < 2", "--style", "unicode", stdin="G (x > 1)")
    assert result.exit_code == 0
    assert result.stdout == "□ (x > 1) ∧ (y < 2)\n"


def test_edit_output_file_and_in_place(cli, speed_file, tmp_path):
    out = tmp_path / "out" / "edited.stl"
    written = cli("edit", str(speed_file), "--replace", "v_eg <= 10", "v_eg <= 4", "-o", str(out))
    assert (written.exit_code, written.stdout) == (0, "")
    assert out.read_text() == "# speed rule\nG[0,57] ((v_eg <= 4) & (v_eg > -1))\n"
    assert speed_file.read_text() == SPEED

    in_place = cli("edit", str(speed_file), "--in-place", "--remove", "v_eg > -1")
    assert (in_place.exit_code, in_place.stdout) == (0, "")
    assert speed_file.read_text() == "# speed rule\nG[0,57] (v_eg <= 10)\n"


def test_failed_in_place_edit_leaves_the_file_untouched(cli, speed_file):
    result = cli(
        "edit", str(speed_file), "--in-place", "--add", "y < 1", "--replace", "v_eg <= 11", "v_eg <= 4"
    )
    assert_clean_error(result, "cannot replace 'v_eg <= 11'", "closest subformulas present: 'v_eg <= 10'")
    assert speed_file.read_text() == SPEED
    assert sorted(path.name for path in speed_file.parent.iterdir()) == ["speed.stl"]  # no temp file left


def test_edit_absent_subformula_to_remove_names_the_closest(cli, speed_file):
    result = cli("edit", str(speed_file), "--remove", "v_eg > -2")
    assert_clean_error(result, "cannot remove 'v_eg > -2'", "'v_eg > -1'")


def test_edit_usage_errors(cli, speed_file, tmp_path):
    both = cli("edit", str(speed_file), "-o", str(tmp_path / "x.stl"), "--in-place")
    assert_clean_error(both, "either -o/--output or --in-place")
    assert not (tmp_path / "x.stl").exists()
    assert_clean_error(cli("edit", "-", "--in-place", stdin="x > 1"), "--in-place needs a file")
    one_value = cli("edit", str(speed_file), "--replace", "v_eg <= 10")
    assert one_value.exit_code == 2 and "requires 2 arguments" in one_value.stderr
    bad_add = cli("edit", str(speed_file), "--add", "G[0,5 (x > 1)")
    assert_clean_error(bad_add, "line 1, column 7", "--add", "expected ']' to close the interval")


_NO_TORCH = """
import sys
from stlgan.cli import main
sys.argv = ["stlgan", *sys.argv[1:]]
try:
    main()
except SystemExit as exc:
    code = exc.code
print("torch" in sys.modules, "numpy" in sys.modules, code, file=sys.stderr)
"""


@pytest.mark.parametrize("command", [["fmt", "SPEED", "--style", "latex"], ["edit", "SPEED", "--simplify"]])
def test_fmt_and_edit_do_not_import_torch(speed_file, command):
    args = [str(speed_file) if arg == "SPEED" else arg for arg in command]
    done = subprocess.run(
        [sys.executable, "-c", _NO_TORCH, *args], capture_output=True, text=True, timeout=120
    )
    assert done.stderr.strip().splitlines()[-1] == "False False 0", done.stderr


# -- sizes, implied operands, minimisation against data ------------------------------------------

REDUNDANT = "G[0,14] (p_x < 6.17) & G[0,24] (p_x < 6.13) & F[3,9] (p_y > 0)\n"


def test_fmt_stats_prints_the_size(cli, tmp_path):
    path = tmp_path / "f.stl"
    path.write_text(REDUNDANT)
    result = cli("fmt", str(path), "--stats")
    assert result.exit_code == 0, result.stderr
    assert result.stdout.startswith("3 conjuncts, 3 predicates, 7 nodes, temporal depth 1, ")


def test_edit_simplify_drops_a_conjunct_another_implies(cli, tmp_path):
    path = tmp_path / "f.stl"
    path.write_text(REDUNDANT)
    result = cli("edit", str(path), "--simplify")
    assert result.exit_code == 0, result.stderr
    assert parse(result.stdout) == parse("G[0,24] (p_x < 6.13) & F[3,9] (p_y > 0)")


def _labelled(tmp_path: Path, *, negatives: bool) -> Path:
    import numpy as np

    from stlgan.data import Demonstrations, save_demonstrations

    rng = np.random.default_rng(7)
    x = rng.uniform(-1.0, 0.8, size=(40, 6, 1))
    labels = np.ones(40, dtype=np.int64)
    if negatives:
        x[20:, 3, 0] = 1.5
        labels[20:] = -1
    path = tmp_path / "labelled.npz"
    save_demonstrations(path, Demonstrations(features=x, feature_names=("x",), labels=labels))
    return path


def test_edit_minimize_reports_and_writes_the_minimised_formula(cli, tmp_path):
    import json

    formula = tmp_path / "f.stl"
    formula.write_text("G (x < 1.2) & G[0,2] (x < 9) & F (x > -5)\n")
    out = tmp_path / "min.stl"
    data = _labelled(tmp_path, negatives=True)
    result = cli("edit", str(formula), "--minimize", str(data), "--json", "-o", str(out))
    assert result.exit_code == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["size_before"]["conjuncts"] == 3 and report["size_after"]["conjuncts"] == 1
    assert report["mcr_before"] == report["mcr_after"] == 0.0
    minimised = parse(out.read_text())
    assert str(minimised) == report["formula"] and minimised.child.bound < 1.2  # tightened
    assert "3 → 1 conjuncts" in result.stderr


@pytest.mark.parametrize(
    ("args", "words"),
    [(("--json",), ("--minimize",)), (("--minimize", "POSITIVES"), ("both classes",))],
)
def test_edit_minimize_bad_use_is_one_error(cli, tmp_path, args, words):
    formula = tmp_path / "f.stl"
    formula.write_text("G (x < 1.2)\n")
    positives = _labelled(tmp_path, negatives=False)
    result = cli("edit", str(formula), *[str(positives) if a == "POSITIVES" else a for a in args])
    assert_clean_error(result, *words)
