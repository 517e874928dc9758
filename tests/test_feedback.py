"""The feedback design (issue 12): what the controller plans from, the wheel feed-forward,
sensor-derived rates, intra-period CoP extremes, and closed against open loop on the
dynamic plant. The full grid (3 paths x 3 speeds x 5 lags) is in the README; here a few
short cells keep the suite fast."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

import pepper_mpc as pm
from pepper_mpc import feedback
from pepper_mpc.config import Config, with_overrides
from pepper_mpc.geometry import octagon_ratio, support_margin
from pepper_mpc.loop import ClosedLoop
from pepper_mpc.model import Command, RobotState
from pepper_mpc.reference import Path
from pepper_mpc.scenarios import Scenario
from pepper_mpc.sim.dynamic import DynamicSimulator

QUIET = [
    "sim.kind=dynamic",
    "sim.slip=0",
    "sim.slip_noise=0",
    "sim.encoder_noise=0",
    "sim.wheel_acceleration_limit=0",
]

VARIANTS = {name: list(overrides) for name, overrides in feedback.VARIANTS.items()}


def _command(v0, a0, j, T=0.1, lag=0.0, gain=0.0) -> Command:
    base = np.zeros((3, 2))
    base[1], base[2] = v0, a0
    return Command(T, base, base.copy(), np.asarray(j, float), np.asarray(j, float), 0.3, 0.5,
                   lag, gain)  # fmt: skip


def test_feed_forward_makes_a_matching_wheel_loop_follow_the_plan() -> None:
    """w' = ((1 - e) u - w) / tau with u = (v + tau a) / (1 - e) gives w = v when w starts
    at v: after a period w equals the plan's end velocity v0 + a0 T + j T^2 / 2 (1e-12), the
    yaw rate its r0 + alpha T; without the feed-forward it falls short (hand values)."""
    tau, e = 0.05, 0.03
    cfg = with_overrides(
        Config(), QUIET + [f"sim.wheel_lag={tau}", f"sim.wheel_tracking_error={e}"]
    )
    v0, a0, j, T = np.array([0.4, -0.2]), np.array([1.0, 0.5]), np.array([-3.0, 2.0]), 0.1
    start = RobotState.at_rest(np.zeros(2))
    base = start.base.copy()
    base[1], base[2] = v0, a0
    start = RobotState(base=base, body=base.copy(), yaw=0.0, yaw_rate=0.3)
    for lag, gain in ((tau, e), (0.0, 0.0)):
        sim = DynamicSimulator(cfg)
        sim.reset(start)
        sim.step(_command(v0, a0, j, T, lag, gain))
        end = v0 + a0 * T + j * T * T / 2
        if lag:
            np.testing.assert_allclose(sim.wheel_velocity, end, atol=1e-12)
            assert sim.truth().yaw_rate == pytest.approx(0.3 + 0.5 * T, abs=1e-12)
        else:
            assert np.all(np.abs(sim.wheel_velocity - end) > 0.01)


def test_measured_rates_are_backward_differences_of_the_readings() -> None:
    """The dynamic plant's measured velocity is (x_k - x_{k-1}) / T of its position
    readings, its acceleration the same difference of those velocities; rates at a reset
    are the reset state's."""
    sim = DynamicSimulator(with_overrides(Config(), ["sim.kind=dynamic"]))
    sim.reset(RobotState.at_rest(np.zeros(2)))
    first = sim.measure()
    assert not first.base[1:].any() and first.yaw_rate == 0.0
    readings = [first]
    for k in range(3):
        sim.step(_command([0.3 * k, 0.1], [0.5, 0.0], [0.0, 1.0]))
        readings.append(sim.measure())
    a, b, c = readings[-3:]
    np.testing.assert_allclose(c.base[1], (c.base[0] - b.base[0]) / 0.1, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(c.body[1], (c.body[0] - b.body[0]) / 0.1, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(c.base[2], (c.base[1] - b.base[1]) / 0.1, rtol=1e-12, atol=1e-12)
    assert c.yaw_rate == pytest.approx((c.yaw - b.yaw) / 0.1, rel=1e-12, abs=1e-15)
    assert sim.measure() is c  # reading twice in a period gives the same readings


@pytest.mark.parametrize("yaw", ["fixed", "follow_path"])
@pytest.mark.parametrize("model", ["two_mass", "one_mass"])
def test_kinematic_plant_closed_equals_open_for_every_feedback_mode(yaw, model) -> None:
    scenario = Scenario.named("complex")
    columns = {}
    for name, overrides in VARIANTS.items():
        mode = [f"controller.yaw={yaw}", f"controller.model={model}"]
        cfg = with_overrides(pm.resolve_preset("default"), overrides + mode)
        columns[name] = pm.simulate(cfg, scenario, duration=5.0).columns
    for name in ("full", "position", "position_ff"):
        for key in ("base_x", "base_y", "base_yaw", "base_vx", "base_ax", "body_x", "cop_y"):
            np.testing.assert_array_equal(columns[name][key], columns["open"][key], err_msg=name)


def test_intra_period_extremes_are_the_cop_at_every_internal_step() -> None:
    """Period.extremes: the CoP relative to b at each internal step start of the period, as
    stepping one internal step at a time computes it (fast path and stepping agree), and
    the run's metrics are the largest of them and of the period-start samples."""
    cfg = with_overrides(pm.resolve_preset("default"), ["sim.kind=dynamic"])
    path = Path([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]], 1.0)
    loops = [ClosedLoop(cfg, path), ClosedLoop(cfg, path)]
    loops[1].simulator.fast_path = False
    for loop in loops:
        loop.plan()
    for _ in range(25):
        a, b = (loop.advance() for loop in loops)
        assert a.extremes.max_octagon_ratio == pytest.approx(b.extremes.max_octagon_ratio, abs=1e-9)
        assert a.extremes.min_support_margin == pytest.approx(
            b.extremes.min_support_margin, abs=1e-9
        )
    # By hand on one period: CoP - b at the 20 internal step starts (dt = 5 ms), stepping a
    # copy of the plant 5 ms at a time under the same velocity profile (no slip noise, so
    # the copy draws nothing the original does not).
    quiet = with_overrides(cfg, ["sim.slip_noise=0"])
    loop = ClosedLoop(quiet, path)
    period = loop.plan()
    for _ in range(12):
        period = loop.advance()
    sim = copy.deepcopy(loop.simulator)
    command = period.plan.command
    rel, yaws = [], []
    for i in range(20):
        truth = sim.truth()
        rel.append(truth.cop - truth.base[0])
        yaws.append(truth.yaw)
        sim.step(_sub_command(command, i * 0.005, 0.005))
    after = loop.advance()
    r = quiet.robot.support_radius
    assert after.extremes.max_octagon_ratio == pytest.approx(
        float(octagon_ratio(np.array(rel), r).max()), abs=1e-9
    )
    assert after.extremes.min_support_margin == pytest.approx(
        float(support_margin(np.array(rel), np.zeros(2), np.array(yaws), r).min()), abs=1e-9
    )
    log = pm.simulate(cfg, Scenario("corner", path, 5.0))
    rows = log.columns
    sampled = octagon_ratio(
        np.stack([rows["cop_x"] - rows["base_x"], rows["cop_y"] - rows["base_y"]], 1), r
    ).max()
    assert log.metrics.max_cop_octagon_ratio >= sampled
    assert log.metrics.max_cop_octagon_ratio == max(
        sampled, max(p.extremes.max_octagon_ratio for p in _periods(cfg, path, 51)[1:])
    )


def _periods(cfg, path, count):
    loop = ClosedLoop(cfg, path)
    out = [loop.plan()]
    out += [loop.advance() for _ in range(count - 1)]
    return out


def _sub_command(command: Command, start: float, duration: float) -> Command:
    """The part of ``command`` from ``start`` for ``duration`` (same velocity profile)."""

    def shift(state, jerk):
        s = np.array(state)
        out = s.copy()
        out[1] = s[1] + s[2] * start + jerk * start * start / 2
        out[2] = s[2] + jerk * start
        return out

    return Command(
        duration,
        shift(command.base_start, command.base_jerk),
        shift(command.body_start, command.body_jerk),
        command.base_jerk,
        command.body_jerk,
        command.yaw_rate + command.yaw_acceleration * start,
        command.yaw_acceleration,
    )


# ----------------------------------------------------------------------------- grid


@pytest.mark.parametrize(
    "name, speed, lag",
    [
        ("sharp_turn", 0.5, 0.0),
        ("sharp_turn", 1.0, 0.05),
        ("sharp_turn", 1.3, 0.1),
        ("s_curve", 0.5, 0.1),
        ("s_curve", 1.0, 0.0),
        ("s_curve", 1.3, 0.05),
        ("rectangle", 0.5, 0.05),
        ("rectangle", 1.0, 0.1),
        ("rectangle", 1.3, 0.0),
    ],
)
def test_closed_loop_beats_open_loop_on_the_dynamic_plant(name, speed, lag) -> None:
    """Default closed loop (position feedback) tracks better than open loop, never falls,
    and its smallest CoP margin to D (intra-period extremes included) is at most 8 mm below
    open loop's. Nine cells of the README's grid (every path and speed, lags 0, 0.05, 0.1),
    5 s each; the README lists the cells of the full grid where the margin is 5-16 mm worse."""
    closed = feedback.run(name, speed, lag, "position", duration=5.0)
    opened = feedback.run(name, speed, lag, "open", duration=5.0)
    assert not closed.fell
    assert closed.tracking_rms < opened.tracking_rms
    assert closed.min_support_margin > opened.min_support_margin - 0.008


def test_pushes_are_still_corrected() -> None:
    """The push scenario on the default dynamic plant: closed loop reacts (it tips and lands
    back), does not fall, and ends as near the reference as the same run unpushed (2 cm)."""
    cfg = with_overrides(pm.resolve_preset("default"), ["sim.kind=dynamic"])
    pushed = pm.simulate(cfg, Scenario.named("push"))
    calm = pm.simulate(cfg, Scenario("calm", pushed.scenario.path, pushed.scenario.duration))
    assert not pushed.metrics.fell
    tilt = pushed.columns["tilt"]
    assert tilt.max() > 0.0 and tilt[-20:].max() == 0.0

    def end_error(log) -> float:
        c = log.columns
        return float(np.hypot(c["base_x"][-1] - c["ref_x"][-1], c["base_y"][-1] - c["ref_y"][-1]))

    assert end_error(pushed) < end_error(calm) + 0.02


@pytest.mark.parametrize("sides", [4, 8, 16])
def test_polygon_acceleration_bound_inscribed_in_the_circle(sides) -> None:
    """limits.acceleration_shape: polygon keeps |B''| <= a (a regular polygon inscribed in
    the circle of radius a: sides / 2 double-sided rows n_i . B'' <= a cos(pi / sides)); the
    paper's box lets a diagonal run accelerate at a sqrt(2). Kinematic plant, so the
    logged accelerations are the planned ones (hand values 1e-6)."""
    a = 1.7
    diagonal = Scenario("diagonal", Path([[0.0, 0.0], [3.0, 3.0]], 1.4), 4.0)
    norms = {}
    for shape in ("box", "polygon"):
        cfg = with_overrides(
            pm.resolve_preset("default"),
            [f"limits.acceleration_shape={shape}", f"limits.acceleration_sides={sides}"],
        )
        problem = pm.Controller(cfg).problem
        rows = problem.row_groups["base_acceleration"]
        per_sample = 2 if shape == "box" else sides // 2
        assert rows.stop - rows.start == per_sample * cfg.controller.horizon
        c = pm.simulate(cfg, diagonal).columns
        norms[shape] = float(np.hypot(c["base_ax"], c["base_ay"]).max())
    assert norms["box"] == pytest.approx(a * math.sqrt(2.0), abs=1e-6)
    assert norms["polygon"] <= a + 1e-6
    # Normals at 2 pi i / sides, vertices half-way between: 45 degrees is a vertex (|B''| =
    # a) when sides = 4 mod 8, a normal (a cos(pi / sides)) when sides = 0 mod 8.
    on_vertex = sides % 8 == 4
    expected = a if on_vertex else a * math.cos(math.pi / sides)
    assert norms["polygon"] == pytest.approx(expected, abs=1e-6)


def test_acceleration_sides_must_be_even() -> None:
    with pytest.raises(pm.ConfigError, match="must be even"):
        pm.load_config_text("limits:\n  acceleration_sides: 7\n")
