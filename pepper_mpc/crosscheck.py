"""The paper's linear model against rigid-body contact physics (issue 17), from runs on the
MuJoCo plant (``pepper_mpc/sim/mujoco.py``; needs the ``[mujoco]`` extra).

Four comparisons, each a function returning plain dataclasses (the report's section and the
README's tables read them; :func:`markdown` writes them as text):

* :func:`cop_comparison`: along a closed-loop run, the CoP of eq 4 computed from the true
  horizontal motion of the two CoMs (the paper's constant heights ``l`` and ``h``) against
  the CoP of MuJoCo's three normal contact forces, and what the difference is made of: the
  true heights and vertical accelerations (the lean's arc) and the rate of the bodies'
  angular momenta (their rotational inertia). Newton-Euler with both closes the gap.
* :func:`tipping_thresholds`: the smallest sideways push (force x duration grid) that lifts a
  wheel of the robot standing still, against the model's ``F* = M g d / h`` (the CoP moves
  by ``h F / (M g)``; ``d`` the distance from ``b`` to D's edge along the push), on the
  MuJoCo and the dynamic plants.
* :func:`run_summary` for the paper's high-speed claim (1-mass against 2-mass model), closed
  against open loop and the weight sets 1 and 2, on the MuJoCo and the dynamic plants.

Command line: ``python -m pepper_mpc.crosscheck [--quick]`` prints the tables.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field

import numpy as np

from .config import Config, resolve_preset, with_overrides
from .geometry import triangle_edge_normals
from .metrics import point_support_margin
from .model import Command, RobotState
from .runner import Run
from .scenarios import Scenario
from .sim import Push

#: The sideways push of the tipping threshold: along +y (the robot's left), on its CoM.
PUSH_DIRECTION = np.array([0.0, 1.0])
#: Durations of the push grid (s).
PUSH_DURATIONS = (0.02, 0.05, 0.1, 0.2, 0.5, 1.0)
#: Largest force searched (N) and the bisection's resolution (N).
PUSH_MAX_FORCE = 400.0
PUSH_RESOLUTION = 0.5
#: How long after the push ends a lift still counts (s): the body swings back.
PUSH_SETTLE = 0.6


def mujoco_config(preset: str, *overrides: str) -> Config:
    """A shipped preset on the MuJoCo plant."""
    return with_overrides(resolve_preset(preset), ["sim.kind=mujoco", *overrides])


def _simulator(config: Config):
    from .sim.mujoco import MujocoSimulator

    return MujocoSimulator(config)


# ----------------------------------------------------------------------------- CoP


@dataclass(frozen=True)
class CopComparison:
    """The CoP of eq 4 against the contact CoP along one run (distances in mm).

    Attributes:
        t: (rows,) s. contact, eq4, heights, full: (rows, 2) CoPs (m): from the contact
            forces, eq 4 on the true motion, the point masses with their true heights and
            vertical accelerations, and Newton-Euler with the angular momenta.
        rms, max: of ``|eq4 - contact|`` (mm); ``at``: when the maximum is (s).
        heights_rms: RMS of ``|eq4 - heights|`` (the arc and vertical accelerations, mm).
        inertia_rms: RMS of ``|heights - full|`` (the bodies' rotational inertia, mm).
        residual_max: max of ``|full - contact|`` (mm): the check that nothing is missing.
        base_acc_at_max: |b''| (m/s^2) when the difference with every wheel down is largest
            (``down_at``, s).
        lean_acc_at_max: |o''| (m/s^2) of the body offset then.
        down_rms, down_max: the same over the periods with every wheel on the floor at
            every MuJoCo step of the period before (mm); ``lifted_periods`` the others
            (there eq 4's CoP leaves D while the contact CoP stays on its edge: the tipping).
        spin_estimate_at_max: ``I_c |o''| / (L M g)`` (mm): the CoP shift of the upper
            body's own rotational inertia ``I_c`` (about its CoM) as it turns at
            ``theta'' = o'' / L`` while leaning; eq 4 treats the body as a point mass.
    """

    preset: str
    scenario: str
    t: np.ndarray
    contact: np.ndarray
    eq4: np.ndarray
    heights: np.ndarray
    full: np.ndarray
    rms: float
    max: float
    at: float
    heights_rms: float
    inertia_rms: float
    residual_max: float
    base_acc_at_max: float
    lean_acc_at_max: float
    spin_estimate_at_max: float = math.nan
    down_rms: float = math.nan
    down_max: float = math.nan
    down_at: float = math.nan
    lifted_periods: int = 0
    summary: RunSummary | None = None


def _norm_mm(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return 1e3 * np.linalg.norm(a - b, axis=1)


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x * x))) if len(x) else 0.0


def cop_comparison(
    preset: str, scenario: str, *overrides: str, duration: float | None = None
) -> CopComparison:
    """Run ``preset`` on ``scenario`` (closed as the preset says) on the MuJoCo plant."""
    config = mujoco_config(preset, *overrides)
    sim = _simulator(config)
    keys = ("t", "contact", "eq4", "heights", "full", "b", "o", "down")
    rows: dict[str, list] = {k: [] for k in keys}
    summary = _Summary(config, preset, scenario, "mujoco")
    run = Run(config, Scenario.named(scenario), duration=duration, simulator=sim)
    for row in run.rows():
        state = sim.contact_state()
        truth = sim.truth()
        rows["t"].append(row[0])
        rows["contact"].append(state.cop)
        rows["eq4"].append(state.cop_eq4)
        rows["heights"].append(state.cop_heights)
        rows["full"].append(state.cop_full)
        rows["b"].append(truth.base[2])
        rows["o"].append(truth.body[2] - truth.base[2])
        rows["down"].append(not (sim.lifted_in_step.any() or state.lifted.any()))
        summary.add(sim, truth)
    arr = {k: np.array(v) for k, v in rows.items()}
    diff = _norm_mm(arr["eq4"], arr["contact"])
    k = int(np.argmax(diff))
    down = arr["down"].astype(bool)
    # What explains the largest difference with every wheel down (else the largest at all).
    j = int(np.argmax(np.where(down, diff, -1.0))) if down.any() else k
    return CopComparison(
        preset=preset,
        scenario=scenario,
        t=arr["t"],
        contact=arr["contact"],
        eq4=arr["eq4"],
        heights=arr["heights"],
        full=arr["full"],
        rms=_rms(diff),
        max=float(diff[k]),
        at=float(arr["t"][k]),
        heights_rms=_rms(_norm_mm(arr["eq4"], arr["heights"])),
        inertia_rms=_rms(_norm_mm(arr["heights"], arr["full"])),
        residual_max=float(_norm_mm(arr["full"], arr["contact"]).max()),
        base_acc_at_max=float(np.linalg.norm(arr["b"][j])),
        lean_acc_at_max=float(np.linalg.norm(arr["o"][j])),
        down_at=float(arr["t"][j]),
        down_rms=_rms(diff[down]),
        down_max=float(diff[down].max()) if down.any() else math.nan,
        lifted_periods=int((~down).sum()),
        spin_estimate_at_max=1e3 * _body_spin_inertia(config) * float(np.linalg.norm(arr["o"][j])),
        summary=summary.result(run.metrics.result()),
    )


def _body_spin_inertia(config: Config) -> float:
    """``I_c / (L M g)`` (s^2): the upper body's moment of inertia about a horizontal axis
    through its CoM (solid cylinder, ``mujoco.body_radius`` and ``body_length``) over the
    lean arm ``L`` and the weight."""
    robot, mj = config.robot, config.mujoco
    inertia = robot.body_mass * (3 * mj.body_radius**2 + mj.body_length**2) / 12.0
    L = robot.body_height - mj.hip_height
    return inertia / (L * robot.total_mass * robot.gravity)


# ----------------------------------------------------------------------------- runs


@dataclass(frozen=True)
class RunSummary:
    """One closed- or open-loop run on a plant.

    Attributes:
        tracking_rms, max_cop_ratio (contact CoP over D''), min_margin (m, to D), fell:
            from the run's metrics. lifted_periods: periods in which a wheel left the floor
            (MuJoCo: any MuJoCo step; dynamic plant: tilt > 0 at the period's end);
            first_lift: time of the first (s, NaN if none); max_tilt (rad).
        t, margin, lifted: per period: time (s), CoP margin to D (m), a wheel lifted.
    """

    preset: str
    scenario: str
    plant: str
    tracking_rms: float
    max_tracking_error: float
    max_cop_ratio: float
    min_margin: float
    fell: bool
    lifted_periods: int
    first_lift: float
    max_tilt: float
    slip_periods: int = 0
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    margin: np.ndarray = field(default_factory=lambda: np.zeros(0))
    lifted: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))


class _Summary:
    def __init__(self, config: Config, preset: str, scenario: str, plant: str) -> None:
        self.preset, self.scenario, self.plant = preset, scenario, plant
        self.lifted = 0
        self.slipped = 0
        self.first = math.nan
        self.max_tilt = 0.0
        self.r = config.robot.support_radius
        self.series: list[tuple[float, float, bool]] = []

    def add(self, sim, truth) -> None:
        lifted = bool(getattr(sim, "lifted_in_step", np.zeros(1)).any()) or truth.tilt > 0
        margin = point_support_margin(truth.cop, truth.base[0], truth.yaw, self.r)
        self.series.append((float(truth.time), margin, lifted))
        if lifted:
            self.lifted += 1
            if math.isnan(self.first):
                self.first = float(truth.time)
        self.slipped += int(bool(getattr(sim, "slipped_in_step", np.zeros(1)).any()))
        self.max_tilt = max(self.max_tilt, float(truth.tilt))

    def result(self, metrics) -> RunSummary:
        return RunSummary(
            preset=self.preset,
            scenario=self.scenario,
            plant=self.plant,
            tracking_rms=metrics.tracking_rms,
            max_tracking_error=metrics.max_tracking_error,
            max_cop_ratio=metrics.max_cop_octagon_ratio,
            min_margin=metrics.min_support_margin,
            fell=metrics.fell,
            lifted_periods=self.lifted,
            first_lift=self.first,
            max_tilt=self.max_tilt,
            slip_periods=self.slipped,
            t=np.array([row[0] for row in self.series]),
            margin=np.array([row[1] for row in self.series]),
            lifted=np.array([row[2] for row in self.series], dtype=bool),
        )


def run_summary(
    preset: str, scenario: str, plant: str, *overrides: str, duration: float | None = None
) -> RunSummary:
    """Run ``preset`` on ``scenario`` on the ``mujoco`` or ``dynamic`` plant."""
    config = with_overrides(resolve_preset(preset), [f"sim.kind={plant}", *overrides])
    if plant == "mujoco":
        sim = _simulator(config)
    else:
        from .sim.dynamic import DynamicSimulator

        sim = DynamicSimulator(config)
    summary = _Summary(config, preset, scenario, plant)
    run = Run(config, Scenario.named(scenario), duration=duration, simulator=sim)
    for _ in run.rows():
        summary.add(sim, sim.truth())
    return summary.result(run.metrics.result())


# ----------------------------------------------------------------------------- tipping


@dataclass(frozen=True)
class TipThreshold:
    """Smallest force (N) of a push of ``duration`` (s) that lifts a wheel, per plant.

    ``model``: ``M g d / h`` (N), the same for every duration (eq 4 with a rigid robot whose
    wheels hold it: the push's moment ``h F`` moves the CoP at once). ``servo_model``: the
    same divided by :func:`servo_overshoot` of the MuJoCo hip (for a long push). NaN: not
    reached below :data:`PUSH_MAX_FORCE`.
    """

    duration: float
    mujoco: float
    dynamic: float
    model: float
    servo_model: float = math.nan


def servo_overshoot(inertia: float, stiffness: float, damping: float) -> float:
    """Peak of the force a spring-damper passes to its base, over a step force on its mass
    (>= 1): ``1 - min_t x''(t)``, ``x''(t) = e^(-zeta w t) (cos w_d t - zeta / sqrt(1 -
    zeta^2) sin w_d t)`` per unit step (underdamped; 1 when critically damped or over)."""
    w = math.sqrt(stiffness / inertia)
    zeta = damping / (2.0 * math.sqrt(stiffness * inertia))
    if zeta >= 1.0:
        return 1.0
    wd = w * math.sqrt(1.0 - zeta * zeta)
    t = np.linspace(0.0, 10.0 / w, 20001)
    acc = np.exp(-zeta * w * t) * (np.cos(wd * t) - zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t))
    return float(1.0 - acc.min())


def hip_overshoot(config: Config) -> float:
    """:func:`servo_overshoot` of the MuJoCo hip: the upper body's inertia about the pivot
    (``m_c L^2`` plus its own), ``mujoco.hip_stiffness`` and ``hip_damping``."""
    robot, mj = config.robot, config.mujoco
    L = robot.body_height - mj.hip_height
    own = robot.body_mass * (3 * mj.body_radius**2 + mj.body_length**2) / 12.0
    return servo_overshoot(robot.body_mass * L * L + own, mj.hip_stiffness, mj.hip_damping)


def model_threshold(config: Config, direction: np.ndarray = PUSH_DIRECTION) -> float:
    """``M g d / h``: ``d`` the distance (m) from ``b`` to D's boundary along ``direction``."""
    robot = config.robot
    u = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    along = triangle_edge_normals(0.0) @ u
    d = robot.support_radius / along.max()  # the first edge the ray from b meets
    return robot.total_mass * robot.gravity * d / robot.body_height


def _lifts(sim, kind: str, force: float, duration: float, step: float) -> bool:
    sim.reset(RobotState.at_rest(np.zeros(2)))
    sim.add_push(Push(0.0, duration, tuple(force * PUSH_DIRECTION)))
    hold = np.zeros((3, 2))
    command = Command(step, hold, hold.copy(), np.zeros(2), np.zeros(2))
    for _ in range(int(round((duration + PUSH_SETTLE) / step))):
        sim.step(command)
        if kind == "mujoco" and sim.lifted_in_step.any():
            return True
        if kind == "dynamic" and (sim.max_tilt > 0.0 or sim.tilt_edge >= 0):
            return True
    return False


def _threshold(sim, kind: str, duration: float, step: float, resolution: float) -> float:
    lo, hi = 0.0, PUSH_MAX_FORCE
    if not _lifts(sim, kind, hi, duration, step):
        return math.nan
    while hi - lo > resolution:
        mid = (lo + hi) / 2.0
        if _lifts(sim, kind, mid, duration, step):
            hi = mid
        else:
            lo = mid
    return hi


def tipping_thresholds(
    config: Config | None = None,
    durations: tuple[float, ...] = PUSH_DURATIONS,
    resolution: float = PUSH_RESOLUTION,
) -> list[TipThreshold]:
    """Bisection of the lifting force for each push duration, robot at rest, commands held
    at zero (the plant alone: its wheel and hip servos, no MPC), control step 0.02 s."""
    from .sim.dynamic import DynamicSimulator

    config = config or mujoco_config("default", "mujoco.encoder_noise=0")
    step = 0.02
    mj = _simulator(config)
    dyn = DynamicSimulator(with_overrides(config, ["sim.slip_noise=0", "sim.encoder_noise=0"]))
    model = model_threshold(config)
    servo_model = model / hip_overshoot(config)
    return [
        TipThreshold(
            duration=tau,
            mujoco=_threshold(mj, "mujoco", tau, step, resolution),
            dynamic=_threshold(dyn, "dynamic", tau, step, resolution),
            model=model,
            servo_model=servo_model,
        )
        for tau in durations
    ]


# ----------------------------------------------------------------------------- cost


@dataclass(frozen=True)
class Cost:
    """What the MuJoCo plant costs in a closed-loop run (wall times on this machine).

    Attributes:
        step_ms_median, step_ms_p90: the plant's :meth:`step` per control period (ms).
        periods_per_second: the whole closed loop (controller and plant).
    """

    scenario: str
    step_ms_median: float
    step_ms_p90: float
    periods_per_second: float


def cost(scenario: str = "sharp_turn", solver: str = "daqp") -> Cost:
    """Time ``paper_set1`` in closed loop on ``scenario`` on the MuJoCo plant."""
    import time

    config = mujoco_config("paper_set1", f"controller.solver={solver}")
    sim = _simulator(config)
    run = Run(config, Scenario.named(scenario), simulator=sim)
    steps, start, periods = [], time.perf_counter(), 0
    for _ in run.rows():
        periods += 1
        steps.append(sim.step_seconds)
    wall = time.perf_counter() - start
    ms = 1e3 * np.array(steps[1:])
    return Cost(scenario, float(np.median(ms)), float(np.percentile(ms, 90)), periods / wall)


# ----------------------------------------------------------------------------- all


@dataclass
class CrossCheck:
    """Everything :func:`crosscheck` measured."""

    cop: list[CopComparison] = field(default_factory=list)
    tipping: list[TipThreshold] = field(default_factory=list)
    high_speed: list[RunSummary] = field(default_factory=list)
    loops: list[RunSummary] = field(default_factory=list)
    push: list[RunSummary] = field(default_factory=list)


#: (label, preset) of the closed/open loop and weight-set comparison on ``sharp_turn``.
LOOP_RUNS = (
    ("closed loop, set 1", "paper_set1"),
    ("open loop, set 1", "paper_open_loop"),
    ("closed loop, set 2", "paper_set2"),
)


def crosscheck(quick: bool = False) -> CrossCheck:
    """All four comparisons (``quick``: shorter runs and a coarser push grid, for tests)."""
    duration = 4.0 if quick else None
    out = CrossCheck()
    for scenario in ("sharp_turn", "high_speed"):
        out.cop.append(cop_comparison("paper_set1", scenario, duration=duration))
    durations = (0.02, 0.2) if quick else PUSH_DURATIONS
    out.tipping = tipping_thresholds(durations=durations, resolution=2.0 if quick else 0.5)
    for plant in ("mujoco", "dynamic"):
        for preset in ("paper_one_mass", "paper_set1"):
            out.high_speed.append(run_summary(preset, "high_speed", plant, duration=duration))
        for _, preset in LOOP_RUNS:
            out.loops.append(run_summary(preset, "sharp_turn", plant, duration=duration))
        for preset in ("paper_set1", "paper_open_loop"):
            pushed = 8.0 if quick else None
            out.push.append(run_summary(preset, "push", plant, duration=pushed))
    return out


def _f(x: float, spec: str = ".1f") -> str:
    return "-" if isinstance(x, float) and math.isnan(x) else format(x, spec)


def markdown(result: CrossCheck) -> str:
    """The tables of :class:`CrossCheck` as Markdown."""
    lines = [
        "CoP of eq 4 (true motion, constant heights) against the contact CoP (closed loop):",
        "",
    ]
    lines += [
        "| run | RMS | max | at | wheels down: RMS, max (lifted periods) "
        "| arc + vertical acc. (RMS) | rotational inertia (RMS) "
        "| Newton-Euler residual (max) | b'' then | o'' then | I_c o'' / (L M g) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in result.cop:
        lines.append(
            f"| {c.preset}, {c.scenario} | {c.rms:.2f} mm | {c.max:.2f} mm | {c.at:.1f} s "
            f"| {c.down_rms:.2f} mm, {c.down_max:.2f} mm at {c.down_at:.1f} s ({c.lifted_periods}) "
            f"| {c.heights_rms:.2f} mm | {c.inertia_rms:.2f} mm | {c.residual_max:.3f} mm "
            f"| {c.base_acc_at_max:.2f} m/s^2 | {c.lean_acc_at_max:.2f} m/s^2 "
            f"| {c.spin_estimate_at_max:.2f} mm |"
        )
    lines += [
        "",
        "Smallest sideways (+y) push on the upper body that lifts a wheel, robot at rest:",
        "",
    ]
    lines += [
        "| duration | MuJoCo | dynamic plant | model M g d / h | model / hip servo overshoot |",
        "|---|---|---|---|---|",
    ]
    for tip in result.tipping:
        lines.append(
            f"| {tip.duration:g} s | {_f(tip.mujoco)} N | {_f(tip.dynamic)} N | {tip.model:.1f} N "
            f"| {tip.servo_model:.1f} N |"
        )
    for title, runs in (
        ("High speed (`high_speed`), 1-mass against 2-mass model:", result.high_speed),
        ("`sharp_turn`: closed against open loop, weight sets 1 and 2:", result.loops),
        ("`push` (60 N for 0.2 s sideways at 3 s, backwards at 6 s):", result.push),
    ):
        lines += ["", title, ""]
        lines += [
            "| plant | preset | tracking RMS | max CoP/D'' | min margin to D | wheel lifted "
            "| first lift | max tilt | fell |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for s in runs:
            lines.append(
                f"| {s.plant} | {s.preset} | {s.tracking_rms:.3f} m | {s.max_cop_ratio:.3f} "
                f"| {1e3 * s.min_margin:+.1f} mm | {s.lifted_periods} periods "
                f"| {_f(s.first_lift)} s | {s.max_tilt:.3f} rad | {'yes' if s.fell else 'no'} |"
            )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pepper_mpc.crosscheck", description=__doc__)
    parser.add_argument("--quick", action="store_true", help="short runs, coarse push grid")
    parser.add_argument("--cost", action="store_true", help="only time the plant (daqp)")
    args = parser.parse_args(argv)
    if args.cost:
        for scenario in ("sharp_turn", "high_speed"):
            c = cost(scenario)
            print(
                f"{scenario}: plant {c.step_ms_median:.2f} ms per period (median, p90 "
                f"{c.step_ms_p90:.2f} ms), closed loop {c.periods_per_second:.0f} periods/s"
            )
        return 0
    print(markdown(crosscheck(args.quick)), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


__all__ = [
    "Cost",
    "CopComparison",
    "CrossCheck",
    "RunSummary",
    "TipThreshold",
    "cop_comparison",
    "cost",
    "crosscheck",
    "markdown",
    "model_threshold",
    "run_summary",
    "tipping_thresholds",
]
