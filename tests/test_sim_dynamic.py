"""The dynamic plant (sim/dynamic.py) against hand calculations, then closed-loop runs.

Each effect is isolated by turning the others off (every effect has a key, 0 = off).
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

import pepper_mpc as pm
from pepper_mpc.config import Config, with_overrides
from pepper_mpc.model import Command, RobotState
from pepper_mpc.sim import Push
from pepper_mpc.sim.dynamic import LYING_TILT, DynamicSimulator

#: Every nonideal effect off: a plant equal to the model but for what a test turns on.
QUIET = [
    "sim.kind=dynamic",
    "sim.slip=0",
    "sim.slip_noise=0",
    "sim.encoder_noise=0",
    "sim.wheel_tracking_error=0",
    "sim.wheel_acceleration_limit=0",
]


def plant(*overrides: str) -> DynamicSimulator:
    return DynamicSimulator(with_overrides(Config(), QUIET + list(overrides)))


def hold(duration: float, velocity=(0.0, 0.0), offset_velocity=(0.0, 0.0)) -> Command:
    """A command of constant base velocity (m/s) and constant body-offset velocity."""
    base = np.zeros((3, 2))
    base[1] = velocity
    body = base.copy()
    body[1] += offset_velocity
    return Command(
        duration=duration,
        base_start=base,
        body_start=body,
        base_jerk=np.zeros(2),
        body_jerk=np.zeros(2),
    )


def at_rest(offset, yaw: float = 0.0) -> RobotState:
    state = RobotState.at_rest(np.zeros(2), yaw)
    body = state.body.copy()
    body[0] = offset
    return state.replace(body=body)


def run_for(sim: DynamicSimulator, seconds: float, command: Command | None = None) -> None:
    command = command or hold(0.1)
    for _ in range(int(round(seconds / command.duration))):
        sim.step(command)


# ----------------------------------------------------------------------------- tipping


@pytest.mark.parametrize(
    "direction, yaw, threshold, edge",
    [
        # Front edge (normal +x): the CoM m_c o / M must pass r: o* = M r / m_c = 0.2 m.
        ((1.0, 0.0), 0.0, 30.0 * 0.09 / 13.5, 0),
        # Left-rear edge (normal at 120 deg): CoM y beyond r / sin(120 deg).
        ((0.0, 1.0), 0.0, 30.0 * 0.09 / math.sin(math.radians(120)) / 13.5, 1),
        # D turns with the yaw: at yaw = pi the front edge faces -x.
        ((-1.0, 0.0), math.pi, 30.0 * 0.09 / 13.5, 0),
    ],
)
@pytest.mark.parametrize("fast", [True, False])
def test_static_com_beyond_an_edge_falls_and_inside_stays(direction, yaw, threshold, edge, fast):
    """Hand threshold o* (m) of the body offset for the CoM to reach the edge; 5 % inside
    stays down for 3 s, 5 % beyond falls over that edge and ends lying (pi/2)."""
    d = np.array(direction)
    inside = plant()
    inside.fast_path = fast
    inside.reset(at_rest(0.95 * threshold * d, yaw))
    run_for(inside, 3.0)
    state = inside.truth()
    assert state.tilt == 0.0 and state.tilt_edge == -1 and not state.fallen
    beyond = plant()
    beyond.fast_path = fast
    beyond.reset(at_rest(1.05 * threshold * d, yaw))
    run_for(beyond, 3.0)
    state = beyond.truth()
    assert state.fallen and state.tilt_edge == edge
    assert state.tilt == pytest.approx(LYING_TILT)


def test_tipping_from_rest_matches_the_linearised_cosh_solution():
    """Static robot, CoM just beyond the front edge (body offset 0.21 m).

    About the edge: u_b = -r, u_c = o - r (horizontal distances beyond the edge), heights
    l and h; U = (m_b u_b + m_c u_c) / M, Z = (m_b l + m_c h) / M, R = hypot(U, Z),
    I = m_b (u_b^2 + l^2) + m_c (u_c^2 + h^2). Gravity alone: I psi'' = M g R sin(psi +
    alpha), alpha = atan(U / Z); linearised in phi = psi + alpha (the CoM's angle past the
    edge's vertical), phi(t) = alpha cosh(omega t) with omega = sqrt(M g R / I).
    Tolerance: 0.5 % on phi while phi < 0.06 rad (the sin phi ~ phi error is < 0.06 %).
    """
    mb, mc, lb, h, r, g = 16.5, 13.5, 0.13, 0.73, 0.09, 9.81
    M, o = mb + mc, 0.21
    ub, uc = -r, o - r
    U, Z = (mb * ub + mc * uc) / M, (mb * lb + mc * h) / M
    alpha, R = math.atan(U / Z), math.hypot(U, Z)
    inertia = mb * (ub**2 + lb**2) + mc * (uc**2 + h**2)
    omega = math.sqrt(M * g * R / inertia)
    assert omega == pytest.approx(3.885, abs=1e-3)  # the hand value (rad/s)
    sim = plant()
    sim.reset(at_rest((o, 0.0)))
    slow = plant()
    slow.fast_path = False
    slow.reset(at_rest((o, 0.0)))
    for k in range(1, 7):
        slow.step(hold(0.1))
        sim.step(hold(0.1))
        phi = sim.truth().tilt + alpha
        expected = alpha * math.cosh(omega * 0.1 * k)
        assert phi == pytest.approx(expected, rel=5e-3), k
        assert slow.truth().tilt == pytest.approx(sim.truth().tilt, abs=1e-12)


def test_a_push_beyond_the_gravity_moment_tips_and_the_robot_lands_back():
    """A 60 N sideways push for 0.2 s on a robot at rest: h F n_y = 0.73 * 60 * 0.866 =
    37.9 N m exceeds M g r = 26.5 N m, so it tips about the left-rear edge (1), then lands
    (inelastic: tilt and rate 0) once the push ends, and stays up."""
    sim = plant()
    sim.reset(RobotState.at_rest(np.zeros(2)))
    sim.add_push(Push(0.0, 0.2, (0.0, 60.0)))
    tilts, edges = [], []
    for _ in range(30):
        sim.step(hold(0.1))
        tilts.append(sim.truth().tilt)
        edges.append(sim.truth().tilt_edge)
    assert max(tilts) > 0.005 and 1 in edges
    final = sim.truth()
    assert final.tilt == 0.0 and final.tilt_edge == -1 and not final.fallen


# ----------------------------------------------------------------------------- wheels


def test_a_velocity_step_reaches_63_percent_in_one_lag_time_constant():
    """w' = (u - w) / tau from rest under a step u = 0.1 m/s: w(t) = u (1 - exp(-t/tau)).
    Exact discretisation: equal to round-off (1e-12 m/s)."""
    tau = 0.02
    sim = plant(f"sim.wheel_lag={tau}")
    sim.reset(RobotState.at_rest(np.zeros(2)))
    sim.step(hold(tau, velocity=(0.1, 0.0)))
    assert sim.wheel_velocity[0] == pytest.approx(0.1 * (1 - math.exp(-1)), abs=1e-12)
    sim.step(hold(0.1, velocity=(0.1, 0.0)))
    t = tau + 0.1
    assert sim.wheel_velocity[0] == pytest.approx(0.1 * (1 - math.exp(-t / tau)), abs=1e-12)


def test_the_acceleration_limit_and_the_tracking_error():
    """a_max = 4 m/s^2, tau = 0.02 s, step to 1 m/s: the lag asks (1 - w)/tau >= 4 until
    w = 0.92, so w = 4 t exactly at t = 0.1 and 0.2 s (1e-12). With a tracking error e =
    0.03 the wheels settle at (1 - e) u (after 1 s, exp(-50) ~ 0)."""
    sim = plant("sim.wheel_acceleration_limit=4", "sim.wheel_lag=0.02")
    sim.reset(RobotState.at_rest(np.zeros(2)))
    for t in (0.1, 0.2):
        sim.step(hold(0.1, velocity=(1.0, 0.0)))
        assert sim.wheel_velocity[0] == pytest.approx(4.0 * t, abs=1e-12)
    short = plant("sim.wheel_tracking_error=0.03", "sim.wheel_lag=0.02")
    short.reset(RobotState.at_rest(np.zeros(2)))
    run_for(short, 1.0, hold(0.1, velocity=(0.5, 0.0)))
    assert short.wheel_velocity[0] == pytest.approx(0.97 * 0.5, abs=1e-12)


def test_odometry_drift_over_a_straight_run_equals_slip_times_distance():
    """b' = (1 - s) w, odometry integral of w: odometry - truth = s * odometry distance
    (exact, 1e-12 m), here s = 0.05 over a 4 s run at 0.5 m/s (with the lag's start,
    ``u tau (1 - exp(-t / tau))`` short of ``u t``)."""
    sim = plant("sim.slip=0.05")
    sim.reset(RobotState.at_rest(np.zeros(2)))
    run_for(sim, 4.0, hold(0.1, velocity=(0.5, 0.0)))
    odometry = sim.measure().base[0, 0]
    truth = sim.truth().base[0, 0]
    tau = Config().sim.wheel_lag
    assert odometry == pytest.approx(2.0 - 0.5 * tau * (1 - math.exp(-4.0 / tau)), abs=1e-9)
    assert odometry - truth == pytest.approx(0.05 * odometry, abs=1e-12)


# ----------------------------------------------------------------------------- body


def test_a_steady_push_displaces_the_body_by_force_over_stiffness():
    """m_c o'' = k (o_ref - o) - d o' + F: at rest o = F / k = 30 / 12000 = 2.5 mm (1e-9 m
    after 3 s; damping ratio 0.7 at 4.8 Hz decays as exp(-21 t)). The CoP moves by
    (m_c g o + h F) / (M g) (eq 4 plus the push's moment)."""
    sim = plant()
    sim.reset(RobotState.at_rest(np.zeros(2)))
    sim.add_push(Push(0.0, 100.0, (30.0, 0.0)))
    run_for(sim, 3.0)
    truth, measured = sim.truth(), sim.measure()
    offset = truth.body[0] - truth.base[0]
    assert offset == pytest.approx([30.0 / 12000.0, 0.0], abs=1e-9)
    assert measured.body[0] - measured.base[0] == pytest.approx(offset, abs=1e-12)
    cop = (13.5 * 9.81 * offset[0] + 0.73 * 30.0) / (30.0 * 9.81)
    assert truth.cop - truth.base[0] == pytest.approx([cop, 0.0], abs=1e-9)
    assert truth.tilt == 0.0


def test_the_servo_force_limit_lets_a_push_carry_the_body_away():
    """F_max = 1 N, push 11 N: the servo saturates within ~5 ms, then o'' = (F - F_max) /
    m_c, so o(t) ~ (F - F_max) t^2 / (2 m_c) = 0.0926 m at 0.5 s (1 % for the first
    internal step, during which the servo force is still growing)."""
    sim = plant("sim.body_force_limit=1")
    sim.reset(RobotState.at_rest(np.zeros(2)))
    sim.add_push(Push(0.0, 10.0, (11.0, 0.0)))
    run_for(sim, 0.5)
    truth = sim.truth()
    assert truth.body[0, 0] - truth.base[0, 0] == pytest.approx(10.0 * 0.25 / 27.0, rel=1e-2)
    assert truth.tilt == 0.0


def test_encoder_noise_has_its_standard_deviation():
    """Measured offset minus true offset over 2000 draws: std 0.5 mm within 5 %, mean
    within 4 standard errors."""
    sim = plant("sim.encoder_noise=0.0005")
    sim.reset(RobotState.at_rest(np.zeros(2)))
    errors = []
    for _ in range(1000):
        sim.step(hold(0.1))
        errors.append(sim.measure().body[0] - sim.truth().body[0])
    errors = np.array(errors).ravel()
    assert errors.std() == pytest.approx(0.0005, rel=0.05)
    assert abs(errors.mean()) < 4 * 0.0005 / math.sqrt(errors.size)


# ----------------------------------------------------------------------------- numerics


def commands(count: int, scale: float = 1.0) -> list[Command]:
    """A varied command sequence (quadratic velocity profiles, turning yaw); at scale 1 the
    velocity jumps between periods make the robot tip."""
    out = []
    rng = np.random.default_rng(3)
    for _ in range(count):
        base = np.zeros((3, 2))
        base[1], base[2] = rng.uniform(-0.3, 0.3, 2), rng.uniform(-0.5, 0.5, 2)
        body = base.copy()
        body[1:] += rng.uniform(-0.05, 0.05, (2, 2))
        out.append(
            Command(
                0.1,
                scale * base,
                scale * body,
                scale * rng.uniform(-2, 2, 2),
                scale * rng.uniform(-2, 2, 2),
                yaw_rate=0.2,
                yaw_acceleration=rng.uniform(-1, 1),
            )
        )
    return out


def trajectory(sim: DynamicSimulator, sequence: list[Command]) -> np.ndarray:
    sim.reset(RobotState.at_rest(np.zeros(2)))
    sim.add_push(Push(0.52, 0.31, (8.0, -5.0)))
    rows = []
    for command in sequence:
        sim.step(command)
        t, m = sim.truth(), sim.measure()
        rows.append(
            np.concatenate(
                [
                    t.base.ravel(),
                    t.body.ravel(),
                    t.cop,
                    [t.yaw, t.tilt],
                    m.base.ravel(),
                    m.body.ravel(),
                    [m.yaw, m.yaw_rate],
                ]
            )
        )
    return np.array(rows)


def test_the_fast_path_equals_internal_stepping():
    """The one-product period and the internal steps give the same states (1e-10), with
    tipping and landing in the sequence."""
    sequence = commands(30)
    fast = DynamicSimulator(with_overrides(Config(), ["sim.kind=dynamic"]))
    slow = DynamicSimulator(with_overrides(Config(), ["sim.kind=dynamic"]))
    slow.fast_path = False
    np.testing.assert_allclose(
        trajectory(fast, sequence), trajectory(slow, sequence), atol=1e-10, rtol=0
    )


def test_same_seed_identical_different_seeds_differ():
    sequence = commands(20)
    runs = [
        trajectory(
            DynamicSimulator(with_overrides(Config(), ["sim.kind=dynamic", f"sim.seed={seed}"])),
            sequence,
        )
        for seed in (7, 7, 8)
    ]
    assert np.array_equal(runs[0], runs[1])
    assert not np.allclose(runs[0], runs[2])


def test_a_different_internal_step_changes_little():
    """dt = 5 ms vs 1 ms on gentle commands (no limit active, no tipping, so both are
    exact): equal to 1e-9."""
    sequence = commands(20, scale=0.2)
    a = trajectory(plant("sim.dt=0.005"), sequence)
    b = trajectory(plant("sim.dt=0.001"), sequence)
    assert a[:, 15].max() == 0.0  # the tilt column
    np.testing.assert_allclose(a, b, atol=1e-9, rtol=0)


# ----------------------------------------------------------------------------- closed loop


@functools.cache
def run(preset: str, scenario: str, *overrides: str):
    cfg = pm.with_overrides(pm.resolve_preset(preset), ["sim.kind=dynamic", *overrides])
    return pm.simulate(cfg, pm.Scenario.named(scenario))


def test_closed_loop_tracks_while_open_loop_drifts():
    """sharp_turn on the default dynamic plant (measured: closed 0.080 m, open 0.140 m RMS).

    Closed loop corrects what odometry sees (the wheels' lag and tracking error); neither
    loop can correct the slip, which odometry does not see: with the wheels' tracking error
    and lag off both loops drift alike (measured 0.0653 vs 0.0653 m), and the test states it."""
    closed, opened = run("paper_set1", "sharp_turn"), run("paper_open_loop", "sharp_turn")
    assert not closed.metrics.fell and not opened.metrics.fell
    assert closed.metrics.tracking_rms < opened.metrics.tracking_rms - 0.02
    ends = [
        np.hypot(
            log.columns["base_x"][-1] - log.columns["ref_x"][-1],
            log.columns["base_y"][-1] - log.columns["ref_y"][-1],
        )
        for log in (closed, opened)
    ]
    assert ends[0] < ends[1]
    perfect_wheels = ("sim.wheel_tracking_error=0", "sim.wheel_lag=0")
    closed0 = run("paper_set1", "sharp_turn", *perfect_wheels)
    opened0 = run("paper_open_loop", "sharp_turn", *perfect_wheels)
    assert abs(closed0.metrics.tracking_rms - opened0.metrics.tracking_rms) < 0.01


def test_push_scenario_closed_loop_recovers():
    """The sideways push tips the robot (it lands back) and closed loop ends as near the
    reference as the same run without pushes (2 cm)."""
    log = run("paper_set1", "push")
    assert not log.metrics.fell
    tilt = log.columns["tilt"]
    assert tilt.max() > 0.0 and tilt[-20:].max() == 0.0
    assert tilt.max() < math.atan(0.09 / Config().robot.combined_height)  # fall angle
    calm = pm.simulate(
        pm.with_overrides(pm.resolve_preset("paper_set1"), ["sim.kind=dynamic"]),
        pm.Scenario("calm", log.scenario.path, log.scenario.duration),
    )

    def end_error(x) -> float:
        c = x.columns
        return float(np.hypot(c["base_x"][-1] - c["ref_x"][-1], c["base_y"][-1] - c["ref_y"][-1]))

    assert end_error(log) < end_error(calm) + 0.02


def test_one_mass_model_at_high_speed_is_reported_not_tuned():
    """What the 1-mass model does at high speed on this plant, next to the 2-mass model;
    the plant was not tuned to make either fall.

    Measured (default plant, high_speed, closed loop with position feedback and the CoP's
    intra-period extremes; README, "The dynamic simulator"): 1-mass max CoP octagon ratio
    1.078, min support margin +10.8 mm, did not fall; 2-mass 0.933, +23.7 mm, did not fall
    (kinematic plant: 1-mass 1.000 / +11.7 mm, 2-mass 0.953 / +24.1 mm). So here neither
    falls: the plant's departures from the model move the CoP by less than the gap between
    D'' and D. The paper's real robot lost balance with the 1-mass model; this simulator
    does not reproduce that, and the test pins what it does.
    """
    one, two = run("paper_one_mass", "high_speed"), run("paper_set1", "high_speed")
    for log in (one, two):
        assert not log.metrics.fell
        assert log.metrics.min_support_margin > 0.0  # the CoP stayed inside D
        assert log.columns["tilt"].max() == 0.0
