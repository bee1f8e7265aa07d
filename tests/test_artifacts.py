"""Atomic writes and safe bundles (stlgan.artifacts)."""

from __future__ import annotations

import errno
import os
import pickle
import signal
import stat
import struct
import subprocess
import sys
import time
import zipfile

import pytest
import torch

from stlgan.artifacts import (
    atomic_open,
    atomic_write_bytes,
    atomic_write_text,
    check_output_target,
    load_bundle,
    save_bundle,
)
from stlgan.errors import ArtifactError, OutputError
from stlgan.input_guard import guard_inputs, note_input


def test_atomic_write_replaces_whole_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "out.txt"
    atomic_write_text(target, "old\n")
    atomic_write_text(target, "new\n")
    assert target.read_text() == "new\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]


def test_failed_write_keeps_the_old_content(tmp_path):
    target = tmp_path / "out.txt"
    atomic_write_text(target, "old\n")
    with pytest.raises(RuntimeError), atomic_open(target) as handle:
        handle.write("half")
        raise RuntimeError("crash mid-write")
    assert target.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]


def test_written_files_get_umask_permissions_not_owner_only(tmp_path):
    old = os.umask(0o022)
    try:
        atomic_write_text(tmp_path / "f.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "f.txt").stat().st_mode) == 0o644


def test_bundle_round_trip(tmp_path):
    path = tmp_path / "m.pt"
    save_bundle(path, "stlgan.test", {"w": torch.arange(3.0)}, {"names": ["a"]})
    state, meta = load_bundle(path, "stlgan.test")
    assert torch.equal(state["w"], torch.arange(3.0))
    assert meta == {"names": ["a"]}


def test_bundle_of_another_kind_is_refused(tmp_path):
    path = tmp_path / "m.pt"
    save_bundle(path, "stlgan.policy", {}, {})
    with pytest.raises(ArtifactError, match="stlgan.policy file, expected a stlgan.tlinet"):
        load_bundle(path, "stlgan.tlinet")


class _Hostile:
    def __reduce__(self):
        return (os.system, ("touch pwned",))


def test_hostile_pickle_is_refused_without_running_code(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "evil.pt"
    path.write_bytes(pickle.dumps({"format": "stlgan.tlinet", "x": _Hostile()}))
    with pytest.raises(ArtifactError, match="not a loadable"):
        load_bundle(path, "stlgan.tlinet")
    assert not (tmp_path / "pwned").exists()


@pytest.mark.parametrize("content", [b"", b"garbage bytes", b'{"format": "stlgan.tlinet"}'])
def test_corrupt_files_are_refused(tmp_path, content):
    path = tmp_path / "bad.pt"
    path.write_bytes(content)
    with pytest.raises(ArtifactError):
        load_bundle(path, "stlgan.tlinet")


# ----------------------------------------------------------------------------- what -o may name


def test_overwriting_keeps_the_targets_permissions(tmp_path):
    target = tmp_path / "secret.txt"
    target.write_text("old")
    os.chmod(target, 0o600)
    atomic_write_text(target, "new")
    assert target.read_text() == "new"
    assert stat.S_IMODE(target.stat().st_mode) == 0o600


def test_a_symlink_is_written_through_and_stays_a_link(tmp_path):
    real = tmp_path / "real.stl"
    real.write_text("old")
    os.chmod(real, 0o640)
    link = tmp_path / "link.stl"
    link.symlink_to("real.stl")
    atomic_write_text(link, "new")
    assert link.is_symlink() and os.readlink(link) == "real.stl"
    assert real.read_text() == "new" and stat.S_IMODE(real.stat().st_mode) == 0o640
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.stl", "real.stl"]


def test_a_dangling_symlink_creates_the_file_it_names(tmp_path):
    link = tmp_path / "link.stl"
    link.symlink_to("made.stl")
    atomic_write_text(link, "new")
    assert link.is_symlink() and (tmp_path / "made.stl").read_text() == "new"


def test_a_symlink_loop_is_refused(tmp_path):
    (tmp_path / "a").symlink_to("b")
    (tmp_path / "b").symlink_to("a")
    with pytest.raises(ArtifactError, match="symbolic link"):
        atomic_write_text(tmp_path / "a", "x")


@pytest.mark.skipif(os.geteuid() != 0, reason="making a link owned by another user needs root")
def test_another_users_symlink_in_a_sticky_shared_folder_is_not_followed(tmp_path):
    shared = tmp_path / "shared"
    shared.mkdir()
    os.chmod(shared, 0o1777)
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    planted = shared / "out.stl"
    planted.symlink_to(victim)
    os.lchown(planted, 4242, 4242)
    with pytest.raises(ArtifactError, match="another user"):
        atomic_write_text(planted, "overwritten")
    assert victim.read_text() == "precious" and planted.is_symlink()


def test_a_hard_link_is_refused_and_both_names_keep_the_content(tmp_path):
    first = tmp_path / "a.pt"
    first.write_text("old")
    os.link(first, tmp_path / "b.pt")
    with pytest.raises(ArtifactError, match="2 hard links"):
        atomic_write_text(first, "new")
    assert first.read_text() == (tmp_path / "b.pt").read_text() == "old"
    assert os.stat(first).st_ino == os.stat(tmp_path / "b.pt").st_ino


@pytest.mark.parametrize("kind", ["directory", "fifo", "device", "dot"])
def test_non_regular_targets_are_refused(tmp_path, kind):
    if kind == "directory":
        target = tmp_path / "folder"
        target.mkdir()
    elif kind == "fifo":
        target = tmp_path / "pipe"
        os.mkfifo(target)
    elif kind == "device":
        target = tmp_path / "null"
        target.symlink_to("/dev/null")  # a link, followed, to a real device
    else:
        target = tmp_path / "."
    before = os.lstat(target)
    with pytest.raises(ArtifactError):
        atomic_write_text(target, "x")
    after = os.lstat(target)
    assert (after.st_mode, after.st_ino) == (before.st_mode, before.st_ino)
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_the_commands_own_input_is_refused_only_inside_guard_inputs(tmp_path):
    source = tmp_path / "m.pt"
    save_bundle(source, "stlgan.test", {"w": torch.zeros(1)}, {})
    original = source.read_bytes()
    with guard_inputs():
        note_input(source)
        with pytest.raises(ArtifactError, match="this command's input"):
            check_output_target(source)
        with pytest.raises(ArtifactError, match="this command's input"):
            save_bundle(source, "stlgan.test", {"w": torch.ones(1)}, {})
        atomic_write_text(tmp_path / "other.txt", "fine")
    assert source.read_bytes() == original
    note_input(source)  # outside the block: nothing recorded (library use may save in place)
    save_bundle(source, "stlgan.test", {"w": torch.ones(1)}, {})
    assert torch.equal(load_bundle(source, "stlgan.test")[0]["w"], torch.ones(1))


def test_a_long_name_fits_and_a_too_long_one_is_one_error(tmp_path):
    fits = tmp_path / ("n" * 250)
    atomic_write_text(fits, "x")  # the temporary's name is shortened, not the target's
    assert fits.read_text() == "x"
    with pytest.raises(OutputError, match="File name too long"):
        atomic_write_text(tmp_path / ("n" * 300), "x")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["n" * 250]


@pytest.mark.parametrize(
    ("where", "error"),
    [
        ("fsync", OSError(errno.ENOSPC, "No space left on device")),
        ("fsync", OSError(errno.EFBIG, "File too large")),
        ("replace", OSError(errno.EBUSY, "Device or resource busy")),
        ("open", PermissionError(errno.EACCES, "Permission denied")),
    ],
)
def test_os_failures_become_one_artifact_error_and_leave_nothing(tmp_path, monkeypatch, where, error):
    import stlgan.artifacts as artifacts

    target = tmp_path / "out.txt"
    target.write_text("old")

    def fail(*args, **kwargs):
        raise error

    monkeypatch.setattr(artifacts.os, where, fail)
    with pytest.raises(OutputError) as caught:
        atomic_write_text(target, "new")
    monkeypatch.undo()
    assert str(caught.value) == f"{target}: cannot write ({os.strerror(error.errno)})"
    # also an OSError, for callers that add their own advice to OS failures (a run's --resume)
    assert caught.value.errno == error.errno and caught.value.filename == str(target)
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]


def test_a_path_under_a_file_or_in_proc_is_one_error(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="Not a directory"):
        atomic_write_text(tmp_path / "file" / "out.txt", "x")
    with pytest.raises(OutputError, match="/proc/"):
        atomic_write_text("/proc/stlgan-test.txt", "x")


# -------------------------------------------------------------------- temporaries of killed writers


def _temporary(folder, target_name: str, pid: int, age: float = 0.0):
    path = folder / f".{target_name}.stlgan-{pid}-0123abcd.tmp"
    path.write_text("half")
    if age:
        stamp = time.time() - age
        os.utime(path, (stamp, stamp))
    return path


def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_stale_temporaries_of_dead_writers_are_removed_and_no_others(tmp_path):
    dead = _temporary(tmp_path, "out.txt", _dead_pid())
    reused = _temporary(tmp_path, "out.txt", os.getpid(), age=10 * 365 * 86400)  # PID reused since
    alive = _temporary(tmp_path, "out.txt", os.getppid())  # a live writer, just started
    other_target = _temporary(tmp_path, "other.txt", _dead_pid())
    foreign = tmp_path / ".out.txt.abcdefgh.tmp"  # not this writer's pattern
    foreign.write_text("someone else's")
    atomic_write_text(tmp_path / "out.txt", "new")
    assert not dead.exists() and not reused.exists()
    assert alive.exists() and other_target.exists() and foreign.exists()


def test_a_sigkilled_writer_leaves_a_temporary_that_the_next_write_removes(tmp_path):
    target = tmp_path / "model.pt"
    code = (
        "import os, signal, sys\n"
        "from stlgan.artifacts import atomic_open\n"
        "with atomic_open(sys.argv[1], 'wb') as handle:\n"
        "    handle.write(b'half a model')\n"
        "    handle.flush()\n"
        "    os.kill(os.getpid(), signal.SIGKILL)\n"
    )
    completed = subprocess.run([sys.executable, "-c", code, str(target)], timeout=60)
    assert completed.returncode == -signal.SIGKILL
    left = [p.name for p in tmp_path.iterdir()]
    assert len(left) == 1 and left[0].startswith(".model.pt.stlgan-") and not target.exists()
    atomic_write_bytes(target, b"whole")
    assert [p.name for p in tmp_path.iterdir()] == ["model.pt"]


# ------------------------------------------------------------------------------- bundle integrity


def _storage_offset(path, member_suffix: str) -> int:
    """Byte offset in the file of the data of the zip member ending with ``member_suffix``."""
    with zipfile.ZipFile(path) as archive:
        info = next(i for i in archive.infolist() if i.filename.endswith(member_suffix))
    with open(path, "rb") as handle:
        handle.seek(info.header_offset + 26)
        name_length, extra_length = struct.unpack("<HH", handle.read(4))
    return info.header_offset + 30 + name_length + extra_length


def test_a_flipped_bit_in_a_tensor_is_refused_by_the_checksum(tmp_path):
    path = tmp_path / "m.pt"
    save_bundle(path, "stlgan.test", {"w": torch.arange(4.0)}, {"names": ["a"]})
    data = bytearray(path.read_bytes())
    data[_storage_offset(path, "data/0") + 5] ^= 0x10
    path.write_bytes(bytes(data))
    with pytest.raises(ArtifactError, match="SHA-256"):
        load_bundle(path, "stlgan.test")


def test_a_bundle_without_the_checksum_loads_only_as_version_1(tmp_path):
    path = tmp_path / "old.pt"
    payload = {"format": "stlgan.test", "version": 1, "meta": '{"a": 1}', "state": {"w": torch.ones(2)}}
    torch.save(payload, path)
    state, meta = load_bundle(path, "stlgan.test")  # written before checksums existed
    assert meta == {"a": 1} and torch.equal(state["w"], torch.ones(2))
    torch.save({**payload, "version": 2}, path)
    with pytest.raises(ArtifactError, match="SHA-256"):
        load_bundle(path, "stlgan.test")


@pytest.mark.parametrize(
    ("meta_text", "message"),
    [
        ("[" * 5000 + "]" * 5000, "nested deeper"),
        ('{"a": ' + "[" * 40 + "]" * 40 + "}", "nested deeper"),
        ('{"seed": ' + "9" * 5000 + "}", "not valid JSON"),
        ("[1, 2]", "expected a JSON object"),
        ('{"a": ', "not valid JSON"),
    ],
)
def test_hostile_metadata_is_refused(tmp_path, meta_text, message):
    from stlgan.artifacts import BUNDLE_VERSION, bundle_digest

    path = tmp_path / "m.pt"
    state = {"w": torch.ones(1)}
    digest = bundle_digest("stlgan.test", BUNDLE_VERSION, meta_text, state)
    torch.save(
        {"format": "stlgan.test", "version": 2, "meta": meta_text, "state": state, "sha256": digest}, path
    )
    with pytest.raises(ArtifactError, match=message):
        load_bundle(path, "stlgan.test")
