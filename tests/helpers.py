"""Helpers shared by several test modules (fixtures live in ``conftest.py``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pepper_mpc.model import transition


def rollout(s0: np.ndarray, jerks: np.ndarray, T: float) -> np.ndarray:
    """States (N, 3) after each period, one axis, by iterating eq 6."""
    A, B = transition(T)
    out, s = [], s0.copy()
    for j in jerks:
        s = A @ s + B * j
        out.append(s)
    return np.array(out)


def rss_bytes(pid: int | str = "self") -> int:
    """Resident set size of a process (Linux ``/proc``), in bytes."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
    raise RuntimeError("no VmRSS")
