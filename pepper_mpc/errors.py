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
