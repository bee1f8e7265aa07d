"""The CLI stays thin (issue 13, point 3): short commands, one error route, small files.

A command parses its options, calls one library function and prints. Measured on the source by
AST: every function registered as a command (``@app.command``, ``@sweep_app.command``, the
``@app.callback``) has at most 25 lines of body after its docstring (the help text) and at most
30 lines in all, its signature included. Errors and negative verdicts are raised to the one
boundary, ``main()``: no command exits by itself.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

CLI = Path(__file__).resolve().parents[2] / "stlgan" / "cli"
MAX_BODY, MAX_FUNCTION, MAX_FILE = 25, 30, 500


def _is_command(node: ast.FunctionDef) -> bool:
    for decorator in node.decorator_list:
        target = decorator.func if isinstance(decorator, ast.Call) else decorator
        if isinstance(target, ast.Attribute) and target.attr in ("command", "callback"):
            return True
    return False


def _commands() -> list[tuple[str, ast.FunctionDef]]:
    found = []
    for path in sorted(CLI.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef) and _is_command(node):
                found.append((f"{path.name}:{node.name}", node))
    return found


def _sizes(node: ast.FunctionDef) -> tuple[int, int]:
    """``(body lines after the docstring, function lines without the docstring)``."""
    body = node.body
    docstring = 0
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
        docstring = body[0].end_lineno - body[0].lineno + 1
        body = body[1:]
    body_lines = body[-1].end_lineno - body[0].lineno + 1 if body else 0
    return body_lines, node.end_lineno - node.lineno + 1 - docstring


def test_the_measure_finds_every_command():
    names = {name.split(":")[1] for name, _ in _commands()}
    assert len(names) >= 17  # 15 commands, the sweep group's two and the root callback
    assert {"fmt_command", "adversarial_cmd", "demo_cmd", "run_cmd", "_root"} <= names


@pytest.mark.parametrize(("name", "node"), _commands(), ids=[name for name, _ in _commands()])
def test_every_command_function_is_short(name, node):
    body, whole = _sizes(node)
    assert body <= MAX_BODY, f"{name}: {body} lines of body (at most {MAX_BODY})"
    assert whole <= MAX_FUNCTION, f"{name}: {whole} lines (at most {MAX_FUNCTION})"


def test_the_measure_fails_a_long_command():
    source = "@app.command('x')\ndef x():\n    '''Help.'''\n" + "    a = 1\n" * 26
    node = ast.parse(source).body[0]
    assert _is_command(node) and _sizes(node) == (26, 27)  # def line + 26 body lines


def test_commands_raise_to_the_one_boundary_and_never_exit_themselves():
    for path in CLI.glob("*.py"):
        text = path.read_text()
        assert "def fail(" not in text and "fail(" not in text.replace("failed", ""), path.name
        if path.name != "app.py":  # app.py: --version's callback ends the parse, as click's own do
            assert "typer.Exit" not in text and "sys.exit" not in text, path.name


def test_no_cli_file_is_long():
    for path in CLI.glob("*.py"):
        assert len(path.read_text().splitlines()) <= MAX_FILE, path.name
