"""The kinematic plant integrates the commanded jerk exactly."""

from __future__ import annotations

import numpy as np

from pepper_mpc.config import Config
from pepper_mpc.model import Command, RobotState, cop, integrate
from pepper_mpc.sim import Push, make_simulator
from pepper_mpc.sim.kinematic import KinematicSimulator


def test_exact_integration_and_perfect_measurement(rng: np.random.Generator) -> None:
    sim = make_simulator(Config())
    assert isinstance(sim, KinematicSimulator)
    start = RobotState(
        base=rng.normal(size=(3, 2)), body=rng.normal(size=(3, 2)), yaw=0.2, yaw_rate=0.1
    )
    sim.reset(start)
    jb, jc = rng.normal(size=2), rng.normal(size=2)
    cmd = Command(0.1, start.base, start.body, jb, jc, yaw_rate=0.1, yaw_acceleration=0.5)
    sim.step(cmd)
    truth = sim.truth()
    # Hand calculation of eq 6 for one axis: x + vT + aT^2/2 + jT^3/6.
    T = 0.1
    b = start.base
    expected_x = b[0, 0] + b[1, 0] * T + b[2, 0] * T * T / 2 + jb[0] * T**3 / 6
    assert abs(truth.base[0, 0] - expected_x) < 1e-14
    np.testing.assert_allclose(truth.body, integrate(start.body, jc, T), atol=1e-14)
    assert abs(truth.yaw - (0.2 + 0.1 * T + 0.5 * T * T / 2)) < 1e-14
    np.testing.assert_allclose(sim.measure().base, truth.base)
    assert truth.time == 0.1 and truth.tilt == 0.0 and not truth.fallen
    np.testing.assert_allclose(
        truth.cop, cop(truth.base[0], truth.base[2], truth.body[0], truth.body[2], Config().robot)
    )


def test_pushes_do_not_move_the_kinematic_plant() -> None:
    sim = make_simulator(Config())
    sim.reset(RobotState.at_rest(np.zeros(2)))
    sim.add_push(Push(0.0, 1.0, (100.0, 0.0)))
    zero = np.zeros(2)
    sim.step(Command(0.1, np.zeros((3, 2)), np.zeros((3, 2)), zero, zero))
    np.testing.assert_allclose(sim.truth().base, 0.0)


def test_simulator_registry_builds_registered_plants_lazily() -> None:
    """A plant joins make_simulator by registering (no edit of sim/base.py); a string
    registration is imported only when made; an unknown kind is refused by name."""
    import dataclasses

    import pytest

    from pepper_mpc.errors import ConfigError
    from pepper_mpc.sim import SIMULATORS, register_simulator

    cfg = Config()
    assert isinstance(make_simulator(cfg), KinematicSimulator)
    toy = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, kind="toy"))
    try:
        register_simulator("toy", "pepper_mpc.sim.kinematic:KinematicSimulator")
        assert isinstance(SIMULATORS["toy"], str)
        assert isinstance(make_simulator(toy), KinematicSimulator)
        assert SIMULATORS["toy"] is KinematicSimulator
    finally:
        SIMULATORS.pop("toy", None)
    with pytest.raises(ConfigError, match="unknown simulator 'toy'"):
        make_simulator(toy)
