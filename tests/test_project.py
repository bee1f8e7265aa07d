"""Checks on the project's own files: the README's commands, CI, packaging and layering."""

from __future__ import annotations

import ast
import re
import sys
import tomllib
from pathlib import Path

from tests.import_contract import check as check_imports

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


def test_ci_runs_exactly_the_readme_test_command_then_the_type_check():
    test_command = _readme_commands()[1].split(" && ")[-1]
    ci_lines = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    ci_lines = [line for line in ci_lines if line and not line.startswith("#")]
    assert test_command in ci_lines, f"{test_command!r} is not a line of .ci/run"
    after = ci_lines[ci_lines.index(test_command) + 1 :]
    assert after == ["python -m mypy"], ".ci/run must end with the README's test command, then mypy"


def test_mypy_checks_the_package_and_the_formula_half_strictly():
    mypy = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mypy"]
    assert mypy["files"] == ["stlgan"]
    (formula,) = [o for o in mypy["overrides"] if "stlgan.formula.*" in o["module"]]
    for flag in (
        "disallow_untyped_defs",
        "disallow_any_generics",
        "warn_return_any",
        "disallow_untyped_calls",
    ):
        assert formula[flag] is True, flag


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

    # the formula half, data files, run folders and the scores load without torch (what the lazy
    # torch imports of HEAVY_DEPENDENCIES are for)
    modules = "stlgan, stlgan.formula, stlgan.cli, stlgan.data, stlgan.runs, stlgan.evaluate, stlgan.config"
    code = f"import sys, {modules}; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


#: The layers of stlgan, lowest first (the contract of ``tests/import_contract.py``). A module may
#: import its own layer and the layers below, never one above; nothing loops. Where the units
#: between the README's formula → data → nn → envs → train → cli sit, and why:
LAYERS: tuple[tuple[str, ...], ...] = (
    ("stlgan", "errors"),  # the package's own __init__ (its version) and the exception types
    ("artifacts", "input_guard", "progress"),  # safe writes and bundles; the inputs; progress
    ("formula",),  # syntax and exact semantics: lark and numpy, no torch
    ("config",),  # the typed settings of every command (pydantic models, the YAML loader)
    ("data",),  # the demonstrations file
    ("run_records", "runs"),  # run folders: a policy file is named by its run folder too
    ("nn",),  # torch: TLINet, the formula compiler, decoding, the LSTM policy, learned dynamics
    ("envs",),  # systems, their experts and closed-loop rollouts of a policy through them
    ("evaluate",),  # scores of trajectories and policies (the adversarial loop scores with it)
    ("train",),  # inference, policy training, the adversarial loop, fine-tuning, baselines
    ("plots", "sweep"),  # figures; sweeps of the training commands
    ("pipelines",),  # whole workflows end to end (the demo: data, training, evaluation, figure)
    ("cli", "__main__"),  # the commands
)

#: What a function may import lazily, to keep it off the import path of everything else: torch
#: (so ``import stlgan.formula``, data files and the CLI's start-up stay torch-free), the optional
#: extras, and the generated parser tables (which may be missing while they are rebuilt).
HEAVY_DEPENDENCIES = (
    "torch",
    "matplotlib",
    "gymnasium",
    "mujoco",
    "stable_baselines3",
    "imitation",
    "ray",
    "tslearn",
    "rtamt",
    "stlgan.formula._stl_tables",
)


def test_every_layer_imports_only_downward_and_nothing_loops():
    problems = check_imports(ROOT / "stlgan", LAYERS, heavy=HEAVY_DEPENDENCIES, lazy_units=("cli",))
    assert problems == [], "the import contract is broken:\n" + "\n".join(problems)


def _package(tmp_path: Path, files: dict[str, str]) -> Path:
    """A synthetic package ``pkg`` under ``tmp_path`` made of ``files`` (path → source)."""
    for name, text in {"__init__.py": "", **files}.items():
        path = tmp_path / "pkg" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return tmp_path / "pkg"


#: Layers of the synthetic package: ``low`` and ``side`` at the bottom, ``high`` above them.
_TOY_LAYERS = (("pkg", "low", "side"), ("high",))
_TOY_BASE = {"low/__init__.py": "", "side/__init__.py": "", "high/__init__.py": "", "high/b.py": "X = 1\n"}


def _toy_problems(tmp_path: Path, files: dict[str, str]) -> list[str]:
    root = _package(tmp_path, {**_TOY_BASE, **files})
    return check_imports(root, _TOY_LAYERS, heavy=("heavylib",), lazy_units=())


def test_the_import_checker_passes_a_clean_tree(tmp_path):
    clean = {
        "low/a.py": "import json\n\nfrom pkg.side import c\n\n\ndef f():\n    import heavylib  # optional\n",
        "side/c.py": "",
        "high/d.py": "from pkg.high import b\nfrom pkg.low import a\nfrom . import b as again\n",
    }
    assert _toy_problems(tmp_path, clean) == []


def test_the_import_checker_refuses_an_upward_import_wherever_it_hides(tmp_path):
    for n, source in enumerate(
        [
            "from pkg.high import b\n",  # at module level
            "def f():\n    from pkg.high.b import X  # a function-local import is no hiding place\n",
            "from typing import TYPE_CHECKING\n\nif TYPE_CHECKING:\n    from pkg.high import b\n",
            "from ..high import b\n",  # relative
            "import pkg.high.b\n",
        ]
    ):
        problems = _toy_problems(tmp_path / str(n), {"low/a.py": source})
        assert any("imports pkg.high.b from the higher layer high" in p for p in problems), (source, problems)


def test_the_import_checker_refuses_cycles_between_packages_and_between_modules(tmp_path):
    between_units = _toy_problems(
        tmp_path / "units", {"low/a.py": "from pkg.side import c\n", "side/c.py": "from pkg.low import a\n"}
    )
    assert any(p.startswith("import cycle between packages: ") for p in between_units), between_units
    # a loop inside one package, closed by a function-local import
    inside = _toy_problems(
        tmp_path / "modules",
        {"low/a.py": "from pkg.low import e\n", "low/e.py": "def f():\n    from pkg.low import a  # loops\n"},
    )
    assert "import cycle between modules: pkg.low.a -> pkg.low.e -> pkg.low.a" in inside, inside


def test_the_import_checker_refuses_lazy_imports_that_defer_nothing_heavy(tmp_path):
    problems = _toy_problems(
        tmp_path / "light",
        {"low/a.py": "def f():\n    import json  # cheap\n    from pkg.side import c\n", "side/c.py": ""},
    )
    assert sum("defers no heavy dependency" in p for p in problems) == 2, problems
    # a heavy one is fine with its reason, refused without, and pointless once loaded at the top
    problems = _toy_problems(tmp_path / "bare", {"low/a.py": "def f():\n    import heavylib\n"})
    assert any("needs a short comment" in p for p in problems), problems
    problems = _toy_problems(
        tmp_path / "twice", {"low/a.py": "import heavylib\n\n\ndef f():\n    import heavylib  # why\n"}
    )
    assert any("defers no heavy dependency" in p for p in problems), problems
    # an stlgan-side module that loads a heavy dependency may be deferred like the dependency itself
    problems = _toy_problems(
        tmp_path / "via",
        {"side/c.py": "import heavylib\n", "low/a.py": "def f():\n    from pkg.side import c  # heavy\n"},
    )
    assert problems == [], problems


def test_the_import_checker_wants_every_package_placed_in_a_layer(tmp_path):
    problems = _toy_problems(tmp_path, {"stray/__init__.py": ""})
    assert problems == ["unit 'stray' is in no layer: place it in the layer table"]


def test_no_library_file_is_over_500_lines() -> None:
    """A module past 500 lines holds more than one job (issue 13): split it by responsibility."""
    root = Path(__file__).resolve().parents[1] / "stlgan"
    long = {
        str(path.relative_to(root)): n
        for path in root.rglob("*.py")
        if (n := len(path.read_text().splitlines())) > 500
    }
    assert not long, long
