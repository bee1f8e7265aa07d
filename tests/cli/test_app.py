"""The root command: --version, -h, shell completion, and --debug before or after the command."""

from __future__ import annotations

import os
import subprocess
import sys

import stlgan
from tests.cli.support import run_main


def test_version_and_short_help(capsys):
    code, out, _ = run_main(capsys, "--version")
    assert code == 0 and out == f"stlgan {stlgan.__version__}\n"
    code, short, _ = run_main(capsys, "-h")
    assert code == 0 and short == run_main(capsys, "--help")[1]
    for needle in ("--version", "--debug", "--install-completion", "--show-completion", "-h, --help"):
        assert needle in short, needle
    # the environment variables are documented on the root page
    assert "STLGAN_DEBUG=1" in short and "STLGAN_TORCH_THREADS" in short


def test_show_completion_prints_a_script_for_the_shell():
    env = {**os.environ, "SHELL": "/bin/bash", "STLGAN_DEBUG": "0"}
    done = subprocess.run(
        [sys.executable, "-m", "stlgan", "--show-completion"],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    assert "_stlgan_completion" in done.stdout and "_STLGAN_COMPLETE" in done.stdout
    # the script's callback: completing `stlgan mon` offers `monitor`
    env.update(_STLGAN_COMPLETE="complete_bash", COMP_WORDS="stlgan mon", COMP_CWORD="1")
    done = subprocess.run(
        [sys.executable, "-m", "stlgan"], capture_output=True, text=True, env=env, timeout=60
    )
    assert done.stdout.split() == ["monitor"]


def test_debug_works_before_and_after_the_command(cli, tmp_path):
    missing = str(tmp_path / "missing.stl")
    quiet = cli("fmt", missing)
    assert quiet.exit_code == 2 and quiet.stderr.startswith("error: formula file not found")
    assert "Traceback" not in quiet.stderr
    for args in (("--debug", "fmt", missing), ("fmt", missing, "--debug"), ("fmt", "--debug", missing)):
        loud = cli(*args)
        assert (
            loud.exit_code != 0 and "Traceback" in loud.stderr and "formula file not found" in loud.stderr
        ), args
    # after `--`, --debug is an argument of the command, not the option
    literal = cli("fmt", "--", "--debug")
    assert literal.exit_code == 2 and "Traceback" not in literal.stderr and "--debug" in literal.stderr
    # STLGAN_DEBUG=1 does the same as --debug
    env = {**os.environ, "STLGAN_DEBUG": "1"}
    done = subprocess.run(
        [sys.executable, "-m", "stlgan", "fmt", missing], capture_output=True, text=True, env=env, timeout=60
    )
    assert "Traceback" in done.stderr


def test_debug_does_not_leak_into_the_next_call(capsys, tmp_path):
    from stlgan.cli.app import debug_enabled

    (tmp_path / "f.stl").write_text("G[0,5] (x <= 4)\n")
    assert run_main(capsys, "fmt", str(tmp_path / "f.stl"), "--debug")[0] == 0
    assert run_main(capsys, "fmt", str(tmp_path / "f.stl"))[0] == 0
    assert debug_enabled() is (os.environ.get("STLGAN_DEBUG", "") not in ("", "0"))
