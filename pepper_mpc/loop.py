"""What happens in one control period: the one place the loop is written.

A :class:`ClosedLoop` owns a controller, a plant and a cursor on a reference path. Each
period (Section IV, Fig. 4):

1. read the plant's true state (logged, never shown to the controller);
2. take the reference window at the cursor;
3. read the measurement (what the sensors report) and let the controller plan from it
   (closed loop) or from its own prediction (open loop, ``controller.loop: open``). An
   exception out of the controller does not stop the loop: the period takes the
   controller's ``hold`` plan (:meth:`~pepper_mpc.controller.Controller.hold`) and
   :attr:`Period.error` says why;
4. :meth:`ClosedLoop.advance` runs the plan's command on the plant for one period, moves
   the cursor and plans the next period.

Every consumer (the runner and its CSV, the metrics, the dashboard's lanes, the bench, the
report) reads the :class:`Period` records this returns. Two cursors:

* ``Cursor.TIME`` (``pepper-mpc run``): period ``k`` samples the reference at ``t = k T``;
* ``Cursor.DISTANCE`` (the dashboard): the reference point moves by ``speed * T`` of arc
  length each period (clamped at the end of an open path), so changing the speed or the
  path never makes it jump; time accumulates period by period (``T`` may change).

Changes between periods re-plan the *current* period from the loop state it was first
planned from (:meth:`retune`, :meth:`repath`): the open-loop prediction is not advanced twice.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from .config import Config
from .controller import Controller, ControllerMemory, Plan
from .model import RobotState
from .reference import Path, ReferenceWindow
from .sim import CopExtremes, PlantState, Push, Simulator, make_simulator


class Cursor(StrEnum):
    """How the reference point moves from one period to the next."""

    TIME = "time"
    DISTANCE = "distance"


@dataclass(frozen=True)
class Period:
    """One control period, as planned at its start.

    Attributes:
        index: periods since the (re)start (0 first).
        time: s since the (re)start; distance: the cursor's arc length on the path (m).
        reference: the reference window the plan tracked.
        truth: the plant's true state at the period's start (before its command acts).
        measured: what the sensors reported then (the controller's input).
        plan: the controller's decision (``plan.command`` is what the plant receives).
        error: ``"ExceptionType: message"`` when the controller raised (the plan is then
            the controller's hold plan), else ``""``.
        extremes: the CoP's extremes inside the period that ended at this one's start
            (``Simulator.period_extremes``; None at a restart or on a plant without them).
    """

    index: int
    time: float
    distance: float
    reference: ReferenceWindow
    truth: PlantState
    measured: RobotState
    plan: Plan
    error: str = ""
    extremes: CopExtremes | None = None

    @property
    def push_force(self) -> np.ndarray:
        """(2,) the push on the upper body at the period's start (N)."""
        return self.truth.push_force


class ClosedLoop:
    """Controller + plant + reference cursor (see the module docstring).

    Args:
        config: the whole configuration (controller, plant, limits).
        path: the reference path.
        cursor: how the reference moves (``Cursor.TIME`` or ``Cursor.DISTANCE``).
        start: initial state (default: at rest at the path's point ``distance``).
        distance: initial arc length of the cursor (m).
        pushes: pushes scheduled at every (re)start (times from the start).
        controller, simulator: use these instead of building them from ``config``.

    The loop is reset but not planned: call :meth:`plan` for period 0, then
    :meth:`advance` for each next period. :attr:`current` is the last planned period.
    """

    def __init__(
        self,
        config: Config,
        path: Path,
        cursor: Cursor | str = Cursor.TIME,
        start: RobotState | None = None,
        distance: float = 0.0,
        pushes: tuple[Push, ...] = (),
        controller: Controller | None = None,
        simulator: Simulator | None = None,
    ) -> None:
        self.config = config
        self.path = path
        self.cursor = Cursor(cursor)
        self.pushes = tuple(pushes)
        self.controller = controller or Controller(config)
        self.simulator = simulator or make_simulator(config)
        self._reset(start, distance)

    # ----------------------------------------------------------------- lifecycle

    def _reset(self, state: RobotState | None, distance: float) -> None:
        if state is None:
            state = RobotState.at_rest(self.path.at_distance(distance)[0])
        self.simulator.reset(state)
        for push in self.pushes:
            self.simulator.add_push(push)
        self.controller.reset()
        self.index = 0
        self.time = 0.0
        self.distance = float(distance)
        self.current: Period | None = None
        self._memory: ControllerMemory | None = None

    def restart(
        self, path: Path | None = None, state: RobotState | None = None, distance: float = 0.0
    ) -> Period:
        """Time 0 at ``state`` (default: at rest at ``distance`` on the path); plans period 0."""
        if path is not None:
            self.path = path
        self._reset(state, distance)
        return self.plan()

    # ----------------------------------------------------------------- period

    def window(self) -> ReferenceWindow:
        """The reference window at the cursor."""
        T, N = self.config.controller.period, self.config.controller.horizon
        if self.cursor is Cursor.TIME:
            return self.path.window(self.index * T, N, T)
        return self.path.window_at(self.distance, N, self.path.speed * T)

    def plan(self) -> Period:
        """Plan the current period (again, from the same loop state, if already planned)."""
        if self._memory is not None:
            self.controller.restore(self._memory)
        truth = self.simulator.truth()
        reference = self.window()
        measured = self.simulator.measure()
        self._memory = self.controller.memory()
        error = ""
        try:
            plan = self.controller.step(measured, reference)
        except Exception as exc:  # noqa: BLE001 - the loop must survive; reported in error
            plan = self.controller.hold(measured, reference, f"{type(exc).__name__}: {exc}")
            error = plan.solver_status
        if self.cursor is Cursor.TIME:
            self.time = self.index * self.config.controller.period
        extremes = self.simulator.period_extremes() if self.index > 0 else None
        self.current = Period(
            self.index, self.time, self.distance, reference, truth, measured, plan, error, extremes
        )
        return self.current

    def advance(self) -> Period:
        """Run the current plan on the plant for one period, move the cursor, plan the next."""
        if self.current is None:
            raise RuntimeError("advance() before plan()")
        T = self.config.controller.period
        self.simulator.step(self.current.plan.command)
        self.index += 1
        self._memory = None
        if self.cursor is Cursor.DISTANCE:
            self.time += T
            self.distance += self.path.speed * T
            if not self.path.closed:
                self.distance = min(self.distance, self.path.length)
        else:
            self.distance = self.path.speed * self.index * T
        return self.plan()

    # ----------------------------------------------------------------- changes

    def retune(self, config: Config) -> Period:
        """Apply ``config`` between periods and re-plan the current period.

        A change of weights only reuses the QP's matrices (``Controller.retuned``); the new
        controller takes over the loop state the current period was planned from (open-loop
        prediction, held heading). A change of ``sim`` or ``robot`` builds a new plant at
        the current true state. Raises (leaving the loop unchanged) if ``config`` cannot
        be built.
        """
        controller = self.controller.retuned(config)  # may raise: nothing has changed yet
        controller.restore(self._memory or self.controller.memory())
        if config.sim != self.config.sim or config.robot != self.config.robot:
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
        self.controller, self.config = controller, config
        self._memory = None
        return self.plan()

    def repath(self, path: Path) -> Period:
        """Follow ``path`` from the projection of the current reference point onto it (the
        same arc length when only the speed changed); re-plans the current period."""
        old = self.path
        if not (np.array_equal(old.waypoints, path.waypoints) and old.closed == path.closed):
            self.distance = path.project(old.at_distance(self.distance)[0])
        self.path = path
        return self.plan()

    def push(self, duration: float, force: tuple[float, float]) -> Push:
        """Push the upper body from now for ``duration`` s with ``force`` (N); returns it."""
        push = Push(start=self.simulator.truth().time, duration=duration, force=force)
        self.simulator.add_push(push)
        return push
