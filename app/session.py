"""The dashboard's GUI-free session: configuration, path, lanes, presets, the loop thread.

Threads and data flow:

* Any thread (viser's callback pool, tests) calls the public methods. They validate a change
  with the library (``config_from_dict``; a refusal raises the library's ``ConfigError``) and
  record it under one lock: the *desired* configuration (a whole :class:`Config`, path
  included) and a queue of typed commands (:data:`Command`: reset, step, push, scheduled
  push, compare on/off).
* The loop thread owns the lanes (:class:`~app.lane.Lane`: a library ``ClosedLoop`` and its
  bounded histories). Between two control periods it takes the desired configuration and the
  queued commands and applies them whole (``match`` on the command's type): a new
  configuration retunes each lane's loop (``ClosedLoop.retune``), a new path re-projects the
  reference (``ClosedLoop.repath``), both re-plan the period about to run, so a change acts
  from the next period on. Nothing the GUI does touches a controller directly.
* After every period (and after every applied change, play/pause or speed change) the loop
  publishes an immutable :class:`~app.view.Snapshot` built by the pure functions of
  :mod:`app.view`. The 30 Hz frame thread reads snapshots only (:meth:`Session.frame`
  interpolates the robots' poses from the snapshot's own data).

The module is past 500 lines because the public methods (changes, commands, reads) and the
loop thread share one lock and one pending record: split, that invariant would be spread over
two files. A *lane*: the main lane always exists; compare mode adds a ghost lane with another
configuration on the same path and speed (each lane keeps its own period and horizon).
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import yaml

from pepper_mpc.config import Config, PathConfig, config_from_dict, parse_path
from pepper_mpc.errors import ConfigError
from pepper_mpc.model import RobotState
from pepper_mpc.reference import Path
from pepper_mpc.scenarios import SCENARIOS, Scenario
from pepper_mpc.sim import SIMULATORS, Push
from pepper_mpc.solvers import available_backends

from .lane import Lane
from .security import RealTimeGuard
from .view import Snapshot, interpolate, path_line

#: Commands waiting for the loop; more are refused (a client flooding the server).
MAX_PENDING_COMMANDS = 256
#: Wall samples used for the real-time factor.
RTF_SAMPLES = 50
#: Latencies kept for the change-to-controller measurement.
LATENCY_SAMPLES = 200
#: Name of the dashboard's own default path in the scenario dropdown (a library scenario, so
#: that ``pepper-mpc run --scenario loop`` runs it too).
LOOP_SCENARIO = "loop"
#: That path: a closed 2.5 m x 2 m rectangle with sharp corners (``scenarios._loop``).
DASHBOARD_PATH = Scenario.named(LOOP_SCENARIO).path.to_config()
#: Shortest control period the dashboard runs (s): the page's slider minimum, enforced for
#: presets and uploads too (a horizon of 200 at 1 ms took minutes per period).
MIN_PERIOD = 0.02
#: Sim speeds accepted (times real time).
SIM_SPEED_RANGE = (0.05, 8.0)
#: Where clicks may put waypoints: the floor grid the scene draws, (x_min, x_max, y_min,
#: y_max) in m. A click near the horizon would otherwise land tens of metres away.
DRAW_AREA = (-4.75, 7.25, -5.0, 7.0)

# ----------------------------------------------------------------------------- commands


@dataclass(frozen=True)
class Reset:
    """Every lane back to the start of the path, at rest, time 0."""


@dataclass(frozen=True)
class Step:
    """One control period (while paused)."""


@dataclass(frozen=True)
class PushNow:
    """A push on every lane's upper body from now: ``force`` (N, world) for ``duration`` s."""

    duration: float
    force: tuple[float, float]


@dataclass(frozen=True)
class PushAt:
    """A scheduled push on every lane's plant clock (a scenario's)."""

    push: Push


@dataclass(frozen=True)
class Compare:
    """Start (``on``) or stop compare mode."""

    on: bool


Command = Reset | Step | PushNow | PushAt | Compare


def ground_point(
    ray_origin: tuple[float, float, float], ray_direction: tuple[float, float, float]
) -> np.ndarray | None:
    """Where a click's ray meets the ground z = 0, as (2,) m, or None if it misses."""
    oz, dz = float(ray_origin[2]), float(ray_direction[2])
    if dz >= -1e-9:
        return None
    t = -oz / dz
    point = np.array([ray_origin[0] + t * ray_direction[0], ray_origin[1] + t * ray_direction[1]])
    return point if np.isfinite(point).all() else None


def draw_refusal(point: np.ndarray | None) -> str:
    """Why a click's ground point cannot be a waypoint ("" if it can)."""
    x0, x1, y0, y1 = DRAW_AREA
    area = f"x {x0:g} to {x1:g} m, y {y0:g} to {y1:g} m (the floor grid)"
    if point is None:
        return f"That click missed the floor (the sky): click on the grid, {area}."
    x, y = float(point[0]), float(point[1])
    if not (x0 <= x <= x1 and y0 <= y <= y1):
        return f"({x:.1f}, {y:.1f}) m is outside the drawing area: {area}."
    return ""


# ----------------------------------------------------------------------------- session


@dataclass
class _Pending:
    """Changes recorded by callers, applied whole by the loop (guarded by Session._lock)."""

    config: Config
    version: int = 0
    ghost_config: Config | None = None
    ghost_preset: str = ""
    ghost_version: int = 0
    commands: deque = field(default_factory=lambda: deque())
    changed_at: float = 0.0


class Session:
    """The dashboard's backend. Thread-safe public methods; one loop thread owns the lanes.

    Args:
        config: initial configuration; its ``path`` (or :data:`DASHBOARD_PATH`) is followed.
        preset: name shown for it.
        playing: start playing.
    """

    def __init__(self, config: Config, preset: str = "default", playing: bool = True) -> None:
        if config.path is None:
            config = dataclasses.replace(config, path=DASHBOARD_PATH)
        self._check(config)
        self._lock = threading.Lock()  # guards _pending, _playing, _sim_speed, _snapshot
        self._lanes_lock = threading.Lock()  # guards the lanes against csv() readers
        self._step_requests = 0
        self._discontinuity = False
        self._wake = threading.Event()
        self._pending = _Pending(config=config)
        self._applied_version = 0
        self._applied_ghost_version = 0
        self._playing = playing
        self._sim_speed = 1.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._snapshot: Snapshot | None = None
        self._seq = 0
        self._message = ""
        self.preset = preset
        self.scenario = LOOP_SCENARIO  # the last scenario loaded (the dropdown shows it)
        self.config = config
        self.path = Path.from_config(config.path)
        self.main = Lane("main", config, self.path, preset)
        self.ghost: Lane | None = None
        self.missed_deadlines = 0
        self.realtime = RealTimeGuard()
        self._guard_message = ""
        self.latencies: deque[float] = deque(maxlen=LATENCY_SAMPLES)
        self._rtf: deque[tuple[float, float]] = deque(maxlen=RTF_SAMPLES)
        self._interval = config.controller.period
        self._listeners: list[Callable[[Snapshot], None]] = []
        self._published_run_state: tuple[bool, float] = (playing, 1.0)
        self._publish(advanced=False)

    # ----------------------------------------------------------------- validation

    @staticmethod
    def _check(config: Config) -> None:
        """Refuse what the library accepts but this machine cannot run."""
        if config.controller.solver not in available_backends():
            raise ConfigError(
                f"QP solver {config.controller.solver!r} is not installed "
                f"(available: {', '.join(available_backends())})",
                "controller.solver",
                "dashboard",
            )
        if config.controller.period < MIN_PERIOD:
            # The page's slider minimum: shorter periods cost more than real time here.
            raise ConfigError(
                f"the dashboard runs periods of at least {MIN_PERIOD} s, "
                f"got {config.controller.period}",
                "controller.period",
                "dashboard",
            )
        if config.sim.kind not in SIMULATORS:
            raise ConfigError(
                f"simulator {config.sim.kind!r} is not installed "
                f"(available: {', '.join(SIMULATORS)}; mujoco needs the [mujoco] extra)",
                "sim.kind",
                "dashboard",
            )
        if config.sim.kind == "mujoco":  # its MJCF's own checks (heights, stable servo rates)
            from pepper_mpc.sim.mujoco import check_config

            check_config(config)

    # ----------------------------------------------------------------- changes (any thread)

    def desired_config(self) -> Config:
        """The configuration the page shows: applied now or at the next period."""
        with self._lock:
            return self._pending.config

    def desired_ghost(self) -> tuple[Config | None, str]:
        with self._lock:
            return self._pending.ghost_config, self._pending.ghost_preset

    def update_config(self, changes: dict[str, Any], ghost: bool = False) -> Config:
        """Merge ``{section: {key: value}}`` into the desired configuration.

        Raises:
            ConfigError: the library refused the change (the message names the key).
        """
        with self._lock:
            base = self._pending.ghost_config if ghost else self._pending.config
            if base is None:
                raise ConfigError("compare mode is off", "compare", "dashboard")
            new = config_from_dict(changes, "dashboard", base=base)
            self._check(new)
            self._set_locked(new, ghost)
        self._wake.set()
        return new

    def set_config(self, config: Config, preset: str = "", ghost: bool = False) -> None:
        """Replace the whole desired configuration (a preset load). A preset without a path
        keeps the current path; the ghost always follows the main lane's path."""
        self._check(config)
        with self._lock:
            if config.path is None or ghost:
                config = dataclasses.replace(config, path=self._pending.config.path)
            self._set_locked(config, ghost)
            if ghost:
                self._pending.ghost_preset = preset or self._pending.ghost_preset
            elif preset:
                self.preset = preset
        self._wake.set()

    def _set_locked(self, config: Config, ghost: bool) -> None:
        p = self._pending
        if ghost:
            p.ghost_config = config
            p.ghost_version += 1
        else:
            p.config = config
            p.version += 1
        p.changed_at = time.perf_counter()

    def _path_change(self, make: Callable[[PathConfig], dict[str, Any]]) -> PathConfig:
        with self._lock:
            current = self._pending.config.path
            assert current is not None
            new = parse_path(make(current), "dashboard")
            self._set_locked(dataclasses.replace(self._pending.config, path=new), ghost=False)
        self._wake.set()
        return new

    def set_path(
        self, waypoints: list | np.ndarray, closed: bool | None = None, speed: float | None = None
    ) -> PathConfig:
        """A whole new path (validated by ``config.parse_path``)."""
        pts = [[float(x), float(y)] for x, y in np.asarray(waypoints, dtype=float).reshape(-1, 2)]
        return self._path_change(
            lambda p: {
                "waypoints": pts,
                "speed": p.speed if speed is None else speed,
                "closed": p.closed if closed is None else closed,
            }
        )

    def set_speed(self, speed: float) -> PathConfig:
        """Reference speed (m/s); the reference keeps its arc length, so it does not jump."""
        return self._path_change(
            lambda p: {
                "waypoints": [list(w) for w in p.waypoints],
                "speed": speed,
                "closed": p.closed,
            }
        )

    def add_waypoint(self, xy: np.ndarray | tuple[float, float]) -> PathConfig:
        point = [float(xy[0]), float(xy[1])]
        return self._path_change(
            lambda p: {
                "waypoints": [list(w) for w in p.waypoints] + [point],
                "speed": p.speed,
                "closed": p.closed,
            }
        )

    def undo_waypoint(self) -> PathConfig:
        """Drop the last waypoint (the first one always stays)."""
        return self._path_change(
            lambda p: {
                "waypoints": [list(w) for w in p.waypoints[:-1]] or [list(p.waypoints[0])],
                "speed": p.speed,
                "closed": p.closed and len(p.waypoints) > 3,
            }
        )

    def move_waypoint(self, index: int, xy: np.ndarray | tuple[float, float]) -> PathConfig:
        def make(p: PathConfig) -> dict[str, Any]:
            if not 0 <= index < len(p.waypoints):
                raise ConfigError(
                    f"no waypoint {index} (the path has {len(p.waypoints)})",
                    "waypoints",
                    "dashboard",
                )
            pts = [list(w) for w in p.waypoints]
            pts[index] = [float(xy[0]), float(xy[1])]
            return {"waypoints": pts, "speed": p.speed, "closed": p.closed}

        return self._path_change(make)

    def close_path(self, closed: bool = True) -> PathConfig:
        return self._path_change(
            lambda p: {
                "waypoints": [list(w) for w in p.waypoints],
                "speed": p.speed,
                "closed": bool(closed),
            }
        )

    def clear_path(self) -> PathConfig:
        """Start a new path at the main robot's reference point (draw from there)."""
        snap = self.snapshot()
        start = [float(v) for v in snap.main.reference]
        return self._path_change(
            lambda p: {"waypoints": [start], "speed": p.speed, "closed": False}
        )

    def start_path(self, xy: np.ndarray | tuple[float, float]) -> PathConfig:
        """A new open path from the main robot's reference point to ``xy`` (the first click
        of draw mode)."""
        start = [float(v) for v in self.snapshot().main.reference]
        point = [float(xy[0]), float(xy[1])]
        return self._path_change(
            lambda p: {"waypoints": [start, point], "speed": p.speed, "closed": False}
        )

    def _command(self, command: Command) -> None:
        with self._lock:
            if len(self._pending.commands) >= MAX_PENDING_COMMANDS:
                raise ConfigError("too many pending commands; try again", "", "dashboard")
            self._pending.commands.append(command)
        self._wake.set()

    def play(self) -> None:
        with self._lock:
            self._playing = True
        if self._message and self._message == self._guard_message:
            self._message = ""  # the real-time guard's pause: the user plays again
        self._wake.set()

    def pause(self) -> None:
        with self._lock:
            self._playing = False
        self._wake.set()

    @property
    def playing(self) -> bool:
        with self._lock:
            return self._playing

    def step(self) -> None:
        """One control period (when paused)."""
        self._command(Step())

    def reset(self) -> None:
        """Every lane back to the start of the path, at rest, time 0."""
        self._command(Reset())

    def set_sim_speed(self, factor: float) -> None:
        """Simulated seconds per wall second."""
        if not (math.isfinite(factor) and SIM_SPEED_RANGE[0] <= factor <= SIM_SPEED_RANGE[1]):
            raise ConfigError(
                f"must be in [{SIM_SPEED_RANGE[0]}, {SIM_SPEED_RANGE[1]}], got {factor}",
                "sim speed",
                "dashboard",
            )
        with self._lock:
            self._sim_speed = float(factor)
        self._wake.set()

    def push(self, direction_deg: float, strength: float, duration: float = 0.2) -> None:
        """A push on the upper body of every lane: ``strength`` N toward ``direction_deg``
        (world, counter-clockwise from +x) for ``duration`` s (the dynamic plant feels it)."""
        if not (math.isfinite(strength) and 0.0 <= strength <= 1e4):
            raise ConfigError(f"must be in [0, 10000] N, got {strength}", "push", "dashboard")
        if not (math.isfinite(duration) and 0.0 < duration <= 10.0):
            raise ConfigError(f"must be in (0, 10] s, got {duration}", "push", "dashboard")
        a = math.radians(direction_deg)
        self._command(PushNow(duration, (strength * math.cos(a), strength * math.sin(a))))

    def load_scenario(self, name: str) -> None:
        """Follow a named scenario's path from its start (its pushes too, on the dynamic plant);
        :data:`LOOP_SCENARIO` is the dashboard's own closed loop."""
        if name not in scenario_names():
            raise ConfigError(
                f"unknown scenario (known: {', '.join(scenario_names())})", "--scenario"
            )
        if name == LOOP_SCENARIO:
            path, pushes = DASHBOARD_PATH, ()
        else:
            scenario = Scenario.named(name)
            path, pushes = scenario.path.to_config(), scenario.pushes
        self.scenario = name
        with self._lock:
            self._set_locked(dataclasses.replace(self._pending.config, path=path), ghost=False)
            self._pending.commands.append(Reset())
            for push in pushes:
                self._pending.commands.append(PushAt(push))
        self._wake.set()

    def set_compare(self, config: Config | None, preset: str = "") -> None:
        """Start compare mode with a ghost lane under ``config`` (from the main robot's
        current state), or stop it (None)."""
        if config is not None:
            self._check(config)
        with self._lock:
            if config is not None:
                config = dataclasses.replace(config, path=self._pending.config.path)
            self._pending.ghost_config = config
            self._pending.ghost_preset = preset
            self._pending.ghost_version += 1
            self._pending.commands.append(Compare(config is not None))
        self._wake.set()

    # ----------------------------------------------------------------- reads (any thread)

    def snapshot(self) -> Snapshot:
        """The last published snapshot."""
        with self._lock:
            assert self._snapshot is not None
            return self._snapshot

    def frame(self, now: float | None = None) -> Snapshot:
        """The last snapshot with the robots' poses interpolated between the last two periods
        (the robots are drawn one period late, moving smoothly)."""
        return interpolate(self.snapshot(), time.monotonic() if now is None else now)

    def csv(self, ghost: bool = False) -> str:
        """The run so far (last :data:`HISTORY_ROWS` periods) in the command line's CSV."""
        with self._lanes_lock:  # the loop mutates rows only under this lock
            lane = self.ghost if ghost else self.main
            if lane is None:
                raise ConfigError("compare mode is off", "compare", "dashboard")
            return lane.csv()

    def path_yaml(self) -> str:
        """The current path in the ``pepper-mpc run --path FILE`` format."""
        path = self.desired_config().path
        assert path is not None
        data = {
            "waypoints": [[float(x), float(y)] for x, y in path.waypoints],
            "speed": float(path.speed),
            "closed": bool(path.closed),
        }
        header = "# pepper-mpc path, exported by the dashboard: pepper-mpc run --path FILE\n"
        return header + yaml.safe_dump(data, sort_keys=False, default_flow_style=None)

    def add_listener(self, callback: Callable[[Snapshot], None]) -> None:
        """Called (from the loop thread) after each publication; must be quick."""
        self._listeners.append(callback)

    # ----------------------------------------------------------------- loop thread

    def start(self) -> None:
        """Start the loop thread (idempotent)."""
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="pepper-mpc-loop", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the loop thread and wait for it."""
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None

    def step_once(self) -> None:
        """Apply pending changes, run one period, publish (for tests; loop not started)."""
        self._apply_pending()
        self._step_requests = 0
        self._advance()
        self._publish(advanced=True)

    def apply_pending(self) -> None:
        """Apply pending changes without running a period (for tests; loop not started)."""
        if self._apply_pending_and_steps():
            self._publish(advanced=False)

    def _run(self) -> None:
        deadline = time.monotonic()
        was_playing = False
        while not self._stop.is_set():
            if self._apply_pending_and_steps():
                self._publish(advanced=False)
            with self._lock:
                playing, speed = self._playing, self._sim_speed
            interval = self.config.controller.period / speed
            now = time.monotonic()
            if playing and not was_playing:
                deadline = now
            if playing != was_playing:
                self._publish(advanced=False)  # the page shows Play/Pause from the snapshot
            was_playing = playing
            if playing and now >= deadline:
                work_start = now
                self._advance(interruptible=True)
                self._interval = interval
                self._publish(advanced=True)
                deadline += interval
                now = time.monotonic()
                if now > deadline:
                    # The period's work overran its wall budget: count it, do not catch up.
                    self.missed_deadlines += 1
                    deadline = now
                # Rest so that the server's threads run (security.RealTimeGuard).
                rest, too_slow = self.realtime.after_period(now - work_start)
                deadline = max(deadline, now + rest)
                if too_slow:
                    with self._lock:
                        self._playing = False
                    self._message = self._guard_message = self.realtime.pause_message()
                    self.realtime.reset()
                    self._publish(advanced=False)
            self._wake.wait(max(0.0, deadline - now) if playing else 0.1)
            self._wake.clear()

    def _apply_pending_and_steps(self) -> bool:
        changed = self._apply_pending()
        steps, self._step_requests = self._step_requests, 0
        for _ in range(steps):
            self._advance()
        return changed or steps > 0 or self._run_state_changed()

    def _run_state_changed(self) -> bool:
        """Whether play/pause or the sim speed changed since the last publication: then the
        page must show it at once (the loop publishes), and the real-time factor starts a new
        window (a paused stretch, or another speed, must not count in it)."""
        with self._lock:
            state = (self._playing, self._sim_speed)
        if state == self._published_run_state:
            return False
        self._rtf.clear()
        return True

    def _apply_pending(self) -> bool:
        """Apply the desired configuration and the queued commands (loop thread). Returns
        whether anything changed."""
        with self._lock:
            p = self._pending
            version, config = p.version, p.config
            ghost_version, ghost_config, ghost_preset = (
                p.ghost_version,
                p.ghost_config,
                p.ghost_preset,
            )
            commands = list(p.commands)
            p.commands.clear()
            changed_at = p.changed_at
        changed = False
        if version != self._applied_version:
            self._apply_config(config)
            self._applied_version = version
            self.latencies.append(time.perf_counter() - changed_at)
            changed = True
        for command in commands:
            self._execute(command, ghost_config, ghost_preset)
            changed = True
        if ghost_version != self._applied_ghost_version:
            with self._lanes_lock:
                ghost = self.ghost
                if ghost is not None and ghost_config is not None:
                    if _without_path(ghost_config) != _without_path(ghost.config):
                        self._guard(lambda: ghost.reconfigure(ghost_config), "compare")
                    ghost.preset = ghost_preset
            self._applied_ghost_version = ghost_version
            self.latencies.append(time.perf_counter() - changed_at)
            changed = True
        return changed

    def _guard(self, action: Callable[[], None], what: str) -> None:
        try:
            action()
            if self._message.startswith(f"{what}: not applied"):
                self._message = ""  # a later change of the same kind went through
        except Exception as exc:  # noqa: BLE001 - shown in the page; the loop goes on
            self._message = f"{what}: not applied ({type(exc).__name__}: {exc})"

    def _apply_config(self, config: Config) -> None:
        with self._lanes_lock:
            if config.path != self.config.path:
                new_path = Path.from_config(config.path)
                for lane in (self.main, self.ghost):
                    if lane is not None:
                        lane.repath(new_path)
                self.path = new_path
            if _without_path(config) != _without_path(self.main.config):
                self._guard(lambda: self.main.reconfigure(config), "configuration")
            loop = self.main.loop
            loop.config = dataclasses.replace(loop.config, path=config.path)
            self.config = loop.config

    def _execute(self, command: Command, ghost_config: Config | None, ghost_preset: str) -> None:
        with self._lanes_lock:
            lanes = [lane for lane in (self.main, self.ghost) if lane is not None]
            match command:
                case Reset():
                    for lane in lanes:
                        lane.restart(self.path)
                    self._rtf.clear()
                    self._discontinuity = True
                case Step():
                    self._step_requests += 1
                case PushNow(duration=duration, force=force):
                    for lane in lanes:
                        lane.push(duration, force)
                case PushAt(push=push):
                    for lane in lanes:
                        lane.add_push(push)
                case Compare(on=True) if ghost_config is not None:
                    self._discontinuity = True
                    self._start_ghost(ghost_config, ghost_preset)
                case Compare():
                    self._discontinuity = True
                    self.ghost = None

    def _start_ghost(self, ghost_config: Config, ghost_preset: str) -> None:
        """The ghost lane from the main robot's true state and reference point (lanes lock)."""
        truth = self.main.simulator.truth()
        start = RobotState(
            base=np.array(truth.base),
            body=np.array(truth.body),
            yaw=truth.yaw,
            yaw_rate=truth.yaw_rate,
        )
        config = dataclasses.replace(ghost_config, path=self.config.path)
        try:
            ghost = Lane("ghost", config, self.path, ghost_preset, start, self.main.s)
            ghost.fork_from(self.main)
            self.ghost = ghost
        except Exception as exc:  # noqa: BLE001 - shown in the page
            self._message = f"compare: not started ({type(exc).__name__}: {exc})"
            self.ghost = None
            with self._lock:
                self._pending.ghost_config = None

    def _advance(self, interruptible: bool = False) -> None:
        """One period of the main lane, and of the ghost until it has caught up.

        ``interruptible`` (the playing loop): a Pause or a queued command (Reset) stops the
        ghost's catch-up between two of its periods (it catches up at the next period), so
        that they act after one period of one lane rather than after the whole catch-up.
        """
        with self._lanes_lock:  # rows and plans change here; csv() takes the lock too
            self.main.advance()
            if self.ghost is not None:
                while self.ghost.t + 1e-9 < self.main.t:
                    if interruptible and self._interrupted():
                        break
                    self.ghost.advance()
            self._rtf.append((time.monotonic(), self.main.t))

    def _interrupted(self) -> bool:
        with self._lock:
            return not self._playing or bool(self._pending.commands)

    def real_time_factor(self) -> float:
        """Simulated seconds per wall second over the last :data:`RTF_SAMPLES` periods."""
        if len(self._rtf) < 2:
            return 0.0
        (w0, s0), (w1, s1) = self._rtf[0], self._rtf[-1]
        return (s1 - s0) / (w1 - w0) if w1 > w0 else 0.0

    def _publish(self, advanced: bool = True) -> None:
        """Build and publish a snapshot (loop thread). After a period, the previous pose is
        the start of the interpolation; after a mere change the interpolation goes on."""
        prev = self._snapshot
        with self._lanes_lock:
            main = self.main.view()
            ghost = self.ghost.view() if self.ghost is not None else None
        numbers = dataclasses.replace(
            main.numbers, rtf=self.real_time_factor(), missed_deadlines=self.missed_deadlines
        )
        main = dataclasses.replace(main, numbers=numbers)
        path = self.path
        line = path_line(path.waypoints, path.closed)
        ghost_plots = None
        if ghost is not None and ghost.plots is not None and len(ghost.plots.t) >= 2:
            if main.plots is not None:  # on the main lane's time axis (equal when T is)
                ghost_plots = ghost.plots.sampled_at(main.plots.t)
        published = time.monotonic()
        prev_main = prev_ghost = None
        if prev is not None and not self._discontinuity:
            if advanced:
                prev_main = prev.main.pose
                prev_ghost = prev.ghost.pose if prev.ghost is not None else None
            else:
                published, prev_main, prev_ghost = prev.published, prev.prev_main, prev.prev_ghost
        self._discontinuity = False
        with self._lock:
            self._seq += 1
            self._published_run_state = (self._playing, self._sim_speed)
            snap = Snapshot(
                seq=self._seq,
                config_version=self._applied_version,
                time=self.main.t,
                playing=self._playing,
                sim_speed=self._sim_speed,
                config=self.config,
                path_waypoints=np.array(path.waypoints),
                path_closed=path.closed,
                path_line=np.array(line),
                main=main,
                ghost=ghost,
                message=self._message,
                lag=self.realtime.lag_message(
                    numbers.rtf, self._sim_speed, len(self._rtf) if self._playing else 0
                ),
                published=published,
                interval=self._interval,
                prev_main=prev_main,
                prev_ghost=prev_ghost if ghost is not None else None,
                ghost_plots=ghost_plots,
            )
            self._snapshot = snap
        for listener in self._listeners:
            listener(snap)


def _without_path(config: Config) -> Config:
    return dataclasses.replace(config, path=None)


def scenario_names() -> list[str]:
    """The dashboard's loop and the library's named scenarios."""
    return [LOOP_SCENARIO, *(name for name in SCENARIOS if name != LOOP_SCENARIO)]
