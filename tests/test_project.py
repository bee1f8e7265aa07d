"""Checks on the project's own files: the README's commands, CI, packaging and layering."""

from __future__ import annotations

import ast
import re
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    block = re.search(r"```bash\n(.*?)```", text, re.S)
    assert block, "the README must open with a bash block of set-up commands"
    return [line for line in block.group(1).splitlines() if line and not line.startswith("#")]


def test_readme_opens_with_two_setup_commands_from_a_fresh_venv():
    commands = _readme_commands()
    assert len(commands) == 2
    fresh_venv = "python3 -m venv .venv && . .venv/bin/activate && pip install torch==2.13.0"
    for command in commands:
        assert command.startswith(fresh_venv)


def test_ci_runs_exactly_the_readme_test_command():
    test_command = _readme_commands()[1].split(" && ")[-1]
    ci_lines = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert test_command in ci_lines, f"{test_command!r} is not a line of .ci/run"
    assert ci_lines[-1] == test_command, ".ci/run must end with the README's test command"


def test_every_subpackage_is_listed_for_installation():
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    on_disk = {
        ".".join(init.parent.relative_to(ROOT).parts)
        for init in (ROOT / "stlgan").rglob("__init__.py")
        if "__pycache__" not in init.parts
    }
    assert on_disk | {"stlgan.grammar"} == listed


def test_grammar_is_shipped_as_package_data():
    from importlib.resources import files

    assert (files("stlgan.grammar") / "stl.lark").read_text().strip()


def _imports_of(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def test_formula_package_is_torch_free_and_imports_nothing_above_it():
    for path in (ROOT / "stlgan" / "formula").rglob("*.py"):
        for name in _imports_of(path):
            top = name.split(".")[0]
            assert top != "torch", f"{path.name} imports torch"
            if top == "stlgan":
                assert name.startswith(("stlgan.formula", "stlgan.errors")), f"{path.name} imports {name}"


def test_only_the_cli_imports_typer():
    for path in (ROOT / "stlgan").rglob("*.py"):
        if "cli" in path.relative_to(ROOT / "stlgan").parts:
            continue
        assert not any(name.split(".")[0] == "typer" for name in _imports_of(path)), path


def test_importing_stlgan_does_not_import_torch():
    import subprocess

    code = "import sys, stlgan, stlgan.formula, stlgan.cli; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
