"""Helpers shared by several test modules (fixtures live in ``conftest.py``)."""

from __future__ import annotations

import time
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


def kkt_residual(p, x, g, lo, hi, V=None) -> float:
    """Stationarity residual with multipliers fitted on the active rows (solver-independent)."""
    V = p.constraint_matrix if V is None else V
    v = V @ x
    active = (v <= lo + 1e-7) | (v >= hi - 1e-7)
    r = p.hessian @ x + g
    if not active.any():
        return float(np.linalg.norm(r) / max(1.0, np.linalg.norm(g)))
    sign = np.where(v[active] >= hi[active] - 1e-7, 1.0, -1.0)
    A = V[active].T * sign  # H x + g + A mu = 0 with mu >= 0
    mu, *_ = np.linalg.lstsq(A, -r, rcond=None)
    assert mu.min() > -1e-6 * max(1.0, np.abs(mu).max()), "a multiplier has the wrong sign"
    return float(np.linalg.norm(r + A @ mu) / max(1.0, np.linalg.norm(g)))


def wait_until(predicate, timeout: float, step: float = 0.05) -> bool:
    """Poll ``predicate`` every ``step`` s until it is true or ``timeout`` s have passed;
    returns its last value (as a bool)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(step)
    return bool(predicate())


def input_id(page, label: str) -> str:
    """The element id of the GUI row labelled ``label`` (viser: ``<label for=ID>``)."""
    ident = page.locator("label", has_text=label).first.get_attribute("for")
    assert ident, f"no label {label!r}"
    return ident
