"""Hostile and broken artifacts, outputs that cannot be written, and interrupts (issue 18).

Every run of a command here must end with exit 0, 1, 2 or 130, print no traceback, leave no
temporary file, and change no file unless it succeeded. Most runs go in-process through the real
entry point (:func:`stlgan.cli.main`, the console script's error boundary) with captured streams;
the few that need a real process (signals, a file-size limit, a Ctrl-C during shutdown) run one.

Families:
- S2, damaged bundles: hypothesis flips bits of a real small model and policy; a flipped file
  either is refused or loads exactly the saved content (the flip hit bytes the loader ignores).
- item 6, hostile bundles that pass ``weights_only`` and the checksum (their author recomputed
  it): one hand-written case per kind of bad content.
- item 2, outputs that cannot be written, for every command that writes.
- S1, targets that must not be replaced (devices, hard links, the input itself).
- items 3 and 13: Ctrl-C at many points of every command, a Ctrl-C during shutdown, a file-size
  limit, and a SIGKILL mid-write.
"""

from __future__ import annotations

import contextlib
import errno
import io
import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stlgan.artifacts import BUNDLE_VERSION, bundle_digest, load_bundle, save_bundle
from stlgan.cli import main
from stlgan.data import save_demonstrations
from stlgan.envs import get_system
from stlgan.envs.generate import generate_demonstrations
from stlgan.envs.rollout import policy_input_size
from stlgan.errors import ArtifactError
from stlgan.nn.inference_model import InferenceModel
from stlgan.nn.policy import LSTMPolicy, load_policy, save_policy
from tests.configs import tiny_inference, tiny_policy, tiny_run

TINY_POLICY = tiny_policy(steps=2, batch_size=4, hidden_size=4, eval_size=4)
TINY_RUN = tiny_run(inference=tiny_inference(epochs=2, batch_size=8), policy=TINY_POLICY, iterations=1)
EXIT_CODES = {0, 1, 2, 130}


def run(*args: str) -> tuple[int, str, str]:
    """``stlgan ARGS`` in-process: (exit code, stdout, stderr). Any escaping exception fails."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            main(list(args))
            code = 0
        except SystemExit as exc:
            code = int(exc.code or 0)
    return code, out.getvalue(), err.getvalue()


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (recursively) and its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def temporaries(folder: Path) -> list[str]:
    return [str(p) for p in folder.rglob("*") if p.name.endswith(".tmp") or ".stlgan-" in p.name]


def check_outcome(code: int, err: str, folder: Path, before: dict[str, bytes]) -> None:
    """The suite's bar: a known exit code, no traceback, no temporary, nothing changed on failure."""
    assert code in EXIT_CODES, (code, err)
    assert "Traceback" not in err, err
    assert temporaries(folder) == []
    if code != 0:
        assert snapshot(folder) == before, "a failed command changed or added files"
    if code == 2:  # one error line, the last (progress lines may come before it)
        lines = err.splitlines()
        assert lines[-1].startswith("error: ") and sum(x.startswith("error") for x in lines) == 1, err


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    """Small real inputs: driving demonstrations, a model trained on them, a policy, configs."""
    root = tmp_path_factory.mktemp("hostile")
    driving = get_system("driving")
    save_demonstrations(root / "drive.npz", generate_demonstrations(driving, 8, seed=0))
    save_demonstrations(root / "nav.npz", get_system("navigation").expert(6, np.random.default_rng(5)))
    code, _, err = run("infer", str(root / "drive.npz"), "--epochs", "3", "-o", str(root / "model.pt"))
    assert code == 0, err
    code, formula, err = run("extract-formula", str(root / "model.pt"), "--style", "ascii")
    assert code == 0, err
    (root / "formula.txt").write_text(formula)
    policy = LSTMPolicy(policy_input_size(driving), driving.control_low, driving.control_high, hidden_size=4)
    save_policy(root / "policy.pt", policy, {"system": "driving"})
    (root / "policy.yaml").write_text(yaml.safe_dump(TINY_POLICY))
    (root / "run.yaml").write_text(yaml.safe_dump(TINY_RUN))
    (root / "bc.yaml").write_text(yaml.safe_dump({"epochs": 1, "hidden_size": 4, "num_layers": 1}))
    (root / "rule.stl").write_text("G[0,57] (v_eg <= 10)\n")
    return root


# ------------------------------------------------------------------------ S2: flipped bits


@pytest.fixture(scope="module")
def flip_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("flips")


def _flipped(source: Path, target: Path, flips: list[tuple[int, int]]) -> None:
    data = bytearray(source.read_bytes())
    for position, bit in flips:
        data[position % len(data)] ^= 1 << bit
    target.write_bytes(bytes(data))


FLIPS = st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 7)), min_size=1, max_size=3)


@settings(max_examples=50, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
@given(flips=FLIPS)
def test_a_bit_flipped_model_is_refused_or_loads_exactly_what_was_saved(work, flip_dir, flips):
    original = work / "model.pt"
    state, meta = load_bundle(original, "stlgan.tlinet")
    expected = work.joinpath("formula.txt").read_text()
    damaged = flip_dir / "model.pt"
    _flipped(original, damaged, flips)
    before = snapshot(flip_dir)
    code, out, err = run("extract-formula", str(damaged), "--style", "ascii")
    check_outcome(code, err, flip_dir, before)
    assert code in (0, 2)
    if code == 0:  # the flips hit bytes the loader never reads (zip headers, pickle memo slots)
        assert out == expected
        again, again_meta = load_bundle(damaged, "stlgan.tlinet")
        assert again_meta == meta and again.keys() == state.keys()
        assert all(torch.equal(again[k], state[k]) for k in state)
    else:
        assert str(damaged) in err


@settings(max_examples=40, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
@given(flips=FLIPS)
def test_a_bit_flipped_policy_is_refused_or_loads_exactly_what_was_saved(work, flip_dir, flips):
    original, _ = load_policy(work / "policy.pt")
    damaged = flip_dir / "policy.pt"
    _flipped(work / "policy.pt", damaged, flips)
    try:
        policy, _ = load_policy(damaged)
    except ArtifactError as exc:
        assert str(damaged) in str(exc)
        return
    expected = original.state_dict()
    assert all(torch.equal(t, expected[k]) for k, t in policy.state_dict().items())


# ------------------------------------------------------- item 6: hostile but well-formed bundles


def write_raw_bundle(path: Path, kind: str, meta_text: str, state: dict[str, torch.Tensor]) -> None:
    """A bundle with a valid checksum around any metadata text: what a hostile author can make."""
    digest = bundle_digest(kind, BUNDLE_VERSION, meta_text, state)
    payload = {"format": kind, "version": BUNDLE_VERSION, "meta": meta_text, "state": state, "sha256": digest}
    torch.save(payload, path)


def _edit_state(key: str, change):
    def edit(state, meta):
        state[key] = change(state[key].clone())

    return edit


def _set(tensor, index, value):
    tensor[index] = value
    return tensor


def _invert(state, meta):
    t1, t2 = state["tlinet.temporal.0.t1"], state["tlinet.temporal.0.t2"]
    t1[0], t2[0] = 9.0, 3.0


def _meta(key, value):
    def edit(state, meta):
        meta[key] = value

    return edit


def _config(key, value):
    def edit(state, meta):
        meta["config"][key] = value

    return edit


HOSTILE_MODELS = {
    "coordinate out of range": (_edit_state("tlinet.predicates.coords", lambda t: _set(t, 0, 99)), "coords"),
    "inverted window": (_invert, "inverted window"),
    "NaN threshold": (_edit_state("tlinet.predicates.b", lambda t: _set(t, 0, float("nan"))), "NaN"),
    "infinite scale": (
        _edit_state("tlinet.predicates.scale", lambda t: _set(t, 0, float("inf"))),
        "NaN or inf",
    ),
    "zero scale": (_edit_state("tlinet.predicates.scale", lambda t: _set(t, 0, 0.0)), "positive"),
    "activation above 1": (_edit_state("tlinet.boolean.0.p", lambda t: _set(t, (0, 0), 7.0)), "[0, 1]"),
    "wrong shape": (_edit_state("tlinet.boolean.0.p", lambda t: t[:, :1].clone()), "tlinet.boolean.0.p"),
    "horizon of 10^12": (_config("horizon", 10**12), "horizon"),
    "infinite beta": (_config("beta", float("inf")), "beta"),
    "a non-string rule": (_meta("rules", [5]), "rules"),
    "a rule past the horizon": (_meta("rules", ["G[0,1000000000000] (v_eg < 4)"]), "past the horizon"),
    "a rule that is not a formula": (_meta("rules", ["G[0,3] ((("]), "not a formula"),
    "feature names not a list": (_meta("feature_names", "v_eg"), "feature_names"),
    "a huge n_features": (_config("n_features", 10**40), "predicates over"),
}


@pytest.mark.parametrize("case", sorted(HOSTILE_MODELS))
def test_a_hostile_model_is_refused_before_anything_is_built(work, tmp_path, case):
    edit, message = HOSTILE_MODELS[case]
    state, meta = load_bundle(work / "model.pt", "stlgan.tlinet")
    edit(state, meta)
    path = tmp_path / "hostile.pt"
    write_raw_bundle(path, "stlgan.tlinet", json.dumps(meta), state)
    before = snapshot(tmp_path)
    for command in (["extract-formula", str(path)], ["train-policy", "--env", "driving", "--model", str(path),
                                                    "-o", str(tmp_path / "p.pt")]):  # fmt: skip
        code, _, err = run(*command)
        check_outcome(code, err, tmp_path, before)
        assert code == 2 and "hostile.pt" in err and message in err, err


@pytest.mark.parametrize(
    ("meta_text", "message"),
    [
        ('{"config": ' + "[" * 20000 + "]" * 20000 + "}", "nested deeper"),
        ('{"seed": ' + "7" * 5000 + "}", "not valid JSON"),
        ('{"config": {"horizon": ' + "1" * 4000 + "}}", "horizon"),
    ],
)
def test_hostile_model_metadata_is_refused(work, tmp_path, meta_text, message):
    state, _ = load_bundle(work / "model.pt", "stlgan.tlinet")
    if "horizon" in meta_text:  # a valid config otherwise, with a 4000-digit horizon
        meta = load_bundle(work / "model.pt", "stlgan.tlinet")[1]
        meta_text = json.dumps(meta).replace(
            f'"horizon": {meta["config"]["horizon"]}', '"horizon": ' + "1" * 4000
        )
    path = tmp_path / "hostile.pt"
    write_raw_bundle(path, "stlgan.tlinet", meta_text, state)
    code, _, err = run("extract-formula", str(path))
    check_outcome(code, err, tmp_path, snapshot(tmp_path))
    assert code == 2 and message in err and len(err) < 1000, err


def _policy_case(change):
    def build(state, meta):
        change(state, meta["policy"])

    return build


HOSTILE_POLICIES = {
    "a hidden size of 10^9": (_policy_case(lambda s, c: c.update(hidden_size=10**9)), "hidden_size"),
    "a string layer count": (_policy_case(lambda s, c: c.update(num_layers="3")), "num_layers"),
    "an inverted box": (_policy_case(lambda s, c: c.update(low=c["high"], high=c["low"])), "high > low"),
    "a NaN bound": (_policy_case(lambda s, c: c.update(low=[float("nan")] * len(c["low"]))), "finite"),
    "a NaN weight": (_policy_case(lambda s, c: s["head.weight"].fill_(float("nan"))), "NaN"),
    "a zero input scale": (_policy_case(lambda s, c: s["input_std"].zero_()), "input_std"),
    "a missing tensor": (_policy_case(lambda s, c: s.pop("head.bias")), "damaged policy"),
    "a box unlike its config": (_policy_case(lambda s, c: s["high"].add_(1.0)), "control box"),
}


@pytest.mark.parametrize("case", sorted(HOSTILE_POLICIES))
def test_a_hostile_policy_is_refused_before_anything_is_built(work, tmp_path, case):
    change, message = HOSTILE_POLICIES[case]
    state, meta = load_bundle(work / "policy.pt", "stlgan.policy")
    state = {k: v.clone() for k, v in state.items()}
    change(state, meta)
    path = tmp_path / "hostile.pt"
    write_raw_bundle(path, "stlgan.policy", json.dumps(meta), state)
    code, _, err = run("evaluate", str(path), "--env", "driving", "-n", "2")
    check_outcome(code, err, tmp_path, snapshot(tmp_path))
    assert code == 2 and "hostile.pt" in err and message in err, err


# ---------------------------------------------------------- item 2: outputs that cannot be written


def _commands(work: Path, out: str) -> dict[str, list[str]]:
    """Every command that writes, with ``out`` as its output."""
    return {
        "generate": ["generate", "driving", "-n", "8", "-o", out],
        "edit": ["edit", str(work / "rule.stl"), "--add", "G[0,5] (v_eg <= 4)", "-o", out],
        "infer": ["infer", str(work / "drive.npz"), "--epochs", "1", "-o", out],
        "extract-formula": ["extract-formula", str(work / "model.pt"), "-o", out],
        "plot": ["plot", str(work / "drive.npz"), "-n", "1", "-o", out],
        "train-policy": [
            "train-policy",
            "--env",
            "driving",
            "--formula",
            str(work / "rule.stl"),
            "-c",
            str(work / "policy.yaml"),
            "-o",
            out,
        ],  # fmt: skip
        "train-bc": [
            "train-bc",
            str(work / "nav.npz"),
            "--env",
            "navigation",
            "-c",
            str(work / "bc.yaml"),
            "-o",
            out,
        ],  # fmt: skip
        "finetune": [
            "finetune",
            str(work / "policy.pt"),
            "--env",
            "driving",
            "--formula",
            str(work / "rule.stl"),
            "-c",
            str(work / "policy.yaml"),
            "-o",
            out,
        ],  # fmt: skip
    }


CHEAP = ["generate", "edit", "infer", "extract-formula", "plot", "train-bc"]
ALL_WRITERS = [*CHEAP, "train-policy", "finetune"]


def _with_suffix(command: str, name: str) -> str:
    suffix = {"plot": ".png", "edit": ".stl", "extract-formula": ".stl", "generate": ".npz"}.get(
        command, ".pt"
    )
    return name + suffix


@pytest.mark.parametrize("command", CHEAP)
@pytest.mark.parametrize("target", ["a directory", "dot", "a name too long", "under a file", "in /proc"])
def test_an_output_the_os_refuses_is_one_error_line(work, tmp_path, command, target):
    folder = tmp_path / "out"
    folder.mkdir()
    (folder / "file").write_text("x")
    out = {
        "a directory": str(folder),
        "dot": ".",
        "a name too long": str(folder / _with_suffix(command, "n" * 300)),
        "under a file": str(folder / "file" / _with_suffix(command, "x")),
        "in /proc": "/proc/" + _with_suffix(command, "stlgan-x"),
    }[target]
    before = snapshot(folder)
    cwd = os.getcwd()
    os.chdir(folder)
    try:
        code, _, err = run(*_commands(work, out)[command])
    finally:
        os.chdir(cwd)
    check_outcome(code, err, folder, before)
    assert code == 2, err


@pytest.mark.parametrize("command", ALL_WRITERS)
@pytest.mark.parametrize(
    "failure",
    [OSError(errno.ENOSPC, "No space left on device"), PermissionError(errno.EACCES, "Permission denied")],
    ids=["full disk", "read-only folder"],
)
def test_a_write_that_fails_is_one_error_line_and_keeps_the_old_file(
    work, tmp_path, monkeypatch, command, failure
):
    import stlgan.artifacts as artifacts

    out = tmp_path / _with_suffix(command, "result")
    out.write_bytes(b"the previous result")

    def refuse(*args, **kwargs):
        raise failure

    # ENOSPC strikes when the data reaches the disk; EACCES when the file is created (tests run
    # as root, where a read-only folder would not stop the writer).
    monkeypatch.setattr(artifacts.os, "fsync" if failure.errno == errno.ENOSPC else "open", refuse)
    before = snapshot(tmp_path)
    code, _, err = run(*_commands(work, str(out))[command])
    monkeypatch.undo()
    check_outcome(code, err, tmp_path, before)
    assert code == 2 and str(out) in err and os.strerror(failure.errno) in err, err


def test_run_folder_commands_refuse_an_impossible_output_folder(work, tmp_path, monkeypatch):
    from stlgan.pipelines import demo as demo_pipeline

    (tmp_path / "file").write_text("x")
    before = snapshot(tmp_path)
    code, _, err = run("adversarial", str(work / "nav.npz"), "--env", "navigation",
                       "-c", str(work / "run.yaml"), "-o", str(tmp_path / "file" / "run"))  # fmt: skip
    check_outcome(code, err, tmp_path, before)
    assert code == 2
    monkeypatch.setattr(demo_pipeline, "DEMO_QUICK", {"demos": 6, "config": TINY_RUN})
    code, _, err = run("demo", "-o", "/proc/stlgan-demo")
    check_outcome(code, err, tmp_path, before)
    assert code == 2 and "/proc/stlgan-demo" in err


# ------------------------------------------------------------------ S1: targets never replaced


@pytest.mark.parametrize("command", ["generate", "extract-formula", "infer"])
def test_a_device_or_a_hard_link_is_never_replaced(work, tmp_path, command):
    device = tmp_path / "null"
    device.symlink_to("/dev/null")
    linked = tmp_path / _with_suffix(command, "linked")
    linked.write_bytes(b"keep me")
    os.link(linked, tmp_path / "other-name")
    for target in (str(device), "/dev/null", str(linked)):
        before = snapshot(tmp_path)
        code, _, err = run(*_commands(work, target)[command])
        check_outcome(code, err, tmp_path, before)
        assert code == 2 and ("regular file" in err or "hard links" in err), err
    assert os.path.samefile(linked, tmp_path / "other-name")
    assert os.stat("/dev/null").st_rdev == os.makedev(1, 3)


@pytest.mark.parametrize(
    "argv",
    [
        ["infer", "{drive}", "--epochs", "1", "-o", "{drive}"],
        ["extract-formula", "{model}", "-o", "{model}"],
        ["train-bc", "{nav}", "--env", "navigation", "-c", "{bc}", "-o", "{nav}"],
        ["finetune", "{policy}", "--env", "driving", "--formula", "{rule}", "-c", "{cfg}", "-o", "{policy}"],
        ["train-policy", "--env", "driving", "--formula", "{rule}", "-c", "{cfg}", "-o", "{rule}"],
    ],
    ids=["infer", "extract-formula", "train-bc", "finetune", "train-policy"],
)
def test_the_command_never_writes_over_its_own_input(work, tmp_path, argv):
    names = {
        "drive": "drive.npz",
        "model": "model.pt",
        "nav": "nav.npz",
        "policy": "policy.pt",
        "rule": "rule.stl",
    }
    for name in names.values():
        (tmp_path / name).write_bytes((work / name).read_bytes())
    paths = {key: str(tmp_path / name) for key, name in names.items()}
    paths.update(bc=str(work / "bc.yaml"), cfg=str(work / "policy.yaml"))
    before = snapshot(tmp_path)
    code, _, err = run(*[arg.format(**paths) for arg in argv])
    check_outcome(code, err, tmp_path, before)
    # finetune's own check (RunFolder) speaks of "the policy being fine-tuned"; the rest is the writer's
    assert code == 2 and ("this command's input" in err or "being fine-tuned" in err), err


# ------------------------------------------------------------------------ item 3: Ctrl-C anywhere


@contextlib.contextmanager
def ctrl_c_after(calls: int):
    """Raise KeyboardInterrupt (as a Ctrl-C would) at the ``calls``-th Python function call."""
    count = 0

    def tracer(frame, event, arg):
        nonlocal count
        count += 1
        if count == calls:
            raise KeyboardInterrupt
        return None

    sys.settrace(tracer)
    try:
        yield
    finally:
        sys.settrace(None)


INTERRUPTED = {
    **{name: name for name in ALL_WRITERS},
    "fmt": ["fmt", "{rule}"],
    "monitor": ["monitor", "{rule}", "{drive}", "--json", "--expect", "satisfied"],  # every trace passes
    "evaluate": ["evaluate", "{policy}", "--env", "driving", "-n", "4"],
    "adversarial": ["adversarial", "{nav}", "--env", "navigation", "-c", "{run}", "-o", "{out}"],
}


def _count_calls(argv: list[str]) -> int:
    """How many Python function calls an uninterrupted run of ``stlgan ARGV`` makes."""
    count = 0

    def tracer(frame, event, arg):
        nonlocal count
        count += 1

    sys.settrace(tracer)
    try:
        code, _, err = run(*argv)
    finally:
        sys.settrace(None)
    assert code == 0, err
    return count


@pytest.mark.parametrize("command", sorted(INTERRUPTED))
def test_ctrl_c_at_any_point_exits_130_and_leaves_nothing_behind(work, tmp_path, command):
    """Ctrl-C at 5 %, 30 %, 60 % and 90 % of a command's run: start-up, work, and writing."""

    def argv_for(folder: Path) -> list[str]:
        out = folder / ("run" if command == "adversarial" else _with_suffix(command, "result"))
        spec = INTERRUPTED[command]
        if isinstance(spec, str):
            return _commands(work, str(out))[spec]
        paths = {"rule": work / "rule.stl", "drive": work / "drive.npz", "policy": work / "policy.pt",
                 "nav": work / "nav.npz", "run": work / "run.yaml", "out": out}  # fmt: skip
        return [arg.format(**{k: str(v) for k, v in paths.items()}) for arg in spec]

    for warm in ("first", "second"):  # the first run also imports modules and fills caches
        (tmp_path / warm).mkdir()
        total = _count_calls(argv_for(tmp_path / warm))
    codes = []
    for fraction in (0.05, 0.3, 0.6, 0.9):
        folder = tmp_path / f"at{fraction}"
        folder.mkdir()
        before = snapshot(folder)
        with ctrl_c_after(max(1, int(fraction * total))):
            code, _, err = run(*argv_for(folder))
        codes.append(code)
        assert code in (0, 130) and "Traceback" not in err, err
        assert temporaries(folder) == []
        if code == 130:
            assert err.rstrip().endswith("interrupted"), err
            if command != "adversarial":  # a run folder keeps its complete iterations (resumable)
                assert snapshot(folder) == before
    assert 130 in codes


def _cpu_seconds(pid: int) -> float:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_a_real_sigint_during_training_exits_130(work, tmp_path):
    out = tmp_path / "model.pt"
    process = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "stlgan",
            "infer",
            str(work / "drive.npz"),
            "--epochs",
            "100000",
            "--patience",  # train every epoch: no early stop before the Ctrl-C
            "0",
            "-o",
            str(out),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env={**os.environ, "STLGAN_DEBUG": "0"},
        preexec_fn=_default_sigint,
    )
    deadline = time.monotonic() + 120
    while _cpu_seconds(process.pid) < 5.0 and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.1)
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 130, stderr.decode()
    assert "Traceback" not in stderr.decode() and list(tmp_path.iterdir()) == []


def test_a_ctrl_c_during_shutdown_exits_130_without_a_traceback(tmp_path):
    # The command has finished; the Ctrl-C lands while the interpreter runs its exit handlers
    # (where torch's clean-up once printed a KeyboardInterrupt traceback and the exit stayed 0).
    code = (
        "import atexit, os, signal, sys, time\n"
        "def late_ctrl_c():\n"
        "    os.kill(os.getpid(), signal.SIGINT)\n"
        "    time.sleep(5)\n"
        "atexit.register(late_ctrl_c)\n"
        "import torch\n"
        "from stlgan.cli import main\n"
        "sys.argv = ['stlgan', 'envs', '--json']\n"
        "main()\n"
    )
    completed = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, preexec_fn=_default_sigint
    )
    assert completed.returncode == 130, completed.stderr
    assert "Traceback" not in completed.stderr and "KeyboardInterrupt" not in completed.stderr
    assert json.loads(completed.stdout)["systems"]  # the finished command's output is all there


def test_a_file_size_limit_is_one_error_line_not_a_kill(tmp_path):
    def limit_file_size() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))  # SIGXFSZ keeps its default action

    out = tmp_path / "demos.npz"
    completed = subprocess.run(
        [sys.executable, "-m", "stlgan", "generate", "driving", "-n", "8", "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "STLGAN_DEBUG": "0"},
        preexec_fn=limit_file_size,
    )
    assert completed.returncode == 2, completed.stderr
    # progress lines may come first; the failure is one error line at the end, and no traceback
    assert completed.stderr.splitlines()[-1] == f"error: {out}: cannot write (File too large)"
    assert "Traceback" not in completed.stderr
    assert list(tmp_path.iterdir()) == []


def test_a_killed_writer_leaves_a_temporary_that_the_next_command_removes(work, tmp_path):
    target = tmp_path / "formula.stl"
    code = (
        "import os, signal, sys\n"
        "from stlgan.artifacts import atomic_open\n"
        "with atomic_open(sys.argv[1]) as handle:\n"
        "    handle.write('F[0,')\n"
        "    handle.flush()\n"
        "    os.kill(os.getpid(), signal.SIGKILL)\n"
    )
    subprocess.run([sys.executable, "-c", code, str(target)], timeout=60)
    assert len(temporaries(tmp_path)) == 1
    code, _, err = run("extract-formula", str(work / "model.pt"), "-o", str(target))
    assert code == 0, err
    assert temporaries(tmp_path) == [] and target.read_text().strip()


def test_save_then_load_round_trips_a_trained_model_with_its_checksum(work, tmp_path):
    model = InferenceModel.load(work / "model.pt")
    model.save(tmp_path / "again.pt", {"note": "round trip"})
    again = InferenceModel.load(tmp_path / "again.pt")
    assert again.decode() == model.decode() and again.meta["note"] == "round trip"
    state, meta = load_bundle(tmp_path / "again.pt", "stlgan.tlinet")
    save_bundle(tmp_path / "copy.pt", "stlgan.tlinet", state, meta)
    assert InferenceModel.load(tmp_path / "copy.pt").decode() == model.decode()
