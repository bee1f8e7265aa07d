"""The README's code runs as written: its shell blocks top to bottom under ``set -e``, its Python in order.

What runs:
- every ```bash block of README.md after the first (the first is the set-up: a fresh venv and an
  install, which tests/test_project.py and .ci/run cover), in the README's order, as one script
  under ``set -euo pipefail``, in an empty temporary folder where ``examples/`` is the
  repository's and ``stlgan`` is ``python -m stlgan`` of this source tree;
- every ```python block, in order, as one script (they share variables, as in one session), in
  another empty folder.

Sizes: the README shows the real sizes (1000 demonstrations, the example configs). The test cuts
them with the substitutions of ``SHELL_SIZES`` and ``PYTHON_SIZES`` — pairs of (text of the README,
replacement), applied to the extracted code before it runs — and the tiny configs of
``TINY_CONFIGS``, written into ``tiny/``. Every pair must match the README as written, so a README
edit that a pair no longer matches fails here and names the pair, rather than silently running
at full size.

Exit codes: a command listed in ``EXPECTED_EXIT`` must exit with exactly that code (the script
stops otherwise); every other command must exit 0.

Outputs: each file a shell command writes (``-o PATH``, ``> PATH``) must exist afterwards and be
ignored by git (.gitignore), so following the README leaves a clean ``git status``.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")

_TINY_POLICY = "steps: 3\nbatch_size: 8\neval_every: 0\neval_size: 8\nhidden_size: 8\nnum_layers: 1\n"
#: Configs written into ``tiny/`` of the working folder (the same keys as examples/configs/, smaller).
TINY_CONFIGS = {
    "adversarial.yaml": (
        "iterations: 1\n"
        "conjunct_coverage: 0.98\n"
        "inference: {epochs: 3, n_predicates: 4, eval_every: 1}\n"
        "policy: {steps: 3, batch_size: 8, eval_every: 0, eval_size: 8, hidden_size: 8, num_layers: 1}\n"
    ),
    "policy.yaml": _TINY_POLICY,
    "bc.yaml": "epochs: 2\nhidden_size: 8\nnum_layers: 1\n",
    "tlinet.yaml": (
        "n_predicates: 8\nboolean:\n  - {width: 2, type: learned}\n  - {width: 1, type: learned}\n"
        "epochs: 3\neval_every: 1\n"
    ),
}

#: (README text, replacement) for the shell blocks: each must occur in the README.
SHELL_SIZES = [
    ("stlgan generate navigation -o demos.npz", "stlgan generate navigation -n 12 -o demos.npz"),
    (
        "adversarial demos.npz --env navigation -o runs/nav",
        "adversarial demos.npz --env navigation -c tiny/adversarial.yaml --iterations 1 -o runs/nav",
    ),
    ("--env navigation -n 1000 --json", "--env navigation -n 20 --json"),
    ("--env navigation-ood -o runs/ood", "--env navigation-ood -c tiny/policy.yaml -o runs/ood"),
    ("--env navigation -o bc.pt", "--env navigation -c tiny/bc.yaml -o bc.pt"),
    ("stlgan generate driving -o driving.npz", "stlgan generate driving -n 16 -o driving.npz"),
    ("-c examples/configs/tlinet-driving.yaml", "-c tiny/tlinet.yaml"),
    ("--formula slow.stl -o slow.pt", "--formula slow.stl -c tiny/policy.yaml -o slow.pt"),
]

#: (README text, replacement) for the Python blocks: each must occur in the README.
PYTHON_SIZES = [
    ("system.expert(300, ", "system.expert(6, "),
    ('"examples/configs/adversarial_navigation.yaml"', '"tiny/adversarial.yaml"'),
    ("iterations=2", "iterations=1"),
    ("n=500", "n=10"),
    ("PolicyConfig(steps=200)", "PolicyConfig(steps=2, batch_size=8, eval_every=0, eval_size=8)"),
]

#: README commands that exit non-zero by design, with the code they must exit with. None today: the
#: README's `monitor` line tolerates its verdict itself (`|| test $? -eq 1`: a misclassified trace
#: is exit 1, a crash or bad input, exit 2, still stops a `set -e` script).
EXPECTED_EXIT: dict[str, int] = {}


def _blocks(language: str) -> list[str]:
    return [m.group(1) for m in re.finditer(rf"```{language}\n(.*?)```", README, re.S)]


def _substitute(code: str, pairs: list[tuple[str, str]]) -> str:
    for old, new in pairs:
        assert old in code, f"the README no longer contains {old!r}: update this test's size substitutions"
        code = code.replace(old, new)
    return code


def _expect_exit(code: str) -> str:
    """Wrap each EXPECTED_EXIT command so the script goes on only if it exits with its code."""
    for command, expected in EXPECTED_EXIT.items():
        assert command in code, f"the README no longer contains {command!r}: update EXPECTED_EXIT"
        check = (
            f'rc=0; {command} || rc=$?; [ "$rc" -eq {expected} ] || '
            f'{{ echo {shlex.quote(f"README: {command!r}")} "exited $rc, expected {expected}" >&2; exit 1; }}'
        )
        code = code.replace(command, check)
    return code


def _written_files(code: str) -> list[str]:
    """Files the shell commands write: the targets of ``-o``/``--output`` and of ``>`` redirections."""
    paths: list[str] = []
    for line in code.splitlines():
        words = shlex.split(line, comments=True)  # quoted formulas stay whole: "v_eg > -1" is no redirection
        paths += [words[k + 1] for k, word in enumerate(words[:-1]) if word in ("-o", "--output", ">")]
    return list(dict.fromkeys(paths))


def _workdir(tmp_path: Path) -> dict[str, str]:
    """An empty folder with examples/ and tiny/, and the environment in which `stlgan` is this tree."""
    (tmp_path / "examples").symlink_to(ROOT / "examples", target_is_directory=True)
    (tmp_path / "tiny").mkdir()
    for name, text in TINY_CONFIGS.items():
        (tmp_path / "tiny" / name).write_text(text)
    bin_dir = tmp_path / ".bin"
    bin_dir.mkdir()
    wrapper = bin_dir / "stlgan"
    wrapper.write_text(f'#!/bin/sh\nexec {shlex.quote(sys.executable)} -m stlgan "$@"\n')
    wrapper.chmod(0o755)
    return {
        **os.environ,
        "PATH": f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}",
        "PYTHONPATH": str(ROOT),
        "STLGAN_DEBUG": "0",
        "OMP_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
        "MPLBACKEND": "Agg",
    }


def test_readme_shell_blocks_run_top_to_bottom_under_set_e(tmp_path):
    pytest.importorskip("matplotlib")  # the pipeline ends with `stlgan plot`
    shell = _blocks("bash")
    assert len(shell) >= 2, "expected the set-up block and at least one block of commands"
    code = "\n".join(shell[1:])
    outputs = _written_files(code)
    script = "set -euo pipefail\nset -x\n" + _expect_exit(_substitute(code, SHELL_SIZES))
    env = _workdir(tmp_path)
    done = subprocess.run(
        ["bash", "-c", script], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900
    )
    assert done.returncode == 0, f"exit {done.returncode}\n--- stderr (tail) ---\n{done.stderr[-4000:]}"
    assert {"demos.npz", "runs/nav", "learned.stl", "slow.pt", "driving.png", "curves.png"} <= set(outputs)
    missing = [path for path in outputs if not (tmp_path / path).exists()]
    assert not missing, f"the README's commands did not write {missing}"
    assert (tmp_path / "runs" / "nav" / "best" / "policy.pt").is_file()
    assert (tmp_path / "driving.png").read_bytes()[:4] == b"\x89PNG"
    assert "v_eg <= 4" in (tmp_path / "slow.stl").read_text()
    _assert_git_ignores(outputs)


def _assert_git_ignores(paths: list[str]) -> None:
    """Each path, taken at the top of the repository, is ignored by the repository's .gitignore."""
    for path in paths:
        done = subprocess.run(
            ["git", "-c", f"core.excludesFile={os.devnull}", "check-ignore", "-q", "--no-index", path],
            cwd=ROOT,
            capture_output=True,
            text=True,
        )
        assert done.returncode == 0, f"{path} (written by the README's commands) is not in .gitignore"


def test_what_the_setup_block_writes_is_ignored_by_git():
    setup = _blocks("bash")[0]
    outputs = _written_files(setup.replace("&&", "\n"))
    assert "stlgan-demo" in outputs
    _assert_git_ignores([*outputs, ".venv/"])  # a folder: the pattern `.venv/` matches folders only


def test_readme_python_blocks_run_in_order(tmp_path):
    python = _blocks("python")
    assert python, "the README shows the Python API"
    code = _substitute("\n".join(python), PYTHON_SIZES)
    env = _workdir(tmp_path)
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, f"exit {done.returncode}\n--- stderr (tail) ---\n{done.stderr[-4000:]}"
    # the first snippet's printed results, as its comments say
    assert "□[0,10] (v ≤ 4) ∧ ◇[0,10] (v < 0.5)" in done.stdout
    assert "[0.5]" in done.stdout and "[ True]" in done.stdout
    assert (tmp_path / "runs" / "nav-python" / "best" / "policy.pt").is_file()
    assert (tmp_path / "tuned.pt").is_file()
    _assert_git_ignores(["runs/nav-python", "tuned.pt"])
