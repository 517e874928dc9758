"""Plants behind the controller: ``kinematic`` (exact model), ``dynamic`` (lag, slip,
noise, pushes, tipping) and, with the ``[mujoco]`` extra, ``mujoco`` (rigid bodies and
contacts in MuJoCo). A new plant joins with ``register_simulator(kind, factory)``."""

import importlib.util

from .base import (
    SIMULATORS,
    CopExtremes,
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
if importlib.util.find_spec("mujoco") is not None:  # optional: offered only when installed
    register_simulator("mujoco", "pepper_mpc.sim.mujoco:MujocoSimulator")

__all__ = [
    "SIMULATORS",
    "CopExtremes",
    "DynamicSimulator",
    "KinematicSimulator",
    "PlantState",
    "Push",
    "Simulator",
    "make_simulator",
    "register_simulator",
]
