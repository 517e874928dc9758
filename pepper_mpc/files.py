"""How the project writes and reads its files.

Writing: one rule for every file written (CSV logs, presets, reports, benchmarks, tuning
results), decided by what the path names when the write starts:

* ``-``: standard output, streamed;
* a new path or a regular file: atomic replacement, a temporary ``.NAME.*.tmp`` file in the
  same folder, flushed, then renamed over the target. A process killed mid-write leaves the
  previous file intact, never a half-written one; the next write of the same file removes
  such leftovers once they are an hour old (a younger one may belong to a write in
  progress). The new file keeps the old one's permissions, else ``0666`` less the umask;
* a symbolic link: written *through*, to its final target, by the same rule (atomically when
  the target is a regular file or does not exist yet); the link stays a link;
* a FIFO or a character device (``/dev/stdout``, ``/dev/null``, a terminal): opened and
  streamed into, never replaced; ``/dev/full`` fails with its error;
* anything else (a folder, a socket, a block device): refused before anything is written.

A failed write raises :class:`OutputError` naming the file, and leaves no temporary behind.

Reading: :func:`read_regular_file` reads only regular files, and at most a given size
(a preset or path file given as ``/dev/zero`` or a FIFO is refused, never read).
"""

from __future__ import annotations

import io
import os
import secrets
import stat
import sys
import time
from pathlib import Path
from typing import BinaryIO

from .errors import ConfigError, OutputError

#: Age (s) after which a temporary file left by a killed write is removed.
STALE_TEMPORARY_SECONDS = 3600.0
#: The name that means standard output.
STDOUT = "-"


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


def _strerror(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


def resolve_output(path: str | os.PathLike[str]) -> tuple[Path, str]:
    """Where a write of ``path`` goes and how: ``(target, mode)``.

    ``mode`` is ``"stdout"``, ``"replace"`` (atomic replacement of a regular file or a new
    path; ``target`` is a symbolic link's final target) or ``"stream"`` (FIFO, character
    device; ``target`` is the path as given, opened through its links). Raises
    :class:`OutputError` for anything else, or a missing folder, before anything is
    written: call it before a long run to refuse a bad ``--out`` at once.
    """
    if os.fspath(path) == STDOUT:
        return Path(STDOUT), "stdout"
    given = Path(path)
    try:
        info = os.stat(given)  # through every link, /proc's magic ones (/dev/stdout) too
    except FileNotFoundError:
        target = Path(os.path.realpath(given))  # a new path, or a link to one (created)
        if not target.parent.is_dir():
            raise OutputError(f"folder {str(target.parent)!r} does not exist", str(given)) from None
        return target, "replace"
    except OSError as exc:
        raise OutputError(f"cannot write ({_strerror(exc)})", str(given)) from None
    if stat.S_ISFIFO(info.st_mode) or stat.S_ISCHR(info.st_mode):
        return given, "stream"
    if stat.S_ISREG(info.st_mode):
        if not given.is_symlink():
            return given, "replace"
        target = Path(os.path.realpath(given))
        try:
            same = os.path.samestat(os.stat(target), info)
        except OSError:
            same = False
        # A link whose text is not a path (/proc/self/fd/N of a deleted file) is streamed.
        return (target, "replace") if same else (given, "stream")
    kind = "it is a folder" if stat.S_ISDIR(info.st_mode) else "not a regular file or a stream"
    raise OutputError(f"cannot write: {kind}", str(given))


class _Guarded(io.RawIOBase):
    """A raw file descriptor whose write errors become :class:`OutputError` naming the file
    (a closed pipe stays :class:`BrokenPipeError`: a reader that left is not an error)."""

    def __init__(self, fd: int, name: str, close_fd: bool = True) -> None:
        self._fd, self._name, self._close_fd = fd, name, close_fd

    def writable(self) -> bool:
        return True

    def fileno(self) -> int:
        return self._fd

    def write(self, data) -> int:
        try:
            return os.write(self._fd, data)
        except BrokenPipeError:
            raise
        except OSError as exc:
            raise OutputError(f"cannot write ({_strerror(exc)})", self._name) from None

    def close(self) -> None:
        if not self.closed and self._close_fd:
            os.close(self._fd)
        super().close()


class Output:
    """One file being written by the module's rule.

    Write bytes to :attr:`handle`, then :meth:`commit` (or :meth:`discard` on failure); as a
    context manager it commits on success and discards on an exception.

    Args:
        path: the file, ``-`` for standard output.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = os.fspath(path)
        self.target, self.mode = resolve_output(path)
        self._tmp: Path | None = None
        if self.mode == "stdout":
            sys.stdout.flush()  # what was printed before comes first
            raw = _Guarded(sys.stdout.fileno(), "standard output", close_fd=False)
        elif self.mode == "stream":
            try:
                fd = os.open(self.target, os.O_WRONLY | getattr(os, "O_CLOEXEC", 0))
            except OSError as exc:
                raise OutputError(f"cannot open ({_strerror(exc)})", self.path) from None
            raw = _Guarded(fd, self.path)
        else:
            self._tmp, fd = self._open_temporary()
            raw = _Guarded(fd, self.path)
        self.handle: BinaryIO = io.BufferedWriter(raw)  # type: ignore[assignment]

    def _open_temporary(self) -> tuple[Path, int]:
        """A new, exclusive temporary file beside the target.

        Created with mode 0666 so that the kernel applies the umask (``mkstemp`` would force
        0600, and reading the umask means changing it, which races with other threads).
        """
        folder = self.target.parent if str(self.target.parent) else Path(".")
        remove_stale_temporaries(self.target)
        for _ in range(100):
            tmp = folder / f".{self.target.name}.{secrets.token_hex(6)}.tmp"
            try:
                return tmp, os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
            except FileExistsError:
                continue
            except OSError as exc:
                raise OutputError(f"cannot write ({_strerror(exc)})", self.path) from None
        raise OutputError("no free temporary name beside it", self.path)

    def commit(self) -> None:
        """Flush everything; an atomic write gets the old file's mode and is renamed over
        the target. On failure the temporary file is removed and :class:`OutputError` says
        why."""
        try:
            self.handle.flush()
            if self._tmp is not None:
                os.fsync(self.handle.fileno())
                try:
                    os.chmod(self._tmp, self.target.stat().st_mode & 0o777)
                except FileNotFoundError:
                    pass  # a new file: the mode it was created with (0666 less the umask)
                self.handle.close()
                os.replace(self._tmp, self.target)
                self._tmp = None
            else:
                self.handle.close()
        except (OutputError, BrokenPipeError):
            self.discard()
            raise
        except OSError as exc:
            self.discard()
            raise OutputError(f"cannot write ({_strerror(exc)})", self.path) from None

    def discard(self) -> None:
        """Close without committing; an atomic write's temporary file is removed."""
        try:
            self.handle.close()
        except (OSError, OutputError):
            pass  # the buffer could not be flushed: it is being thrown away anyway
        finally:
            if self._tmp is not None:
                try:
                    os.unlink(self._tmp)
                except FileNotFoundError:
                    pass
                self._tmp = None

    def __enter__(self) -> Output:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.discard()


def write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` by the module's rule (atomic for regular files)."""
    with Output(path) as out:
        out.handle.write(data)


def write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write UTF-8 ``text`` to ``path`` by the module's rule."""
    write_bytes(path, text.encode("utf-8"))


def read_regular_file(path: str | os.PathLike[str], limit: int, source: str = "") -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes, else :class:`ConfigError`.

    Opened without blocking (a FIFO with no writer would hang) and checked with ``fstat`` on
    the open descriptor, so a device, a FIFO or a folder is refused before any read; at most
    ``limit + 1`` bytes are read, so a file that grows meanwhile is refused too.
    """
    source = source or os.fspath(path)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        raise ConfigError(f"cannot read file ({_strerror(exc)})", "", source) from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise ConfigError("not a regular file (refused unread)", "", source)
        if info.st_size > limit:
            raise ConfigError(f"file larger than {limit} bytes", "", source)
        chunks, size = [], 0
        while size <= limit:
            chunk = os.read(fd, limit + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise ConfigError(f"cannot read file ({_strerror(exc)})", "", source) from None
    finally:
        os.close(fd)
    if size > limit:
        raise ConfigError(f"file larger than {limit} bytes", "", source)
    return b"".join(chunks)
