"""Run metrics, accumulated one period at a time (constant memory but for solve times).

* ``tracking_rms``, ``max_tracking_error``: |b - B_ref| over the rows (m);
* ``max_cop_octagon_ratio``: max of ``geometry.octagon_ratio`` of the CoP relative to the
  base (1 on D''s boundary), over the rows *and* the plant's intra-period extremes
  (``Period.extremes``: the dynamic plant's internal steps; the kinematic plant has none);
* ``min_support_margin``: signed distance (m) from the CoP to D's edges, negative outside,
  over the same points;
* ``max_body_offset``: max |c - b| (m);
* ``qp_failures``: periods whose plan status is a fallback (``controller.FAILURE_STATUSES``);
* ``solve_us_median``, ``solve_us_p99``: wall time of the QP update and solve (us);
* ``fell``: the robot fell during the run.
"""

from __future__ import annotations

import math
from array import array
from dataclasses import asdict, dataclass

import numpy as np

from .controller import FAILURE_STATUSES
from .geometry import EDGE_NORMALS, octagon_half_widths, support_margin
from .loop import Period


def point_octagon_ratio(x: float, y: float, half: tuple[float, float, float, float]) -> float:
    """``geometry.octagon_ratio`` of one point ``(x, y)`` with D'' half widths ``half``.

    Scalar twin of the vectorised function (numpy on a single point costs ~3 us a call; this
    runs once a period): the rows ``x, y, x + y, x - y`` of OCTAGON_NORMALS; the same
    arithmetic, so the same value to the bit.
    """
    return max(abs(x) / half[0], abs(y) / half[1], abs(x + y) / half[2], abs(x - y) / half[3])


def point_support_margin(point: np.ndarray, center: np.ndarray, yaw: float, r: float) -> float:
    """``geometry.support_margin`` of one point (2,) around ``center`` (2,), in m.

    The same value to the bit, about 10x cheaper: inside D (every period of a normal run)
    it is the distance to the nearest edge, computed with the same operations as the
    vectorised function; outside, that function itself is called.
    """
    d0, d1 = point[0] - center[0], point[1] - center[1]
    c, s = np.cos(yaw), np.sin(yaw)
    local = np.array([c * d0 + s * d1, -s * d0 + c * d1])  # in the base frame
    inside = float((r - local @ EDGE_NORMALS.T).min())  # as support_margin: the same bits
    if inside >= 0.0:
        return inside
    return float(support_margin(point, center, yaw, r))


@dataclass(frozen=True)
class Metrics:
    tracking_rms: float
    max_tracking_error: float
    max_cop_octagon_ratio: float
    min_support_margin: float
    max_body_offset: float
    qp_failures: int
    solve_us_median: float
    solve_us_p99: float
    fell: bool
    periods: int

    def as_dict(self) -> dict:
        return asdict(self)


class MetricsAccumulator:
    """Feed it one row per period with :meth:`add`; read :meth:`result` at any time."""

    def __init__(self, support_radius: float) -> None:
        self.r = support_radius
        self._half = tuple(octagon_half_widths(support_radius).tolist())
        self.count = 0
        self._sq = 0.0
        self._max_err = 0.0
        self._max_ratio = 0.0
        self._min_margin = math.inf
        self._max_offset = 0.0
        self._failures = 0
        self._fell = False
        self._solve_us = array("d")  # 8 bytes a period: 100,000 periods is 0.8 MB

    def add(self, period: Period) -> None:
        """Count one period (its true state at the start, its plan)."""
        truth, plan = period.truth, period.plan
        self.add_values(
            period.reference.position,
            truth.base[0],
            truth.yaw,
            truth.body[0],
            truth.cop,
            plan.status,
            plan.solve_time * 1e6,
            truth.fallen,
        )
        extremes = period.extremes
        if extremes is not None:  # the CoP inside the period before this one's start
            self._max_ratio = max(self._max_ratio, extremes.max_octagon_ratio)
            self._min_margin = min(self._min_margin, extremes.min_support_margin)

    def add_values(
        self,
        ref: np.ndarray,
        base: np.ndarray,
        yaw: float,
        body: np.ndarray,
        cop: np.ndarray,
        status: str,
        solve_us: float,
        fallen: bool,
    ) -> None:
        err = math.hypot(base[0] - ref[0], base[1] - ref[1])
        self.count += 1
        self._sq += err * err
        self._max_err = max(self._max_err, err)
        # Scalar twins of geometry.octagon_ratio / support_margin: one point a period.
        rel_x, rel_y = float(cop[0] - base[0]), float(cop[1] - base[1])
        self._max_ratio = max(self._max_ratio, point_octagon_ratio(rel_x, rel_y, self._half))
        self._min_margin = min(self._min_margin, point_support_margin(cop, base, yaw, self.r))
        self._max_offset = max(self._max_offset, math.hypot(body[0] - base[0], body[1] - base[1]))
        self._failures += status in FAILURE_STATUSES
        self._fell = self._fell or bool(fallen)
        self._solve_us.append(solve_us)

    def result(self) -> Metrics:
        times = np.frombuffer(self._solve_us, dtype=float) if self._solve_us else np.zeros(1)
        return Metrics(
            tracking_rms=math.sqrt(self._sq / self.count) if self.count else 0.0,
            max_tracking_error=self._max_err,
            max_cop_octagon_ratio=self._max_ratio,
            min_support_margin=self._min_margin if self.count else 0.0,
            max_body_offset=self._max_offset,
            qp_failures=self._failures,
            solve_us_median=float(np.median(times)),
            solve_us_p99=float(np.percentile(times, 99)),
            fell=self._fell,
            periods=self.count,
        )
