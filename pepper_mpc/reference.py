"""Reference paths, their sampling over the horizon, and the named scenarios.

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

import json
import math
from dataclasses import dataclass, field
from pathlib import Path as FilePath
from typing import Any

import numpy as np

from .config import PathConfig, parse_float, parse_path, safe_yaml_load
from .errors import ConfigError

MAX_PATH_FILE_BYTES = 1024 * 1024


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

    def with_speed(self, speed: float) -> Path:
        return Path(self.waypoints, speed, self.closed)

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


@dataclass(frozen=True)
class Push:
    """A horizontal force (N) on the upper body from ``start`` (s) for ``duration`` (s)."""

    start: float
    duration: float
    force: tuple[float, float]

    def active(self, t: float) -> bool:
        return self.start <= t < self.start + self.duration


@dataclass(frozen=True)
class Scenario:
    """A path, its duration (s) and the pushes of the run."""

    name: str
    path: Path
    duration: float
    pushes: tuple[Push, ...] = field(default_factory=tuple)
    description: str = ""

    @staticmethod
    def named(name: str) -> Scenario:
        if name not in SCENARIOS:
            raise ConfigError(f"unknown scenario (known: {', '.join(SCENARIOS)})", "--scenario")
        return SCENARIOS[name]()

    @staticmethod
    def from_file(file: str | FilePath) -> Scenario:
        """A ``--path`` file: YAML or JSON with ``waypoints``, ``speed`` and optionally
        ``closed``, ``duration`` (s) and ``pushes`` (list of ``{start, duration, force}``)."""
        source = str(file)
        try:
            raw = FilePath(file).read_bytes()
        except OSError as exc:
            raise ConfigError(f"cannot read file ({exc.strerror or exc})", "", source) from None
        if len(raw) > MAX_PATH_FILE_BYTES:
            raise ConfigError(f"file larger than {MAX_PATH_FILE_BYTES} bytes", "", source)
        if source.endswith(".json"):
            try:
                data = json.loads(raw.decode("utf-8"))
            except (UnicodeDecodeError, json.JSONDecodeError) as exc:
                raise ConfigError(f"malformed JSON: {exc}", "", source) from None
        else:
            data = safe_yaml_load(raw, source)  # YAML is a superset of JSON
        return Scenario.from_dict(data, source, name=FilePath(file).stem)

    @staticmethod
    def from_dict(data: Any, source: str = "", name: str = "path") -> Scenario:
        if not isinstance(data, dict):
            raise ConfigError("expected a mapping with waypoints and speed", "", source)
        extra = {k: data[k] for k in ("duration", "pushes") if k in data}
        core = {k: v for k, v in data.items() if k not in ("duration", "pushes")}
        path = Path.from_config(parse_path(core, source, prefix=""))
        duration = None
        if "duration" in extra:
            duration = parse_float(extra["duration"], "duration", source)
            if not 0.0 < duration <= 24 * 3600:
                raise ConfigError(
                    f"must be > 0 s and at most a day, got {duration}", "duration", source
                )
        pushes = parse_pushes(extra.get("pushes", []), source)
        if duration is None:
            duration = default_duration(path)
        return Scenario(
            name=name,
            path=path,
            duration=duration,
            pushes=pushes,
            description=f"path from {source}" if source else "path",
        )


def default_duration(path: Path) -> float:
    """Path length / speed + 3 s (a closed path: one lap + 3 s)."""
    return path.nominal_duration() + 3.0


def parse_pushes(raw: Any, source: str = "") -> tuple[Push, ...]:
    if not isinstance(raw, list):
        raise ConfigError("expected a list of {start, duration, force}", "pushes", source)
    pushes = []
    for i, item in enumerate(raw):
        key = f"pushes[{i}]"
        if not isinstance(item, dict) or set(item) - {"start", "duration", "force"}:
            raise ConfigError("expected a mapping with start, duration and force", key, source)
        try:
            start = parse_float(item["start"], f"{key}.start", source)
            duration = parse_float(item["duration"], f"{key}.duration", source)
            force = item["force"]
        except KeyError as exc:
            raise ConfigError(f"missing {exc.args[0]}", key, source) from None
        if not isinstance(force, list) or len(force) != 2:
            raise ConfigError("force must be a pair [fx, fy] (N)", f"{key}.force", source)
        fx, fy = (parse_float(v, f"{key}.force", source) for v in force)
        if start < 0 or duration <= 0 or math.hypot(fx, fy) > 1e4:
            raise ConfigError("needs start >= 0, duration > 0 and |force| <= 1e4 N", key, source)
        pushes.append(Push(start, duration, (fx, fy)))
    return tuple(pushes)


# ----------------------------------------------------------------------------- scenarios


def _sharp_turn() -> Scenario:
    path = Path([[0.0, 0.0], [2.0, 0.0], [2.0, 2.5]], speed=0.6)
    return Scenario(
        "sharp_turn",
        path,
        9.0,
        description="2 m straight, then a sharp 90-degree left turn (Figs. 5-8)",
    )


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


def _complex() -> Scenario:
    # Like Fig. 9: curves of both directions, radius 0.7 m at 1 m/s (1.4 m/s^2 lateral).
    R = 0.7
    pieces = [
        (1.0, 0.0),
        (math.pi / 2 * R, 1 / R),
        (0.5, 0.0),
        (math.pi * R, -1 / R),
        (0.5, 0.0),
        (0.75 * math.pi * R, 1 / R),
        (1.0, 0.0),
    ]
    path = Path(arc_polyline(pieces), speed=1.0)
    return Scenario(
        "complex",
        path,
        round(path.nominal_duration() + 3.0, 1),
        description="curves to the left and right, radius 0.7 m at 1 m/s (Fig. 9)",
    )


def _high_speed() -> Scenario:
    path = Path([[0.0, 0.0], [3.0, 0.0], [3.0, 2.5], [6.0, 2.5], [6.0, 0.0]], speed=1.3)
    return Scenario(
        "high_speed",
        path,
        round(path.nominal_duration() + 3.0, 1),
        description="sharp 90-degree turns at 1.3 m/s, near Pepper's 1.4 m/s",
    )


def _push() -> Scenario:
    path = Path([[0.0, 0.0], [5.0, 0.0]], speed=0.5)
    pushes = (Push(3.0, 0.2, (0.0, 60.0)), Push(6.0, 0.2, (-60.0, 0.0)))
    return Scenario(
        "push",
        path,
        12.0,
        pushes,
        description="a straight run at 0.5 m/s, pushed sideways at 3 s and "
        "backwards at 6 s (60 N for 0.2 s on the upper body)",
    )


SCENARIOS = {
    "sharp_turn": _sharp_turn,
    "complex": _complex,
    "high_speed": _high_speed,
    "push": _push,
}
