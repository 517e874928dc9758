"""Measures of a run's rows that the claims and the figures read.

The per-row CoP octagon ratio, margin to D, tracking error and body offset
(:func:`measures`) are computed by the functions :class:`~pepper_mpc.metrics.MetricsAccumulator`
itself uses, one row at a time (rows are period starts, the CSV's contract), so the
whole-run metrics are their extremes to the bit; on the dynamic plant the CoP metrics also
cover the plant's intra-period extremes (``Period.extremes``, not in the rows), which the
rows' values bound (``tests/test_report_analysis.py`` checks both). Nothing here is a second
definition of a metric. The rest are the report's own measures: where a path turns, how a
run takes that turn, the curves of a path, the backward start, the jerk, a push's effect.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import metrics
from ..geometry import octagon_half_widths
from ..runner import RunLog
from ..scenarios import Scenario

#: Half width (s) of the window around the first corner in which "the turn" is measured.
TURN_WINDOW = 1.5
#: Window (s) after the start in which the base's backward excursion is measured.
BACKWARD_WINDOW = 1.0


@dataclass(frozen=True)
class Measures:
    """Per-row measures of a run, each (rows,).

    Attributes:
        tracking_error: |b - B_ref| (m).
        octagon_ratio: the CoP relative to the base against D'' (1 on its boundary).
        support_margin: signed distance (m) from the CoP to D's edges, negative outside.
        body_offset: |c - b| (m).
    """

    tracking_error: np.ndarray
    octagon_ratio: np.ndarray
    support_margin: np.ndarray
    body_offset: np.ndarray


def measures(log: RunLog) -> Measures:
    """:class:`Measures` of every row of ``log``, with the metrics' own per-period functions."""
    c = log.columns
    r = log.config.robot.support_radius
    half = tuple(octagon_half_widths(r).tolist())
    rows = len(c["t"])
    out = np.empty((4, rows))
    for k in range(rows):
        ref = (c["ref_x"][k], c["ref_y"][k])
        base = np.array([c["base_x"][k], c["base_y"][k]])
        body = (c["body_x"][k], c["body_y"][k])
        cop = np.array([c["cop_x"][k], c["cop_y"][k]])
        out[0, k] = math.hypot(base[0] - ref[0], base[1] - ref[1])
        out[1, k] = metrics.point_octagon_ratio(
            float(cop[0] - base[0]), float(cop[1] - base[1]), half
        )
        out[2, k] = metrics.point_support_margin(cop, base, float(c["base_yaw"][k]), r)
        out[3, k] = math.hypot(body[0] - base[0], body[1] - base[1])
    return Measures(*out)


def cop_relative(log: RunLog) -> np.ndarray:
    """CoP minus base, world axes (rows, 2), m."""
    c = log.columns
    return np.stack([c["cop_x"] - c["base_x"], c["cop_y"] - c["base_y"]], axis=1)


def body_offset_in_base(log: RunLog) -> np.ndarray:
    """c - b in the base's frame (rows, 2), m: the frame of H (axis-aligned at fixed yaw)."""
    c = log.columns
    dx, dy = c["body_x"] - c["base_x"], c["body_y"] - c["base_y"]
    cy, sy = np.cos(c["base_yaw"]), np.sin(c["base_yaw"])
    return np.stack([cy * dx + sy * dy, -sy * dx + cy * dy], axis=1)


def jerk_rms(log: RunLog) -> float:
    """RMS of the base's jerk (m/s^3), finite differences of the logged acceleration."""
    c = log.columns
    T = log.config.controller.period
    acc = np.stack([c["base_ax"], c["base_ay"]], axis=1)
    jerk = np.diff(acc, axis=0) / T
    return float(np.sqrt(np.mean(np.sum(jerk**2, axis=1)))) if len(jerk) else 0.0


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """z of a x b for (..., 2) arrays."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


@dataclass(frozen=True)
class Corner:
    """The first turn of a polyline path.

    Attributes:
        point: (2,) the corner (m).
        incoming, outgoing: (2,) unit tangents before and after it.
        turn: +1 for a left (counter-clockwise) turn, -1 for a right turn.
        time: s at which the reference reaches the corner.
    """

    point: np.ndarray
    incoming: np.ndarray
    outgoing: np.ndarray
    turn: float
    time: float


def first_corner(scenario: Scenario, min_angle: float = math.radians(30.0)) -> Corner | None:
    """The first waypoint where the path turns by more than ``min_angle`` (rad)."""
    pts = scenario.path.waypoints
    travelled = 0.0
    for i in range(1, len(pts) - 1):
        a, b = pts[i] - pts[i - 1], pts[i + 1] - pts[i]
        la, lb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
        travelled += la
        if la < 1e-12 or lb < 1e-12:
            continue
        ua, ub = a / la, b / lb
        angle = math.atan2(float(_cross(ua, ub)), float(ua @ ub))
        if abs(angle) > min_angle:
            return Corner(
                pts[i].copy(), ua, ub, math.copysign(1.0, angle), travelled / scenario.path.speed
            )
    return None


@dataclass(frozen=True)
class TurnBehaviour:
    """How a run takes a corner.

    Attributes:
        base_inside_at_corner: m, lateral displacement of the base toward the inside of the
            turn (from the incoming line) when the reference reaches the corner.
        lean_inside: m, the signed lateral body offset (c - b across the incoming direction,
            positive toward the inside) at the instant of its largest magnitude in the
            second before the corner.
        lean_time: s, that instant.
        max_outward_lean: m, the largest lean toward the outside in that second (>= 0).
    """

    base_inside_at_corner: float
    lean_inside: float
    lean_time: float
    max_outward_lean: float


def turn_behaviour(log: RunLog, corner: Corner, window: float = 1.0) -> TurnBehaviour:
    """Measure :class:`TurnBehaviour` on ``log`` for ``corner``."""
    c = log.columns
    t = c["t"]
    base = np.stack([c["base_x"], c["base_y"]], axis=1)
    body = np.stack([c["body_x"], c["body_y"]], axis=1)
    lateral_base = _cross(corner.incoming, base - corner.point) * corner.turn
    at_corner = float(np.interp(corner.time, t, lateral_base))
    lean = _cross(corner.incoming, body - base) * corner.turn
    mask = (t >= corner.time - window) & (t <= corner.time)
    if not mask.any():
        return TurnBehaviour(at_corner, 0.0, corner.time, 0.0)
    idx = np.flatnonzero(mask)
    k = idx[np.argmax(np.abs(lean[idx]))]
    return TurnBehaviour(at_corner, float(lean[k]), float(t[k]), float(max(0.0, -lean[idx].min())))


@dataclass(frozen=True)
class Curve:
    """A curve of the reference: rows ``start..stop`` (exclusive) turning ``turn`` (+1 left).

    Attributes:
        lean_inside: m, signed lateral body offset (positive inside) at the instant of its
            largest magnitude in the curve and the half second before it.
        max_ratio: the CoP's largest octagon ratio in that window.
    """

    start: int
    stop: int
    turn: float
    lean_inside: float
    max_ratio: float


def curves(
    log: RunLog, min_rate: float = 0.3, min_duration: float = 0.5, lead: float = 0.5
) -> list[Curve]:
    """The curves of the reference, where its heading turns faster than ``min_rate`` (rad/s)
    for at least ``min_duration`` (s), each with the body's lean and the CoP's ratio."""
    c = log.columns
    T = log.config.controller.period
    vel = np.stack([c["ref_vx"], c["ref_vy"]], axis=1)
    speed = np.linalg.norm(vel, axis=1)
    moving = speed > 1e-9
    if moving.sum() < 3:
        return []
    # Heading of the reference; where it stands still, the last heading it had (so that
    # stopping is not a turn).
    index = np.maximum.accumulate(np.where(moving, np.arange(len(speed)), 0))
    index = np.where(moving[index], index, int(np.argmax(moving)))
    heading = np.unwrap(np.arctan2(vel[index, 1], vel[index, 0]))
    rate = np.gradient(heading) / T
    width = 5  # moving average over 0.5 s: the 5 cm polyline makes the rate jumpy
    rate = np.convolve(rate, np.ones(width) / width, mode="same")
    rate[~moving] = 0.0
    sign = np.where(rate > min_rate, 1, np.where(rate < -min_rate, -1, 0))
    unit = np.where(moving[:, None], vel / np.maximum(speed, 1e-12)[:, None], 0.0)
    base = np.stack([c["base_x"], c["base_y"]], axis=1)
    body = np.stack([c["body_x"], c["body_y"]], axis=1)
    lateral = _cross(unit, body - base)
    ratios = measures(log).octagon_ratio
    found: list[Curve] = []
    k = 0
    while k < len(sign):
        if sign[k] == 0:
            k += 1
            continue
        stop = k
        while stop < len(sign) and sign[stop] == sign[k]:
            stop += 1
        if (stop - k) * T >= min_duration:
            lo = max(0, k - int(round(lead / T)))
            window = slice(lo, stop)
            turn = float(sign[k])
            lean = lateral[window] * turn
            j = int(np.argmax(np.abs(lean)))
            found.append(Curve(k, stop, turn, float(lean[j]), float(ratios[window].max())))
        k = stop
    return found


@dataclass(frozen=True)
class PhaseRatios:
    """Largest CoP octagon ratio of a run, overall and around its first corner.

    Attributes:
        overall, overall_time: over the whole run, and when (s).
        turn: within ``TURN_WINDOW`` s of the first corner (``overall`` if there is none).
    """

    overall: float
    overall_time: float
    turn: float


def phase_ratios(log: RunLog, window: float = TURN_WINDOW) -> PhaseRatios:
    """:class:`PhaseRatios` of ``log``."""
    ratios = measures(log).octagon_ratio
    t = log.columns["t"]
    k = int(np.argmax(ratios))
    corner = first_corner(log.scenario)
    turn = float(ratios[k])
    if corner is not None:
        mask = np.abs(t - corner.time) <= window + 1e-9
        if mask.any():
            turn = float(ratios[mask].max())
    return PhaseRatios(float(ratios[k]), float(t[k]), turn)


def backward_excursion(log: RunLog, window: float = BACKWARD_WINDOW) -> float:
    """How far (m, >= 0) the base first moves against the reference's initial direction in
    the first ``window`` seconds."""
    c = log.columns
    direction = np.array([c["ref_vx"][0], c["ref_vy"][0]])
    norm = float(np.linalg.norm(direction))
    if norm < 1e-12:
        return 0.0
    direction /= norm
    base = np.stack([c["base_x"] - c["base_x"][0], c["base_y"] - c["base_y"][0]], axis=1)
    along = base @ direction
    mask = c["t"] <= window + 1e-9
    return float(max(0.0, -along[mask].min()))


def push_deviation(pushed: RunLog, unpushed: RunLog) -> np.ndarray:
    """|b_pushed - b_unpushed| per row (m): how far the pushes moved the base (same seed,
    same reference; the rows share their times)."""
    a, b = pushed.columns, unpushed.columns
    n = min(len(a["t"]), len(b["t"]))
    return np.hypot(a["base_x"][:n] - b["base_x"][:n], a["base_y"][:n] - b["base_y"][:n])


def push_reaction(
    closed: RunLog, closed_unpushed: RunLog, open_: RunLog, open_unpushed: RunLog
) -> np.ndarray:
    """Per row (m): the closed loop's own response to the pushes, ``|(b_c - b_c,unpushed) -
    (b_o - b_o,unpushed)|``: the base deviation of closed loop minus the passive deviation
    that open loop (whose commands ignore the measurements) shows under the same pushes."""
    cols = [lg.columns for lg in (closed, closed_unpushed, open_, open_unpushed)]
    n = min(len(c["t"]) for c in cols)
    d = [np.stack([c["base_x"][:n], c["base_y"][:n]], axis=1) for c in cols]
    return np.linalg.norm((d[0] - d[1]) - (d[2] - d[3]), axis=1)
