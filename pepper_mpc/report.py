"""``pepper-mpc report``: the paper's Figs. 5-9 and the experiments it describes in words.

``pepper-mpc report --out DIR [--quick]`` runs every experiment headless and writes into DIR:

* ``report.md``: the metrics table (one row per run), each figure, and under each figure one
  or two sentences *computed from the numbers* saying whether it shows what the paper
  reports (``Claim``); nothing in the verdicts is hard-coded;
* ``fig5.png`` ... ``fig9.png`` (Section IV's figures) and ``zeta_sweep.png``,
  ``alpha3_tradeoff.png``, ``high_speed.png``, ``push.png`` (the worded experiments);
* ``metrics.json``: every run's metrics and every claim, for scripts and tests;
* ``runs/<run>.csv``: every run's log (the ``pepper-mpc run`` CSV columns).

The experiments (Section IV of Lafaye et al. 2014; MATH_NOTES.md, "Behaviour the paper
reports"):

* Fig. 5: ``paper_set1`` on ``sharp_turn``; Fig. 6: ``paper_set2``; Fig. 7:
  ``paper_one_mass``; Fig. 8: ``paper_open_loop`` (open loop on the dynamic plant, next to
  the same controller in closed loop on the same plant); Fig. 9: ``paper_set1`` on
  ``complex``;
* the ``zeta_f`` sweep from 0 to 1 with ``alpha_3 = 5e4`` (set 2's value) on the straight
  start of ``sharp_turn``;
* ``high_speed``: 1-mass against 2-mass, on the dynamic plant and on the kinematic one;
* ``push``: closed against open loop on the dynamic plant;
* the trade-off: tracking error against CoP octagon ratio as ``alpha_3`` sweeps decades.

Runs on the dynamic plant (``pepper_mpc/sim/dynamic.py``) are reported as not run, saying
why, when that module is not installed; nothing is put in their place.

``--quick`` shortens the runs (:data:`QUICK_DURATIONS`) and the sweeps (three points each)
so that the whole report takes seconds; the claims are the same.

matplotlib is imported only when figures are drawn (Agg backend, no display needed).
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import io
import json
import math
import sys
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path as FilePath
from typing import Any

import numpy as np

from . import geometry
from .config import Config, resolve_preset, with_overrides
from .errors import PepperMPCError
from .files import atomic_write_bytes, atomic_write_text
from .reference import Scenario
from .runner import RunLog, simulate

#: Run durations (s) under ``--quick``, by scenario; long enough for every claim's window.
QUICK_DURATIONS = {"sharp_turn": 6.0, "complex": 9.0, "high_speed": 5.0, "push": 8.0}
#: alpha_3 of the zeta_f sweep: set 2's "huge" value (paper, Fig. 6).
LARGE_ALPHA3 = 5e4
#: zeta_f values of the sweep (full, quick).
ZETA_POINTS = tuple(round(0.1 * i, 1) for i in range(11))
ZETA_POINTS_QUICK = (0.0, 0.5, 1.0)
#: Duration (s) of the zeta_f runs: the straight start of sharp_turn (its corner is at 3.3 s).
ZETA_DURATION = 3.0
#: Window (s) after the start in which the base's backward excursion is measured.
BACKWARD_WINDOW = 1.0
#: alpha_3 values of the trade-off sweep (decades; full, quick).
ALPHA3_POINTS = (1e-2, 1e-1, 1.0, 1e1, 1e2, 1e3, 1e4, 1e5)
ALPHA3_POINTS_QUICK = (1.0, 1e2, 1e4)

# Thresholds of the verdicts (each is printed next to the verdict it decides).
#: |c - b| (m) below which the upper body counts as "straight above the base".
STRAIGHT_BODY = 1e-3
#: Backward excursion (m) above which the base counts as "first moving backwards".
BACKWARD_MIN = 5e-3
#: Octagon ratio above which the CoP counts as "about to reach its constraint" in a curve.
NEAR_BOUND_RATIO = 0.8
#: The 1-mass model "tracks adequately": RMS error at most this factor times the 2-mass one.
ADEQUATE_TRACKING = 1.5
#: Numerical slack on the hard D'' constraint (ratio), solver tolerance.
RATIO_TOLERANCE = 1e-6
#: Octagon-ratio tolerance when checking that a sweep is monotone.
MONOTONE_TOLERANCE = 1e-3
#: Time (s) after a push starts at which recovery is measured.
RECOVERY_TIME = 2.0
#: Base deviation (m) caused by a push above which the controller counts as reacting.
REACTION_MIN = 1e-3
#: A push is recovered when its base deviation falls below this fraction of its peak.
RECOVERY_FRACTION = 0.5
#: Half width (s) of the window around the first corner in which "the turn" is measured.
TURN_WINDOW = 1.5
#: zeta_f of the diagnostic alpha_3 sweep (pure CoP centring), next to the presets' 0.5.
DIAGNOSTIC_ZETA = 1.0

DYNAMIC_MISSING = (
    "not run: the dynamic simulator (pepper_mpc/sim/dynamic.py) is not available in this tree"
)


# ----------------------------------------------------------------------------- specs


@dataclass(frozen=True)
class RunSpec:
    """One simulation of the report.

    Attributes:
        key: unique name (also the CSV's file name).
        label: legend label.
        preset: shipped preset name.
        scenario: named scenario.
        overrides: ``--set`` style ``KEY=VALUE`` strings applied to the preset.
        duration: s, or None for the scenario's own.
    """

    key: str
    label: str
    preset: str
    scenario: str
    overrides: tuple[str, ...] = ()
    duration: float | None = None
    no_pushes: bool = False

    def config(self) -> Config:
        config = resolve_preset(self.preset)
        return with_overrides(config, list(self.overrides)) if self.overrides else config

    def scenario_object(self) -> Scenario:
        """The named scenario, without its pushes if ``no_pushes``."""
        scenario = Scenario.named(self.scenario)
        return dataclasses.replace(scenario, pushes=()) if self.no_pushes else scenario

    def describe(self) -> str:
        """``preset [overrides]``, for the table."""
        extra = ", ".join(self.overrides + (("no pushes",) if self.no_pushes else ()))
        return f"{self.preset} [{extra}]" if extra else self.preset


@dataclass(frozen=True)
class Experiment:
    """A section of the report: its runs, its figure, what the paper reports."""

    key: str
    label: str
    title: str
    paper: str
    runs: tuple[RunSpec, ...]
    figure: str


@dataclass(frozen=True)
class Claim:
    """A statement of the paper, checked on the metrics.

    Attributes:
        key: stable id (``"fig6.cop_vs_tracking"``), used by the tests.
        experiment: the key of the experiment it belongs to.
        paper: what the paper reports, in words.
        holds: True / False from the numbers; None when its runs could not be made.
        evidence: the numbers, as a sentence.
    """

    key: str
    experiment: str
    paper: str
    holds: bool | None
    evidence: str

    def sentence(self) -> str:
        word = {True: "Reproduced", False: "Not reproduced", None: "Not checked"}[self.holds]
        return f"**{word}** ({self.paper}): {self.evidence}"


@dataclass
class Results:
    """Logs of the runs by key (absent when a run could not be made, with the reason)."""

    logs: dict[str, RunLog] = field(default_factory=dict)
    missing: dict[str, str] = field(default_factory=dict)

    def get(self, key: str) -> RunLog | None:
        return self.logs.get(key)


def _quick_duration(scenario: str, quick: bool) -> float | None:
    return QUICK_DURATIONS[scenario] if quick else None


def experiments(quick: bool = False) -> list[Experiment]:
    """The report's experiments, in the order of the report."""
    sharp = _quick_duration("sharp_turn", quick)
    dyn = ("sim.kind=dynamic",)
    zetas = ZETA_POINTS_QUICK if quick else ZETA_POINTS
    alphas = ALPHA3_POINTS_QUICK if quick else ALPHA3_POINTS
    zeta_duration = 2.0 if quick else ZETA_DURATION
    return [
        Experiment(
            "fig5",
            "Fig. 5",
            "Closed loop, 2-mass model, weight set 1, sharp 90-degree turn",
            "the base starts turning before the corner, the upper body leans toward the inside "
            "of the turn, the CoP stays inside D'', safely away from its boundary",
            (RunSpec("fig5", "2-mass, set 1", "paper_set1", "sharp_turn", duration=sharp),),
            "fig5.png",
        ),
        Experiment(
            "fig6",
            "Fig. 6",
            "Closed loop, 2-mass model, weight set 2 (alpha_3 = 5e4)",
            "the CoP is kept even closer to the centre, at the expense of a larger tracking error",
            (RunSpec("fig6", "2-mass, set 2", "paper_set2", "sharp_turn", duration=sharp),),
            "fig6.png",
        ),
        Experiment(
            "fig7",
            "Fig. 7",
            "Closed loop, 1-mass model, weight set 1",
            "the base still tracks the reference but the upper body no longer helps, so the "
            "CoP goes closer to the boundary of the support polygon",
            (RunSpec("fig7", "1-mass, set 1", "paper_one_mass", "sharp_turn", duration=sharp),),
            "fig7.png",
        ),
        Experiment(
            "fig8",
            "Fig. 8",
            "Open loop, 2-mass model, weight set 1, on the dynamic simulator",
            "without feedback the robot is still driven correctly but drifts from the "
            "reference; its motion is slightly less smooth (on the robot)",
            (
                RunSpec(
                    "fig8_open",
                    "open loop (dynamic plant)",
                    "paper_open_loop",
                    "sharp_turn",
                    duration=sharp,
                ),
                RunSpec(
                    "fig8_closed",
                    "closed loop (dynamic plant)",
                    "paper_set1",
                    "sharp_turn",
                    dyn,
                    duration=sharp,
                ),
            ),
            "fig8.png",
        ),
        Experiment(
            "fig9",
            "Fig. 9",
            "Closed loop, 2-mass model, weight set 1, a more complex path",
            "the upper body leans inside every curve and the CoP comes close to its bound in "
            "each turn",
            (
                RunSpec(
                    "fig9",
                    "2-mass, set 1",
                    "paper_set1",
                    "complex",
                    duration=_quick_duration("complex", quick),
                ),
            ),
            "fig9.png",
        ),
        Experiment(
            "zeta_sweep",
            "zeta_f sweep",
            f"zeta_f from 0 to 1 with a large alpha_3 (= {LARGE_ALPHA3:g}), straight start "
            "of sharp_turn",
            "zeta_f = 0 keeps the upper body straight above the base; zeta_f near 1 behaves "
            "like an inverted pendulum: asked to go forward, the base first moves backwards",
            tuple(
                RunSpec(
                    f"zeta_{z:.2f}",
                    f"zeta_f = {z:g}",
                    "paper_set1",
                    "sharp_turn",
                    (f"weights.alpha3={LARGE_ALPHA3:g}", f"weights.zeta_f={z:g}"),
                    duration=zeta_duration,
                )
                for z in zetas
            ),
            "zeta_sweep.png",
        ),
        Experiment(
            "high_speed",
            "High speed",
            "1-mass against 2-mass at 1.3 m/s with sharp turns",
            "at high speed the 1-mass model quickly loses balance (on the real robot) while "
            "the 2-mass model keeps it",
            (
                RunSpec(
                    "high_speed_2mass_dynamic",
                    "2-mass, dynamic plant",
                    "paper_set1",
                    "high_speed",
                    dyn,
                    _quick_duration("high_speed", quick),
                ),
                RunSpec(
                    "high_speed_1mass_dynamic",
                    "1-mass, dynamic plant",
                    "paper_one_mass",
                    "high_speed",
                    dyn,
                    _quick_duration("high_speed", quick),
                ),
                RunSpec(
                    "high_speed_2mass_realistic",
                    "2-mass, realistic plant",
                    "realistic",
                    "high_speed",
                    (),
                    _quick_duration("high_speed", quick),
                ),
                RunSpec(
                    "high_speed_1mass_realistic",
                    "1-mass, realistic plant",
                    "realistic",
                    "high_speed",
                    ("controller.model=one_mass",),
                    _quick_duration("high_speed", quick),
                ),
                RunSpec(
                    "high_speed_2mass_kinematic",
                    "2-mass, kinematic plant",
                    "paper_set1",
                    "high_speed",
                    (),
                    _quick_duration("high_speed", quick),
                ),
                RunSpec(
                    "high_speed_1mass_kinematic",
                    "1-mass, kinematic plant",
                    "paper_one_mass",
                    "high_speed",
                    (),
                    _quick_duration("high_speed", quick),
                ),
            ),
            "high_speed.png",
        ),
        Experiment(
            "push",
            "Push recovery",
            "pushes on the dynamic plant, closed against open loop",
            "closed loop reacts to perturbations; open loop does not react",
            (
                RunSpec(
                    "push_closed",
                    "closed loop (dynamic plant)",
                    "paper_set1",
                    "push",
                    dyn,
                    _quick_duration("push", quick),
                ),
                RunSpec(
                    "push_open",
                    "open loop (dynamic plant)",
                    "paper_open_loop",
                    "push",
                    (),
                    _quick_duration("push", quick),
                ),
                RunSpec(
                    "push_closed_unpushed",
                    "closed loop, no pushes",
                    "paper_set1",
                    "push",
                    dyn,
                    _quick_duration("push", quick),
                    no_pushes=True,
                ),
                RunSpec(
                    "push_open_unpushed",
                    "open loop, no pushes",
                    "paper_open_loop",
                    "push",
                    (),
                    _quick_duration("push", quick),
                    no_pushes=True,
                ),
            ),
            "push.png",
        ),
        Experiment(
            "alpha3_sweep",
            "alpha_3 trade-off",
            "tracking error against CoP margin as alpha_3 sweeps decades (set 1 otherwise, "
            "sharp_turn)",
            "a larger alpha_3 keeps the CoP closer to the centre at the cost of tracking "
            "error: the compromise follows the weights in a straightforward way",
            tuple(
                RunSpec(
                    f"alpha3_{a:.0e}",
                    f"alpha_3 = {a:g}",
                    "paper_set1",
                    "sharp_turn",
                    (f"weights.alpha3={a:g}",),
                    duration=sharp,
                )
                for a in alphas
            )
            + tuple(
                RunSpec(
                    f"alpha3_{a:.0e}_zeta1",
                    f"alpha_3 = {a:g}, zeta_f = 1",
                    "paper_set1",
                    "sharp_turn",
                    (f"weights.alpha3={a:g}", f"weights.zeta_f={DIAGNOSTIC_ZETA:g}"),
                    duration=sharp,
                )
                for a in alphas
            ),
            "alpha3_tradeoff.png",
        ),
    ]


# ----------------------------------------------------------------------------- running


def dynamic_available() -> bool:
    """True when the dynamic simulator's module is installed."""
    return importlib.util.find_spec("pepper_mpc.sim.dynamic") is not None


class Progress:
    """A progress bar over the control periods of all runs: tqdm if installed, else a
    line on stderr per run."""

    def __init__(self, total: int, runs: int, enabled: bool = True) -> None:
        self.enabled = enabled
        self.runs = runs
        self.index = 0
        self._done = 0
        self._bar = None
        if not enabled:
            return
        try:
            from tqdm import tqdm
        except ImportError:
            self._bar = None
        else:
            self._bar = tqdm(
                total=total, unit="period", desc="report", file=sys.stderr, dynamic_ncols=True
            )

    def start(self, key: str) -> None:
        self.index += 1
        self._done = 0
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.set_postfix_str(f"run {self.index}/{self.runs} {key}")
        else:
            print(f"report: run {self.index}/{self.runs} {key}", file=sys.stderr, flush=True)

    def update(self, done: int, total: int) -> None:
        if self._bar is not None:
            self._bar.update(done - self._done)
        self._done = done

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def _periods(spec: RunSpec, config: Config) -> int:
    duration = (
        spec.duration if spec.duration is not None else Scenario.named(spec.scenario).duration
    )
    return int(round(duration / config.controller.period)) + 1


def run_experiments(
    exps: Iterable[Experiment], progress: bool = True, runs_dir: FilePath | None = None
) -> Results:
    """Run every spec of ``exps`` (dynamic-plant runs only if that plant exists).

    Args:
        progress: show a progress bar on stderr.
        runs_dir: write each run's CSV there (``<key>.csv``).
    """
    specs = [spec for exp in exps for spec in exp.runs]
    configs = {spec.key: spec.config() for spec in specs}
    results = Results()
    have_dynamic = dynamic_available()
    todo = []
    for spec in specs:
        if configs[spec.key].sim.kind == "dynamic" and not have_dynamic:
            results.missing[spec.key] = DYNAMIC_MISSING
        else:
            todo.append(spec)
    bar = Progress(sum(_periods(s, configs[s.key]) for s in todo), len(todo), progress)
    try:
        for spec in todo:
            bar.start(spec.key)
            config = configs[spec.key]
            csv_path = runs_dir / f"{spec.key}.csv" if runs_dir is not None else None
            try:
                log = simulate(
                    config,
                    spec.scenario_object(),
                    spec.duration,
                    csv_path=csv_path,
                    progress=bar.update,
                )
            except Exception as exc:  # noqa: BLE001 - reported in the table, see below
                if config.sim.kind != "dynamic":
                    raise
                # The dynamic plant is another helper's module, possibly half-written: say
                # in the report that its runs failed, and why, instead of losing the rest.
                results.missing[spec.key] = f"run failed: {type(exc).__name__}: {exc}"
                continue
            results.logs[spec.key] = log
    finally:
        bar.close()
    return results


# ----------------------------------------------------------------------------- analysis


def cop_relative(log: RunLog) -> np.ndarray:
    """CoP minus base, world axes (rows, 2), m."""
    c = log.columns
    return np.stack([c["cop_x"] - c["base_x"], c["cop_y"] - c["base_y"]], axis=1)


def body_offset_in_base(log: RunLog) -> np.ndarray:
    """c - b in the base's frame (rows, 2), m: the frame of H (axis-aligned at fixed yaw)."""
    c = log.columns
    dx, dy = c["body_x"] - c["base_x"], c["body_y"] - c["base_y"]
    cy, sy = np.cos(c["base_yaw"]), np.sin(c["base_yaw"])
    return np.stack([cy * dx + sy * dy, -sy * dx + cy * dy], axis=1)


def octagon_ratios(log: RunLog) -> np.ndarray:
    """``geometry.octagon_ratio`` of the CoP relative to the base, per row."""
    return geometry.octagon_ratio(cop_relative(log), log.config.robot.support_radius)


def support_margins(log: RunLog) -> np.ndarray:
    """Signed distance (m) of the CoP to D's edges per row, negative outside."""
    c = log.columns
    cop = np.stack([c["cop_x"], c["cop_y"]], axis=1)
    base = np.stack([c["base_x"], c["base_y"]], axis=1)
    return geometry.support_margin(cop, base, c["base_yaw"], log.config.robot.support_radius)


def tracking_errors(log: RunLog) -> np.ndarray:
    """|b - B_ref| per row (m)."""
    c = log.columns
    return np.hypot(c["base_x"] - c["ref_x"], c["base_y"] - c["ref_y"])


def jerk_rms(log: RunLog) -> float:
    """RMS of the base's jerk (m/s^3), finite differences of the logged acceleration."""
    c = log.columns
    T = log.config.controller.period
    acc = np.stack([c["base_ax"], c["base_ay"]], axis=1)
    jerk = np.diff(acc, axis=0) / T
    return float(np.sqrt(np.mean(np.sum(jerk**2, axis=1)))) if len(jerk) else 0.0


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """z of a x b for (..., 2) arrays."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


@dataclass(frozen=True)
class Corner:
    """The first turn of a polyline path.

    Attributes:
        point: (2,) the corner (m).
        incoming, outgoing: (2,) unit tangents before and after it.
        turn: +1 for a left (counter-clockwise) turn, -1 for a right turn.
        time: s at which the reference reaches the corner.
    """

    point: np.ndarray
    incoming: np.ndarray
    outgoing: np.ndarray
    turn: float
    time: float


def first_corner(scenario: Scenario, min_angle: float = math.radians(30.0)) -> Corner | None:
    """The first waypoint where the path turns by more than ``min_angle`` (rad)."""
    pts = scenario.path.waypoints
    travelled = 0.0
    for i in range(1, len(pts) - 1):
        a, b = pts[i] - pts[i - 1], pts[i + 1] - pts[i]
        la, lb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
        travelled += la
        if la < 1e-12 or lb < 1e-12:
            continue
        ua, ub = a / la, b / lb
        angle = math.atan2(float(_cross(ua, ub)), float(ua @ ub))
        if abs(angle) > min_angle:
            return Corner(
                pts[i].copy(), ua, ub, math.copysign(1.0, angle), travelled / scenario.path.speed
            )
    return None


@dataclass(frozen=True)
class TurnBehaviour:
    """How a run takes a corner.

    Attributes:
        base_inside_at_corner: m, lateral displacement of the base toward the inside of the
            turn (from the incoming line) when the reference reaches the corner.
        lean_inside: m, the signed lateral body offset (c - b across the incoming direction,
            positive toward the inside) at the instant of its largest magnitude in the
            second before the corner.
        lean_time: s, that instant.
        max_outward_lean: m, the largest lean toward the outside in that second (>= 0).
    """

    base_inside_at_corner: float
    lean_inside: float
    lean_time: float
    max_outward_lean: float


def turn_behaviour(log: RunLog, corner: Corner, window: float = 1.0) -> TurnBehaviour:
    """Measure :class:`TurnBehaviour` on ``log`` for ``corner``."""
    c = log.columns
    t = c["t"]
    base = np.stack([c["base_x"], c["base_y"]], axis=1)
    body = np.stack([c["body_x"], c["body_y"]], axis=1)
    lateral_base = _cross(corner.incoming, base - corner.point) * corner.turn
    at_corner = float(np.interp(corner.time, t, lateral_base))
    lean = _cross(corner.incoming, body - base) * corner.turn
    mask = (t >= corner.time - window) & (t <= corner.time)
    if not mask.any():
        return TurnBehaviour(at_corner, 0.0, corner.time, 0.0)
    idx = np.flatnonzero(mask)
    k = idx[np.argmax(np.abs(lean[idx]))]
    return TurnBehaviour(at_corner, float(lean[k]), float(t[k]), float(max(0.0, -lean[idx].min())))


@dataclass(frozen=True)
class Curve:
    """A curve of the reference: rows ``start..stop`` (exclusive) turning ``turn`` (+1 left).

    Attributes:
        lean_inside: m, signed lateral body offset (positive inside) at the instant of its
            largest magnitude in the curve and the half second before it.
        max_ratio: the CoP's largest octagon ratio in that window.
    """

    start: int
    stop: int
    turn: float
    lean_inside: float
    max_ratio: float


def curves(
    log: RunLog, min_rate: float = 0.3, min_duration: float = 0.5, lead: float = 0.5
) -> list[Curve]:
    """The curves of the reference, where its heading turns faster than ``min_rate`` (rad/s)
    for at least ``min_duration`` (s), each with the body's lean and the CoP's ratio."""
    c = log.columns
    T = log.config.controller.period
    vel = np.stack([c["ref_vx"], c["ref_vy"]], axis=1)
    speed = np.linalg.norm(vel, axis=1)
    moving = speed > 1e-9
    if moving.sum() < 3:
        return []
    # Heading of the reference; where it stands still, the last heading it had (so that
    # stopping is not a turn).
    index = np.maximum.accumulate(np.where(moving, np.arange(len(speed)), 0))
    index = np.where(moving[index], index, int(np.argmax(moving)))
    heading = np.unwrap(np.arctan2(vel[index, 1], vel[index, 0]))
    rate = np.gradient(heading) / T
    width = 5  # moving average over 0.5 s: the 5 cm polyline makes the rate jumpy
    rate = np.convolve(rate, np.ones(width) / width, mode="same")
    rate[~moving] = 0.0
    sign = np.where(rate > min_rate, 1, np.where(rate < -min_rate, -1, 0))
    unit = np.where(moving[:, None], vel / np.maximum(speed, 1e-12)[:, None], 0.0)
    base = np.stack([c["base_x"], c["base_y"]], axis=1)
    body = np.stack([c["body_x"], c["body_y"]], axis=1)
    lateral = _cross(unit, body - base)
    ratios = octagon_ratios(log)
    found: list[Curve] = []
    k = 0
    while k < len(sign):
        if sign[k] == 0:
            k += 1
            continue
        stop = k
        while stop < len(sign) and sign[stop] == sign[k]:
            stop += 1
        if (stop - k) * T >= min_duration:
            lo = max(0, k - int(round(lead / T)))
            window = slice(lo, stop)
            turn = float(sign[k])
            lean = lateral[window] * turn
            j = int(np.argmax(np.abs(lean)))
            found.append(Curve(k, stop, turn, float(lean[j]), float(ratios[window].max())))
        k = stop
    return found


@dataclass(frozen=True)
class PhaseRatios:
    """Largest CoP octagon ratio of a run, overall and around its first corner.

    Attributes:
        overall, overall_time: over the whole run, and when (s).
        turn: within ``TURN_WINDOW`` s of the first corner (``overall`` if there is none).
    """

    overall: float
    overall_time: float
    turn: float


def phase_ratios(log: RunLog, window: float = TURN_WINDOW) -> PhaseRatios:
    """:class:`PhaseRatios` of ``log``."""
    ratios = octagon_ratios(log)
    t = log.columns["t"]
    k = int(np.argmax(ratios))
    corner = first_corner(log.scenario)
    turn = float(ratios[k])
    if corner is not None:
        mask = np.abs(t - corner.time) <= window + 1e-9
        if mask.any():
            turn = float(ratios[mask].max())
    return PhaseRatios(float(ratios[k]), float(t[k]), turn)


def backward_excursion(log: RunLog, window: float = BACKWARD_WINDOW) -> float:
    """How far (m, >= 0) the base first moves against the reference's initial direction in
    the first ``window`` seconds."""
    c = log.columns
    direction = np.array([c["ref_vx"][0], c["ref_vy"][0]])
    norm = float(np.linalg.norm(direction))
    if norm < 1e-12:
        return 0.0
    direction /= norm
    base = np.stack([c["base_x"] - c["base_x"][0], c["base_y"] - c["base_y"][0]], axis=1)
    along = base @ direction
    mask = c["t"] <= window + 1e-9
    return float(max(0.0, -along[mask].min()))


def error_at(log: RunLog, time: float) -> float:
    """Tracking error (m) at ``time`` (s), interpolated; the last row's past the end."""
    return float(np.interp(time, log.columns["t"], tracking_errors(log)))


# ----------------------------------------------------------------------------- claims


def _fmt_m(value: float) -> str:
    """A length in m with a sensible unit."""
    if abs(value) < 0.01:
        return f"{value * 1000:.2f} mm"
    return f"{value:.3f} m"


def _missing(results: Results, keys: Iterable[str]) -> str | None:
    gone = [f"{k} ({results.missing.get(k, 'not run')})" for k in keys if k not in results.logs]
    return "; ".join(gone) if gone else None


def _not_checked(key: str, exp: str, paper: str, reason: str) -> Claim:
    return Claim(key, exp, paper, None, reason)


def claims_fig5(r: Results) -> list[Claim]:
    """Fig. 5: anticipation of the corner, lean inside the turn, CoP inside D''."""
    out = []
    gone = _missing(r, ["fig5"])
    paper_a = "the base starts turning before the corner"
    paper_b = "the upper body leans toward the inside of the turn"
    paper_c = "the CoP stays inside D''"
    if gone:
        return [
            _not_checked(k, "fig5", p, gone)
            for k, p in (
                ("fig5.anticipation", paper_a),
                ("fig5.lean_inside", paper_b),
                ("fig5.cop_inside", paper_c),
            )
        ]
    log = r.logs["fig5"]
    corner = first_corner(log.scenario)
    assert corner is not None  # sharp_turn has a corner
    tb = turn_behaviour(log, corner)
    out.append(
        Claim(
            "fig5.anticipation",
            "fig5",
            paper_a,
            tb.base_inside_at_corner > 0.0,
            f"when the reference reaches the corner (t = {corner.time:.2f} s) the base is "
            f"{_fmt_m(tb.base_inside_at_corner)} toward the inside of the turn from the incoming "
            "line (positive = it has already started turning).",
        )
    )
    words = "inside" if tb.lean_inside > 0 else "outside"
    out.append(
        Claim(
            "fig5.lean_inside",
            "fig5",
            paper_b,
            tb.lean_inside > 0.0,
            f"in the second before the corner the largest lateral body offset is "
            f"{_fmt_m(abs(tb.lean_inside))} toward the {words} of the turn (t = "
            f"{tb.lean_time:.1f} s); the largest outward lean in that second is "
            f"{_fmt_m(tb.max_outward_lean)}.",
        )
    )
    m = log.metrics
    ph = phase_ratios(log)
    out.append(
        Claim(
            "fig5.cop_inside",
            "fig5",
            paper_c,
            m.max_cop_octagon_ratio <= 1.0 + RATIO_TOLERANCE,
            f"max CoP octagon ratio {m.max_cop_octagon_ratio:.3f} (1 = on D'') at t = "
            f"{ph.overall_time:.1f} s, {ph.turn:.3f} within {TURN_WINDOW:g} s of the corner; "
            f"minimum margin to D {_fmt_m(m.min_support_margin)}.",
        )
    )
    return out


def claims_fig6(r: Results) -> list[Claim]:
    """Fig. 6 against Fig. 5: CoP nearer the centre, larger tracking error."""
    paper = "set 2 keeps the CoP closer to the centre than set 1, with a larger tracking error"
    gone = _missing(r, ["fig5", "fig6"])
    if gone:
        return [_not_checked("fig6.cop_vs_tracking", "fig6", paper, gone)]
    m1, m2 = r.logs["fig5"].metrics, r.logs["fig6"].metrics
    p1, p2 = phase_ratios(r.logs["fig5"]), phase_ratios(r.logs["fig6"])
    holds = (
        m2.max_cop_octagon_ratio < m1.max_cop_octagon_ratio
        and p2.turn < p1.turn
        and m2.tracking_rms > m1.tracking_rms
    )
    return [
        Claim(
            "fig6.cop_vs_tracking",
            "fig6",
            paper,
            holds,
            f"max CoP octagon ratio {m2.max_cop_octagon_ratio:.3f} (set 2) against "
            f"{m1.max_cop_octagon_ratio:.3f} (set 1) over the run, {p2.turn:.3f} against "
            f"{p1.turn:.3f} around the corner; tracking RMS {_fmt_m(m2.tracking_rms)} "
            f"against {_fmt_m(m1.tracking_rms)} (max {_fmt_m(m2.max_tracking_error)} against "
            f"{_fmt_m(m1.max_tracking_error)}).",
        )
    ]


def claims_fig7(r: Results) -> list[Claim]:
    """Fig. 7 against Fig. 5: the 1-mass CoP nearer the boundary, tracking kept."""
    paper_a = "the 1-mass model's CoP goes closer to the boundary than the 2-mass model's"
    paper_b = "the 1-mass model still tracks the reference"
    paper_c = "on a plant identical to its model the 1-mass CoP stays inside D'' (hard rows)"
    gone = _missing(r, ["fig5", "fig7"])
    if gone:
        return [
            _not_checked(k, "fig7", p, gone)
            for k, p in (
                ("fig7.cop_closer", paper_a),
                ("fig7.tracks", paper_b),
                ("fig7.cop_inside", paper_c),
            )
        ]
    m2, m1 = r.logs["fig5"].metrics, r.logs["fig7"].metrics
    p2, p1 = phase_ratios(r.logs["fig5"]), phase_ratios(r.logs["fig7"])
    return [
        Claim(
            "fig7.cop_closer",
            "fig7",
            paper_a,
            p1.turn > p2.turn
            and m1.max_cop_octagon_ratio > m2.max_cop_octagon_ratio
            and m1.min_support_margin < m2.min_support_margin,
            f"around the corner the max CoP octagon ratio is {p1.turn:.3f} (1-mass) against "
            f"{p2.turn:.3f} (2-mass), over the run {m1.max_cop_octagon_ratio:.3f} against "
            f"{m2.max_cop_octagon_ratio:.3f}; minimum margin to D "
            f"{_fmt_m(m1.min_support_margin)} against {_fmt_m(m2.min_support_margin)}; the "
            f"1-mass body stays within {_fmt_m(m1.max_body_offset)} of the base.",
        ),
        Claim(
            "fig7.tracks",
            "fig7",
            paper_b,
            m1.tracking_rms <= ADEQUATE_TRACKING * m2.tracking_rms,
            f"tracking RMS {_fmt_m(m1.tracking_rms)} against {_fmt_m(m2.tracking_rms)} for "
            f"the 2-mass model (adequate: at most {ADEQUATE_TRACKING:g} times).",
        ),
        Claim(
            "fig7.cop_inside",
            "fig7",
            paper_c,
            m1.max_cop_octagon_ratio <= 1.0 + RATIO_TOLERANCE,
            f"max ratio {m1.max_cop_octagon_ratio:.6f} on the kinematic plant.",
        ),
    ]


def claims_fig8(r: Results) -> list[Claim]:
    """Fig. 8: open against closed loop on the dynamic plant (drift, smoothness)."""
    paper_a = "open loop drifts from the reference (more than closed loop on the same plant)"
    paper_b = "open loop is slightly less smooth (on the robot; may not reproduce here)"
    gone = _missing(r, ["fig8_open", "fig8_closed"])
    if gone:
        return [
            _not_checked("fig8.drift", "fig8", paper_a, gone),
            _not_checked("fig8.smoothness", "fig8", paper_b, gone),
        ]
    lo, lc = r.logs["fig8_open"], r.logs["fig8_closed"]
    end_o, end_c = float(tracking_errors(lo)[-1]), float(tracking_errors(lc)[-1])
    jo, jc = jerk_rms(lo), jerk_rms(lc)
    return [
        Claim(
            "fig8.drift",
            "fig8",
            paper_a,
            lo.metrics.tracking_rms > lc.metrics.tracking_rms and end_o > end_c,
            f"tracking RMS {_fmt_m(lo.metrics.tracking_rms)} open against "
            f"{_fmt_m(lc.metrics.tracking_rms)} closed; error at the end of the run "
            f"{_fmt_m(end_o)} against {_fmt_m(end_c)}; open loop {_balance_words(lo.metrics)}, "
            f"closed loop {_balance_words(lc.metrics)}.",
        ),
        Claim(
            "fig8.smoothness",
            "fig8",
            paper_b,
            jo > jc,
            f"RMS base jerk {jo:.3f} m/s^3 open against {jc:.3f} m/s^3 closed (closed loop "
            "feeds back the simulator's sensor noise).",
        ),
    ]


def claims_fig9(r: Results) -> list[Claim]:
    """Fig. 9: lean inside every curve, CoP near its bound in each, CoP inside D''."""
    paper_a = "the upper body leans inside every curve"
    paper_b = f"the CoP comes close to its bound in each turn (ratio >= {NEAR_BOUND_RATIO:g})"
    paper_c = "the CoP stays inside D''"
    gone = _missing(r, ["fig9"])
    if gone:
        return [
            _not_checked(k, "fig9", p, gone)
            for k, p in (
                ("fig9.lean_inside", paper_a),
                ("fig9.cop_near_bound", paper_b),
                ("fig9.cop_inside", paper_c),
            )
        ]
    log = r.logs["fig9"]
    found = curves(log)
    inside = [cv for cv in found if cv.lean_inside > 0.0]
    near = [cv for cv in found if cv.max_ratio >= NEAR_BOUND_RATIO]
    T = log.config.controller.period
    leans = ", ".join(f"{cv.lean_inside * 1000:+.1f}" for cv in found)
    ratios = ", ".join(f"{cv.max_ratio:.2f}" for cv in found)
    times = ", ".join(f"{cv.start * T:.1f}-{cv.stop * T:.1f}" for cv in found)
    m = log.metrics
    return [
        Claim(
            "fig9.lean_inside",
            "fig9",
            paper_a,
            bool(found) and len(inside) == len(found),
            f"{len(inside)} of {len(found)} curves (t = {times} s) have the body leaning "
            f"inside; signed leans (mm, + = inside): {leans or 'none'}.",
        ),
        Claim(
            "fig9.cop_near_bound",
            "fig9",
            paper_b,
            bool(found) and len(near) == len(found),
            f"{len(near)} of {len(found)} curves reach a CoP ratio of {NEAR_BOUND_RATIO:g}; "
            f"per-curve maxima: {ratios or 'none'}.",
        ),
        Claim(
            "fig9.cop_inside",
            "fig9",
            paper_c,
            m.max_cop_octagon_ratio <= 1.0 + RATIO_TOLERANCE,
            f"max ratio {m.max_cop_octagon_ratio:.6f}, min margin to D "
            f"{_fmt_m(m.min_support_margin)}.",
        ),
    ]


def _sweep_logs(r: Results, exp: Experiment) -> list[tuple[RunSpec, RunLog]]:
    return [(s, r.logs[s.key]) for s in exp.runs if s.key in r.logs]


def _zeta_of(spec: RunSpec) -> float:
    return float(
        next(o for o in spec.overrides if o.startswith("weights.zeta_f=")).split("=", 1)[1]
    )


def _alpha3_of(spec: RunSpec) -> float:
    return float(
        next(o for o in spec.overrides if o.startswith("weights.alpha3=")).split("=", 1)[1]
    )


def claims_zeta(r: Results, exp: Experiment) -> list[Claim]:
    """The zeta_f sweep: straight body at 0, backward start near 1."""
    paper_a = "zeta_f = 0 with a large alpha_3 keeps the upper body straight above the base"
    paper_b = "zeta_f near 1: the base first moves backwards when asked to go forward"
    runs = _sweep_logs(r, exp)
    if len(runs) < len(exp.runs):
        reason = _missing(r, [s.key for s in exp.runs]) or "runs missing"
        return [
            _not_checked("zeta.straight_body", "zeta_sweep", paper_a, reason),
            _not_checked("zeta.backwards", "zeta_sweep", paper_b, reason),
        ]
    runs.sort(key=lambda item: _zeta_of(item[0]))
    (s0, l0), (s1, l1) = runs[0], runs[-1]
    z1 = _zeta_of(s1)
    backs = ", ".join(f"{_zeta_of(s):g}: {backward_excursion(lg) * 1000:.1f}" for s, lg in runs)
    off0 = l0.metrics.max_body_offset
    back1, back0 = backward_excursion(l1), backward_excursion(l0)
    return [
        Claim(
            "zeta.straight_body",
            "zeta_sweep",
            paper_a,
            _zeta_of(s0) == 0.0 and off0 < STRAIGHT_BODY,
            f"max |c - b| {_fmt_m(off0)} at zeta_f = 0 (straight: below "
            f"{_fmt_m(STRAIGHT_BODY)}), against {_fmt_m(l1.metrics.max_body_offset)} at "
            f"zeta_f = {z1:g}.",
        ),
        Claim(
            "zeta.backwards",
            "zeta_sweep",
            paper_b,
            back1 > BACKWARD_MIN and back1 > back0,
            f"backward excursion of the base in the first {BACKWARD_WINDOW:g} s: "
            f"{_fmt_m(back1)} at zeta_f = {z1:g}, {_fmt_m(back0)} at 0 (counts from "
            f"{_fmt_m(BACKWARD_MIN)}); per zeta_f (mm): {backs}.",
        ),
    ]


#: The plants of the high-speed experiment: key suffix and words.
HIGH_SPEED_PLANTS = (
    ("dynamic", "the dynamic plant (default sim values)"),
    ("realistic", "the realistic plant (configs/realistic.yaml)"),
)


def _balance_words(m: Any) -> str:
    if m.fell:
        return "fell"
    return "tipped without falling" if m.min_support_margin < 0 else "kept all wheels down"


def claims_high_speed(r: Results) -> list[Claim]:
    """High speed: 1-mass against 2-mass on each dynamic plant and on the kinematic one."""
    paper_a = "at high speed the 1-mass model loses balance, the 2-mass model keeps it"
    paper_b = (
        "on a plant identical to the model both keep the CoP inside D'' (1-mass: hard constraints)"
    )
    out = []
    for plant, words in HIGH_SPEED_PLANTS:
        keys = [f"high_speed_2mass_{plant}", f"high_speed_1mass_{plant}"]
        gone = _missing(r, keys)
        key = f"high_speed.{plant}"
        if gone:
            out.append(_not_checked(key, "high_speed", f"{paper_a} ({plant} plant)", gone))
            continue
        m2, m1 = (r.logs[k].metrics for k in keys)
        holds = m1.fell and not m2.fell
        weaker = "smaller" if m1.min_support_margin < m2.min_support_margin else "not smaller"
        out.append(
            Claim(
                key,
                "high_speed",
                f"{paper_a} ({plant} plant)",
                holds,
                f"on {words} the 1-mass robot {_balance_words(m1)} and the 2-mass robot "
                f"{_balance_words(m2)}; minimum margin to D {_fmt_m(m1.min_support_margin)} "
                f"(1-mass, {weaker}) against {_fmt_m(m2.min_support_margin)} (2-mass); QP "
                f"failures {m1.qp_failures} and {m2.qp_failures}.",
            )
        )
    keys = ["high_speed_2mass_kinematic", "high_speed_1mass_kinematic"]
    gone = _missing(r, keys)
    if gone:
        out.append(_not_checked("high_speed.kinematic", "high_speed", paper_b, gone))
    else:
        m2, m1 = (r.logs[k].metrics for k in keys)
        out.append(
            Claim(
                "high_speed.kinematic",
                "high_speed",
                paper_b,
                max(m1.max_cop_octagon_ratio, m2.max_cop_octagon_ratio) <= 1.0 + RATIO_TOLERANCE
                and not (m1.fell or m2.fell),
                f"max CoP octagon ratio {m1.max_cop_octagon_ratio:.3f} (1-mass) and "
                f"{m2.max_cop_octagon_ratio:.3f} (2-mass); tracking RMS {_fmt_m(m1.tracking_rms)} "
                f"and {_fmt_m(m2.tracking_rms)}; QP failures {m1.qp_failures} and "
                f"{m2.qp_failures}.",
            )
        )
    return out


def push_deviation(pushed: RunLog, unpushed: RunLog) -> np.ndarray:
    """|b_pushed - b_unpushed| per row (m): how far the pushes moved the base (same seed,
    same reference; the rows share their times)."""
    a, b = pushed.columns, unpushed.columns
    n = min(len(a["t"]), len(b["t"]))
    return np.hypot(a["base_x"][:n] - b["base_x"][:n], a["base_y"][:n] - b["base_y"][:n])


def claims_push(r: Results) -> list[Claim]:
    """Pushes: closed-loop reaction and recovery, and tipping, against open loop."""
    paper_a = "closed loop reacts to a push; open loop does not react"
    paper_b = "after reacting, closed loop returns to its unpushed motion"
    paper_c = (
        "expected of feedback, not stated by the paper: closed loop tips no more than "
        "open loop under the same pushes"
    )
    keys = ["push_closed", "push_open", "push_closed_unpushed", "push_open_unpushed"]
    gone = _missing(r, keys)
    if gone:
        return [
            _not_checked("push.reaction", "push", paper_a, gone),
            _not_checked("push.recovery", "push", paper_b, gone),
            _not_checked("push.balance", "push", paper_c, gone),
        ]
    lc, lo, uc, uo = (r.logs[k] for k in keys)
    dc, do = push_deviation(lc, uc), push_deviation(lo, uo)
    t = lc.columns["t"][: len(dc)]
    pushes = [p for p in lc.scenario.pushes if p.start + RECOVERY_TIME <= t[-1] + 1e-9]
    if not pushes:
        reason = "no push ends inside the run"
        return [
            _not_checked("push.reaction", "push", paper_a, reason),
            _not_checked("push.recovery", "push", paper_b, reason),
            _not_checked("push.balance", "push", paper_c, reason),
        ]
    fell = f"closed loop {_balance_words(lc.metrics)}, open loop {_balance_words(lo.metrics)}"
    n = min(len(dc), len(do))
    active = push_reaction(lc, uc, lo, uo)
    parts, recovered = [], True
    for p in pushes:
        window = (t >= p.start) & (t <= p.start + RECOVERY_TIME + 1e-9)
        peak = float(dc[window].max())
        after = float(np.interp(p.start + RECOVERY_TIME, t, dc))
        recovered = recovered and after < RECOVERY_FRACTION * peak
        parts.append(
            f"push at {p.start:g} s: peak {_fmt_m(peak)}, {_fmt_m(after)} {RECOVERY_TIME:g} s later"
        )
    tilt_c, tilt_o = (float(np.max(lg.columns["tilt"])) for lg in (lc, lo))
    mc, mo = lc.metrics.min_support_margin, lo.metrics.min_support_margin
    return [
        Claim(
            "push.reaction",
            "push",
            paper_a,
            float(active.max()) > REACTION_MIN,
            f"the pushes move the base by up to {_fmt_m(float(dc.max()))} in closed loop "
            f"and {_fmt_m(float(do[:n].max()))} in open loop (each against the same run "
            "without pushes). Open-loop commands never depend on the measurements (the "
            "controller plans from its own prediction), so its deviation is the plant's "
            "passive response; the closed loop's own reaction, the difference of the two, "
            f"reaches {_fmt_m(float(active.max()))} (reacting: more than "
            f"{_fmt_m(REACTION_MIN)}); {fell}.",
        ),
        Claim(
            "push.recovery",
            "push",
            paper_b,
            recovered,
            "closed-loop base deviation caused by each push: "
            + "; ".join(parts)
            + f" (recovered: below {RECOVERY_FRACTION:g} x the peak).",
        ),
        Claim(
            "push.balance",
            "push",
            paper_c,
            mc >= mo and tilt_c <= tilt_o,
            f"min CoP margin to D {_fmt_m(mc)} closed against {_fmt_m(mo)} open (negative: "
            f"the robot tips onto two wheels); max tilt {math.degrees(tilt_c):.2f} deg "
            f"against {math.degrees(tilt_o):.2f} deg; {fell}.",
        ),
    ]


def push_reaction(
    closed: RunLog, closed_unpushed: RunLog, open_: RunLog, open_unpushed: RunLog
) -> np.ndarray:
    """Per row (m): the closed loop's own response to the pushes, ``|(b_c - b_c,unpushed) -
    (b_o - b_o,unpushed)|``: the base deviation of closed loop minus the passive deviation
    that open loop (whose commands ignore the measurements) shows under the same pushes."""
    cols = [lg.columns for lg in (closed, closed_unpushed, open_, open_unpushed)]
    n = min(len(c["t"]) for c in cols)
    d = [np.stack([c["base_x"][:n], c["base_y"][:n]], axis=1) for c in cols]
    return np.linalg.norm((d[0] - d[1]) - (d[2] - d[3]), axis=1)


def _monotone(values: list[float], increasing: bool, tol: float) -> bool:
    steps = np.diff(values)
    return bool(np.all(steps >= -tol) if increasing else np.all(steps <= tol))


def _zeta_series(spec: RunSpec) -> float:
    """zeta_f of a sweep run: its override, else the presets' 0.5."""
    for o in spec.overrides:
        if o.startswith("weights.zeta_f="):
            return float(o.split("=", 1)[1])
    return 0.5


def alpha3_series(r: Results, exp: Experiment, zeta: float) -> list[tuple[float, RunLog]]:
    """(alpha_3, log) of the trade-off sweep at ``zeta``, by increasing alpha_3."""
    runs = [(_alpha3_of(s), lg) for s, lg in _sweep_logs(r, exp) if _zeta_series(s) == zeta]
    return sorted(runs, key=lambda item: item[0])


def claims_alpha3(r: Results, exp: Experiment) -> list[Claim]:
    """The alpha_3 trade-off: its two ends, and whether it is monotone in between."""
    paper_a = (
        "from the smallest to the largest alpha_3 the CoP margin grows and the tracking error grows"
    )
    paper_b = (
        "the compromise follows alpha_3 straightforwardly: tracking error and CoP "
        "margin both grow monotonically over the decades"
    )
    runs = alpha3_series(r, exp, 0.5)
    if len(runs) < 2:
        reason = _missing(r, [s.key for s in exp.runs]) or "runs missing"
        return [
            _not_checked("alpha3.ends", "alpha3_sweep", paper_a, reason),
            _not_checked("alpha3.monotone", "alpha3_sweep", paper_b, reason),
        ]
    rms = [lg.metrics.tracking_rms for _, lg in runs]
    margin = [lg.metrics.min_support_margin for _, lg in runs]
    turn = [phase_ratios(lg).turn for _, lg in runs]
    table = ", ".join(
        f"{a:g}: {lg.metrics.tracking_rms * 1000:.0f} mm / "
        f"{lg.metrics.min_support_margin * 1000:.1f} mm"
        for a, lg in runs
    )
    ends = rms[-1] > rms[0] and margin[-1] > margin[0]
    rms_up = _monotone(rms, True, 1e-4)  # 0.1 mm
    margin_up = _monotone(margin, True, 1e-4)
    where = []
    if not rms_up:
        where.append("the tracking RMS is not monotone")
    if not margin_up:
        drops = [
            f"{runs[i][0]:g} -> {runs[i + 1][0]:g}"
            for i in range(len(runs) - 1)
            if margin[i + 1] < margin[i] - 1e-4
        ]
        where.append(f"the CoP margin shrinks from alpha_3 = {', '.join(drops)}")
    diag = alpha3_series(r, exp, DIAGNOSTIC_ZETA)
    diag_text = ""
    if diag:
        dturn = [phase_ratios(lg).turn for _, lg in diag]
        shape = "monotone" if _monotone(dturn, False, MONOTONE_TOLERANCE) else "not monotone"
        diag_text = (
            f" With zeta_f = {DIAGNOSTIC_ZETA:g} (CoP centring only) the max ratio "
            "around the corner is " + ", ".join(f"{x:.2f}" for x in dturn) + f" ({shape})."
        )
    return [
        Claim(
            "alpha3.ends",
            "alpha3_sweep",
            paper_a,
            ends,
            f"alpha_3 = {runs[0][0]:g}: tracking RMS {_fmt_m(rms[0])}, min margin to D "
            f"{_fmt_m(margin[0])}; alpha_3 = {runs[-1][0]:g}: {_fmt_m(rms[-1])}, "
            f"{_fmt_m(margin[-1])}.",
        ),
        Claim(
            "alpha3.monotone",
            "alpha3_sweep",
            paper_b,
            rms_up and margin_up,
            f"alpha_3: tracking RMS / min margin to D = {table}"
            + (f" ({'; '.join(where)})" if where else "")
            + ". Max CoP ratio around the corner (zeta_f = 0.5): "
            + ", ".join(f"{x:.2f}" for x in turn)
            + "."
            + diag_text,
        ),
    ]


def all_claims(exps: list[Experiment], r: Results) -> list[Claim]:
    """Every claim of the report, in order (verdicts as plain bools or None)."""
    by_key = {e.key: e for e in exps}
    out: list[Claim] = []
    out += claims_fig5(r) + claims_fig6(r) + claims_fig7(r) + claims_fig8(r) + claims_fig9(r)
    out += claims_zeta(r, by_key["zeta_sweep"])
    out += claims_high_speed(r) + claims_push(r)
    out += claims_alpha3(r, by_key["alpha3_sweep"])
    return [dataclasses.replace(c, holds=None if c.holds is None else bool(c.holds)) for c in out]


# ----------------------------------------------------------------------------- figures

COLORS = {
    "ref": "0.25",
    "base": "tab:blue",
    "body": "tab:orange",
    "cop": "tab:green",
    "D": "tab:purple",
    "octagon": "tab:red",
    "H": "tab:brown",
    "other": "0.6",
}


def _matplotlib():
    """matplotlib's Figure class, with the Agg backend (no display)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    return Figure


def _save(fig: Any, path: FilePath) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    atomic_write_bytes(path, buf.getvalue())


def _instants(log: RunLog, count: int = 5) -> list[int]:
    """Rows at which D and D'' are drawn: around the first corner, else evenly spaced."""
    t = log.columns["t"]
    corner = first_corner(log.scenario)
    if corner is not None and corner.time < t[-1]:
        times = [corner.time + dt for dt in (-1.6, -0.6, 0.0, 0.5, 1.5)]
    else:
        moving = log.scenario.path.nominal_duration() or t[-1]
        times = list(np.linspace(0.1, 0.9, count) * min(moving, t[-1]))
    return sorted({int(np.argmin(np.abs(t - s))) for s in times if 0.0 <= s <= t[-1]})


def _draw_shapes(
    ax: Any, log: RunLog, rows: Iterable[int], label: bool = True, annotate: bool = True
) -> None:
    """D (turning with the yaw) and D'' (world axes) around the base at ``rows``, with the
    CoP (x) and the upper body (o) at those instants."""
    c = log.columns
    r = log.config.robot.support_radius
    octagon = geometry.octagon_vertices(r)
    for n, k in enumerate(rows):
        b = np.array([c["base_x"][k], c["base_y"][k]])
        tri = geometry.triangle_vertices(b, float(c["base_yaw"][k]), r)
        first = label and n == 0
        ax.fill(tri[:, 0], tri[:, 1], color=COLORS["D"], alpha=0.10, lw=0)
        ax.plot(
            *np.vstack([tri, tri[:1]]).T,
            color=COLORS["D"],
            lw=1.0,
            label="D (wheel triangle)" if first else None,
        )
        octo = np.vstack([octagon, octagon[:1]]) + b
        ax.plot(
            octo[:, 0],
            octo[:, 1],
            color=COLORS["octagon"],
            lw=1.0,
            label="D'' (CoP octagon)" if first else None,
        )
        ax.plot(c["cop_x"][k], c["cop_y"][k], "x", color=COLORS["cop"], ms=7, mew=2)
        ax.plot(c["body_x"][k], c["body_y"][k], "o", color=COLORS["body"], ms=4)
        ax.plot(b[0], b[1], ".", color=COLORS["base"], ms=6)
        if annotate:
            ax.annotate(
                f"t={c['t'][k]:.1f}s", b + np.array([2.2 * r, -2.2 * r]), fontsize=8, color="0.2"
            )


def _draw_paths(
    ax: Any,
    log: RunLog,
    compare: RunLog | None = None,
    compare_label: str = "",
    legend: bool = True,
) -> None:
    c = log.columns
    wp = log.scenario.path.waypoints
    ax.plot(
        wp[:, 0], wp[:, 1], "--", color=COLORS["ref"], lw=1.2, label="reference" if legend else None
    )
    if compare is not None:
        cc = compare.columns
        ax.plot(
            cc["base_x"],
            cc["base_y"],
            color=COLORS["other"],
            lw=2.0,
            label=f"base, {compare_label}" if legend else None,
        )
    ax.plot(
        c["base_x"], c["base_y"], color=COLORS["base"], lw=1.8, label="base b" if legend else None
    )
    ax.plot(
        c["body_x"],
        c["body_y"],
        color=COLORS["body"],
        lw=1.2,
        label="upper body c" if legend else None,
    )
    ax.plot(
        c["cop_x"],
        c["cop_y"],
        color=COLORS["cop"],
        lw=0.9,
        alpha=0.9,
        label="CoP p" if legend else None,
    )


def _draw_top_view(
    ax: Any,
    log: RunLog,
    compare: RunLog | None = None,
    compare_label: str = "",
    instants: bool = True,
) -> None:
    _draw_paths(ax, log, compare, compare_label)
    if instants:
        _draw_shapes(ax, log, _instants(log))
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)


def _draw_corner_inset(ax: Any, log: RunLog, compare: RunLog | None = None) -> None:
    """A zoom on the first corner (when it is reached during the run)."""
    corner = first_corner(log.scenario)
    t = log.columns["t"]
    if corner is None or corner.time > t[-1]:
        return
    half = 0.32  # m, half width of the zoom
    c = log.columns
    base = np.array(
        [np.interp(corner.time, t, c["base_x"]), np.interp(corner.time, t, c["base_y"])]
    )
    if np.linalg.norm(base - corner.point) < 0.5 * half:  # at the corner: frame both
        inner = corner.point + half * 0.45 * (corner.outgoing - corner.incoming)
    else:  # the base cuts the corner far inside: follow the base
        inner = base
    inset = ax.inset_axes([0.09, 0.47, 0.5, 0.5])
    _draw_paths(inset, log, compare, legend=False)
    rows = sorted({int(np.argmin(np.abs(t - (corner.time + dt)))) for dt in (-0.3, 0.0, 0.3)})
    _draw_shapes(inset, log, rows[1:2], label=False, annotate=False)
    for k in rows:
        inset.plot(
            log.columns["cop_x"][k], log.columns["cop_y"][k], "x", color=COLORS["cop"], ms=7, mew=2
        )
        inset.plot(
            log.columns["body_x"][k], log.columns["body_y"][k], "o", color=COLORS["body"], ms=4
        )
        inset.annotate(
            f"{t[k]:.1f}s",
            (log.columns["body_x"][k], log.columns["body_y"][k]),
            xytext=(-22, 4),
            textcoords="offset points",
            fontsize=7,
            color=COLORS["body"],
        )
    inset.set_xlim(inner[0] - half, inner[0] + half)
    inset.set_ylim(inner[1] - half, inner[1] + half)
    inset.set_aspect("equal")
    inset.tick_params(labelsize=7)
    inset.grid(True, alpha=0.3)
    inset.set_title(
        f"zoom on the corner (D, D'' at t = {t[rows[len(rows) // 2]]:.1f} s)", fontsize=8
    )
    ax.indicate_inset_zoom(inset, edgecolor="0.4")


def _draw_time_plots(
    axes: list[Any],
    log: RunLog,
    compare: RunLog | None = None,
    compare_label: str = "",
    marks: Iterable[tuple[float, str]] = (),
) -> None:
    c = log.columns
    t = c["t"]
    robot = log.config.robot
    bound = geometry.octagon_half_widths(robot.support_radius)[0]
    a1, a2, a3 = axes
    a1.plot(t, c["ref_x"], "--", color="tab:blue", lw=1.0, label="ref x")
    a1.plot(t, c["ref_y"], "--", color="tab:red", lw=1.0, label="ref y")
    a1.plot(t, c["base_x"], color="tab:blue", lw=1.6, label="base x")
    a1.plot(t, c["base_y"], color="tab:red", lw=1.6, label="base y")
    if compare is not None:
        cc = compare.columns
        a1.plot(
            cc["t"],
            cc["base_x"],
            color=COLORS["other"],
            lw=1.0,
            label=f"base x, y ({compare_label})",
        )
        a1.plot(cc["t"], cc["base_y"], color=COLORS["other"], lw=1.0)
    m = log.metrics
    a1.set_ylabel("position (m)")
    a1.set_title(
        f"base vs reference: tracking RMS {_fmt_m(m.tracking_rms)}, "
        f"max {_fmt_m(m.max_tracking_error)}",
        fontsize=9,
    )
    rel = cop_relative(log)
    a2.plot(t, rel[:, 0], color="tab:blue", lw=1.4, label="p - b, x")
    a2.plot(t, rel[:, 1], color="tab:red", lw=1.4, label="p - b, y")
    a2.plot(
        t,
        octagon_ratios(log) * bound,
        color="0.35",
        lw=0.8,
        alpha=0.7,
        label="octagon ratio x 3r~ (on D'' at the dashed line)",
    )
    for s in (1, -1):
        a2.axhline(
            s * bound,
            color=COLORS["octagon"],
            ls="--",
            lw=1.0,
            label="D'' bound on x, y (3r~)" if s == 1 else None,
        )
    a2.set_ylim(*_symmetric_limits(rel, bound))
    a2.set_ylabel("CoP - base (m)")
    a2.set_title(
        f"CoP relative to the base: max octagon ratio {m.max_cop_octagon_ratio:.2f}, "
        f"min margin to D {_fmt_m(m.min_support_margin)}",
        fontsize=9,
    )
    off = body_offset_in_base(log)
    kx, ky = robot.body_reach_x, robot.body_reach_y
    a3.plot(t, off[:, 0], color="tab:blue", lw=1.4, label="c - b, x")
    a3.plot(t, off[:, 1], color="tab:red", lw=1.4, label="c - b, y")
    for s in (1, -1):
        a3.axhline(
            s * kx,
            color=COLORS["H"],
            ls="--",
            lw=1.0,
            label=f"H bound x (+-{kx:g})" if s == 1 else None,
        )
        if ky != kx:
            a3.axhline(
                s * ky,
                color=COLORS["H"],
                ls=":",
                lw=1.0,
                label=f"H bound y (+-{ky:g})" if s == 1 else None,
            )
    a3.set_ylim(*_symmetric_limits(off, max(kx, ky)))
    a3.set_ylabel("c - b, base frame (m)")
    a3.set_xlabel("t (s)")
    a3.set_title(
        f"upper body relative to the base: max |c - b| {_fmt_m(m.max_body_offset)}", fontsize=9
    )
    for ax in axes:
        for when, _text in marks:
            ax.axvline(when, color="0.5", ls=":", lw=1.0)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=7, ncol=2)
    for when, text in marks:
        a3.annotate(
            text,
            (when, a3.get_ylim()[0]),
            fontsize=7,
            color="0.3",
            xytext=(3, 3),
            textcoords="offset points",
        )


def _symmetric_limits(values: np.ndarray, bound: float) -> tuple[float, float]:
    """y limits showing the bounds +-``bound`` and all the (finite) data, with a margin."""
    finite = values[np.isfinite(values)]
    top = max(bound, float(np.abs(finite).max()) if finite.size else 0.0) * 1.15
    return -top, top


def _marks(log: RunLog) -> list[tuple[float, str]]:
    marks = []
    corner = first_corner(log.scenario)
    if corner is not None and corner.time <= log.duration:
        marks.append((corner.time, "ref at corner"))
    for p in log.scenario.pushes:
        if p.start <= log.duration:
            marks.append((p.start, f"push {p.force[0]:+g},{p.force[1]:+g} N"))
    return marks


def figure_run(
    exp: Experiment,
    log: RunLog,
    path: FilePath,
    compare: RunLog | None = None,
    compare_label: str = "",
) -> None:
    """Top view and the three time plots of one run (Figs. 5-9)."""
    Figure = _matplotlib()
    fig = Figure(figsize=(15, 8.2), layout="constrained")
    gs = fig.add_gridspec(3, 2, width_ratios=[1.05, 1.0])
    top = fig.add_subplot(gs[:, 0])
    a1 = fig.add_subplot(gs[0, 1])
    a2 = fig.add_subplot(gs[1, 1], sharex=a1)
    a3 = fig.add_subplot(gs[2, 1], sharex=a1)
    _draw_top_view(top, log, compare, compare_label)
    if first_corner(log.scenario) is not None:
        _draw_corner_inset(top, log, compare)
        top.legend(loc="lower left", bbox_to_anchor=(0.02, 0.1), fontsize=8)
    top.set_title(
        "top view (D and D'' drawn at a few instants; x = CoP, o = upper body)", fontsize=9
    )
    _draw_time_plots([a1, a2, a3], log, compare, compare_label, _marks(log))
    fig.suptitle(f"{exp.label}. {exp.title} ({log.config.sim.kind} plant)", fontsize=12)
    _save(fig, path)


def _unavailable(ax: Any, text: str) -> None:
    ax.text(
        0.5,
        0.5,
        text,
        ha="center",
        va="center",
        wrap=True,
        fontsize=10,
        transform=ax.transAxes,
        color="tab:red",
    )
    ax.set_xticks([])
    ax.set_yticks([])


def figure_missing(exp: Experiment, reason: str, path: FilePath) -> None:
    """A placeholder saying plainly that the experiment's runs could not be made."""
    Figure = _matplotlib()
    fig = Figure(figsize=(10, 3), layout="constrained")
    _unavailable(fig.add_subplot(1, 1, 1), reason)
    fig.suptitle(f"{exp.label}. {exp.title}: NOT RUN", fontsize=12)
    _save(fig, path)


def figure_zeta(exp: Experiment, r: Results, path: FilePath) -> None:
    """Base motion along the reference at the start, and the two measures, against zeta_f."""
    Figure = _matplotlib()
    import matplotlib as mpl

    runs = sorted(_sweep_logs(r, exp), key=lambda item: _zeta_of(item[0]))
    fig = Figure(figsize=(14, 5.0), layout="constrained")
    a1, a2, a3 = fig.subplots(1, 3)
    cmap = mpl.colormaps["viridis"]
    for s, lg in runs:
        z = _zeta_of(s)
        c = lg.columns
        mask = c["t"] <= 1.5 + 1e-9
        a1.plot(
            c["t"][mask],
            (c["base_x"] - c["base_x"][0])[mask] * 1000,
            color=cmap(z),
            lw=1.5,
            label=f"zeta_f={z:g}",
        )
        off = np.hypot(c["body_x"] - c["base_x"], c["body_y"] - c["base_y"])
        a2.plot(c["t"], off * 1000, color=cmap(z), lw=1.5)
    a1.plot(
        runs[0][1].columns["t"][:16],
        (runs[0][1].columns["ref_x"][:16] - runs[0][1].columns["ref_x"][0]) * 1000,
        "--",
        color="0.3",
        lw=1.0,
        label="reference",
    )
    a1.axhline(0.0, color="k", lw=0.8)
    deepest = max(20.0, max(backward_excursion(lg) * 1000 for _, lg in runs))
    a1.set_ylim(-1.5 * deepest, 4.0 * deepest)
    a1.set_xlim(0.0, 1.2)
    a1.set_xlabel("t (s)")
    a1.set_ylabel("base displacement along the reference (mm)")
    a1.set_title("first 1.2 s, zoomed on the start (asked to go forward at t = 0)", fontsize=9)
    a1.legend(fontsize=7, ncol=2)
    a2.set_xlabel("t (s)")
    a2.set_ylabel("|c - b| (mm)")
    a2.set_title("upper-body offset from the base", fontsize=9)
    zs = [_zeta_of(s) for s, _ in runs]
    a3.plot(
        zs,
        [backward_excursion(lg) * 1000 for _, lg in runs],
        "o-",
        color="tab:blue",
        label=f"backward excursion in the first {BACKWARD_WINDOW:g} s",
    )
    a3.plot(
        zs,
        [lg.metrics.max_body_offset * 1000 for _, lg in runs],
        "s-",
        color="tab:orange",
        label="max |c - b|",
    )
    a3.axhline(
        BACKWARD_MIN * 1000,
        color="tab:blue",
        ls=":",
        lw=0.8,
        label=f"'backwards' threshold {BACKWARD_MIN * 1000:g} mm",
    )
    a3.set_xlabel("zeta_f")
    a3.set_ylabel("mm")
    a3.set_title("per zeta_f", fontsize=9)
    a3.legend(fontsize=7)
    for ax in (a1, a2, a3):
        ax.grid(True, alpha=0.3)
    fig.suptitle(
        f"zeta_f sweep with alpha_3 = {LARGE_ALPHA3:g} (Sec. III; straight start of "
        "sharp_turn, kinematic plant)",
        fontsize=12,
    )
    _save(fig, path)


def figure_alpha3(exp: Experiment, r: Results, path: FilePath) -> None:
    """The trade-off curve (tracking RMS against CoP margin) and both against alpha_3, for
    the presets' zeta_f = 0.5 and the diagnostic zeta_f = 1."""
    Figure = _matplotlib()
    fig = Figure(figsize=(16, 5.2), layout="constrained")
    a1, a2, a3 = fig.subplots(1, 3)
    series = (
        (0.5, "tab:blue", "o", "zeta_f = 0.5 (presets)"),
        (DIAGNOSTIC_ZETA, "tab:purple", "s", f"zeta_f = {DIAGNOSTIC_ZETA:g} (diagnostic)"),
    )
    for zeta, color, marker, name in series:
        runs = alpha3_series(r, exp, zeta)
        if not runs:
            continue
        alphas = [a for a, _ in runs]
        rms = [lg.metrics.tracking_rms * 1000 for _, lg in runs]
        margin = [lg.metrics.min_support_margin * 1000 for _, lg in runs]
        overall = [lg.metrics.max_cop_octagon_ratio for _, lg in runs]
        turn = [phase_ratios(lg).turn for _, lg in runs]
        a1.semilogx(rms, margin, marker + "-", color=color, label=name)
        side = 1 if zeta == 0.5 else -1  # the series' labels on opposite sides
        for a, x, y in zip(alphas, rms, margin, strict=True):
            a1.annotate(
                f"{a:g}",
                (x, y),
                xytext=(6 * side, -3),
                textcoords="offset points",
                fontsize=7,
                color=color,
                ha="left" if side > 0 else "right",
            )
        a2.semilogx(alphas, rms, marker + "-", color=color, label=name)
        a3.semilogx(alphas, overall, marker + "-", color=color, label=f"{name}, whole run")
        a3.semilogx(
            alphas,
            turn,
            marker + "--",
            color=color,
            mfc="none",
            label=f"{name}, within {TURN_WINDOW:g} s of the corner",
        )
    a3.set_ylim(-0.05, 1.3)
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    a1.xaxis.set_major_formatter(ScalarFormatter())
    a1.xaxis.set_minor_formatter(NullFormatter())
    a1.set_xlabel("tracking RMS (mm, log scale)")
    a1.set_ylabel("min CoP margin to D (mm)")
    a1.set_title("trade-off curve (point labels: alpha_3)", fontsize=9)
    a2.set_xlabel("alpha_3")
    a2.set_ylabel("tracking RMS (mm)")
    a2.set_title("tracking error against alpha_3", fontsize=9)
    a3.axhline(1.0, color=COLORS["octagon"], ls=":", lw=1.0)
    a3.set_xlabel("alpha_3")
    a3.set_ylabel("max CoP octagon ratio (1 = on D'')")
    a3.set_title("CoP octagon ratio against alpha_3 (whole run includes the start)", fontsize=9)
    for ax in (a1, a2, a3):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(
        "alpha_3 trade-off on sharp_turn (weight set 1 otherwise, kinematic plant; "
        "Sec. IV, Fig. 6 text)",
        fontsize=12,
    )
    _save(fig, path)


def figure_high_speed(exp: Experiment, r: Results, path: FilePath) -> None:
    """Top views of the high-speed runs (one per plant) and their CoP margins to D and
    octagon ratios over time."""
    Figure = _matplotlib()
    fig = Figure(figsize=(16, 9.5), layout="constrained")
    gs = fig.add_gridspec(2, 3, height_ratios=[1.1, 1.0])
    labels = {s.key: s.label for s in exp.runs}
    plants = [p for p, _ in HIGH_SPEED_PLANTS] + ["kinematic"]
    line = {"dynamic": "-", "realistic": "--", "kinematic": ":"}
    for i, plant in enumerate(plants):
        ax = fig.add_subplot(gs[0, i])
        k2, k1 = f"high_speed_2mass_{plant}", f"high_speed_1mass_{plant}"
        l2, l1 = r.get(k2), r.get(k1)
        if l2 is None or l1 is None:
            _unavailable(ax, r.missing.get(k2) or r.missing.get(k1) or "not run")
            ax.set_title(f"{plant} plant", fontsize=9)
            continue
        _draw_top_view(ax, l2, l1, "1-mass", instants=False)
        for lg in (l2, l1):
            if lg.metrics.fell:
                k = int(np.argmax(lg.columns["fallen"] > 0))
                ax.plot(
                    lg.columns["base_x"][k],
                    lg.columns["base_y"][k],
                    "*",
                    ms=14,
                    color="tab:red",
                    label="fell here",
                )
        ax.legend(fontsize=7, loc="lower right")
        ax.set_title(
            f"{plant} plant: 2-mass (blue) {_balance_words(l2.metrics)}, min margin "
            f"{_fmt_m(l2.metrics.min_support_margin)};\n1-mass (grey) "
            f"{_balance_words(l1.metrics)}, min margin "
            f"{_fmt_m(l1.metrics.min_support_margin)}",
            fontsize=9,
        )
    am = fig.add_subplot(gs[1, :2])
    ar = fig.add_subplot(gs[1, 2])
    for plant in plants:
        for model, color in (("2mass", "tab:blue"), ("1mass", "tab:red")):
            key = f"high_speed_{model}_{plant}"
            lg = r.get(key)
            if lg is None:
                continue
            am.plot(
                lg.columns["t"],
                support_margins(lg) * 1000,
                color=color,
                ls=line[plant],
                lw=1.2,
                label=labels[key],
            )
            ar.plot(
                lg.columns["t"],
                octagon_ratios(lg),
                color=color,
                ls=line[plant],
                lw=1.0,
                label=labels[key],
            )
    am.axhline(0.0, color="k", lw=1.0, label="edge of D (tipping)")
    am.set_xlabel("t (s)")
    am.set_ylabel("CoP margin to D (mm)")
    am.set_title("CoP margin to the support triangle D (negative: tipping)", fontsize=9)
    ar.axhline(1.0, color=COLORS["octagon"], ls="--", lw=1.0, label="D'' boundary")
    ar.set_xlabel("t (s)")
    ar.set_ylabel("CoP octagon ratio")
    ar.set_title("CoP octagon ratio", fontsize=9)
    for ax in (am, ar):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, ncol=2 if ax is am else 1)
    fig.suptitle(
        "High speed (1.3 m/s, sharp turns): 1-mass against 2-mass model on three "
        "plants (Sec. IV text)",
        fontsize=12,
    )
    _save(fig, path)


def figure_push(exp: Experiment, r: Results, path: FilePath) -> None:
    """Top view, tracking error, base deviation caused by the pushes and CoP margin, closed
    against open loop, with the pushes marked."""
    Figure = _matplotlib()
    keys = ["push_closed", "push_open", "push_closed_unpushed", "push_open_unpushed"]
    fig = Figure(figsize=(15, 8.5), layout="constrained")
    (a0, a1), (a2, a3) = fig.subplots(2, 2)
    gone = _missing(r, keys)
    if gone:
        for ax in (a0, a1, a2, a3):
            _unavailable(ax, gone)
    else:
        lc, lo, uc, uo = (r.logs[k] for k in keys)
        for lg, unp, color, name in (
            (lc, uc, "tab:blue", "closed loop"),
            (lo, uo, "tab:red", "open loop"),
        ):
            t = lg.columns["t"]
            tag = " (fell)" if lg.metrics.fell else ""
            a0.plot(t, lg.columns["base_y"] * 1000, color=color, lw=1.5, label=f"base, {name}")
            a0.plot(
                t,
                lg.columns["body_y"] * 1000,
                color=color,
                lw=1.0,
                ls="--",
                label=f"upper body, {name}",
            )
            a1.plot(t, tracking_errors(lg) * 1000, color=color, lw=1.5, label=name + tag)
            a1.plot(
                unp.columns["t"],
                tracking_errors(unp) * 1000,
                color=color,
                lw=0.8,
                ls="--",
                label=f"{name}, no pushes",
            )
            dev = push_deviation(lg, unp)
            a2.plot(t[: len(dev)], dev * 1000, color=color, lw=1.5, label=name + tag)
            a3.plot(t, support_margins(lg) * 1000, color=color, lw=1.3, label=name + tag)
        a3.axhline(0.0, color="k", lw=1.0, label="edge of D (tipping)")
        a0.plot(
            lc.columns["t"], lc.columns["ref_y"] * 1000, ":", color="0.3", lw=1.0, label="reference"
        )
        a0.set_ylabel("y (mm)")
        a0.set_title("sideways positions (the reference runs along x at y = 0)", fontsize=9)
        for ax in (a0, a1, a2, a3):
            for p in lc.scenario.pushes:
                if p.start <= lc.duration:
                    ax.axvspan(p.start, p.start + p.duration, color="0.7", alpha=0.6)
                    ax.axvline(p.start + RECOVERY_TIME, color="0.5", ls=":", lw=1.0)
            ax.set_xlabel("t (s)")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7, loc="best")
        for p in lc.scenario.pushes:
            if p.start <= lc.duration:
                a2.annotate(
                    f"push ({p.force[0]:+g}, {p.force[1]:+g}) N",
                    (p.start, 0),
                    xytext=(3, 3),
                    textcoords="offset points",
                    fontsize=8,
                )
        a1.set_ylabel("|b - B_ref| (mm)")
        a1.set_title("tracking error (dashed: the same run without pushes)", fontsize=9)
        a2.set_ylabel("|b - b without pushes| (mm)")
        a2.set_title(
            f"how far the pushes moved the base (dotted: {RECOVERY_TIME:g} s after each push)",
            fontsize=9,
        )
        a3.set_ylabel("CoP margin to D (mm)")
        a3.set_title("CoP margin to the support triangle D", fontsize=9)
    fig.suptitle(
        "Push recovery on the dynamic plant: closed against open loop (Sec. IV text; "
        "grey bands: pushes on the upper body)",
        fontsize=12,
    )
    _save(fig, path)


def draw_figures(exps: list[Experiment], r: Results, out: FilePath) -> dict[str, str]:
    """Every figure; returns ``experiment key -> file name``."""
    made = {}
    for exp in exps:
        target = out / exp.figure
        keys = [s.key for s in exp.runs]
        have = [k for k in keys if k in r.logs]
        if not have:
            figure_missing(exp, _missing(r, keys) or "not run", target)
        elif exp.key in ("fig5", "fig6", "fig7", "fig9"):
            figure_run(exp, r.logs[keys[0]], target)
        elif exp.key == "fig8":
            if "fig8_open" in r.logs:
                figure_run(exp, r.logs["fig8_open"], target, r.get("fig8_closed"), "closed loop")
            else:
                figure_missing(exp, _missing(r, ["fig8_open"]) or "not run", target)
        elif exp.key == "zeta_sweep":
            figure_zeta(exp, r, target)
        elif exp.key == "alpha3_sweep":
            figure_alpha3(exp, r, target)
        elif exp.key == "high_speed":
            figure_high_speed(exp, r, target)
        elif exp.key == "push":
            figure_push(exp, r, target)
        made[exp.key] = exp.figure
    return made


# ----------------------------------------------------------------------------- writing

TABLE_HEADER = (
    "| experiment | run | preset [overrides] | plant | tracking RMS (m) | "
    "max error (m) | max CoP octagon ratio | min margin to D (m) | "
    "max abs(c - b) (m) | QP failures | fell |"
)


def table_rows(exps: list[Experiment], r: Results) -> list[str]:
    """The markdown table of every run."""
    lines = [TABLE_HEADER, "|" + "---|" * 11]
    for exp in exps:
        for spec in exp.runs:
            plant = spec.config().sim.kind
            log = r.get(spec.key)
            head = f"| {exp.label} | {spec.label} | {spec.describe()} | {plant} |"
            if log is None:
                why = r.missing.get(spec.key, "not run")
                lines.append(head + f" {why} |" + " |" * 6)
                continue
            m = log.metrics
            lines.append(
                head + f" {m.tracking_rms:.4f} | {m.max_tracking_error:.4f} | "
                f"{m.max_cop_octagon_ratio:.3f} | {m.min_support_margin:.4f} | "
                f"{m.max_body_offset:.4f} | {m.qp_failures} | {'yes' if m.fell else 'no'} |"
            )
    return lines


def render_markdown(exps: list[Experiment], r: Results, claims: list[Claim], quick: bool) -> str:
    """The text of report.md."""
    from . import __version__

    counts = {True: 0, False: 0, None: 0}
    for cl in claims:
        counts[cl.holds] += 1
    lines = [
        "# Paper reproduction report: Lafaye, Gouaillier, Wieber (Humanoids 2014)",
        "",
        f"Generated by `pepper-mpc report{' --quick' if quick else ''}` (pepper-mpc "
        f"{__version__}). {'Quick mode: shortened runs and 3-point sweeps. ' if quick else ''}"
        "Every verdict below is computed from the metrics of the runs; the thresholds are "
        "named next to the verdicts they decide.",
        "",
        "Choices that decide what some figures show: `zeta_f = 0.5` in the paper's weight "
        "sets (the paper gives no value; see configs/paper_set1.yaml); the CoP octagon D'' "
        "is in the world's axes; yaw is fixed, as in the paper. Runs on the *kinematic* "
        "plant integrate the controller's own model exactly; the *dynamic* plant adds wheel "
        "lag, slip, compliance, noise and tipping (seeded: the report is reproducible).",
        "",
        "How the turn is measured: the references start at full speed from rest, so the "
        "largest CoP ratio of a whole run can come from its start (its time is given); "
        f"claims about a turn use the rows within {TURN_WINDOW:g} s of the time the "
        "reference reaches the corner. Table: whole runs.",
        "",
        f"Claims: {counts[True]} reproduced, {counts[False]} not reproduced, "
        f"{counts[None]} not checked (runs missing).",
        "",
    ]
    for cl in claims:
        mark = {True: "yes", False: "NO", None: "n/a"}[cl.holds]
        lines.append(f"- [{mark}] {cl.key}: {cl.paper}")
    lines += [
        "",
        "## Metrics (one row per run)",
        "",
        *table_rows(exps, r),
        "",
        "Octagon ratio: 1 on the boundary of D''. Margin to D: signed distance from the "
        "CoP to the wheel triangle's edges, negative outside (tipping).",
        "",
    ]
    for exp in exps:
        lines += [
            f"## {exp.label}: {exp.title}",
            "",
            f"The paper: {exp.paper}.",
            "",
            f"![{exp.label}]({exp.figure})",
            "",
        ]
        for cl in claims:
            if cl.experiment == exp.key:
                lines += [cl.sentence(), ""]
    return "\n".join(lines).rstrip() + "\n"


def metrics_record(exps: list[Experiment], r: Results, claims: list[Claim], quick: bool) -> dict:
    """metrics.json: runs (spec, metrics or why missing) and claims."""
    runs = {}
    for exp in exps:
        for spec in exp.runs:
            log = r.get(spec.key)
            entry: dict[str, Any] = {
                "experiment": exp.key,
                "label": spec.label,
                "preset": spec.preset,
                "scenario": spec.scenario,
                "overrides": list(spec.overrides),
                "no_pushes": spec.no_pushes,
                "plant": spec.config().sim.kind,
                "duration": None if log is None else log.duration,
            }
            if log is None:
                entry["missing"] = r.missing.get(spec.key, "not run")
            else:
                entry["metrics"] = _jsonable(log.metrics.as_dict())
            runs[spec.key] = entry
    return {
        "quick": quick,
        "runs": runs,
        "claims": [dataclasses.asdict(cl) for cl in claims],
        "figures": {e.key: e.figure for e in exps},
    }


def _jsonable(d: dict) -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, float) and not math.isfinite(v):
            out[k] = None
        elif isinstance(v, (np.floating, np.integer, np.bool_)):
            out[k] = v.item()
        else:
            out[k] = v
    return out


@dataclass
class Report:
    """What :func:`make_report` wrote: the folder, the files, the runs and the claims."""

    out: FilePath
    files: list[FilePath]
    results: Results
    claims: list[Claim]
    experiments: list[Experiment]


def make_report(
    out: str | FilePath, quick: bool = False, progress: bool = True, keep_csv: bool = True
) -> Report:
    """Run every experiment and write the report into ``out`` (created if needed).

    Returns:
        The :class:`Report` (files written, logs, claims).
    """
    folder = FilePath(out)
    if folder.exists() and not folder.is_dir():
        raise PepperMPCError(f"--out: {str(folder)!r} exists and is not a folder")
    folder.mkdir(parents=True, exist_ok=True)
    runs_dir = folder / "runs"
    if keep_csv:
        runs_dir.mkdir(exist_ok=True)
    exps = experiments(quick)
    results = run_experiments(exps, progress, runs_dir if keep_csv else None)
    claims = all_claims(exps, results)
    figures = draw_figures(exps, results, folder)
    files = [folder / name for name in figures.values()]
    atomic_write_text(folder / "report.md", render_markdown(exps, results, claims, quick))
    atomic_write_text(
        folder / "metrics.json",
        json.dumps(metrics_record(exps, results, claims, quick), indent=1, allow_nan=False) + "\n",
    )
    files += [folder / "report.md", folder / "metrics.json"]
    if keep_csv:
        files += [runs_dir / f"{key}.csv" for key in results.logs]
    return Report(folder, files, results, claims, exps)


# ----------------------------------------------------------------------------- CLI


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``pepper-mpc report`` options."""
    parser.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="folder for report.md, the PNG figures, metrics.json, runs/",
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="shorter runs and 3-point sweeps (for tests and a first look)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--no-csv", action="store_true", help="do not write runs/*.csv")


def run(args: argparse.Namespace) -> int:
    """Make the report; print where it is and the claims' tally. Exit 0 (2 without
    matplotlib, checked before any run)."""
    if importlib.util.find_spec("matplotlib") is None:
        print(
            "pepper-mpc: error: the report's figures need matplotlib: "
            "pip install 'pepper-mpc[report]'",
            file=sys.stderr,
        )
        return 2
    report = make_report(
        args.out, quick=args.quick, progress=not args.no_progress, keep_csv=not args.no_csv
    )
    tally = {True: 0, False: 0, None: 0}
    for cl in report.claims:
        tally[cl.holds] += 1
    print(
        f"{report.out / 'report.md'}: {tally[True]} claims reproduced, {tally[False]} not "
        f"reproduced, {tally[None]} not checked; {len(report.results.logs)} runs, "
        f"{len(report.results.missing)} not run"
    )
    return 0


__all__ = [
    "Claim",
    "Experiment",
    "Report",
    "Results",
    "RunSpec",
    "add_arguments",
    "all_claims",
    "backward_excursion",
    "curves",
    "dynamic_available",
    "experiments",
    "first_corner",
    "make_report",
    "run",
    "run_experiments",
    "turn_behaviour",
]
