"""Start-up: command modules load only when their command runs, and plain options skip pydantic.

Issue 15, point 4. The speed itself is measured in benchmarks/bench_startup.py (docs/benchmarks.md);
these tests check the mechanisms and that they change nothing a user sees: the help listing reads
as with every module loaded, and every option converts its values as typer itself would.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import typer.main

from stlgan.cli import app
from stlgan.cli._coercion import PlainCoercion
from stlgan.cli.app import COMMANDS

ROOT = Path(__file__).resolve().parents[2]
DRIVING = ROOT / "examples" / "formulas" / "driving.stl"
COMMAND_MODULES = {f"stlgan.cli.{module}" for module, _ in COMMANDS.values()}

_PROBE = """
import json, sys
from stlgan.cli import main
try:
    main(sys.argv[1:])
except SystemExit as exc:
    code = exc.code
print(json.dumps({"code": code, "modules": sorted(sys.modules)}), file=sys.stderr)
"""


def _modules_after(*args: str) -> tuple[int, set[str]]:
    """Exit code and ``sys.modules`` of a fresh ``stlgan ARGS`` process."""
    done = subprocess.run(
        [sys.executable, "-c", _PROBE, *args], capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    report = json.loads(done.stderr.strip().splitlines()[-1])
    return report["code"] or 0, set(report["modules"])


@pytest.mark.parametrize(
    ("args", "own_module"),
    [
        (("fmt", str(DRIVING)), "stlgan.cli.formula_cmds"),
        (("edit", str(DRIVING), "--simplify", "--tolerance", "0.5"), "stlgan.cli.formula_cmds"),
        (("monitor", str(DRIVING), "missing.npz"), "stlgan.cli.monitor_cmd"),
        (("--help",), None),
    ],
)
def test_formula_commands_load_their_own_module_and_neither_torch_nor_pydantic(args, own_module):
    code, modules = _modules_after(*args)
    assert code in (0, 2)
    assert not {"torch", "pydantic", "pydantic_core"} & modules
    assert modules & COMMAND_MODULES == ({own_module} if own_module else set())


def test_a_command_still_loads_what_it_needs():
    code, modules = _modules_after("train-bc", "--help")
    assert code == 0 and "stlgan.cli.policy_cmds" in modules and "stlgan.cli.demo_cmd" not in modules


def _first_paragraph(text: str) -> str:
    return " ".join(text.split("\n\n")[0].split())


def test_every_command_is_in_the_table_with_its_own_summary():
    group = typer.main.get_command(app)
    assert group.list_commands(None) == list(COMMANDS)
    for name, (module, summary) in COMMANDS.items():
        command = group.get_command(None, name)
        assert command is not None and command.callback is not None or name == "sweep", name
        assert _first_paragraph(command.help) == summary, name
        defined_in = command.callback.__module__ if name != "sweep" else "stlgan.cli.sweep_cmds"
        assert defined_in == f"stlgan.cli.{module}", name


def test_the_listing_reads_the_same_before_and_after_the_modules_load():
    """``stlgan --help`` in a fresh process (no command module loaded) against the same page in a
    process that imported every command module first, at two terminal widths."""
    for width in ("80", "200"):
        env = {
            "COLUMNS": width,
            "PATH": "/usr/bin:/bin",
            "PYTHONPATH": str(ROOT),
            "PYTHONDONTWRITEBYTECODE": "1",
        }
        fresh = subprocess.run(
            [sys.executable, "-m", "stlgan", "--help"], capture_output=True, text=True, env=env, timeout=120
        )
        probe = (
            "import importlib\n"
            "from stlgan.cli.app import COMMANDS, main\n"
            "[importlib.import_module('stlgan.cli.' + m) for m, _ in COMMANDS.values()]\n"
            "main(['--help'])\n"
        )
        loaded = subprocess.run(
            [sys.executable, "-c", probe], capture_output=True, text=True, env=env, timeout=120
        )
        assert fresh.returncode == loaded.returncode == 0, fresh.stderr + loaded.stderr
        assert fresh.stdout == loaded.stdout


def _all_params():
    """``(command name, command, parameter)`` of every parameter of every command."""
    group = typer.main.get_command(app)
    found = [("stlgan", group, p) for p in group.params]
    for name in COMMANDS:
        command = group.get_command(None, name)
        for sub in getattr(command, "commands", {}).values():
            found += [(f"{name} {sub.name}", sub, p) for p in sub.params]
        found += [(name, command, p) for p in command.params]
    return [(n, c, p) for n, c, p in found if hasattr(p, "type_descriptor")]


SAMPLES = ["0", "12", "-3", "007", "1.5", "-0.25", "1e3", "inf", "nan", " 4", "abc", "", "-", "cpu", "CUDA",
           "ascii", "Latex", "labels", "x.stl", "missing/file.npz", "9" * 25]  # fmt: skip


def _outcome(coercion, value, param, ctx):
    try:
        result = coercion.coerce(value, param=param, ctx=ctx)
    except Exception as exc:  # noqa: BLE001 - compared, message and kind
        return ("error", type(exc).__name__, str(exc))
    return ("value", type(result).__name__, repr(result))


def test_plain_coercion_gives_what_typer_gives_for_every_option_and_value(tmp_path):
    from typer._click import Context
    from typer._coercion import build_runtime_param

    existing = tmp_path / "f.stl"
    existing.write_text("true\n")
    values = [*SAMPLES, str(existing), str(tmp_path)]
    checked = 0
    for name, command, param in _all_params():
        ctx = Context(command)
        typer_way = build_runtime_param(param.type_descriptor)
        many = param.multiple or param.nargs == -1
        cases = [None, param.default, *([tuple(values[:3]), tuple(values)] if many else values)]
        for value in cases:
            ours = _outcome(PlainCoercion(param), value, param, ctx)
            assert ours == _outcome(typer_way, value, param, ctx), (name, param.name, value)
            checked += 1
    assert checked > 1000
