"""Parsing works from a wheel, an editable install and the source tree alike (the grammar is found).

``grammar/`` lives at the top of the repository and is installed as the data package
``stlgan.grammar``. Run from the repository root, ``python -m stlgan`` imports the *source*
``stlgan/`` folder even when a wheel is installed, and that folder has no ``stlgan/grammar``: the
parser then reads the ``grammar/`` folder beside it. Each case runs in a fresh interpreter on a
copy of the project, built with setuptools as pip would (``.ci/run`` installs the wheel the same way).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
FORMULA = "G[0,57] (v_eg <= 4)\n"
PROBE = "import stlgan, stlgan.formula as f; print(stlgan.__file__); print(f.parse('G[0,5] (x <= 4)'))"


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> Path:
    """A copy of what a checkout holds for a build: pyproject, README, stlgan/ and grammar/."""
    src = tmp_path_factory.mktemp("install") / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    for name in ("stlgan", "grammar"):
        shutil.copytree(ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__"))
    (src / "driving.stl").write_text(FORMULA)
    return src


def _python(args: list[str], cwd: Path, pythonpath: list[Path] = ()) -> subprocess.CompletedProcess:
    """A fresh ``python -S ARGS``: only ``pythonpath`` and the dependencies' folder are importable.

    ``-S`` keeps the test environment's own ``.pth`` hooks (an editable stlgan of this checkout)
    out of the way, so each case sees only the installation it sets up.
    """
    import lark

    dependencies = Path(lark.__file__).resolve().parents[1]
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = os.pathsep.join(str(p) for p in [*pythonpath, dependencies])
    env["STLGAN_DEBUG"] = "0"
    return subprocess.run(
        [sys.executable, "-S", *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=300
    )


def _build(project: Path, hook: str, out: Path) -> Path:
    """Run setuptools' PEP 517 ``hook`` (build_wheel or build_editable) on ``project``; the wheel."""
    out.mkdir()
    code = f"from setuptools import build_meta; print(build_meta.{hook}({str(out)!r}))"
    done = _python(["-c", code], cwd=project)
    assert done.returncode == 0, done.stderr
    return out / done.stdout.strip().splitlines()[-1]


def _install(wheel: Path, target: Path) -> None:
    """``pip install --no-deps --target TARGET WHEEL`` (for a pure wheel: unpack it into TARGET)."""
    with zipfile.ZipFile(wheel) as archive:
        archive.extractall(target)


def test_a_wheel_parses_from_anywhere_and_from_a_source_checkout(project, tmp_path):
    wheel = _build(project, "build_wheel", tmp_path / "dist")
    with zipfile.ZipFile(wheel) as archive:
        assert "stlgan/grammar/stl.lark" in archive.namelist()
    site = tmp_path / "site"
    _install(wheel, site)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    done = _python(["-c", PROBE], cwd=elsewhere, pythonpath=[site])
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(str(site / "stlgan")) and "G[0,5] (x <= 4)" in done.stdout
    # From the checkout's root the source folder shadows the wheel (the failure of issue 16).
    done = _python(["-c", PROBE], cwd=project, pythonpath=[site])
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(str(project / "stlgan")) and "G[0,5] (x <= 4)" in done.stdout
    done = _python(["-m", "stlgan", "fmt", "driving.stl"], cwd=project, pythonpath=[site])
    assert done.returncode == 0, done.stderr
    assert done.stdout == FORMULA


def test_an_editable_install_parses(project, tmp_path):
    wheel = _build(project, "build_editable", tmp_path / "dist")
    site = tmp_path / "site"
    _install(wheel, site)
    # A --target folder is no site folder: process its .pth hook (the editable finder) as
    # site-packages would, with the folder first so its finder module is the one imported.
    hook = f"import site, sys; sys.path.insert(0, {str(site)!r}); site.addsitedir({str(site)!r}); "
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    for cwd in (elsewhere, project):
        done = _python(["-c", hook + PROBE], cwd=cwd)
        assert done.returncode == 0, done.stderr
        assert done.stdout.startswith(str(project / "stlgan")) and "G[0,5] (x <= 4)" in done.stdout


def test_the_source_tree_parses_and_a_missing_grammar_is_one_clear_error(project, tmp_path):
    done = _python(["-m", "stlgan", "fmt", "driving.stl"], cwd=project)
    assert done.returncode == 0, done.stderr
    assert done.stdout == FORMULA
    broken = tmp_path / "broken"
    shutil.copytree(project / "stlgan", broken / "stlgan")
    (broken / "f.stl").write_text(FORMULA)
    done = _python(["-m", "stlgan", "fmt", "f.stl"], cwd=broken)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert done.stderr.startswith("error: cannot find the formula grammar stl.lark")
