"""Atomic file writes: a temporary file in the same folder, flushed, then renamed.

A process killed mid-write leaves the previous file intact, never a half-written one. Its
hidden ``.NAME.*.tmp`` file is never read, and the next write of the same file removes such
leftovers once they are an hour old (a younger one may belong to a write in progress).
The new file keeps the old one's permissions, else the usual ``0666`` less the umask.
"""

from __future__ import annotations

import os
import secrets
import time
from pathlib import Path
from typing import BinaryIO

#: Age (s) after which a temporary file left by a killed write is removed.
STALE_TEMPORARY_SECONDS = 3600.0


def remove_stale_temporaries(target: Path, older_than: float = STALE_TEMPORARY_SECONDS) -> int:
    """Remove the ``.NAME.*.tmp`` files of ``target`` older than ``older_than`` seconds;
    return how many were removed."""
    folder = target.parent if str(target.parent) else Path(".")
    removed = 0
    now = time.time()
    for leftover in folder.glob(f".{target.name}.*.tmp"):
        try:
            if now - leftover.stat().st_mtime > older_than:
                leftover.unlink()
                removed += 1
        except FileNotFoundError:
            continue  # removed meanwhile by another writer
    return removed


def open_temporary(target: Path) -> tuple[Path, BinaryIO]:
    """A new, exclusive temporary file beside ``target``, opened for binary writing.

    Created with mode 0666 so that the kernel applies the umask (``mkstemp`` would force
    0600, and reading the umask means changing it, which races with other threads).
    """
    folder = target.parent if str(target.parent) else Path(".")
    remove_stale_temporaries(target)
    for _ in range(100):
        tmp = folder / f".{target.name}.{secrets.token_hex(6)}.tmp"
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        return tmp, os.fdopen(fd, "wb")
    raise FileExistsError(f"no free temporary name beside {target}")


def commit_temporary(tmp: Path, handle: BinaryIO, target: Path) -> None:
    """Flush ``handle`` to disk, give it the old file's mode and rename it over ``target``."""
    handle.flush()
    os.fsync(handle.fileno())
    handle.close()
    try:
        os.chmod(tmp, target.stat().st_mode & 0o777)
    except FileNotFoundError:
        pass  # a new file: the mode it was created with (0666 less the umask) stands
    os.replace(tmp, target)


def discard_temporary(tmp: Path, handle: BinaryIO) -> None:
    """Close and remove a temporary file that will not be committed."""
    handle.close()
    try:
        os.unlink(tmp)
    except FileNotFoundError:
        pass


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (same-folder temp file + ``os.replace``)."""
    target = Path(path)
    tmp, handle = open_temporary(target)
    try:
        handle.write(data)
        commit_temporary(tmp, handle, target)
    except BaseException:
        discard_temporary(tmp, handle)
        raise


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))
