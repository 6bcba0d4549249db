"""Atomic writes: complete or absent, never a partial file; errors leave the target untouched."""

import os
import socket
import stat

import pytest

from tmd_torque.atomic import atomic_write, atomic_write_text


def test_write_replaces_and_is_readable(tmp_path):
    p = tmp_path / "f.json"
    atomic_write_text(p, "one")
    atomic_write_text(p, "two")
    assert p.read_text() == "two"
    assert oct(os.stat(p).st_mode & 0o777) == oct(0o644)
    assert [x.name for x in tmp_path.iterdir()] == ["f.json"]


def test_failed_write_keeps_the_old_file_and_leaves_no_temp(tmp_path):
    p = tmp_path / "f.txt"
    atomic_write_text(p, "old")

    def boom(tmp):
        with open(tmp, "w") as f:
            f.write("half")
        raise RuntimeError("crash mid-write")

    with pytest.raises(RuntimeError):
        atomic_write(p, boom)
    assert p.read_text() == "old"
    assert [x.name for x in tmp_path.iterdir()] == ["f.txt"]


def test_missing_folder(tmp_path):
    with pytest.raises(FileNotFoundError):
        atomic_write_text(tmp_path / "nope" / "f.txt", "x")


def test_a_fifo_target_is_refused_and_left_as_it_is(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(ValueError, match="is a FIFO, not a regular file"):
        atomic_write_text(fifo, "x")
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert [x.name for x in tmp_path.iterdir()] == ["pipe"]  # no temporary file left


def test_a_socket_target_is_refused(tmp_path):
    path = tmp_path / "s.sock"
    sock = socket.socket(socket.AF_UNIX)
    try:
        sock.bind(str(path))
        with pytest.raises(ValueError, match="is a socket"):
            atomic_write_text(path, "x")
        assert stat.S_ISSOCK(os.stat(path).st_mode)
    finally:
        sock.close()


def test_a_link_to_a_fifo_is_refused_a_link_to_a_file_is_replaced(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    (tmp_path / "to_pipe").symlink_to(fifo)
    with pytest.raises(ValueError, match="FIFO"):
        atomic_write_text(tmp_path / "to_pipe", "x")
    (tmp_path / "f").write_text("old")
    (tmp_path / "to_f").symlink_to(tmp_path / "f")
    atomic_write_text(tmp_path / "to_f", "new")
    assert (tmp_path / "to_f").read_text() == "new"
