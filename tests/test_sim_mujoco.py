"""The MuJoCo plant against hand calculations (statics, CoM projection, tipping, traction,
odometry, determinism). Skipped, with the reason, where MuJoCo is not installed."""

from __future__ import annotations

import os

import numpy as np
import pytest

if os.environ.get("PEPPER_MPC_REQUIRE_MUJOCO"):
    import mujoco  # noqa: F401  (CI: a missing engine fails the run instead of skipping)
else:
    pytest.importorskip("mujoco", reason="MuJoCo plant tests need the [mujoco] extra")

import pepper_mpc as pm  # noqa: E402
from pepper_mpc.errors import ConfigError  # noqa: E402
from pepper_mpc.model import Command, RobotState  # noqa: E402
from pepper_mpc.sim.mujoco import MujocoSimulator, mjcf  # noqa: E402

QUIET = ["mujoco.encoder_noise=0"]


def make(*overrides: str) -> MujocoSimulator:
    return MujocoSimulator(pm.with_overrides(pm.Config(), [*QUIET, *overrides]))


def hold(offset=(0.0, 0.0), velocity=(0.0, 0.0), T=0.1) -> Command:
    """A command holding the base at ``velocity`` and the body at ``offset`` from it."""
    base = np.zeros((3, 2))
    base[1] = velocity
    body = base.copy()
    return Command(T, base, body, np.zeros(2), np.zeros(2))


def rest_with_offset(sim: MujocoSimulator, offset) -> None:
    state = RobotState.at_rest(np.zeros(2))
    body = state.body.copy()
    body[0] = offset
    sim.reset(state.replace(body=body))


def statics(points: np.ndarray, com: np.ndarray, weight: float) -> np.ndarray:
    """Normal forces (3,) of three supports at ``points`` (3, 2) under ``weight`` at ``com``:
    force balance and the two moment balances about the vertical (3 equations, 3 unknowns)."""
    A = np.vstack([np.ones(3), points.T])
    return np.linalg.solve(A, weight * np.array([1.0, com[0], com[1]]))


def test_rest_forces_sum_to_weight_and_split_as_statics():
    sim = make()
    robot = sim.config.robot
    weight = robot.total_mass * robot.gravity
    for offset in [(0.0, 0.0), (0.05, -0.03), (-0.08, 0.02)]:
        rest_with_offset(sim, offset)
        for _ in range(10):  # 1 s: the servo settles on the offset
            sim.step(hold())
        truth, contact = sim.truth(), sim.contact_state()
        com = (robot.base_mass * truth.base[0] + robot.body_mass * truth.body[0]) / robot.total_mass
        expected = statics(contact.points, com, weight)
        assert contact.normal.sum() == pytest.approx(weight, rel=0.01)
        np.testing.assert_allclose(contact.normal, expected, rtol=0.01)
        # The lean is the commanded one, on the arc (the height drops by L (1 - cos)).
        np.testing.assert_allclose(truth.body[0] - truth.base[0], offset, atol=1e-3)
        L = robot.body_height - sim.config.mujoco.hip_height
        drop = L - np.sqrt(L * L - np.dot(offset, offset))
        assert contact.body_height == pytest.approx(robot.body_height - drop, abs=1e-3)


def test_cop_at_constant_velocity_is_the_combined_com_projection():
    sim = make()
    robot = sim.config.robot
    for k in range(40):  # ramp to 0.4 m/s along a diagonal, then hold
        v = min(0.4, 0.02 * k)
        command = hold(velocity=(v * 0.8, v * 0.6))
        command.base_start[2] = (0.16, 0.12) if v < 0.4 else (0.0, 0.0)
        command.body_start[:] = command.base_start
        sim.step(command)
    truth, contact = sim.truth(), sim.contact_state()
    np.testing.assert_allclose(truth.base[1], (0.32, 0.24), atol=2e-3)
    com = (robot.base_mass * truth.base[0] + robot.body_mass * truth.body[0]) / robot.total_mass
    np.testing.assert_allclose(contact.cop, com, atol=1e-3)


def test_static_lean_past_an_edge_tips_and_one_inside_does_not():
    robot = pm.Config().robot
    # The combined CoM is m_c o / M ahead of b; the front edge is r ahead of b.
    edge_offset = robot.support_radius * robot.total_mass / robot.body_mass  # 0.2 m
    for factor, tips in [(0.8, False), (1.15, True)]:
        sim = make()
        rest_with_offset(sim, (factor * edge_offset, 0.0))
        lifted_force = []
        for _ in range(15):
            sim.step(hold())
            contact = sim.contact_state()
            for i in np.nonzero(contact.lifted)[0]:
                lifted_force.append(abs(sim.data.actuator_force[sim._drives[i]]))
        truth = sim.truth()
        assert truth.fallen is tips
        if tips:
            assert truth.tilt > 0.3 and truth.tilt_edge == 0  # over the front edge
            assert lifted_force and max(lifted_force) == 0.0  # lifted wheels drive nothing
        else:
            assert truth.tilt == 0.0 and not sim.contact_state().lifted.any()


def test_a_lifted_wheel_gives_no_traction():
    sim = make()
    sim.reset(RobotState.at_rest(np.zeros(2)))
    sim.data.qpos[2] += 0.03  # 3 cm up: about 78 ms of free fall, every wheel off the floor
    sim.step(hold(velocity=(1.0, 0.0), T=0.02))
    contact = sim.contact_state()
    assert contact.lifted.all() and contact.normal.sum() == 0.0
    assert np.all(sim.data.actuator_force[sim._drives] == 0.0)
    assert abs(sim.truth().base[1, 0]) < 1e-9  # the command moved nothing
    # The odometry sees the wheels spinning (they turn at their lagged command).
    assert sim.measure().base[1, 0] > 0.5


@pytest.mark.parametrize("yaw", ["fixed", "follow_path"])
def test_measured_state_agrees_with_truth_when_nothing_slips(yaw):
    cfg = pm.with_overrides(pm.resolve_preset("paper_set1"), [*QUIET, f"controller.yaw={yaw}"])
    sim = MujocoSimulator(cfg)
    run = pm.runner.Run(cfg, pm.Scenario.named("sharp_turn"), duration=5.5, simulator=sim)
    worst = np.zeros(6)
    for _ in run.rows():
        truth, seen = sim.truth(), sim.measure()
        assert not sim.contact_state().slipping.any()
        worst = np.maximum(
            worst,
            [
                np.abs(seen.base[0] - truth.base[0]).max(),
                np.abs(seen.base[1] - truth.base[1]).max(),
                np.abs((seen.body[0] - seen.base[0]) - (truth.body[0] - truth.base[0])).max(),
                np.abs((seen.body[1] - seen.base[1]) - (truth.body[1] - truth.base[1])).max(),
                abs(seen.yaw - truth.yaw),
                np.abs(seen.base[2] - truth.base[2]).max(),
            ],
        )
    # Odometry integrates each MuJoCo step's start velocity, MuJoCo its end velocity (h v =
    # 1.2 mm at 0.6 m/s, h omega = 4 mrad at 2 rad/s); the acceleration is a one-step
    # difference of the wheel speeds. The body's velocity includes the base's turning.
    assert worst[0] < 2.5e-3 and worst[1] < 0.01 and worst[2] < 2e-4 and worst[3] < 2e-3
    assert worst[4] < (5e-3 if yaw == "follow_path" else 1e-4) and worst[5] < 0.3


def test_runs_are_deterministic_for_a_seed():
    def run(seed: int) -> np.ndarray:
        cfg = pm.with_overrides(
            pm.resolve_preset("paper_set1"), [f"sim.seed={seed}", "mujoco.encoder_noise=0.002"]
        )
        scenario = pm.Scenario.named("push")
        sim = MujocoSimulator(cfg)
        rows = pm.runner.Run(cfg, scenario, duration=3.5, simulator=sim).rows()
        return np.array([row[5:18] for row in rows], dtype=float)

    first, again, other = run(3), run(3), run(4)
    assert np.array_equal(first, again)
    assert not np.array_equal(first, other)


def test_push_is_a_real_force_on_the_upper_body():
    sim = make()
    sim.add_push(pm.Push(0.0, 0.3, (0.0, 40.0)))
    sim.step(hold())
    truth = sim.truth()
    np.testing.assert_allclose(truth.push_force, (0.0, 40.0))
    assert truth.body[0, 1] - truth.base[0, 1] > 1e-4  # the servo gives way a little
    assert truth.cop[1] > 0.0  # and the contact forces shift towards the push


def test_mjcf_is_built_from_the_configuration_and_checked():
    text = mjcf(pm.with_overrides(pm.Config(), ["robot.base_mass=20"]))
    assert 'mass="20"' in text and "<mesh" not in text
    with pytest.raises(ConfigError, match="mujoco.hip_height"):
        MujocoSimulator(pm.with_overrides(pm.Config(), ["mujoco.hip_height=0.8"]))
    with pytest.raises(ConfigError, match="mujoco.wheel_gain"):  # diverges at 2 ms
        MujocoSimulator(pm.with_overrides(pm.Config(), ["mujoco.wheel_gain=6000"]))
    MujocoSimulator(pm.with_overrides(pm.Config(), ["mujoco.wheel_gain=6000", "mujoco.dt=0.001"]))


def test_registry_and_dashboard_offer_the_mujoco_plant():
    import dataclasses

    from app.backend import Session
    from pepper_mpc.config import default_config
    from pepper_mpc.sim import SIMULATORS, make_simulator

    assert "mujoco" in SIMULATORS
    sim = make_simulator(pm.with_overrides(pm.Config(), ["sim.kind=mujoco"]))
    assert isinstance(sim, MujocoSimulator)
    path = pm.config.PathConfig(waypoints=((0.0, 0.0), (3.0, 0.0)), speed=0.3)
    session = Session(dataclasses.replace(default_config(), path=path), playing=False)
    session.update_config({"sim": {"kind": "mujoco"}})
    for _ in range(5):
        session.step_once()
    assert isinstance(session.main.simulator, MujocoSimulator)
    session.push(90.0, 400.0, 0.5)  # far beyond the ~36 N that lifts a wheel
    tilts, fallen = [], False
    for _ in range(20):
        session.step_once()
        view = session.snapshot().main
        tilts.append(view.pose.tilt)
        fallen = fallen or view.fallen
    assert fallen and max(tilts) > 0.3 and session.snapshot().main.pose.tilt_edge >= 0
    session.reset()
    session.apply_pending()
    assert not session.snapshot().main.fallen and session.snapshot().main.pose.tilt == 0.0


def test_dashboard_refuses_a_mujoco_configuration_it_cannot_build():
    from app.backend import Session

    session = Session(pm.Config(), playing=False)
    session.update_config({"sim": {"kind": "mujoco"}})
    with pytest.raises(ConfigError, match="mujoco.wheel_gain"):
        session.update_config({"mujoco": {"wheel_gain": 6000.0}})
