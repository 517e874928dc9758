"""files.py: the write-through rule and bounded reads, on special files in temporary folders.

Every FIFO, link and device used here lives in ``tmp_path`` (character devices: a link in
``tmp_path`` to ``/dev/null`` or ``/dev/full``, which are only written to, never replaced).
"""

from __future__ import annotations

import errno
import os
import stat
import threading
from pathlib import Path

import pytest

from pepper_mpc import files
from pepper_mpc.errors import ConfigError, OutputError
from pepper_mpc.files import Output, read_regular_file, resolve_output, write_bytes, write_text


def _reader(fifo: Path, out: list[bytes]) -> threading.Thread:
    def read() -> None:
        with open(fifo, "rb") as f:
            out.append(f.read())

    thread = threading.Thread(target=read, daemon=True)
    thread.start()
    return thread


def test_regular_file_and_new_path_are_replaced_atomically(tmp_path: Path) -> None:
    target = tmp_path / "a.txt"
    write_text(target, "one")
    inode = target.stat().st_ino
    write_text(target, "two")
    assert target.read_text() == "two"
    assert target.stat().st_ino != inode  # renamed over, not rewritten in place
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]


def test_a_symlink_is_written_through_atomically_and_stays_a_link(tmp_path: Path) -> None:
    real = tmp_path / "real.csv"
    real.write_text("old")
    os.chmod(real, 0o640)
    link = tmp_path / "link.csv"
    link.symlink_to(real)
    write_text(link, "new")
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert real.read_text() == "new"
    assert stat.S_IMODE(real.stat().st_mode) == 0o640  # the target keeps its mode
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.csv", "real.csv"]


def test_a_dangling_symlink_creates_its_target(tmp_path: Path) -> None:
    link = tmp_path / "link.csv"
    link.symlink_to(tmp_path / "made.csv")
    write_text(link, "x")
    assert link.is_symlink() and (tmp_path / "made.csv").read_text() == "x"


def test_a_fifo_is_streamed_into_not_replaced(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got: list[bytes] = []
    reader = _reader(fifo, got)
    write_bytes(fifo, b"streamed\n")
    reader.join(10)
    assert got == [b"streamed\n"]
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)  # still the FIFO
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pipe"]


def test_a_link_to_a_character_device_writes_into_the_device(tmp_path: Path) -> None:
    null = tmp_path / "null"
    null.symlink_to("/dev/null")
    write_text(null, "gone")
    assert null.is_symlink() and stat.S_ISCHR(os.stat(null).st_mode)
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


def test_a_full_device_fails_with_its_error_and_leaves_nothing(tmp_path: Path) -> None:
    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full")
    full = tmp_path / "full"
    full.symlink_to("/dev/full")
    with pytest.raises(OutputError) as info:
        write_text(full, "x" * 100_000)
    assert "No space left on device" in str(info.value) and str(full) in str(info.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["full"]


def test_a_folder_or_a_missing_folder_is_refused_before_writing(tmp_path: Path) -> None:
    with pytest.raises(OutputError, match="folder"):
        resolve_output(tmp_path)
    with pytest.raises(OutputError, match="does not exist"):
        resolve_output(tmp_path / "no" / "x.csv")
    with pytest.raises(OutputError):
        write_text(tmp_path, "x")
    assert list(tmp_path.iterdir()) == []


def test_dash_is_standard_output(capfd, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    write_text("-", "to stdout\n")
    assert capfd.readouterr().out == "to stdout\n"
    assert not (tmp_path / "-").exists()


def test_a_write_failing_mid_way_removes_its_temporary(tmp_path: Path, monkeypatch) -> None:
    """A full disk, simulated: every write of the temporary file fails with ENOSPC."""
    target = tmp_path / "p.yaml"
    target.write_text("old\n")

    def full(fd: int, data) -> int:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(files.os, "write", full)
    with pytest.raises(OutputError) as info:
        write_text(target, "new\n" * 10_000)
    monkeypatch.undo()
    assert "No space left on device" in str(info.value) and "None" not in str(info.value)
    assert target.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.yaml"]


def test_output_discarded_on_exception_leaves_the_old_file(tmp_path: Path) -> None:
    target = tmp_path / "keep.csv"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with Output(target) as out:
            out.handle.write(b"half")
            raise RuntimeError("killed")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.csv"]


def test_reads_refuse_fifos_devices_and_oversize_files_unread(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)  # no writer: a blocking open would hang
    with pytest.raises(ConfigError, match="not a regular file"):
        read_regular_file(fifo, 1000)
    zero = tmp_path / "zero.yaml"
    zero.symlink_to("/dev/zero")  # endless: a plain read would exhaust memory
    with pytest.raises(ConfigError, match="not a regular file"):
        read_regular_file(zero, 1000)
    big = tmp_path / "big.yaml"
    big.write_bytes(b"x" * 1001)
    with pytest.raises(ConfigError, match="larger than 1000 bytes"):
        read_regular_file(big, 1000)
    ok = tmp_path / "ok.yaml"
    ok.write_bytes(b"x" * 1000)
    assert read_regular_file(ok, 1000) == b"x" * 1000
