"""Tests of gwmap.io: atomic writes."""

import os

import pytest

from gwmap import io
from gwmap.errors import GwmapError
from gwmap.io import atomic_write_bytes, atomic_write_text


# ---------------------------------------------------------------------- atomic write


def test_atomic_write_replaces_and_leaves_no_temp(tmp_path):
    target = tmp_path / "out.txt"
    atomic_write_text(target, "first\n")
    atomic_write_text(target, "second\r\n")
    assert target.read_bytes() == b"second\r\n"  # no newline translation
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_atomic_write_keeps_permissions(tmp_path):
    target = tmp_path / "out.bin"
    atomic_write_bytes(target, b"a")
    # A new file gets the usual 0o666 & ~umask, not mkstemp's private 0o600 ...
    assert target.stat().st_mode & 0o777 == 0o666 & ~io._UMASK
    # ... and a replaced file keeps its mode.
    target.chmod(0o640)
    atomic_write_bytes(target, b"b")
    assert target.stat().st_mode & 0o777 == 0o640


@pytest.mark.parametrize("failing", ["fsync", "replace"])
def test_atomic_write_failure_keeps_previous_file(tmp_path, monkeypatch, failing):
    target = tmp_path / "map.yaml"
    target.write_bytes(b"previous")

    def boom(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(io.os, failing, boom)
    with pytest.raises(GwmapError, match="No space left") as info:
        atomic_write_bytes(target, b"new content")
    assert str(target) in str(info.value)
    monkeypatch.undo()
    assert target.read_bytes() == b"previous"
    assert [p.name for p in tmp_path.iterdir()] == ["map.yaml"]


def test_atomic_write_interrupted_mid_write_keeps_previous_file(tmp_path, monkeypatch):
    # A non-OSError (here KeyboardInterrupt during the write) propagates unchanged,
    # still without a temp file or a damaged target.
    target = tmp_path / "map.pgm"
    target.write_bytes(b"previous")

    def interrupted_fsync(fd):
        raise KeyboardInterrupt

    monkeypatch.setattr(io.os, "fsync", interrupted_fsync)
    with pytest.raises(KeyboardInterrupt):
        atomic_write_bytes(target, b"new")
    monkeypatch.undo()
    assert target.read_bytes() == b"previous"
    assert [p.name for p in tmp_path.iterdir()] == ["map.pgm"]


def test_atomic_write_unwritable_location(tmp_path):
    # A path whose "directory" is a regular file cannot be written, even by root.
    blocker = tmp_path / "file"
    blocker.write_bytes(b"x")
    with pytest.raises(GwmapError, match="cannot write"):
        atomic_write_bytes(blocker / "map.npz", b"data")
    assert blocker.read_bytes() == b"x"


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0, reason="root ignores directory permissions")
def test_atomic_write_read_only_directory(tmp_path):
    target = tmp_path / "map.yaml"
    target.write_bytes(b"previous")
    tmp_path.chmod(0o500)
    try:
        with pytest.raises(GwmapError, match="cannot write"):
            atomic_write_text(target, "new")
    finally:
        tmp_path.chmod(0o700)
    assert target.read_bytes() == b"previous"
