"""`stlgan generate`, `stlgan envs` and `stlgan plot` through the real entry point."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from stlgan.data import load_demonstrations


def test_generate_is_reproducible_byte_for_byte(cli, tmp_path):
    first, second = tmp_path / "a.npz", tmp_path / "b.npz"
    for path in (first, second):
        result = cli("generate", "driving", "-n", "8", "--seed", "4", "-o", str(path))
        assert result.exit_code == 0, result.stderr
    assert first.read_bytes() == second.read_bytes()
    demos = load_demonstrations(first)
    assert int((demos.labels == 1).sum()) == 4 and sum(demos.meta["pedestrian"]) == 4


def test_generate_navigation_experts_and_negatives(cli, tmp_path):
    out = tmp_path / "nav.npz"
    result = cli("generate", "navigation", "-n", "3", "--negatives", "2", "--seed", "4", "-o", str(out))
    assert result.exit_code == 0, result.stderr
    demos = load_demonstrations(out)
    assert demos.env == "navigation" and list(demos.labels) == [1, 1, 1, -1, -1]
    assert demos.actions.shape == (5, 24, 2) and demos.states.shape == (5, 25, 9)
    assert demos.meta["seed"] == 4
    # the same bytes when generated in this process (other thread settings, other start-up)
    from stlgan.data import save_demonstrations
    from stlgan.envs import get_system
    from stlgan.envs.generate import generate_demonstrations

    again = tmp_path / "again.npz"
    save_demonstrations(again, generate_demonstrations(get_system("navigation"), 3, negatives=2, seed=4))
    assert again.read_bytes() == out.read_bytes()


def test_unknown_env_lists_the_known_ones(cli, tmp_path):
    result = cli("generate", "mars-rover", "-o", str(tmp_path / "x.npz"))
    assert result.exit_code == 2
    assert "mars-rover" in result.stderr and "navigation" in result.stderr and "driving" in result.stderr
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "x.npz").exists()


@pytest.mark.parametrize("args", [["-n", "0"], ["-n", "-5"], ["--negatives", "-1"], ["-n", "6"]])
def test_impossible_sizes_exit_2(cli, tmp_path, args):
    env = "driving" if args == ["-n", "6"] else "navigation"
    result = cli("generate", env, *args, "-o", str(tmp_path / "x.npz"))
    assert result.exit_code == 2
    assert result.stderr.startswith("error: ") and "Traceback" not in result.stderr
    assert not (tmp_path / "x.npz").exists()


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process (Linux /proc; 0 where unavailable)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _default_sigint() -> None:
    """In the child, before exec: SIGINT's default action, whatever the test runner's is."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_interrupted_generation_leaves_nothing(tmp_path):
    out = tmp_path / "big.npz"
    env = {**os.environ, "STLGAN_DEBUG": "0"}
    process = subprocess.Popen(
        [sys.executable, "-m", "stlgan", "generate", "navigation", "-n", "4000", "-o", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
        # A runner that ignores SIGINT (a background job, some CI) passes that on to its children,
        # and Python then keeps ignoring it: give the child the default disposition back.
        preexec_fn=_default_sigint,
    )
    # interrupt once the imports are surely done and the expert is optimising (CPU time, not wall
    # time: the machine may be loaded)
    deadline = time.monotonic() + 120
    while _cpu_seconds(process.pid) < 6.0 and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.2)
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 130, stderr.decode()
    assert "Traceback" not in stderr.decode()
    assert list(tmp_path.iterdir()) == []


def test_envs_json_lists_the_case_studies(cli):
    result = cli("envs", "--json")
    assert result.exit_code == 0, result.stderr
    rows = {row["name"]: row for row in json.loads(result.stdout)["systems"]}
    assert rows["navigation"]["features"] == ["p_x", "p_y", "d_g1", "d_g2", "d_o"]
    assert rows["driving"]["horizon"] == 57 and rows["navigation-ood"]["horizon"] == 24


def test_envs_table(cli):
    result = cli("envs")
    assert result.exit_code == 0, result.stderr
    for name in ("navigation", "navigation-ood", "driving", "p_eg"):
        assert name in result.stdout


@pytest.fixture(scope="module")
def small_sets(tmp_path_factory):
    from stlgan.data import save_demonstrations
    from stlgan.envs import get_system
    from stlgan.envs.generate import generate_demonstrations

    folder = tmp_path_factory.mktemp("sets")
    paths = {}
    for name, n in (("navigation", 2), ("driving", 8)):
        paths[name] = folder / f"{name}.npz"
        save_demonstrations(paths[name], generate_demonstrations(get_system(name), n, seed=0))
    return paths


@pytest.mark.parametrize("name", ["navigation", "driving"])
def test_plot_writes_a_figure(cli, tmp_path, small_sets, name):
    out = tmp_path / "fig.png"
    result = cli("plot", str(small_sets[name]), "-n", "2", "-o", str(out))
    assert result.exit_code == 0, result.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_negatives(cli, tmp_path, small_sets):
    out = tmp_path / "neg.svg"
    result = cli("plot", str(small_sets["driving"]), "--episodes", "negative", "-o", str(out))
    assert result.exit_code == 0, result.stderr
    assert b"<svg" in out.read_bytes()[:500]
    result = cli(
        "plot", str(small_sets["navigation"]), "--episodes", "negative", "-o", str(tmp_path / "x.png")
    )
    assert result.exit_code == 2 and "no negative" in result.stderr
    assert not (tmp_path / "x.png").exists()


def test_plot_with_a_policy(cli, tmp_path, small_sets):
    from stlgan.envs import get_system
    from stlgan.envs.rollout import policy_input_size
    from stlgan.nn.policy import LSTMPolicy, save_policy

    system = get_system("navigation")
    policy = LSTMPolicy(policy_input_size(system), system.control_low, system.control_high)
    save_policy(tmp_path / "policy.pt", policy, {"system": "navigation"})
    out = tmp_path / "fig.pdf"
    result = cli(
        "plot", str(small_sets["navigation"]), "--policy", str(tmp_path / "policy.pt"), "-o", str(out)
    )
    assert result.exit_code == 0, result.stderr
    assert out.read_bytes()[:4] == b"%PDF"


def test_plot_bad_format_and_missing_matplotlib(cli, tmp_path, small_sets):
    result = cli("plot", str(small_sets["driving"]), "-o", str(tmp_path / "fig.bmp"))
    assert result.exit_code == 2 and ".png" in result.stderr
    argv = ["stlgan", "plot", str(small_sets["driving"]), "-o", str(tmp_path / "f.png")]
    code = (
        "import sys; sys.modules['matplotlib'] = None; from stlgan.cli import main; "
        f"sys.argv = {argv!r}; main()"
    )
    completed = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert completed.returncode == 2
    assert "pip install stlgan[plot]" in completed.stderr
    assert not (tmp_path / "f.png").exists()
