"""Named scenarios (a path, a duration, pushes) and the ``--path`` files that define more.

``Scenario.named`` gives the shipped ones (:data:`SCENARIOS`), ``Scenario.from_file`` reads
a YAML or JSON file; the paths themselves are :class:`~pepper_mpc.reference.Path`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path as FilePath
from typing import Any

from .config import key_text, parse_float, parse_path, safe_yaml_load
from .errors import ConfigError
from .files import read_regular_file
from .reference import Path, arc_polyline
from .sim.base import Push

MAX_PATH_FILE_BYTES = 1024 * 1024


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
        raw = read_regular_file(file, MAX_PATH_FILE_BYTES, source)  # no FIFO, no /dev/zero
        if source.endswith(".json"):
            try:
                data = json.loads(raw.decode("utf-8"), object_pairs_hook=_unique_keys)
            except (UnicodeDecodeError, json.JSONDecodeError) as exc:
                raise ConfigError(f"malformed JSON: {exc}", "", source) from None
            except _DuplicateKey as exc:
                raise ConfigError(f"refused JSON: {exc}", "", source) from None
        else:
            data = safe_yaml_load(raw, source)  # YAML is a superset of JSON
        return Scenario.from_dict(data, source, name=FilePath(file).stem)

    @staticmethod
    def from_dict(data: Any, source: str = "", name: str = "path") -> Scenario:
        if not isinstance(data, dict):
            raise ConfigError("expected a mapping with waypoints and speed", "", source)
        extra = {k: data[k] for k in ("duration", "pushes") if k in data}
        core = {k: v for k, v in data.items() if k not in ("duration", "pushes")}
        path = Path.from_config(parse_path(core, source, prefix="", run_keys=True))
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


class _DuplicateKey(ValueError):
    """A JSON object with a key given twice."""


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """``json.loads``'s object hook: refuse a key given twice (JSON keeps the last)."""
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise _DuplicateKey(f"duplicate key '{key_text(key)}'")
        out[key] = value
    return out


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


def _loop() -> Scenario:
    path = Path([[0.0, 0.0], [2.5, 0.0], [2.5, 2.0], [0.0, 2.0]], speed=0.5, closed=True)
    return Scenario(
        "loop",
        path,
        default_duration(path),
        description="the dashboard's default path: a closed 2.5 m x 2 m rectangle with sharp "
        "corners at 0.5 m/s (one lap + 3 s)",
    )


SCENARIOS = {
    "sharp_turn": _sharp_turn,
    "complex": _complex,
    "high_speed": _high_speed,
    "push": _push,
    "loop": _loop,
}
