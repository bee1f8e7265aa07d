"""Atomic writes and safe bundles (stlgan.artifacts)."""

from __future__ import annotations

import os
import pickle
import stat

import pytest
import torch

from stlgan.artifacts import atomic_open, atomic_write_text, load_bundle, save_bundle
from stlgan.errors import ArtifactError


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
