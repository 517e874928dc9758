"""The simulator interface shared by the kinematic and the dynamic plants.

A simulator owns the *true* state of the robot. Each control period the runner reads
:meth:`Simulator.truth` (logged), :meth:`Simulator.measure` (what the controller sees:
odometry and encoders), then hands the period's :class:`~pepper_mpc.model.Command` to
:meth:`Simulator.step`. Pushes (:class:`Push`) are scheduled with :meth:`Simulator.add_push`.

Plants join :data:`SIMULATORS` with :func:`register_simulator` (the kinematic and dynamic
ones in ``pepper_mpc/sim/__init__.py``); :func:`make_simulator` builds the one
``config.sim.kind`` names. A registration may name its class as ``"module:Class"``, imported
only when that plant is made (for plants with optional dependencies).
"""

from __future__ import annotations

import importlib
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..config import Config
from ..errors import ConfigError
from ..model import Command, RobotState


@dataclass(frozen=True)
class Push:
    """A horizontal force (N) on the upper body from ``start`` (s) for ``duration`` (s)."""

    start: float
    duration: float
    force: tuple[float, float]

    def active(self, t: float) -> bool:
        return self.start <= t < self.start + self.duration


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


@dataclass(frozen=True)
class CopExtremes:
    """The CoP's extremes inside the last period (between two period starts), at the
    plant's internal steps, for the metrics (the CSV samples period starts only).

    Attributes:
        max_octagon_ratio: largest ``geometry.octagon_ratio`` of the CoP relative to b.
        min_support_margin: smallest ``geometry.support_margin`` of the CoP to D (m).
    """

    max_octagon_ratio: float
    min_support_margin: float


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

    def period_extremes(self) -> CopExtremes | None:
        """The CoP's extremes inside the last period, or None (not computed by this plant,
        or no period since the reset)."""
        return None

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


#: A plant's factory: a callable ``(config) -> Simulator`` (usually the class), or its
#: ``"module:attribute"`` name, imported when first made.
SimulatorFactory = Callable[[Config], Simulator] | str
#: ``sim.kind`` -> factory. Join with :func:`register_simulator`.
SIMULATORS: dict[str, SimulatorFactory] = {}


def register_simulator(kind: str, factory: SimulatorFactory) -> None:
    """Make ``sim.kind: kind`` build ``factory(config)`` (replacing any earlier entry)."""
    SIMULATORS[kind] = factory


def make_simulator(config: Config) -> Simulator:
    """The simulator named by ``config.sim.kind`` (see :data:`SIMULATORS`)."""
    kind = config.sim.kind
    if kind not in SIMULATORS:
        known = ", ".join(SIMULATORS)
        raise ConfigError(f"unknown simulator {kind!r} (known: {known})", "sim.kind")
    factory = SIMULATORS[kind]
    if isinstance(factory, str):
        module, _, attribute = factory.partition(":")
        factory = SIMULATORS[kind] = getattr(importlib.import_module(module), attribute)
    return factory(config)
