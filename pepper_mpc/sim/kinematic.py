"""The kinematic plant: the robot does exactly what the controller's model says.

Base and body integrate the commanded jerk exactly over the period (eq 6), the yaw its
constant acceleration; sensors are perfect. It is identical to the controller's model, so
closed and open loop coincide on it, the CoP of a solved QP stays inside D'' and the robot
never tips. It ignores pushes: a plant that does exactly what it is told cannot be pushed
(use ``sim.kind: dynamic`` for pushes).
"""

from __future__ import annotations

import numpy as np

from ..model import Command, RobotState, cop, integrate
from .base import PlantState, Simulator


class KinematicSimulator(Simulator):
    """Exact integration of the commanded jerks; perfect measurement."""

    def __init__(self, config) -> None:
        super().__init__(config)
        self.reset(RobotState.at_rest(np.zeros(2)))

    def reset(self, state: RobotState) -> None:
        self._state = RobotState(
            base=np.array(state.base, dtype=float),
            body=np.array(state.body, dtype=float),
            yaw=float(state.yaw),
            yaw_rate=float(state.yaw_rate),
        )
        self.time = 0.0
        self.pushes = []

    def step(self, command: Command) -> None:
        T = command.duration
        s = self._state
        rate_end = s.yaw_rate + command.yaw_acceleration * T
        self._state = RobotState(
            base=integrate(s.base, command.base_jerk, T),
            body=integrate(s.body, command.body_jerk, T),
            yaw=s.yaw + T * (s.yaw_rate + rate_end) / 2.0,
            yaw_rate=rate_end,
        )
        self.time += T

    def measure(self) -> RobotState:
        return self._state

    def truth(self) -> PlantState:
        s = self._state
        robot = self.config.robot
        p = cop(s.base[0], s.base[2], s.body[0], s.body[2], robot)
        return PlantState(
            time=self.time,
            base=s.base,
            body=s.body,
            yaw=s.yaw,
            yaw_rate=s.yaw_rate,
            cop=p,
            push_force=np.zeros(2),
        )
