"""Plants behind the controller: ``kinematic`` (exact model) and ``dynamic`` (lag, slip,
noise, pushes, tipping)."""

from .base import PlantState, Simulator, make_simulator

__all__ = ["PlantState", "Simulator", "make_simulator"]
