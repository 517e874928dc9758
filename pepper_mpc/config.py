"""Typed, validated configuration: frozen dataclasses, YAML load and save.

A configuration has six sections (``robot``, ``weights``, ``controller``, ``limits``, ``sim``,
``mujoco``) and an optional ``path`` (waypoints drawn in the dashboard, saved with a preset).
Every key is optional: an omitted key takes the value of the shipped ``default`` preset
(``configs/default.yaml``, which equals ``Config()``; a test keeps them equal).

Rules, applied to files and to ``--set KEY=VALUE`` alike:

* unknown keys, wrong types and out-of-range values are refused with a :class:`ConfigError`
  naming the dotted key and the file;
* a float field accepts an int, and a string that spells a finite number (PyYAML 1.1 reads
  ``5e4`` and ``1e-5`` as strings); a bool is never a number; NaN and infinities are refused;
* files are read with ``yaml.safe_load`` only (no tags that construct objects);
* ``load_config_text(dump_config(c)) == c`` and dumping is deterministic.

Changing a configuration builds a new object (:func:`with_overrides`, ``dataclasses.replace``).
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal, get_args, get_origin, get_type_hints

import yaml

from .errors import ConfigError, ConfigErrors
from .files import read_regular_file, write_text

#: Largest horizon accepted (samples). The QP has 4N variables and 10N rows.
MAX_HORIZON = 200
#: Largest preset file read (bytes); larger files are refused before parsing.
MAX_PRESET_BYTES = 256 * 1024
#: Largest number of waypoints in a path.
MAX_WAYPOINTS = 10_000
#: Most errors of one file reported (a file with more says so and stops there).
MAX_REPORTED_ERRORS = 20

_FLOAT_RE = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$")


def _f(
    default: Any,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    unit: str = "",
    doc: str = "",
    even: bool = False,
) -> Any:
    """A dataclass field with range metadata (``lo``/``hi`` bounds, ``lo_open`` for > lo,
    ``even`` for an integer that must be even)."""
    meta = {"lo": lo, "hi": hi, "lo_open": lo_open, "unit": unit, "doc": doc, "even": even}
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class RobotConfig:
    """The two point masses and the geometry of the support and of the body's reach."""

    base_mass: float = _f(16.5, lo=0.0, lo_open=True, hi=1e4, unit="kg", doc="m_b, mobile base")
    base_height: float = _f(0.13, lo=0.0, lo_open=True, hi=10.0, unit="m", doc="l, height of b")
    body_mass: float = _f(13.5, lo=0.0, lo_open=True, hi=1e4, unit="kg", doc="m_c, upper body")
    body_height: float = _f(0.73, lo=0.0, lo_open=True, hi=10.0, unit="m", doc="h, height of c")
    support_radius: float = _f(
        0.09, lo=0.001, hi=5.0, unit="m", doc="r, radius of D' (inradius of the wheel triangle D)"
    )
    body_reach_x: float = _f(0.1, lo=0.0, lo_open=True, hi=5.0, unit="m", doc="k^x, half size of H")
    body_reach_y: float = _f(0.1, lo=0.0, lo_open=True, hi=5.0, unit="m", doc="k^y, half size of H")
    gravity: float = _f(9.81, lo=0.1, hi=100.0, unit="m/s^2", doc="g")

    @property
    def total_mass(self) -> float:
        """M = m_b + m_c (kg)."""
        return self.base_mass + self.body_mass

    @property
    def combined_height(self) -> float:
        """Height of the overall CoM, (m_b l + m_c h) / M (m): the 1-mass model's height."""
        return (self.base_mass * self.base_height + self.body_mass * self.body_height) / (
            self.total_mass
        )


@dataclass(frozen=True)
class WeightsConfig:
    """Weights of the four objectives (eq 41) and the CoP/body mix of O3 (eq 17)."""

    alpha1: float = _f(10.0, lo=0.0, hi=1e12, doc="base velocity tracking O1")
    alpha2: float = _f(10.0, lo=0.0, hi=1e12, doc="base position tracking O2")
    alpha3: float = _f(1.0, lo=0.0, hi=1e12, doc="robustness O3 (CoP and body centring)")
    alpha4: float = _f(
        1e-5,
        lo=0.0,
        lo_open=True,
        hi=1e12,
        doc="jerk smoothness O4; > 0 keeps the Hessian positive definite",
    )
    zeta_f: float = _f(0.5, lo=0.0, hi=1.0, doc="share of CoP centring in O3")


@dataclass(frozen=True)
class ControllerConfig:
    """The MPC itself: model, loop, horizon, period, solver and yaw mode."""

    model: Literal["two_mass", "one_mass"] = "two_mass"
    loop: Literal["closed", "open"] = "closed"
    horizon: int = _f(20, lo=1, hi=MAX_HORIZON, doc="N, samples in the horizon")
    period: float = _f(0.1, lo=0.001, hi=1.0, unit="s", doc="T, control period")
    solver: Literal["piqp", "daqp"] = "piqp"
    yaw: Literal["fixed", "follow_path"] = "fixed"
    #: Closed loop plans from the measured positions of b and c and the measured yaw, with
    #: velocities, accelerations and yaw rate from its own prediction (``position``), or
    #: from the whole measured state (``full``, the first implementation). Open loop ignores it.
    feedback: Literal["position", "full"] = "position"
    wheel_lag_compensation: float = _f(
        0.0,
        lo=0.0,
        hi=1.0,
        unit="s",
        doc="feed-forward of a first-order wheel (and yaw) velocity loop: command "
        "(v + tau a) / (1 - e); tau here (0: off)",
    )
    wheel_gain_compensation: float = _f(
        0.0,
        lo=0.0,
        hi=0.5,
        doc="feed-forward of the wheel loop's steady-state shortfall e in (v + tau a) / (1 - e)",
    )
    # The QP's form (``sparse.py``): condensed (jerks only, dense matrices), lifted (jerks and
    # states, sparse matrices, cost linear in N; piqp only) or picked by N (auto).
    formulation: Literal["dense", "sparse", "auto"] = "auto"


@dataclass(frozen=True)
class LimitsConfig:
    """Velocity and acceleration boxes of the base (eqs 32-33) and yaw limits."""

    base_velocity: float = _f(1.4, lo=0.0, lo_open=True, hi=100.0, unit="m/s")
    base_acceleration: float = _f(1.7, lo=0.0, lo_open=True, hi=1000.0, unit="m/s^2")
    yaw_rate: float = _f(2.0, lo=0.0, lo_open=True, hi=100.0, unit="rad/s")
    yaw_acceleration: float = _f(4.0, lo=0.0, lo_open=True, hi=1000.0, unit="rad/s^2")
    #: ``box``: |a_x|, |a_y| <= base_acceleration (the paper, eq 33: 2.4 m/s^2 on diagonals);
    #: ``polygon``: the acceleration vector in a regular polygon inscribed in the circle of
    #: radius base_acceleration (``acceleration_sides / 2`` double-sided rows per sample).
    acceleration_shape: Literal["box", "polygon"] = "box"
    acceleration_sides: int = _f(
        8, lo=4, hi=64, even=True, doc="sides of the polygon acceleration bound (even)"
    )


@dataclass(frozen=True)
class SimConfig:
    """The plant: ``kinematic`` integrates the jerk exactly; ``dynamic`` is the real-ish robot.

    Every effect of the dynamic simulator has its own key; setting it to 0 turns it off
    (see ``pepper_mpc/sim/dynamic.py`` and the README for the physics and the defaults).
    """

    kind: Literal["kinematic", "dynamic", "mujoco"] = "kinematic"
    seed: int = _f(0, lo=0, hi=2**32 - 1, doc="seed of every random draw of the plant")
    dt: float = _f(0.005, lo=1e-4, hi=0.05, unit="s", doc="internal step of the dynamic plant")
    wheel_lag: float = _f(
        0.05, lo=0.0, hi=2.0, unit="s", doc="time constant of the wheel velocity loop (0: none)"
    )
    wheel_tracking_error: float = _f(
        0.03,
        lo=0.0,
        hi=0.5,
        doc="fraction of the commanded velocity the wheel loop "
        "falls short of in steady state; seen by odometry",
    )
    wheel_acceleration_limit: float = _f(
        4.0, lo=0.0, hi=1000.0, unit="m/s^2", doc="largest wheel acceleration (0: unlimited)"
    )
    body_stiffness: float = _f(
        12000.0,
        lo=0.0,
        hi=1e7,
        unit="N/m",
        doc="servo stiffness holding c on its command (0: rigid)",
    )
    body_damping: float = _f(560.0, lo=0.0, hi=1e6, unit="N s/m", doc="servo damping")
    body_force_limit: float = _f(
        300.0, lo=0.0, hi=1e5, unit="N", doc="largest servo force per axis (0: unlimited)"
    )
    slip: float = _f(0.02, lo=0.0, hi=0.5, doc="fraction of wheel velocity lost to slip")
    slip_noise: float = _f(
        0.005, lo=0.0, hi=1.0, unit="m/s", doc="std of the random ground velocity added by slip"
    )
    encoder_noise: float = _f(
        0.0005, lo=0.0, hi=0.1, unit="m", doc="std of the noise on the measured body offset c - b"
    )


@dataclass(frozen=True)
class MujocoConfig:
    """The MuJoCo plant (``sim.kind: mujoco``, optional extra ``[mujoco]``): its geometry,
    wheel and hip servos, contacts and sensors (``pepper_mpc/sim/mujoco.py``; README table)."""

    dt: float = _f(0.002, lo=1e-4, hi=0.01, unit="s", doc="MuJoCo time step")
    hip_height: float = _f(
        0.33, lo=0.0, lo_open=True, hi=10.0, unit="m", doc="height of the two-axis hip pivot"
    )
    base_radius: float = _f(
        0.21, lo=0.01, hi=5.0, unit="m", doc="radius of the base's solid cylinder (inertia)"
    )
    body_radius: float = _f(
        0.15, lo=0.01, hi=5.0, unit="m", doc="radius of the upper body's cylinder (inertia)"
    )
    body_length: float = _f(
        0.6, lo=0.01, hi=10.0, unit="m", doc="length of the upper body's cylinder (inertia)"
    )
    wheel_radius: float = _f(0.07, lo=0.005, hi=1.0, unit="m", doc="radius of the wheel spheres")
    wheel_gain: float = _f(
        1500.0, lo=0.0, lo_open=True, hi=1e6, unit="N s/m", doc="wheel velocity servo gain"
    )
    wheel_lag: float = _f(
        0.01, lo=0.0, hi=1.0, unit="s", doc="first-order lag of the wheel speed command (0: none)"
    )
    wheel_force_limit: float = _f(
        100.0, lo=0.0, lo_open=True, hi=1e5, unit="N", doc="largest drive force of one wheel"
    )
    friction: float = _f(
        0.8, lo=0.0, hi=5.0, doc="wheel-floor friction: drive force <= friction x normal force"
    )
    hip_stiffness: float = _f(
        2000.0, lo=0.0, lo_open=True, hi=1e7, unit="N m/rad", doc="hip position servo gain"
    )
    hip_damping: float = _f(100.0, lo=0.0, hi=1e6, unit="N m s/rad", doc="hip servo damping")
    hip_torque_limit: float = _f(
        120.0, lo=0.0, lo_open=True, hi=1e5, unit="N m", doc="largest hip torque per axis"
    )
    gravity_compensation: bool = True
    contact_timeconst: float = _f(
        0.005, lo=1e-4, hi=0.1, unit="s", doc="time constant of the wheel contacts (solref)"
    )
    encoder_noise: float = _f(
        0.001, lo=0.0, hi=0.1, unit="rad", doc="std of the noise on the hip encoders"
    )


@dataclass(frozen=True)
class PathConfig:
    """A reference path saved with a preset: waypoints (m), speed (m/s), closed loop or not."""

    waypoints: tuple[tuple[float, float], ...] = ((0.0, 0.0), (1.0, 0.0))
    speed: float = _f(0.5, lo=0.0, hi=10.0, unit="m/s")
    closed: bool = False


@dataclass(frozen=True)
class Config:
    """A whole preset."""

    robot: RobotConfig = field(default_factory=RobotConfig)
    weights: WeightsConfig = field(default_factory=WeightsConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    limits: LimitsConfig = field(default_factory=LimitsConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    mujoco: MujocoConfig = field(default_factory=MujocoConfig)
    path: PathConfig | None = None


SECTIONS: dict[str, type] = {
    "robot": RobotConfig,
    "weights": WeightsConfig,
    "controller": ControllerConfig,
    "limits": LimitsConfig,
    "sim": SimConfig,
    "mujoco": MujocoConfig,
}


# ----------------------------------------------------------------------------- coercion


def parse_float(value: Any, key: str, source: str = "") -> float:
    """A finite float from a YAML value: int, float, or a string spelling a number."""
    if isinstance(value, bool):
        raise ConfigError(f"expected a number, got a boolean ({value!r})", key, source)
    try:
        if isinstance(value, (int, float)):
            number = float(value)
        elif isinstance(value, str) and len(value) <= 64 and _FLOAT_RE.match(value.strip()):
            number = float(value.strip())
        else:
            raise ConfigError(f"expected a number, got {describe(value)}", key, source)
    except OverflowError:  # an int beyond the float range (a 400-digit integer)
        raise ConfigError(f"too large for a number, got {describe(value)}", key, source) from None
    if not math.isfinite(number):
        raise ConfigError(f"must be a finite number, got {describe(value)}", key, source)
    return number


def _parse_int(value: Any, key: str, source: str) -> int:
    if isinstance(value, bool):
        raise ConfigError(f"expected an integer, got a boolean ({value!r})", key, source)
    if isinstance(value, int):
        return value
    if isinstance(value, float) and math.isfinite(value) and value.is_integer():
        return int(value)
    if isinstance(value, str) and len(value) <= 64 and re.fullmatch(r"[+-]?\d+", value.strip()):
        return int(value.strip())
    raise ConfigError(f"expected an integer, got {describe(value)}", key, source)


#: Longest text of a value quoted in a message (characters).
DESCRIBE_CHARS = 40


def describe(value: Any) -> str:
    """A short description of a value for a message, of bounded size whatever the value.

    Containers are described by their type and size, never printed; text and numbers are
    quoted up to :data:`DESCRIBE_CHARS` characters (computed from a prefix, never from the
    whole value's ``repr``).
    """
    if isinstance(value, bool) or value is None:
        return repr(value)
    if isinstance(value, int):
        digits = len(str(abs(value))) if abs(value) < 10**DESCRIBE_CHARS else None
        if digits is None:  # len(str(n)) is itself slow for huge n: count bits instead
            digits = int(abs(value).bit_length() * math.log10(2)) + 1
            return f"an integer of about {digits} digits"
        return f"int {value}"
    if isinstance(value, float):
        return f"float {value!r}"
    if isinstance(value, str):
        head = repr(value[: DESCRIBE_CHARS + 1])
        if len(value) > DESCRIBE_CHARS or len(head) > DESCRIBE_CHARS + 2:
            return f"str {repr(value[: DESCRIBE_CHARS - 3])[:-1]}...' ({len(value)} characters)"
        return f"str {head}"
    if isinstance(value, dict):
        return f"a mapping of {len(value)} key{'s' if len(value) != 1 else ''}"
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)} item{'s' if len(value) != 1 else ''}"
    return f"a value of type {type(value).__name__}"


def _describe_number(number: float | int) -> str:
    return describe(number).removeprefix("int ").removeprefix("float ")


def _check_range(number: float, meta: Any, key: str, source: str, unit: str = "") -> None:
    lo, hi = meta.get("lo"), meta.get("hi")
    suffix = f" {unit}" if unit else ""
    got = _describe_number(number)
    if lo is not None:
        if meta.get("lo_open") and not number > lo:
            raise ConfigError(f"must be > {lo}{suffix}, got {got}", key, source)
        if not meta.get("lo_open") and not number >= lo:
            raise ConfigError(f"must be >= {lo}{suffix}, got {got}", key, source)
    if hi is not None and not number <= hi:
        raise ConfigError(f"must be <= {hi}{suffix}, got {got}", key, source)


def _coerce_field(fld: dataclasses.Field, hint: Any, value: Any, key: str, source: str) -> Any:
    meta = fld.metadata
    if get_origin(hint) is Literal:
        choices = get_args(hint)
        if not isinstance(value, str) or value not in choices:
            raise ConfigError(
                f"must be one of {', '.join(choices)}, got {describe(value)}", key, source
            )
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"expected true or false, got {describe(value)}", key, source)
        return value
    if hint is int:
        number = _parse_int(value, key, source)
        _check_range(number, meta, key, source, meta.get("unit", ""))
        if meta.get("even") and number % 2:
            raise ConfigError(f"must be even, got {number}", key, source)
        return number
    if hint is float:
        number = parse_float(value, key, source)
        _check_range(number, meta, key, source, meta.get("unit", ""))
        return number
    raise TypeError(f"unsupported field type {hint!r} for {key}")  # a bug, not bad input


def key_text(name: Any) -> str:
    """A key as shown in a message: bounded, whatever the file holds."""
    text = name if isinstance(name, str) else describe(name)
    return text if len(text) <= DESCRIBE_CHARS else text[: DESCRIBE_CHARS - 3] + "..."


class _Problems:
    """Collects the errors of one file so that all of them are reported (up to a bound)."""

    def __init__(self) -> None:
        self.errors: list[ConfigError] = []

    def add(self, error: ConfigError) -> None:
        self.errors.extend(error.errors if isinstance(error, ConfigErrors) else [error])
        if len(self.errors) > MAX_REPORTED_ERRORS:  # enough to say: stop looking
            self.raise_if_any()

    def raise_if_any(self) -> None:
        if len(self.errors) == 1:
            raise self.errors[0]
        if self.errors:
            raise ConfigErrors(self.errors)


def _build_section(cls: type, data: Any, prefix: str, source: str) -> Any:
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"expected a mapping of keys, got {describe(data)}", prefix, source)
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    problems = _Problems()
    values = {}
    for name, value in data.items():
        key = f"{prefix}.{key_text(name)}"
        if not isinstance(name, str) or name not in fields:
            problems.add(ConfigError(f"unknown key (known: {', '.join(fields)})", key, source))
            continue
        try:
            values[name] = _coerce_field(fields[name], hints[name], value, key, source)
        except ConfigError as exc:
            problems.add(exc)
    problems.raise_if_any()
    return cls(**values)


#: Keys of a path, in a preset's ``path:`` section and in a ``--path`` file alike.
PATH_KEYS = ("waypoints", "speed", "closed")
#: Keys only a ``--path`` file accepts (read by ``reference.Scenario.from_dict``).
RUN_PATH_KEYS = ("duration", "pushes")
#: Why a preset's path has no duration and no pushes.
PRESET_PATH_NOTE = (
    "duration and pushes belong to a --path file only: a preset's path is the one the "
    "dashboard follows, with no end (it holds at the last waypoint, or laps a closed path) "
    "and its pushes come from the page"
)


def parse_path(
    data: Any, source: str = "", prefix: str = "path", run_keys: bool = False
) -> PathConfig:
    """Validate a path mapping ``{waypoints: [[x, y], ...], speed: v, closed: bool}``.

    Args:
        prefix: dotted key of the mapping (``"path"`` in a preset, ``""`` for a file).
        run_keys: the caller reads :data:`RUN_PATH_KEYS` itself (a ``--path`` file), so
            they are accepted and named in the unknown-key message; otherwise (a preset's
            ``path:``) the message says why they are not accepted.
    """
    if not isinstance(data, dict):
        raise ConfigError(
            f"expected a mapping with waypoints and speed, got {describe(data)}", prefix, source
        )
    known = PATH_KEYS + RUN_PATH_KEYS if run_keys else PATH_KEYS
    for name in data:
        if name not in known:
            note = "" if run_keys else f"; {PRESET_PATH_NOTE}"
            raise ConfigError(
                f"unknown key (known: {', '.join(sorted(known))}){note}",
                f"{prefix}.{key_text(name)}" if prefix else key_text(name),
                source,
            )
    key = f"{prefix}.waypoints" if prefix else "waypoints"
    raw = data.get("waypoints")
    if not isinstance(raw, list) or not raw:
        raise ConfigError("expected a non-empty list of [x, y] pairs", key, source)
    if len(raw) > MAX_WAYPOINTS:
        raise ConfigError(f"at most {MAX_WAYPOINTS} waypoints, got {len(raw)}", key, source)
    points = []
    for i, point in enumerate(raw):
        if not isinstance(point, (list, tuple)) or len(point) != 2:
            raise ConfigError(
                f"waypoint {i} must be a pair [x, y], got {describe(point)}", key, source
            )
        xy = tuple(parse_float(v, f"{key}[{i}]", source) for v in point)
        if max(abs(xy[0]), abs(xy[1])) > 1e4:
            raise ConfigError(f"waypoint {i} is more than 10 km away", key, source)
        points.append(xy)
    speed_key = f"{prefix}.speed" if prefix else "speed"
    if "speed" not in data:
        raise ConfigError("missing (m/s)", speed_key, source)
    fields = {f.name: f for f in dataclasses.fields(PathConfig)}
    speed = parse_float(data["speed"], speed_key, source)
    _check_range(speed, fields["speed"].metadata, speed_key, source, "m/s")
    closed = data.get("closed", False)
    if not isinstance(closed, bool):
        raise ConfigError(
            f"expected true or false, got {describe(closed)}",
            f"{prefix}.closed" if prefix else "closed",
            source,
        )
    return PathConfig(waypoints=tuple(points), speed=speed, closed=closed)


def config_from_dict(data: Any, source: str = "", base: Config | None = None) -> Config:
    """Build a :class:`Config` from a parsed YAML mapping, on top of ``base`` (default preset).

    Keys absent from ``data`` keep ``base``'s values. Raises :class:`ConfigError`.
    """
    base = base if base is not None else default_config()
    if data is None:
        data = {}
    if not isinstance(data, dict):
        kind = f"{type(data).__name__} of {len(data)} characters" if isinstance(data, str) else None
        raise ConfigError(  # the file is not a preset: describe it, never quote it
            f"a preset must be a mapping of sections, got {kind or describe(data)}", "", source
        )
    known = list(SECTIONS) + ["path"]
    problems = _Problems()
    for name in data:
        if not isinstance(name, str) or name not in known:
            problems.add(
                ConfigError(f"unknown section (known: {', '.join(known)})", key_text(name), source)
            )
    changes: dict[str, Any] = {}
    for name, cls in SECTIONS.items():
        if name in data:
            merged = dataclasses.asdict(getattr(base, name))
            section = data[name]
            if section is not None and not isinstance(section, dict):
                problems.add(
                    ConfigError(
                        f"expected a mapping of keys, got {describe(section)}", name, source
                    )
                )
                continue
            merged.update(section or {})
            try:
                changes[name] = _build_section(cls, merged, name, source)
            except ConfigError as exc:
                problems.add(exc)
    if "path" in data:
        try:
            changes["path"] = None if data["path"] is None else parse_path(data["path"], source)
        except ConfigError as exc:
            problems.add(exc)
    problems.raise_if_any()
    return dataclasses.replace(base, **changes)


def config_to_dict(config: Config) -> dict[str, Any]:
    """Plain-data form of a configuration, sections and keys in declaration order."""
    out: dict[str, Any] = {}
    for name in SECTIONS:
        out[name] = dataclasses.asdict(getattr(config, name))
    if config.path is not None:
        out["path"] = {
            "waypoints": [[float(x), float(y)] for x, y in config.path.waypoints],
            "speed": config.path.speed,
            "closed": config.path.closed,
        }
    return out


# ----------------------------------------------------------------------------- YAML


class _Refused(yaml.MarkedYAMLError):
    """YAML that parses but that presets and path files do not accept."""


class StrictLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` (no tags that construct objects) that also refuses, at parse time:

    * anchors and aliases (``&a``, ``*a``): presets and path files never need them, and
      nested aliases expand exponentially (a 574-byte file makes gigabytes of values);
    * a key given twice in one mapping (PyYAML keeps the last silently).
    """

    def compose_node(self, parent, index):
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent):
            raise _Refused(
                problem="YAML aliases (*name) are not accepted", problem_mark=event.start_mark
            )
        if getattr(event, "anchor", None) is not None:
            raise _Refused(
                problem="YAML anchors (&name) are not accepted", problem_mark=event.start_mark
            )
        return super().compose_node(parent, index)

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            first: dict[Any, int] = {}
            for key_node, _value in node.value:
                if not isinstance(key_node, yaml.ScalarNode):
                    continue  # a complex key: construct_mapping refuses it (unhashable)
                key = self.construct_object(key_node, deep=deep)
                line = key_node.start_mark.line + 1
                try:
                    if key in first:
                        raise _Refused(
                            problem=f"duplicate key '{key_text(key)}' (first at line {first[key]})",
                            problem_mark=key_node.start_mark,
                        )
                    first[key] = line
                except TypeError:
                    continue  # unhashable: refused by PyYAML itself below
        return super().construct_mapping(node, deep=deep)


def safe_yaml_load(text: str | bytes, source: str = "") -> Any:
    """Parse YAML with :class:`StrictLoader`; every error becomes a :class:`ConfigError`
    whose message has the line and column, and never the file's content."""
    if isinstance(text, bytes):
        if len(text) > MAX_PRESET_BYTES:
            raise ConfigError(f"file larger than {MAX_PRESET_BYTES} bytes", "", source)
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ConfigError(f"not UTF-8 text ({exc.reason})", "", source) from None
    if len(text) > MAX_PRESET_BYTES:
        raise ConfigError(f"file larger than {MAX_PRESET_BYTES} bytes", "", source)
    try:
        return yaml.load(text, Loader=StrictLoader)  # StrictLoader is a SafeLoader
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        kind = "refused YAML" if isinstance(exc, _Refused) else "malformed YAML"
        raise ConfigError(f"{kind}{where}: {_bounded(problem)}", "", source) from None
    except (ValueError, TypeError, RecursionError) as exc:  # e.g. int overflow in a tag
        problem = f"{type(exc).__name__}: {_bounded(str(exc))}"
        raise ConfigError(f"malformed YAML: {problem}", "", source) from None


def _bounded(text: str, limit: int = 120) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


#: What a file with no YAML document in it is told (the same rule for every reader).
EMPTY_FILE = "the file is empty (no settings; a preset of default values is written {})"


def parse_preset_file(data: bytes, source: str) -> Config:
    """A preset file's bytes: refused if larger than :data:`MAX_PRESET_BYTES` or empty
    (nothing but blanks and comments), else parsed and validated. ``validate``, ``run
    --preset FILE`` and the dashboard's uploads all read files through this."""
    if len(data) > MAX_PRESET_BYTES:
        raise ConfigError(f"file larger than {MAX_PRESET_BYTES} bytes", "", source)
    parsed = safe_yaml_load(data, source)
    if parsed is None:
        raise ConfigError(EMPTY_FILE, "", source)
    return config_from_dict(parsed, source)


def load_config_text(text: str | bytes, source: str = "") -> Config:
    """Parse and validate a preset given as YAML text."""
    return config_from_dict(safe_yaml_load(text, source), source)


def load_config(path: str | Path) -> Config:
    """Read and validate a preset file. Raises :class:`ConfigError` naming key and file.

    Only regular files are read, and at most :data:`MAX_PRESET_BYTES` of them (a FIFO or
    ``/dev/zero`` is refused unread); an empty file is refused (:func:`parse_preset_file`).
    """
    source = str(path)
    return parse_preset_file(read_regular_file(path, MAX_PRESET_BYTES, source), source)


def dump_config(config: Config, header: str = "") -> str:
    """YAML text of a configuration; deterministic, and ``load_config_text`` inverts it."""
    body = yaml.safe_dump(
        config_to_dict(config),
        sort_keys=False,
        default_flow_style=None,
        allow_unicode=True,
        width=100,
    )
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    return ("\n".join(lines) + "\n" if lines else "") + body


def save_config(config: Config, path: str | Path, header: str = "") -> None:
    """Write a preset (``files.py``'s rule: atomically for a regular file)."""
    write_text(path, dump_config(config, header))


def with_overrides(config: Config, assignments: list[str], source: str = "--set") -> Config:
    """Apply ``KEY=VALUE`` strings (dotted YAML paths, values parsed as YAML)."""
    data: dict[str, Any] = {}
    for text in assignments:
        if "=" not in text:
            raise ConfigError(f"expected KEY=VALUE, got {describe(text)}", "", source)
        key, raw = text.split("=", 1)
        key = key.strip()
        parts = key.split(".")
        if len(parts) != 2 or parts[0] not in SECTIONS or not parts[1]:
            raise ConfigError(
                f"unknown key (expected SECTION.KEY with SECTION one of {', '.join(SECTIONS)})",
                key,
                source,
            )
        value = safe_yaml_load(raw, source) if raw.strip() else None
        if value is None:
            raise ConfigError("missing value", key, source)
        data.setdefault(parts[0], {})[parts[1]] = value
    return config_from_dict(data, source, base=config)


# ----------------------------------------------------------------------------- presets


def configs_dir() -> Path:
    """The folder of shipped presets: the package data ``pepper_mpc/configs``.

    In the source tree that is a symlink to ``configs/`` at the top; a built wheel carries
    the files themselves (``pyproject.toml``'s package-data). Read through
    ``importlib.resources``, so an installed package finds its own copy, never a source tree.
    """
    folder = resources.files("pepper_mpc") / "configs"
    if not isinstance(folder, Path):  # a zipped install: presets are read as files here
        raise RuntimeError(f"pepper_mpc is installed in an archive ({folder}); install it unzipped")
    return folder


def shipped_presets() -> dict[str, Path]:
    """Names and files of the shipped presets."""
    folder = configs_dir()
    return {p.stem: p for p in sorted(folder.glob("*.yaml"))}


_DEFAULT: Config | None = None


def default_config() -> Config:
    """The shipped ``default`` preset (equal to ``Config()``)."""
    global _DEFAULT
    if _DEFAULT is None:
        path = configs_dir() / "default.yaml"
        _DEFAULT = (
            config_from_dict(safe_yaml_load(path.read_bytes(), str(path)), str(path), base=Config())
            if path.exists()
            else Config()
        )
    return _DEFAULT


def resolve_preset(name_or_path: str) -> Config:
    """A preset argument: a file path if it has a ``/`` or ends in .yaml/.yml, else a name."""
    if "/" in name_or_path or name_or_path.endswith((".yaml", ".yml")):
        return load_config(name_or_path)
    presets = shipped_presets()
    if name_or_path not in presets:
        raise ConfigError(
            f"no shipped preset of that name (known: {', '.join(presets)})", "", name_or_path
        )
    return load_config(presets[name_or_path])
