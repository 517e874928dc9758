"""The dashboard's GUI-free backend, by concept (this module gathers them for importers).

* :mod:`app.session`: the :class:`Session` (pending configuration, typed commands, the loop
  thread, publication);
* :mod:`app.lane`: a :class:`Lane` (the library's ``ClosedLoop`` plus bounded histories);
* :mod:`app.view`: the immutable snapshot records and the pure functions that build them;
* :mod:`app.pose`: where to draw the robot (no trimesh).
"""

from __future__ import annotations

from .lane import HISTORY_ROWS, PLOT_ROWS, TRAIL_POINTS, Lane
from .session import (
    DASHBOARD_PATH,
    DRAW_AREA,
    LATENCY_SAMPLES,
    LOOP_SCENARIO,
    MAX_PENDING_COMMANDS,
    MIN_PERIOD,
    RTF_SAMPLES,
    SIM_SPEED_RANGE,
    Command,
    Compare,
    PushAt,
    PushNow,
    Reset,
    Session,
    Step,
    draw_refusal,
    ground_point,
    scenario_names,
)
from .view import LaneView, LocalShapes, Numbers, PlotSeries, Pose, Snapshot

__all__ = [
    "DASHBOARD_PATH",
    "DRAW_AREA",
    "HISTORY_ROWS",
    "LATENCY_SAMPLES",
    "LOOP_SCENARIO",
    "MAX_PENDING_COMMANDS",
    "MIN_PERIOD",
    "PLOT_ROWS",
    "RTF_SAMPLES",
    "SIM_SPEED_RANGE",
    "TRAIL_POINTS",
    "Command",
    "Compare",
    "Lane",
    "LaneView",
    "LocalShapes",
    "Numbers",
    "PlotSeries",
    "Pose",
    "PushAt",
    "PushNow",
    "Reset",
    "Session",
    "Snapshot",
    "Step",
    "draw_refusal",
    "ground_point",
    "scenario_names",
]
