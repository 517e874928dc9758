"""A lane: one :class:`~pepper_mpc.loop.ClosedLoop` on the dashboard's path, with bounded
histories (loop thread only).

The control period itself is the library's (``ClosedLoop``: plan, advance, retune, repath,
push); a lane keeps what the page shows of it: the command line's CSV rows (the last
:data:`HISTORY_ROWS` periods), the plot window (the last :data:`PLOT_ROWS` periods), the
trails, and a ``metrics.MetricsAccumulator`` since the last reset. The reference moves by arc
length (``Cursor.DISTANCE``): a speed change never makes it jump.
"""

from __future__ import annotations

import dataclasses
from collections import deque

import numpy as np

from pepper_mpc.config import Config
from pepper_mpc.loop import ClosedLoop, Cursor, Period
from pepper_mpc.metrics import MetricsAccumulator
from pepper_mpc.model import RobotState
from pepper_mpc.reference import Path, ReferenceWindow
from pepper_mpc.runner import COLUMNS, csv_row, csv_text
from pepper_mpc.sim import Push

from .view import LaneCounts, LaneView, LocalShapes, lane_view

#: CSV rows kept per lane: 20 minutes at T = 0.1 s. Older rows are dropped.
HISTORY_ROWS = 12_000
#: Points of the base and CoP trails.
TRAIL_POINTS = 240
#: Periods in the live plots' rolling window.
PLOT_ROWS = 200


class Lane:
    """One closed loop following the shared path, and what the page shows of it."""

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
        self.loop = ClosedLoop(config, path, Cursor.DISTANCE, start=state, distance=s)
        self.rows: deque[list] = deque(maxlen=HISTORY_ROWS)
        self.window: deque[Period] = deque(maxlen=PLOT_ROWS)
        self.trail_base: deque[np.ndarray] = deque(maxlen=TRAIL_POINTS)
        self.trail_cop: deque[np.ndarray] = deque(maxlen=TRAIL_POINTS)
        self._local: tuple[object, LocalShapes] | None = None
        self._start(self.loop.plan())

    # ----------------------------------------------------------------- the loop's state

    @property
    def config(self) -> Config:
        return self.loop.config

    @property
    def controller(self):  # -> Controller
        return self.loop.controller

    @property
    def simulator(self):  # -> Simulator
        return self.loop.simulator

    @property
    def current(self) -> Period:
        assert self.loop.current is not None
        return self.loop.current

    @property
    def t(self) -> float:
        return self.loop.time

    @property
    def s(self) -> float:
        return self.loop.distance

    @property
    def ref(self) -> ReferenceWindow:
        return self.current.reference

    @property
    def failures(self) -> int:
        return self.metrics.result().qp_failures

    # ----------------------------------------------------------------- lifecycle

    def _start(self, period: Period) -> None:
        self.rows.clear()
        self.window.clear()
        self.trail_base.clear()
        self.trail_cop.clear()
        self.metrics = MetricsAccumulator(self.config.robot.support_radius)
        self.periods = 0
        self.errors = 0
        self.error = ""
        self._record(period, replace=False)

    def _record(self, period: Period, replace: bool) -> None:
        """Log the planned period (``replace``: it re-plans the last one logged)."""
        row = csv_row(period)
        if replace and self.rows:
            self.rows[-1] = row
            self.window[-1] = period
        else:
            self.rows.append(row)
            self.window.append(period)
            self.metrics.add(period)
            self.periods += 1
        self.errors += bool(period.error)
        self.error = period.error

    def restart(self, path: Path, state: RobotState | None = None, s: float = 0.0) -> None:
        """Time 0 at ``state`` (default: at rest at the path's point ``s``), empty histories."""
        self._start(self.loop.restart(path, state, s))

    def fork_from(self, other: Lane) -> None:
        """Share ``other``'s past: the ghost starts from the main robot's state, so its
        history before the fork is the main's (time, rows, trails; the current period is its
        own plan)."""
        self.loop.time = other.loop.time
        own = dataclasses.replace(self.current, time=other.loop.time)
        self.loop.current = own
        self.rows.clear()
        self.rows.extend(list(other.rows)[:-1])
        self.rows.append(csv_row(own))
        self.window.clear()
        self.window.extend(list(other.window)[:-1])
        self.window.append(own)
        self.trail_base.extend(other.trail_base)
        self.trail_cop.extend(other.trail_cop)
        self.periods = other.periods

    def reconfigure(self, config: Config) -> None:
        """Apply a new configuration between periods and re-plan the coming period (a weight
        change reuses the QP's matrices; raises, changing nothing, if ``config`` cannot be
        built)."""
        radius = self.config.robot.support_radius
        self._record(self.loop.retune(config), replace=True)
        if config.robot.support_radius != radius:
            # The accumulator's D'' is r's: the maxima since reset start again with the new r.
            self.metrics = MetricsAccumulator(config.robot.support_radius)
            self.metrics.add(self.current)

    def repath(self, path: Path) -> None:
        """Follow ``path`` from the projection of the current reference point onto it."""
        self._record(self.loop.repath(path), replace=True)

    def advance(self) -> None:
        """Run the planned period on the plant, move the reference, plan the next period."""
        period = self.loop.advance()
        self._record(period, replace=False)
        self.trail_base.append(np.array(period.truth.base[0]))
        self.trail_cop.append(np.array(period.truth.cop))

    def push(self, duration: float, force: tuple[float, float]) -> None:
        self.loop.push(duration, force)

    def add_push(self, push: Push) -> None:
        """A push scheduled on the plant's clock (a scenario's)."""
        self.loop.simulator.add_push(push)

    # ----------------------------------------------------------------- views

    def local_shapes(self) -> LocalShapes:
        """D, D', D'' and H around the origin (rebuilt when the robot's dimensions change)."""
        robot = self.config.robot
        if self._local is None or self._local[0] is not robot:
            self._local = (robot, LocalShapes.of(robot))
        return self._local[1]

    def view(self) -> LaneView:
        counts = LaneCounts(
            self.metrics.result(),
            self.errors,
            self.error,
            self.periods,
            str(self.controller.formulation),  # dense | sparse (controller.formulation)
        )
        return lane_view(
            self.label,
            self.preset,
            self.config,
            self.current,
            self.window,
            self.trail_base,
            self.trail_cop,
            counts,
            self.local_shapes(),
        )

    def csv(self) -> str:
        rows = list(self.rows)
        columns = {
            name: np.array([r[i] for r in rows], dtype=object) for i, name in enumerate(COLUMNS)
        }
        return csv_text(columns)
