"""What the page draws: immutable snapshot records and the pure functions that make them.

Nothing here holds a lock or reads a lane: the loop thread builds a :class:`Snapshot` from
its lanes' :class:`~pepper_mpc.loop.Period` records (:func:`lane_view`), and the 30 Hz frame
thread only reads snapshots (:func:`interpolate` moves the robots between the last two
periods from the snapshot's own data). Positions are world (x, y) in metres, angles in rad.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pepper_mpc.config import Config, RobotConfig
from pepper_mpc.geometry import (
    circle_points,
    octagon_half_widths,
    octagon_ratio,
    octagon_vertices,
    rectangle_vertices,
    support_margin,
    triangle_vertices,
)
from pepper_mpc.loop import Period
from pepper_mpc.metrics import Metrics, point_octagon_ratio, point_support_margin

from .pose import RobotPose, quat_about, robot_pose


@dataclass(frozen=True)
class Pose:
    """The interpolable part of a lane's state: (2,) arrays in m, angles in rad."""

    base: np.ndarray
    body: np.ndarray
    yaw: float
    cop: np.ndarray
    tilt: float
    tilt_edge: int

    @staticmethod
    def of(period: Period) -> Pose:
        t = period.truth
        return Pose(
            np.array(t.base[0]),
            np.array(t.body[0]),
            float(t.yaw),
            np.array(t.cop),
            float(t.tilt),
            int(t.tilt_edge),
        )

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
class LocalShapes:
    """D (3, 2), D' (65, 2), D'' (8, 2) and H (4, 2) around the origin, unturned: what the
    scene draws in frames that move with b (they depend on the robot's dimensions only)."""

    triangle: np.ndarray
    circle: np.ndarray
    octagon: np.ndarray
    rectangle: np.ndarray

    @staticmethod
    def of(robot: RobotConfig) -> LocalShapes:
        origin, r = np.zeros(2), robot.support_radius
        return LocalShapes(
            triangle_vertices(origin, 0.0, r),
            circle_points(origin, r),
            octagon_vertices(r),
            rectangle_vertices(origin, 0.0, robot.body_reach_x, robot.body_reach_y),
        )


@dataclass(frozen=True)
class PlotSeries:
    """Rolling-window arrays (rows,): time (s), base and reference (m), CoP - b and c - b (m),
    base velocity (m/s) and acceleration (m/s^2), QP solve time (ms), |b - ref| (m)."""

    t: np.ndarray
    base_x: np.ndarray
    base_y: np.ndarray
    ref_x: np.ndarray
    ref_y: np.ndarray
    cop_rel_x: np.ndarray
    cop_rel_y: np.ndarray
    body_rel_x: np.ndarray
    body_rel_y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    ax: np.ndarray
    ay: np.ndarray
    solve_ms: np.ndarray
    error: np.ndarray

    def sampled_at(self, t: np.ndarray) -> PlotSeries:
        """These series at the times ``t`` (NaN before the first sample): the ghost's plots on
        the main lane's time axis (equal when both periods are equal)."""
        return PlotSeries(
            t,
            *(
                np.interp(t, self.t, getattr(self, f.name), left=np.nan)
                for f in dataclasses.fields(self)
                if f.name != "t"
            ),
        )


@dataclass(frozen=True)
class Numbers:
    """The live numbers of one lane (the status table).

    ``tracking_error`` (m), ``cop_ratio`` and ``margin_d`` (m) are the current period's, with
    the library's ``metrics.point_*`` functions; ``max_cop_ratio``, ``failures`` and ``fell``
    come from the lane's ``metrics.MetricsAccumulator`` since the last reset;
    ``tracking_rms_window`` is over the plot window. ``errors``: periods whose controller
    raised (``error``: the last such message). The ``bound_*`` are the plots' limits: D'' per
    axis (3 r~), H (k^x, k^y), velocity, acceleration. ``rtf`` and ``missed_deadlines`` are
    the session's (main lane only); ``formulation``: the QP's (dense | sparse).
    """

    time: float
    tracking_error: float
    tracking_rms_window: float
    cop_ratio: float
    max_cop_ratio: float
    margin_d: float
    status: str
    solver_status: str
    failures: int
    errors: int
    error: str
    solve_ms: float
    solve_ms_median: float
    periods: int
    fallen: bool
    fell: bool
    bound_cop: float
    bound_kx: float
    bound_ky: float
    bound_v: float
    bound_a: float
    formulation: str = ""
    rtf: float = 0.0
    missed_deadlines: int = 0


@dataclass(frozen=True)
class LaneView:
    """What to draw of one lane at one instant.

    Attributes:
        label: "main" or "ghost"; preset: name of the preset it started from.
        robot_config: the lane's robot dimensions; rectangle_turns: H turns with the base
            (``follow_path`` yaw mode).
        pose: interpolable state; robot: where to draw the mesh.
        base_height, body_height: l and h (m). support_radius: r (m).
        triangle: (3, 2) D; circle: (65, 2) D'; octagon: (8, 2) D'' around b (world axes);
        rectangle: (4, 2) H around b. yaw_wxyz: (4,) the base's heading about z.
        local_shapes: the same shapes around the origin (the scene's moving frames).
        cop_ratio: ``geometry.octagon_ratio`` of the CoP (0 centre, 1 on D''), margin_d: signed
            distance (m) of the CoP to D's edges (negative outside: tipping).
        reference: (2,) reference point now; reference_horizon: (N, 2).
        horizon_base, horizon_body, horizon_cop: (N, 2) predicted by the current plan.
        trail_base, trail_cop: (K, 2), oldest first.
        plots: the rolling window (None before the first period); numbers: the status table.
    """

    label: str
    preset: str
    robot_config: RobotConfig
    rectangle_turns: bool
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
    local_shapes: LocalShapes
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
    plots: PlotSeries | None
    numbers: Numbers


@dataclass(frozen=True)
class Snapshot:
    """Everything the page shows at one instant; immutable, replaced whole by the loop.

    Attributes:
        seq: increases with every publication. config_version: of ``config``.
        time: main lane's simulated time (s). playing, sim_speed: loop state.
        config: the applied configuration of the main lane (path included).
        path_waypoints: (M, 2); path_closed; path_line: (K, 2) polyline to draw.
        main, ghost: the lanes (ghost None outside compare mode).
        message: the loop's word on a change it could not apply ("" when none).
        published: ``time.monotonic()`` of the publication; interval: wall time until the
            next one is due (s), for interpolation. prev_main, prev_ghost: the poses the
            robots move from (None: draw them where they are).
        ghost_plots: the ghost's plots on the main lane's time axis.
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
    ghost_plots: PlotSeries | None = None
    #: What the real-time guard says when the loop runs slower than asked ("" otherwise).
    lag: str = ""


# ----------------------------------------------------------------------------- pure views


def at_pose(view: LaneView, pose: Pose) -> LaneView:
    """``view`` with the robot, the support shapes and the CoP margins moved to ``pose``."""
    robot = view.robot_config
    r, b = robot.support_radius, pose.base
    h_yaw = pose.yaw if view.rectangle_turns else 0.0
    return dataclasses.replace(
        view,
        pose=pose,
        robot=robot_pose(
            pose.base, pose.yaw, pose.body, robot.body_height, r, pose.tilt, pose.tilt_edge
        ),
        yaw_wxyz=quat_about(np.array([0.0, 0.0, 1.0]), pose.yaw),
        triangle=triangle_vertices(b, pose.yaw, r),
        circle=circle_points(b, r),
        octagon=b + octagon_vertices(r),
        rectangle=rectangle_vertices(b, h_yaw, robot.body_reach_x, robot.body_reach_y),
        cop_ratio=float(octagon_ratio(pose.cop - b, r)),
        margin_d=float(support_margin(pose.cop, b, pose.yaw, r)),
    )


def plot_series(periods: Sequence[Period]) -> PlotSeries | None:
    """The plot window of a lane from its last periods (oldest first)."""
    if not periods:
        return None

    def col(get) -> np.ndarray:
        return np.array([get(p) for p in periods], dtype=float)

    bx, by = col(lambda p: p.truth.base[0][0]), col(lambda p: p.truth.base[0][1])
    rx, ry = col(lambda p: p.reference.position[0]), col(lambda p: p.reference.position[1])
    return PlotSeries(
        t=col(lambda p: p.time),
        base_x=bx,
        base_y=by,
        ref_x=rx,
        ref_y=ry,
        cop_rel_x=col(lambda p: p.truth.cop[0]) - bx,
        cop_rel_y=col(lambda p: p.truth.cop[1]) - by,
        body_rel_x=col(lambda p: p.truth.body[0][0]) - bx,
        body_rel_y=col(lambda p: p.truth.body[0][1]) - by,
        vx=col(lambda p: p.truth.base[1][0]),
        vy=col(lambda p: p.truth.base[1][1]),
        ax=col(lambda p: p.truth.base[2][0]),
        ay=col(lambda p: p.truth.base[2][1]),
        solve_ms=col(lambda p: p.plan.solve_time * 1e3),
        error=np.hypot(bx - rx, by - ry),
    )


@dataclass(frozen=True)
class LaneCounts:
    """What a lane has counted since its last reset (the loop thread's, copied)."""

    metrics: Metrics
    errors: int
    error: str
    periods: int
    formulation: str = ""


def lane_numbers(
    period: Period, config: Config, plots: PlotSeries | None, counts: LaneCounts
) -> Numbers:
    """The status table of a lane whose current period is ``period``."""
    t, r = period.truth, config.robot.support_radius
    base, ref = t.base[0], period.reference.position
    half = tuple(octagon_half_widths(r).tolist())
    rel = t.cop - base
    window_err = plots.error if plots is not None else np.zeros(1)
    solve = plots.solve_ms if plots is not None else np.zeros(1)
    return Numbers(
        time=period.time,
        tracking_error=math.hypot(base[0] - ref[0], base[1] - ref[1]),
        tracking_rms_window=float(np.sqrt(np.mean(window_err**2))),
        cop_ratio=point_octagon_ratio(float(rel[0]), float(rel[1]), half),
        max_cop_ratio=counts.metrics.max_cop_octagon_ratio,
        margin_d=point_support_margin(t.cop, base, t.yaw, r),
        status=str(period.plan.status),
        solver_status=period.plan.solver_status,
        failures=counts.metrics.qp_failures,
        errors=counts.errors,
        error=counts.error,
        solve_ms=period.plan.solve_time * 1e3,
        solve_ms_median=float(np.median(solve)),
        periods=counts.periods,
        fallen=bool(t.fallen),
        fell=counts.metrics.fell,
        bound_cop=float(half[0]),
        bound_kx=config.robot.body_reach_x,
        bound_ky=config.robot.body_reach_y,
        bound_v=config.limits.base_velocity,
        bound_a=config.limits.base_acceleration,
        formulation=counts.formulation,
    )


def lane_view(
    label: str,
    preset: str,
    config: Config,
    period: Period,
    window: Sequence[Period],
    trail_base: Sequence[np.ndarray],
    trail_cop: Sequence[np.ndarray],
    counts: LaneCounts,
    local_shapes: LocalShapes,
) -> LaneView:
    """The view of a lane whose current (planned) period is ``period``."""
    horizon = period.plan.horizon()
    plots = plot_series(window)
    pose = Pose.of(period)
    robot = config.robot
    view = LaneView(
        label=label,
        preset=preset,
        robot_config=robot,
        rectangle_turns=config.controller.yaw == "follow_path",
        pose=pose,
        robot=robot_pose(pose.base, pose.yaw, pose.body, robot.body_height, 0.0),
        base_height=robot.base_height,
        body_height=robot.body_height,
        support_radius=robot.support_radius,
        triangle=np.zeros((3, 2)),
        circle=np.zeros((1, 2)),
        octagon=np.zeros((8, 2)),
        rectangle=np.zeros((4, 2)),
        yaw_wxyz=np.array([1.0, 0.0, 0.0, 0.0]),
        local_shapes=local_shapes,
        cop_ratio=0.0,
        margin_d=0.0,
        fallen=bool(period.truth.fallen),
        push_force=np.array(period.truth.push_force),
        reference=np.array(period.reference.position),
        reference_horizon=np.array(period.reference.positions),
        horizon_base=np.asarray(horizon["base"]),
        horizon_body=np.asarray(horizon["body"]),
        horizon_cop=np.asarray(horizon["cop"]),
        trail_base=np.array(trail_base).reshape(-1, 2),
        trail_cop=np.array(trail_cop).reshape(-1, 2),
        plots=plots,
        numbers=lane_numbers(period, config, plots, counts),
    )
    return at_pose(view, pose)


def interpolate(snap: Snapshot, now: float) -> Snapshot:
    """``snap`` with the robots' poses interpolated between the last two periods (drawn one
    period late, moving smoothly); reads nothing but the snapshot."""
    if snap.prev_main is None or not snap.playing:
        return snap
    a = min(1.0, max(0.0, (now - snap.published) / max(snap.interval, 1e-3)))
    main = at_pose(snap.main, snap.prev_main.lerp(snap.main.pose, a))
    ghost = snap.ghost
    if ghost is not None and snap.prev_ghost is not None:
        ghost = at_pose(ghost, snap.prev_ghost.lerp(ghost.pose, a))
    return dataclasses.replace(snap, main=main, ghost=ghost)


def path_line(waypoints: np.ndarray, closed: bool) -> np.ndarray:
    """(K, 2) polyline of a path (the first waypoint repeated at the end of a closed one)."""
    if not closed or len(waypoints) < 2:
        return np.array(waypoints)
    return np.vstack([waypoints, waypoints[:1]])
