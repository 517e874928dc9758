"""The log of a run: one CSV row per control period (:class:`~pepper_mpc.loop.Period`).

Row ``k`` (``t = kT``, ``k = 0..round(duration / T)``) records the *true* plant state at the
start of the period, before that period's command acts, the reference at ``t``, and the
status and wall time of the QP solved in that period. See :data:`CSV_COLUMNS`. The periods
come from :class:`~pepper_mpc.loop.ClosedLoop` (time cursor); :func:`csv_row` turns one into
a row, :class:`CsvWriter` streams rows, :class:`RunLog` keeps them as columns.

Python API::

    import pepper_mpc
    log = pepper_mpc.simulate(pepper_mpc.resolve_preset("paper_set1"),
                              pepper_mpc.Scenario.named("sharp_turn"))
    log.columns["base_x"], log.metrics.tracking_rms
"""

from __future__ import annotations

import csv
import io
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .config import Config
from .controller import Controller, Plan
from .files import Output
from .loop import ClosedLoop, Cursor, Period
from .metrics import Metrics, MetricsAccumulator
from .scenarios import Scenario
from .sim import PlantState, Simulator

#: The CSV contract (other tools rely on it exactly); extra columns only after these.
CSV_COLUMNS = (
    "t",
    "ref_x",
    "ref_y",
    "ref_vx",
    "ref_vy",
    "base_x",
    "base_y",
    "base_yaw",
    "base_vx",
    "base_vy",
    "base_ax",
    "base_ay",
    "body_x",
    "body_y",
    "cop_x",
    "cop_y",
    "tilt",
    "fallen",
    "qp_status",
    "solve_us",
)
#: Extra columns, after the contract's.
EXTRA_COLUMNS = ("body_vx", "body_vy", "push_fx", "push_fy", "qp_iterations")
COLUMNS = CSV_COLUMNS + EXTRA_COLUMNS
_TEXT_COLUMNS = ("qp_status",)


@dataclass
class RunLog:
    """A finished run: ``columns`` maps each name of :data:`COLUMNS` to an array (rows,)."""

    columns: dict[str, np.ndarray]
    metrics: Metrics
    config: Config
    scenario: Scenario
    duration: float

    def to_csv(self, path: str | Path) -> None:
        """Write the log as CSV (by ``files.py``'s rule: atomically for a regular file)."""
        with CsvWriter(path) as writer:
            for k in range(len(self.columns["t"])):
                writer.write([self.columns[c][k] for c in COLUMNS])


class CsvWriter:
    """Streams rows to ``path`` by ``files.py``'s rule: a regular file is written to a
    temporary file renamed over it when closed cleanly; ``-``, FIFOs and devices are streamed."""

    def __init__(self, path: str | Path) -> None:
        self.path = path
        self._output = Output(path)
        self._file = io.TextIOWrapper(self._output.handle, encoding="utf-8", newline="")
        self._csv = csv.writer(self._file, lineterminator="\n")
        self._csv.writerow(COLUMNS)

    def write(self, values: list) -> None:
        """One row, values in :data:`COLUMNS` order."""
        self._csv.writerow([_format(v) for v in values])

    def write_period(self, period: Period) -> None:
        self.write(csv_row(period))

    def __enter__(self) -> CsvWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            self._file.detach()  # the text layer's last rows into the output's buffer
        except BaseException:
            self._output.discard()
            if exc_type is None:
                raise
        if exc_type is None:
            self._output.commit()  # removes its temporary file itself if that fails
        else:
            self._output.discard()


def _format(value) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, (bool, np.bool_)):
        return str(int(value))
    v = float(value)
    if v.is_integer() and abs(v) < 1e15:
        return str(int(v))
    return f"{v:.10g}"


def csv_text(columns: dict[str, np.ndarray]) -> str:
    """The CSV of some rows as text (for downloads)."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(COLUMNS)
    for k in range(len(columns["t"])):
        writer.writerow([_format(columns[c][k]) for c in COLUMNS])
    return out.getvalue()


def csv_row(period: Period) -> list:
    """The row of ``period``, in :data:`COLUMNS` order."""
    ref = period.reference
    return row_values(period.time, ref.position, ref.velocity, period.truth, period.plan)


def row_values(
    t: float, ref_pos: np.ndarray, ref_vel: np.ndarray, truth: PlantState, plan: Plan
) -> list:
    """One row in :data:`COLUMNS` order, by attribute (see :func:`csv_row`)."""
    b, c, push = truth.base, truth.body, truth.push_force
    return [
        t,
        ref_pos[0],
        ref_pos[1],
        ref_vel[0],
        ref_vel[1],
        b[0, 0],
        b[0, 1],
        truth.yaw,
        b[1, 0],
        b[1, 1],
        b[2, 0],
        b[2, 1],
        c[0, 0],
        c[0, 1],
        truth.cop[0],
        truth.cop[1],
        truth.tilt,
        int(truth.fallen),
        plan.status,
        plan.solve_time * 1e6,
        c[1, 0],
        c[1, 1],
        push[0],
        push[1],
        plan.iterations,
    ]


class Run:
    """A run in progress on a :class:`~pepper_mpc.loop.ClosedLoop` (time cursor):
    :meth:`periods_iter` yields the :class:`Period` records, :meth:`rows` their CSV rows;
    both feed :attr:`metrics`. The loop is reset at construction and planned when the
    iteration starts (so ``run.simulator`` may still be reset to another state)."""

    def __init__(
        self,
        config: Config,
        scenario: Scenario,
        duration: float | None = None,
        simulator: Simulator | None = None,
        controller: Controller | None = None,
    ) -> None:
        self.config = config
        self.scenario = scenario
        self.duration = float(scenario.duration if duration is None else duration)
        T = config.controller.period
        self.periods = int(round(self.duration / T)) + 1
        self.loop = ClosedLoop(
            config,
            scenario.path,
            Cursor.TIME,
            pushes=scenario.pushes,
            controller=controller,
            simulator=simulator,
        )
        self.controller = self.loop.controller
        self.simulator = self.loop.simulator
        self.metrics = MetricsAccumulator(config.robot.support_radius)

    def periods_iter(self) -> Iterator[Period]:
        period = self.loop.plan()
        for k in range(self.periods):
            self.metrics.add(period)
            yield period
            if k + 1 < self.periods:
                period = self.loop.advance()

    def rows(self) -> Iterator[list]:
        for period in self.periods_iter():
            yield csv_row(period)


def simulate(
    config: Config,
    scenario: Scenario,
    duration: float | None = None,
    csv_path: str | Path | None = None,
    keep: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> RunLog:
    """Run ``scenario`` under ``config`` for ``duration`` s (default: the scenario's).

    Args:
        csv_path: stream the rows to this CSV file (written atomically at the end).
        keep: keep the rows in memory (``RunLog.columns``); False for very long runs.
        progress: called as ``progress(done, total)`` every period.

    Returns:
        The log (columns empty when ``keep`` is False) and its metrics.
    """
    run = Run(config, scenario, duration)
    kept: list[list] = []
    writer = CsvWriter(csv_path) if csv_path is not None else None
    try:
        for k, row in enumerate(run.rows()):
            if writer is not None:
                writer.write(row)
            if keep:
                kept.append(row)
            if progress is not None:
                progress(k + 1, run.periods)
    except BaseException:
        if writer is not None:
            writer.__exit__(RuntimeError, None, None)
        raise
    if writer is not None:
        writer.__exit__(None, None, None)
    columns = _columns(kept)
    return RunLog(columns, run.metrics.result(), config, scenario, run.duration)


def _columns(rows: list[list]) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for i, name in enumerate(COLUMNS):
        values = [row[i] for row in rows]
        out[name] = np.array(values, dtype=object if name in _TEXT_COLUMNS else float)
    if "qp_status" in out:
        out["qp_status"] = out["qp_status"].astype(str)
    return out
