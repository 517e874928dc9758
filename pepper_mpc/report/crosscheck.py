"""The MuJoCo cross-check (issue 17): the paper's linear model against a multibody plant.

This module is the section's one place: :func:`experiments` returns its
:class:`~.spec.Experiment` values (runs on ``sim.kind: mujoco`` through
:class:`~.spec.Setting`, their claims and figure functions, and ``compute`` for what is not a
plain run, such as a grid of pushes), appended after the report's own sections. Runs on a
plant that is not installed are reported as not run (``running.plant_unavailable``).
"""

from __future__ import annotations

from .spec import Experiment


def experiments(quick: bool = False) -> list[Experiment]:
    """The cross-check's sections, in the order of the report (none yet)."""
    return []
