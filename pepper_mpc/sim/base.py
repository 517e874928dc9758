"""The simulator interface shared by the kinematic and the dynamic plants.

A simulator owns the *true* state of the robot. Each control period the runner reads
:meth:`Simulator.truth` (logged), :meth:`Simulator.measure` (what the controller sees:
odometry and encoders), then hands the period's :class:`~pepper_mpc.model.Command` to
:meth:`Simulator.step`. Pushes are scheduled with :meth:`Simulator.add_push`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from ..config import Config
from ..model import Command, RobotState
from ..reference import Push


@dataclass(frozen=True)
class PlantState:
    """The true state at an instant, for logs, metrics and drawing.

    Attributes:
        time: s since reset.
        base, body: (3, 2) true position, velocity, acceleration of b and c (world axes).
        yaw, yaw_rate: true heading (rad) and rate (rad/s).
        cop: (2,) CoP from eq 4 on the true motion, plus the moment of any push. It lies
            outside D exactly when the robot tips (dynamic plant).
        push_force: (2,) horizontal force on the upper body now (N).
        tilt: angle of the base about a support edge (rad), 0 with all wheels down.
        tilt_edge: index of that edge of D (``geometry.triangle_edge_normals``), -1 if none.
        fallen: the combined CoM passed over the edge; stays True until reset.
    """

    time: float
    base: np.ndarray
    body: np.ndarray
    yaw: float
    yaw_rate: float
    cop: np.ndarray
    push_force: np.ndarray
    tilt: float = 0.0
    tilt_edge: int = -1
    fallen: bool = False


class Simulator(ABC):
    """A plant behind the controller."""

    def __init__(self, config: Config) -> None:
        self.config = config
        self.pushes: list[Push] = []

    @abstractmethod
    def reset(self, state: RobotState) -> None:
        """Restart at ``state`` (time 0, not fallen, no pushes pending)."""

    @abstractmethod
    def step(self, command: Command) -> None:
        """Advance by ``command.duration`` seconds under ``command``."""

    @abstractmethod
    def measure(self) -> RobotState:
        """What the controller's sensors report now."""

    @abstractmethod
    def truth(self) -> PlantState:
        """The true state now."""

    def add_push(self, push: Push) -> None:
        """Schedule a push (start time relative to the last reset)."""
        self.pushes.append(push)

    def push_force(self, t: float) -> np.ndarray:
        """Sum of the forces of the pushes active at ``t`` (N), shape (2,)."""
        total = np.zeros(2)
        for push in self.pushes:
            if push.active(t):
                total += push.force
        return total


def make_simulator(config: Config) -> Simulator:
    """The simulator named by ``config.sim.kind``."""
    if config.sim.kind == "dynamic":
        from .dynamic import DynamicSimulator

        return DynamicSimulator(config)
    from .kinematic import KinematicSimulator

    return KinematicSimulator(config)
