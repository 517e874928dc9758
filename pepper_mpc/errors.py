"""The library's exceptions: one small hierarchy, so callers catch ``PepperMPCError``.

A failed QP inside the control loop is *not* an exception: the controller reports it in
its plan's status and applies its documented fallback (see ``controller.py``).
"""

from __future__ import annotations


class PepperMPCError(Exception):
    """Base class of every error this library raises on purpose."""


class ConfigError(PepperMPCError, ValueError):
    """A configuration, preset or path file was refused.

    Attributes:
        key: dotted key that was wrong (``"weights.alpha3"``), or ``""`` for the whole file.
        source: file name or ``"--set"`` that held the value, or ``""``.
        problem: what was wrong, in words.
    """

    def __init__(self, problem: str, key: str = "", source: str = "") -> None:
        self.key = key
        self.source = source
        self.problem = problem
        where = ": ".join(part for part in (source, key) if part)
        super().__init__(f"{where}: {problem}" if where else problem)


class SolverUnavailableError(PepperMPCError):
    """A QP backend was asked for but its package is not installed."""


class OutputError(PepperMPCError):
    """A file could not be written (see ``files.py``); nothing half-written is left behind.

    Attributes:
        path: the file as given (``"-"`` for standard output).
        problem: what went wrong, in words.
    """

    def __init__(self, problem: str, path: str) -> None:
        self.path = path
        self.problem = problem
        super().__init__(f"{path}: {problem}")


class ConfigErrors(ConfigError):
    """Several problems of one file or of one set of ``--set`` values, reported together.

    Attributes:
        errors: the problems, each a :class:`ConfigError`, in the file's order (at most
            ``config.MAX_REPORTED_ERRORS`` + 1: past the bound the file is not read further).
        key, source: those of the first problem.
    """

    def __init__(self, errors: list[ConfigError]) -> None:
        from .config import MAX_REPORTED_ERRORS  # the bound lives with the configuration

        self.errors = tuple(errors)
        first = self.errors[0]
        shown = self.errors[:MAX_REPORTED_ERRORS]
        more = len(self.errors) - len(shown)
        lines = [f"  {': '.join(p for p in (e.key, e.problem) if p)}" for e in shown]
        if more:
            lines.append("  ... and more (not read further)")
        count = f"{len(shown)}{'+' if more else ''} problems"
        super().__init__(count + ":\n" + "\n".join(lines), "", first.source)
        self.key = first.key


class ShapeError(PepperMPCError, ValueError):
    """An array handed to the library has the wrong shape; the message states the expected
    and the given shape."""
