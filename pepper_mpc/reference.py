"""Reference paths and their sampling over the horizon (the named scenarios and the
``--path`` files are in ``scenarios.py``).

A path is 2-D waypoints (m) and a speed (m/s). The reference point starts at the first
waypoint at t = 0 and moves along the polyline at that speed: ``B_ref`` is that point,
``dB_ref`` its velocity (speed times the unit tangent). At a vertex the outgoing segment
counts; zero-length segments are dropped; past the end the point stays at the last waypoint
with zero velocity (a closed path instead wraps around and laps). Corners stay sharp: no
smoothing. The horizon samples are at ``t_k + i T``, ``i = 1..N``.

The dashboard moves the reference by arc length (``speed * T`` each period), so a change
of speed or path never makes it jump: :meth:`Path.window_at` takes a distance, and
:meth:`Path.project` finds where a point lies on a new path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import PathConfig
from .errors import ConfigError


@dataclass(frozen=True)
class ReferenceWindow:
    """The reference now and over the horizon.

    Attributes:
        position, velocity: (2,) reference point and its velocity at the current time.
        positions, velocities: (N, 2) at the N samples of the horizon.
    """

    position: np.ndarray
    velocity: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray


class Path:
    """A polyline traversed at constant speed. Immutable once built."""

    def __init__(self, waypoints: np.ndarray | list, speed: float, closed: bool = False) -> None:
        pts = np.asarray(waypoints, dtype=float).reshape(-1, 2)
        if pts.shape[0] == 0:
            raise ConfigError("a path needs at least one waypoint", "waypoints")
        if not np.isfinite(pts).all():
            raise ConfigError("waypoints must be finite", "waypoints")
        if not (math.isfinite(speed) and speed >= 0.0):
            raise ConfigError(f"speed must be finite and >= 0, got {speed}", "speed")
        self.waypoints = pts.copy()
        self.waypoints.flags.writeable = False
        self.speed = float(speed)
        self.closed = bool(closed)
        chain = np.vstack([pts, pts[:1]]) if closed and len(pts) > 1 else pts
        seg = np.diff(chain, axis=0)
        lengths = np.linalg.norm(seg, axis=1)
        keep = lengths > 1e-12  # drop zero-length segments
        self._starts = chain[:-1][keep]
        self._tangents = seg[keep] / lengths[keep, None] if keep.any() else np.zeros((0, 2))
        self._lengths = lengths[keep]
        self._cumulative = np.concatenate([[0.0], np.cumsum(self._lengths)])
        self.length = float(self._cumulative[-1])
        self._end = chain[-1] if not closed else chain[0]
        self._indices: dict[int, np.ndarray] = {}

    @staticmethod
    def from_config(path: PathConfig) -> Path:
        return Path(np.array(path.waypoints, dtype=float), path.speed, path.closed)

    def to_config(self) -> PathConfig:
        return PathConfig(
            waypoints=tuple((float(x), float(y)) for x, y in self.waypoints),
            speed=self.speed,
            closed=self.closed,
        )

    # ----------------------------------------------------------------- sampling

    def at_distance(self, s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Point (..., 2) and unit tangent (..., 2) at arc length ``s`` (m).

        The tangent is zero past the end of an open path and on a path of zero length.
        """
        s = np.asarray(s, dtype=float)
        if self.length <= 0.0:
            shape = s.shape + (2,)
            return np.broadcast_to(self.waypoints[0], shape).copy(), np.zeros(shape)
        if self.closed:
            s = np.mod(s, self.length)
        s = np.maximum(s, 0.0)
        # This runs every control period (Path.window), so it uses ndarray methods and
        # ufuncs: searchsorted/take as methods and two ufuncs for the clip cost a quarter of
        # np.searchsorted, fancy indexing and np.clip (their Python wrappers), same values.
        cumulative = self._cumulative
        # Outgoing segment. s >= 0 and cumulative[0] == 0, so idx >= 0 already; only the
        # top needs clipping (s at or past the end, or NaN, which sorts last).
        idx = cumulative.searchsorted(s, "right") - 1
        idx = np.minimum(idx, len(self._lengths) - 1)
        local = (s - cumulative.take(idx))[..., None]
        tangent = self._tangents.take(idx, axis=0)  # a new array (take copies)
        point = self._starts.take(idx, axis=0) + local * tangent
        if not self.closed:
            past = s >= self.length
            if past.any():  # np.where with no True would only copy
                point = np.where(past[..., None], self._end, point)
                tangent = np.where(past[..., None], 0.0, tangent)
        return point, tangent

    def sample(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Reference position and velocity at time(s) ``t`` (s) from the start."""
        point, tangent = self.at_distance(self.speed * np.asarray(t, dtype=float))
        return point, self.speed * tangent

    def window_at(self, s: float, N: int, step: float) -> ReferenceWindow:
        """Reference at arc length ``s`` and at ``s + i * step`` for i = 1..N."""
        distances = s + step * self._sample_indices(N)
        points, tangents = self.at_distance(distances)
        velocities = self.speed * tangents
        return ReferenceWindow(points[0], velocities[0], points[1:], velocities[1:])

    def _sample_indices(self, N: int) -> np.ndarray:
        """``np.arange(0, N + 1)``, kept per N (read-only): Path.window runs every period."""
        indices = self._indices.get(N)
        if indices is None:
            indices = self._indices[N] = np.arange(0, N + 1)
            indices.flags.writeable = False
        return indices

    def window(self, t: float, N: int, T: float) -> ReferenceWindow:
        """Reference at time ``t`` and at ``t + i T``, i = 1..N."""
        return self.window_at(self.speed * t, N, self.speed * T)

    def project(self, point: np.ndarray) -> float:
        """Arc length of the point of the path closest to ``point`` (2,)."""
        if self.length <= 0.0:
            return 0.0
        rel = np.asarray(point, dtype=float) - self._starts
        along = np.clip(np.einsum("ij,ij->i", rel, self._tangents), 0.0, self._lengths)
        nearest = self._starts + along[:, None] * self._tangents
        k = int(np.argmin(np.linalg.norm(nearest - point, axis=1)))
        return float(self._cumulative[k] + along[k])

    def nominal_duration(self) -> float:
        """Time to traverse an open path once (s); 0 when the speed is 0."""
        return self.length / self.speed if self.speed > 0 else 0.0


def arc_polyline(pieces: list[tuple[float, float]], step: float = 0.05) -> np.ndarray:
    """Waypoints (K, 2) of a chain of pieces ``(length m, curvature 1/m)`` from the origin
    heading +x, sampled every ``step`` m (midpoint heading: exact chords of each arc)."""
    point, heading, points = np.zeros(2), 0.0, [np.zeros(2)]
    for length, curvature in pieces:
        count = max(1, int(round(length / step)))
        ds = length / count
        for _ in range(count):
            heading += curvature * ds / 2.0
            point = point + ds * np.array([math.cos(heading), math.sin(heading)])
            heading += curvature * ds / 2.0
            points.append(point)
    return np.array(points)
