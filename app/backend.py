"""The dashboard's GUI-free session: configuration, path, lanes, presets, the loop thread.

Threads and data flow:

* Any thread (viser's callback pool, tests) calls the public methods. They validate a change
  with the library (``config_from_dict``; a refusal raises the library's ``ConfigError``) and
  record it under one lock: the *desired* configuration (a whole :class:`Config`, path
  included) and a queue of commands (reset, step, push, scenario, compare on/off).
* The loop thread owns everything else. Between two control periods it takes the desired
  configuration and the queued commands and applies them whole: a new configuration rebuilds
  the controller (and the simulator, from the current true state, when the robot or the plant
  changed); a new path restarts the reference at ``Path.project`` of the current reference
  point; a new speed keeps the arc length. It then re-plans the period about to run, so a
  change acts from the next period on. Nothing the GUI does touches the controller directly.
* After every period (and after every applied change) the loop publishes an immutable
  :class:`Snapshot`: everything the scene and the panel draw, already computed.
  :meth:`Session.frame` interpolates the robot's pose between the last two periods so that a
  30 Hz scene moves smoothly with a 10 Hz controller.

A *lane* is one controller + one simulator + its reference arc length and its bounded
histories. The main lane always exists; compare mode adds a ghost lane with another
configuration on the same path and speed (each lane keeps its own period and horizon).

The reference moves by arc length: each period ``s += speed * T`` and the window is
``Path.window_at(s, N, speed * T)``.
"""

from __future__ import annotations

import copy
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
from pepper_mpc.controller import FAILURE_STATUSES, Controller, Plan
from pepper_mpc.errors import ConfigError
from pepper_mpc.geometry import (
    circle_points,
    octagon_half_widths,
    octagon_ratio,
    octagon_vertices,
    rectangle_vertices,
    support_margin,
    triangle_vertices,
)
from pepper_mpc.model import Command, RobotState
from pepper_mpc.reference import Path, ReferenceWindow
from pepper_mpc.runner import COLUMNS, csv_text, row_values
from pepper_mpc.scenarios import SCENARIOS, Scenario
from pepper_mpc.sim import SIMULATORS, PlantState, Push, Simulator, make_simulator
from pepper_mpc.solvers import available_backends

from .robot_mesh import RobotPose, quat_about, robot_pose
from .security import RealTimeGuard

#: CSV rows kept per lane: 20 minutes at T = 0.1 s. Older rows are dropped.
HISTORY_ROWS = 12_000
#: Points of the base and CoP trails.
TRAIL_POINTS = 240
#: Rows in the live plots' rolling window.
PLOT_ROWS = 200
#: Commands waiting for the loop; more are refused (a client flooding the server).
MAX_PENDING_COMMANDS = 256
#: Wall samples used for the real-time factor.
RTF_SAMPLES = 50
#: Latencies kept for the change-to-controller measurement.
LATENCY_SAMPLES = 200
#: Name of the dashboard's own default path in the scenario dropdown (a library scenario, so
#: that ``pepper-mpc run --scenario loop`` runs it too).
LOOP_SCENARIO = "loop"
#: Shortest control period the dashboard runs (s): the page's slider minimum, enforced for
#: presets and uploads too (a horizon of 200 at 1 ms took minutes per period).
MIN_PERIOD = 0.02
#: That path: a closed 2.5 m x 2 m rectangle with sharp corners (``scenarios._loop``).
DASHBOARD_PATH = Scenario.named(LOOP_SCENARIO).path.to_config()
#: Sim speeds accepted (times real time).
SIM_SPEED_RANGE = (0.05, 8.0)
#: Where clicks may put waypoints: the floor grid the scene draws, (x_min, x_max, y_min,
#: y_max) in m. A click near the horizon would otherwise land tens of metres away.
DRAW_AREA = (-4.75, 7.25, -5.0, 7.0)

_COL = {name: i for i, name in enumerate(COLUMNS)}
_PLOT_COLUMNS = (
    "t",
    "ref_x",
    "ref_y",
    "base_x",
    "base_y",
    "base_vx",
    "base_vy",
    "base_ax",
    "base_ay",
    "body_x",
    "body_y",
    "cop_x",
    "cop_y",
    "solve_us",
)
_PLOT_INDEX = tuple(_COL[name] for name in _PLOT_COLUMNS)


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


# ----------------------------------------------------------------------------- snapshot


@dataclass(frozen=True)
class Pose:
    """The interpolable part of a lane's state: (2,) arrays in m, angles in rad."""

    base: np.ndarray
    body: np.ndarray
    yaw: float
    cop: np.ndarray
    tilt: float
    tilt_edge: int

    def lerp(self, other: Pose, a: float) -> Pose:
        """The pose a fraction ``a`` of the way to ``other`` (the edge is ``other``'s)."""
        return Pose(
            self.base + a * (other.base - self.base),
            self.body + a * (other.body - self.body),
            self.yaw + a * (other.yaw - self.yaw),
            self.cop + a * (other.cop - self.cop),
            self.tilt + a * (other.tilt - self.tilt)
            if self.tilt_edge == other.tilt_edge
            else other.tilt,
            other.tilt_edge,
        )


@dataclass(frozen=True)
class LaneView:
    """What to draw of one lane at one instant. Positions are world (x, y) in metres.

    Attributes:
        label: "main" or "ghost"; preset: name of the preset it started from.
        pose: interpolable state; robot: where to draw the mesh (``robot_mesh.RobotPose``).
        base_height, body_height: l and h (m). support_radius: r (m).
        triangle: (3, 2) D; circle: (65, 2) D'; octagon: (8, 2) D'' around b (world axes);
        rectangle: (4, 2) H around b (turned with the base in follow_path yaw mode).
        yaw_wxyz: (4,) the base's heading as a quaternion about z.
        local_shapes: the same four shapes around the origin, unturned (``triangle`` and,
            when ``rectangle_turns``, ``rectangle`` then turn with ``yaw_wxyz``): what the
            scene draws in frames that move with b, so that a frame only moves them.
        cop_ratio: ``geometry.octagon_ratio`` of the CoP (0 centre, 1 on D''), margin_d: signed
            distance (m) of the CoP to D's edges (negative outside: tipping).
        reference: (2,) reference point now; reference_horizon: (N, 2).
        horizon_base, horizon_body, horizon_cop: (N, 2) predicted by the current plan.
        trail_base, trail_cop: (K, 2), oldest first.
        plots: rolling-window series (see :meth:`Lane.plot_series`).
        numbers: live numbers (see :meth:`Lane.numbers`).
    """

    label: str
    preset: str
    pose: Pose
    robot: RobotPose
    base_height: float
    body_height: float
    support_radius: float
    triangle: np.ndarray
    circle: np.ndarray
    octagon: np.ndarray
    rectangle: np.ndarray
    yaw_wxyz: np.ndarray
    local_shapes: dict[str, np.ndarray]
    rectangle_turns: bool
    cop_ratio: float
    margin_d: float
    fallen: bool
    push_force: np.ndarray
    reference: np.ndarray
    reference_horizon: np.ndarray
    horizon_base: np.ndarray
    horizon_body: np.ndarray
    horizon_cop: np.ndarray
    trail_base: np.ndarray
    trail_cop: np.ndarray
    plots: dict[str, np.ndarray]
    numbers: dict[str, Any]


@dataclass(frozen=True)
class Snapshot:
    """Everything the page shows at one instant; immutable, replaced whole by the loop.

    Attributes:
        seq: increases with every publication. config_version: of ``config``.
        time: main lane's simulated time (s). playing, sim_speed: loop state.
        config: the applied configuration of the main lane (path included).
        path_waypoints: (M, 2); path_closed; path_line: (K, 2) polyline to draw.
        main, ghost: the lanes (ghost None outside compare mode).
        message: the last thing the loop has to say (an applied change, an error).
        published: ``time.monotonic()`` of the publication; interval: wall time until the
            next one is due (s), for interpolation.
    """

    seq: int
    config_version: int
    time: float
    playing: bool
    sim_speed: float
    config: Config
    path_waypoints: np.ndarray
    path_closed: bool
    path_line: np.ndarray
    main: LaneView
    ghost: LaneView | None
    message: str
    published: float
    interval: float
    prev_main: Pose | None = None
    prev_ghost: Pose | None = None
    ghost_plots: dict[str, np.ndarray] = field(default_factory=dict)
    #: What the real-time guard says when the loop runs slower than asked ("" otherwise).
    lag: str = ""


# ----------------------------------------------------------------------------- lane


class Lane:
    """One controller and one simulator following the shared path (loop thread only)."""

    def __init__(
        self,
        label: str,
        config: Config,
        path: Path,
        preset: str,
        state: RobotState | None = None,
        s: float = 0.0,
    ) -> None:
        self.label = label
        self.preset = preset
        self.config = config
        self.controller = Controller(config)
        self.simulator: Simulator = make_simulator(config)
        self.rows: deque[list] = deque(maxlen=HISTORY_ROWS)
        self.trail_base: deque[np.ndarray] = deque(maxlen=TRAIL_POINTS)
        self.trail_cop: deque[np.ndarray] = deque(maxlen=TRAIL_POINTS)
        self.restart(path, state, s)

    # ----------------------------------------------------------------- lifecycle

    def restart(self, path: Path, state: RobotState | None = None, s: float = 0.0) -> None:
        """Time 0 at ``state`` (default: at rest at the path's point ``s``), empty histories."""
        if state is None:
            state = RobotState.at_rest(path.at_distance(s)[0])
        self.simulator.reset(state)
        self.controller.reset()
        self.t = 0.0
        self.s = float(s)
        self.periods = 0
        self.failures = 0
        self.errors = 0
        self.max_cop_ratio = 0.0
        self.fell = False
        self.rows.clear()
        self.trail_base.clear()
        self.trail_cop.clear()
        self.error = ""
        self.plan_for(path, replace=False)

    def fork_from(self, other: Lane) -> None:
        """Share ``other``'s past: the ghost starts from the main robot's state, so its
        history before the fork is the main's (time, rows, trails; the current row is its
        own plan)."""
        self.t = other.t
        own = self.rows[-1]
        own[COLUMNS.index("t")] = other.t
        self.rows.clear()
        self.rows.extend(list(other.rows)[:-1])
        self.rows.append(own)
        self.trail_base.extend(other.trail_base)
        self.trail_cop.extend(other.trail_cop)
        self.periods = other.periods

    def reconfigure(self, config: Config, path: Path) -> None:
        """Apply a new configuration between periods and re-plan the coming period."""
        old = self.config
        # A weight change reuses the prediction and constraint matrices (several times
        # cheaper than a rebuild); the run goes on: the new controller takes over the loop
        # state the current period was planned with (open-loop prediction, held heading).
        controller = self.controller.retuned(config)  # may raise: then nothing has changed
        controller.continue_from(self._before_plan)
        if config.sim != old.sim or config.robot != old.robot:
            truth = self.simulator.truth()
            simulator = make_simulator(config)
            simulator.reset(
                RobotState(
                    base=np.array(truth.base),
                    body=np.array(truth.body),
                    yaw=truth.yaw,
                    yaw_rate=truth.yaw_rate,
                )
            )
            self.simulator = simulator
        self.controller = controller
        self.config = config
        self.plan_for(path, replace=True)

    def repath(self, old: Path, new: Path) -> None:
        """Follow ``new`` from the projection of the current reference point onto it."""
        if not (np.array_equal(old.waypoints, new.waypoints) and old.closed == new.closed):
            point = old.at_distance(self.s)[0]
            self.s = new.project(point)
        self.plan_for(new, replace=True)

    # ----------------------------------------------------------------- period

    def window(self, path: Path) -> ReferenceWindow:
        T, N = self.config.controller.period, self.config.controller.horizon
        return path.window_at(self.s, N, path.speed * T)

    def plan_for(self, path: Path, replace: bool) -> None:
        """Plan the coming period from the measured state; log its row.

        An exception out of the controller (a bug, or a backend made to fail) does not stop
        the loop: the period takes the controller's documented ``hold`` fallback (zero jerk
        from the measured state) and the error is counted and shown.
        """
        self.truth: PlantState = self.simulator.truth()
        self.ref = self.window(path)
        measured = self.simulator.measure()
        if replace and hasattr(self, "_before_plan"):
            # Re-plan the period from the loop state it was first planned from (the
            # prediction must not advance twice; issue 12). ClosedLoop does this in the library.
            self.controller.continue_from(self._before_plan)
        # The controller's loop state before this plan (shallow: step replaces, not mutates).
        self._before_plan = copy.copy(self.controller)
        try:
            plan = self.controller.step(measured, self.ref)
            self.error = ""
        except Exception as exc:  # noqa: BLE001 - the loop must survive; reported below
            plan = self._hold_plan(measured, f"{type(exc).__name__}: {exc}")
            self.errors += 1
            self.error = plan.solver_status
        self.plan: Plan = plan
        row = row_values(self.t, self.ref.position, self.ref.velocity, self.truth, plan)
        if replace and self.rows:
            self.rows[-1] = row
        else:
            self.rows.append(row)
            self.failures += plan.status in FAILURE_STATUSES
            self.periods += 1
        rel = self.truth.cop - self.truth.base[0]
        self.max_cop_ratio = max(self.max_cop_ratio, float(octagon_ratio(rel, self._r)))
        self.fell = self.fell or bool(self.truth.fallen)

    def _hold_plan(self, measured: RobotState, why: str) -> Plan:
        cfg = self.config
        T = cfg.controller.period
        state = measured if measured.is_finite() else RobotState.at_rest(np.zeros(2))
        n = self.controller.problem.size
        command = Command(
            duration=T,
            base_start=state.base,
            body_start=state.body,
            base_jerk=np.zeros(2),
            body_jerk=np.zeros(2),
            yaw_rate=state.yaw_rate,
        )
        p = self.controller.problem
        x = np.zeros(n)
        theta = p.theta(state.base, state.body, self.ref.positions, self.ref.velocities)
        return Plan(
            "hold",
            why,
            0,
            0.0,
            command,
            state,
            x,
            theta,
            np.full(cfg.controller.horizon, state.yaw),
            p,
        )

    def advance(self, path: Path) -> None:
        """Run the planned period on the plant, move the reference, plan the next period."""
        T = self.config.controller.period
        self.simulator.step(self.plan.command)
        self.t += T
        self.s += path.speed * T
        if not path.closed:
            self.s = min(self.s, path.length)
        self.plan_for(path, replace=False)
        self.trail_base.append(np.array(self.truth.base[0]))
        self.trail_cop.append(np.array(self.truth.cop))

    @property
    def _r(self) -> float:
        return self.config.robot.support_radius

    def push(self, duration: float, force: tuple[float, float]) -> None:
        self.simulator.add_push(
            Push(start=self.simulator.truth().time, duration=duration, force=force)
        )

    # ----------------------------------------------------------------- views

    def pose(self) -> Pose:
        t = self.truth
        return Pose(
            np.array(t.base[0]),
            np.array(t.body[0]),
            float(t.yaw),
            np.array(t.cop),
            float(t.tilt),
            int(t.tilt_edge),
        )

    def plot_series(self) -> dict[str, np.ndarray]:
        """Rolling-window arrays (rows,): time, base vs reference, CoP - b, c - b, v, a, QP.

        Keys: t, base_x, base_y, ref_x, ref_y, cop_rel_x, cop_rel_y, body_rel_x, body_rel_y,
        vx, vy, ax, ay, solve_ms, error (|b - ref|, m).
        """
        if not self.rows:
            return {}
        count = min(PLOT_ROWS, len(self.rows))
        tail = [self.rows[i] for i in range(len(self.rows) - count, len(self.rows))]
        table = np.array([[r[i] for i in _PLOT_INDEX] for r in tail], dtype=float)
        col = {name: table[:, k] for k, name in enumerate(_PLOT_COLUMNS)}
        return {
            "t": col["t"],
            "base_x": col["base_x"],
            "base_y": col["base_y"],
            "ref_x": col["ref_x"],
            "ref_y": col["ref_y"],
            "cop_rel_x": col["cop_x"] - col["base_x"],
            "cop_rel_y": col["cop_y"] - col["base_y"],
            "body_rel_x": col["body_x"] - col["base_x"],
            "body_rel_y": col["body_y"] - col["base_y"],
            "vx": col["base_vx"],
            "vy": col["base_vy"],
            "ax": col["base_ax"],
            "ay": col["base_ay"],
            "solve_ms": col["solve_us"] / 1000.0,
            "error": np.hypot(col["base_x"] - col["ref_x"], col["base_y"] - col["ref_y"]),
        }

    def numbers(self, plots: dict[str, np.ndarray], shapes: dict[str, Any]) -> dict[str, Any]:
        """Live numbers; ``shapes`` is :meth:`shapes` of the current pose (its margins)."""
        t = self.truth
        err = float(np.hypot(*(t.base[0] - self.ref.position)))
        window_err = plots.get("error", np.zeros(1))
        solve = plots.get("solve_ms", np.zeros(1))
        return {
            "time": self.t,
            "tracking_error": err,
            "tracking_rms_window": float(np.sqrt(np.mean(window_err**2))),
            "cop_ratio": shapes["cop_ratio"],
            "max_cop_ratio": self.max_cop_ratio,
            "margin_d": shapes["margin_d"],
            "status": self.plan.status,
            "solver_status": self.plan.solver_status,
            "formulation": self.controller.formulation,  # dense | sparse (controller.formulation)
            "failures": self.failures,
            "errors": self.errors,
            "error": self.error,
            "solve_ms": self.plan.solve_time * 1e3,
            "solve_ms_median": float(np.median(solve)),
            "periods": self.periods,
            "fallen": bool(t.fallen),
            "fell": self.fell,
            # Bounds for the plots: D'' per axis (3 r~), H (k^x, k^y), velocity, acceleration.
            "bound_cop": float(octagon_half_widths(self._r)[0]),
            "bound_kx": self.config.robot.body_reach_x,
            "bound_ky": self.config.robot.body_reach_y,
            "bound_v": self.config.limits.base_velocity,
            "bound_a": self.config.limits.base_acceleration,
        }

    def shapes(self, pose: Pose) -> dict[str, Any]:
        """Support shapes, robot pose and CoP margins around ``pose`` (``LaneView`` fields)."""
        cfg = self.config
        r = cfg.robot.support_radius
        b = pose.base
        h_yaw = pose.yaw if cfg.controller.yaw == "follow_path" else 0.0
        return {
            "pose": pose,
            "robot": self.robot_pose(pose),
            "yaw_wxyz": quat_about(np.array([0.0, 0.0, 1.0]), pose.yaw),
            "triangle": triangle_vertices(b, pose.yaw, r),
            "circle": circle_points(b, r),
            "octagon": b + octagon_vertices(r),
            "rectangle": rectangle_vertices(
                b, h_yaw, cfg.robot.body_reach_x, cfg.robot.body_reach_y
            ),
            "cop_ratio": float(octagon_ratio(pose.cop - b, r)),
            "margin_d": float(support_margin(pose.cop, b, pose.yaw, r)),
        }

    def local_shapes(self) -> dict[str, np.ndarray]:
        """D, D', D'' and H around the origin, unturned (they depend on the config only)."""
        robot = self.config.robot
        origin = np.zeros(2)
        if self._local_for is not robot:
            r = robot.support_radius
            self._local = {
                "triangle": triangle_vertices(origin, 0.0, r),
                "circle": circle_points(origin, r),
                "octagon": octagon_vertices(r),
                "rectangle": rectangle_vertices(
                    origin, 0.0, robot.body_reach_x, robot.body_reach_y
                ),
            }
            self._local_for = robot
        return self._local

    _local_for: Any = None

    def view(self) -> LaneView:
        cfg = self.config
        t = self.truth
        horizon = self.plan.horizon()
        plots = self.plot_series()
        shapes = self.shapes(self.pose())
        return LaneView(
            label=self.label,
            preset=self.preset,
            base_height=cfg.robot.base_height,
            body_height=cfg.robot.body_height,
            support_radius=cfg.robot.support_radius,
            fallen=bool(t.fallen),
            push_force=np.array(t.push_force),
            reference=np.array(self.ref.position),
            reference_horizon=np.array(self.ref.positions),
            horizon_base=np.asarray(horizon["base"]),
            horizon_body=np.asarray(horizon["body"]),
            horizon_cop=np.asarray(horizon["cop"]),
            trail_base=np.array(self.trail_base).reshape(-1, 2),
            trail_cop=np.array(self.trail_cop).reshape(-1, 2),
            plots=plots,
            numbers=self.numbers(plots, shapes),
            local_shapes=self.local_shapes(),
            rectangle_turns=cfg.controller.yaw == "follow_path",
            **shapes,
        )

    def robot_pose(self, pose: Pose) -> RobotPose:
        robot = self.config.robot
        return robot_pose(
            pose.base,
            pose.yaw,
            pose.body,
            robot.body_height,
            robot.support_radius,
            pose.tilt,
            pose.tilt_edge,
        )

    def csv(self) -> str:
        rows = list(self.rows)
        columns = {name: np.array([r[i] for r in rows], dtype=object) for name, i in _COL.items()}
        return csv_text(columns)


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

    def _command(self, *command: Any) -> None:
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
        self._command("step")

    def reset(self) -> None:
        """Every lane back to the start of the path, at rest, time 0."""
        self._command("reset")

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
        self._command("push", duration, (strength * math.cos(a), strength * math.sin(a)))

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
            self._pending.commands.append(("reset",))
            for push in pushes:
                self._pending.commands.append(("push_at", push))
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
            self._pending.commands.append(("compare", config is not None))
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
        snap = self.snapshot()
        if snap.prev_main is None or not snap.playing:
            return snap
        now = time.monotonic() if now is None else now
        a = min(1.0, max(0.0, (now - snap.published) / max(snap.interval, 1e-3)))
        main = self._interp(snap.main, snap.prev_main, a)
        ghost = snap.ghost
        if ghost is not None and snap.prev_ghost is not None:
            ghost = self._interp(ghost, snap.prev_ghost, a)
        return dataclasses.replace(snap, main=main, ghost=ghost)

    def _interp(self, view: LaneView, prev: Pose, a: float) -> LaneView:
        lane = self.main if view.label == "main" else self.ghost
        if lane is None:
            return view
        return dataclasses.replace(view, **lane.shapes(prev.lerp(view.pose, a)))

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
                        self._guard(lambda: ghost.reconfigure(ghost_config, self.path), "compare")
                    ghost.preset = ghost_preset
            self._applied_ghost_version = ghost_version
            self.latencies.append(time.perf_counter() - changed_at)
            changed = True
        return changed

    def _guard(self, action: Callable[[], None], what: str) -> None:
        try:
            action()
        except Exception as exc:  # noqa: BLE001 - shown in the page; the loop goes on
            self._message = f"{what}: not applied ({type(exc).__name__}: {exc})"

    def _apply_config(self, config: Config) -> None:
        with self._lanes_lock:
            old_path = self.path
            if config.path != self.config.path:
                new_path = Path.from_config(config.path)
                for lane in (self.main, self.ghost):
                    if lane is not None:
                        lane.repath(old_path, new_path)
                self.path = new_path
            if _without_path(config) != _without_path(self.main.config):
                self._guard(lambda: self.main.reconfigure(config, self.path), "configuration")
            self.main.config = dataclasses.replace(self.main.config, path=config.path)
            self.config = self.main.config

    def _execute(self, command: tuple, ghost_config: Config | None, ghost_preset: str) -> None:
        name = command[0]
        with self._lanes_lock:
            lanes = [lane for lane in (self.main, self.ghost) if lane is not None]
            if name == "reset":
                for lane in lanes:
                    lane.restart(self.path)
                self._rtf.clear()
                self._discontinuity = True
            elif name == "step":
                self._step_requests += 1
            elif name == "push":
                for lane in lanes:
                    lane.push(command[1], command[2])
            elif name == "push_at":
                for lane in lanes:
                    lane.simulator.add_push(command[1])
            elif name == "compare":
                self._discontinuity = True
                if command[1] and ghost_config is not None:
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
                else:
                    self.ghost = None

    def _advance(self, interruptible: bool = False) -> None:
        """One period of the main lane, and of the ghost until it has caught up.

        ``interruptible`` (the playing loop): a Pause or a queued command (Reset) stops the
        ghost's catch-up between two of its periods (it catches up at the next period), so
        that they act after one period of one lane rather than after the whole catch-up.
        """
        with self._lanes_lock:  # rows and plans change here; csv() takes the lock too
            self.main.advance(self.path)
            if self.ghost is not None:
                while self.ghost.t + 1e-9 < self.main.t:
                    if interruptible and self._interrupted():
                        break
                    self.ghost.advance(self.path)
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
        numbers = dict(
            main.numbers, rtf=self.real_time_factor(), missed_deadlines=self.missed_deadlines
        )
        main = dataclasses.replace(main, numbers=numbers)
        path = self.path
        line = (
            path.waypoints
            if not path.closed or len(path.waypoints) < 2
            else np.vstack([path.waypoints, path.waypoints[:1]])
        )
        ghost_plots: dict[str, np.ndarray] = {}
        if ghost is not None and len(ghost.plots.get("t", ())) >= 2 and main.plots:
            # The ghost's series sampled at the main lane's times (equal when T is equal).
            t, gt = main.plots["t"], ghost.plots["t"]
            ghost_plots = {
                k: np.interp(t, gt, v, left=np.nan) for k, v in ghost.plots.items() if k != "t"
            }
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
                    numbers["rtf"], self._sim_speed, len(self._rtf) if self._playing else 0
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
