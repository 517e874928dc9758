"""Plants behind the controller: ``kinematic`` (exact model) and ``dynamic`` (lag, slip,
noise, pushes, tipping). A new plant joins with ``register_simulator(kind, factory)``."""

from .base import (
    SIMULATORS,
    PlantState,
    Push,
    Simulator,
    make_simulator,
    register_simulator,
)
from .dynamic import DynamicSimulator
from .kinematic import KinematicSimulator

register_simulator("kinematic", KinematicSimulator)
register_simulator("dynamic", DynamicSimulator)

__all__ = [
    "SIMULATORS",
    "DynamicSimulator",
    "KinematicSimulator",
    "PlantState",
    "Push",
    "Simulator",
    "make_simulator",
    "register_simulator",
]
