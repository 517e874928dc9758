"""The controller: shortcut exactness, commands, open loop, yaw mode, fallbacks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pepper_mpc.config import Config, ControllerConfig, with_overrides
from pepper_mpc.controller import Controller
from pepper_mpc.model import RobotState, integrate
from pepper_mpc.reference import Path
from pepper_mpc.solvers import SolveResult


def window(speed: float = 0.8, direction=(1.0, 0.0), N: int = 20, T: float = 0.1):
    d = np.asarray(direction, dtype=float)
    return Path([[0, 0], (100 * d).tolist()], speed).window(0.0, N, T)


def test_shortcut_is_exact(rng: np.random.Generator) -> None:
    """Where the shortcut is taken, the solver gives the same answer (1e-5 of the jerk)."""
    cfg = with_overrides(Config(), ["controller.solver=daqp"])
    fast, slow = Controller(cfg, shortcut=True), Controller(cfg, shortcut=False)
    taken = 0
    for _ in range(30):
        state = RobotState.at_rest(np.zeros(2))
        direction = rng.normal(size=2)
        speed = rng.uniform(0.0, 0.5)
        base = state.base.copy()
        base[1] = speed * direction / np.linalg.norm(direction) + rng.normal(size=2) * 0.02
        state = state.replace(base=base, body=base.copy())
        w = window(speed, direction)
        a, b = fast.step(state, w), slow.step(state, w)
        if a.solver_status == "shortcut":
            taken += 1
            np.testing.assert_allclose(a.x, b.x, atol=1e-5 * max(1, np.abs(b.x).max()))
    assert taken >= 5


def test_command_is_the_eq6_velocity_profile() -> None:
    ctrl = Controller(Config())
    state = RobotState.at_rest(np.zeros(2))
    plan = ctrl.step(state, window())
    cmd = plan.command
    T = cmd.duration
    end = integrate(state.base, cmd.base_jerk, T)
    np.testing.assert_allclose(cmd.base_velocity(T), end[1], atol=1e-12)
    np.testing.assert_allclose(cmd.base_velocity(0.0), state.base[1])
    # The first predicted sample of the horizon is where this command ends.
    np.testing.assert_allclose(plan.horizon()["base"][0], end[0], atol=1e-12)


def test_open_loop_feeds_back_its_own_prediction() -> None:
    cfg = with_overrides(Config(), ["controller.loop=open"])
    ctrl = Controller(cfg)
    start = RobotState.at_rest(np.zeros(2))
    first = ctrl.step(start, window())
    # A measurement far away is ignored: the plan starts from the predicted state.
    wrong = RobotState.at_rest(np.array([5.0, 5.0]))
    second = ctrl.step(wrong, window())
    np.testing.assert_allclose(second.state.base, first.command.base_end(), atol=1e-12)
    # Closed loop, feedback position (default): measured positions, predicted rates.
    closed = Controller(Config())
    predicted = closed.step(start, window()).command.base_end()
    planned = closed.step(wrong, window()).state
    np.testing.assert_array_equal(planned.base[0], wrong.base[0])
    np.testing.assert_array_equal(planned.body[0], wrong.body[0])
    np.testing.assert_allclose(planned.base[1:], predicted[1:], atol=1e-12)
    # Closed loop, feedback full: the whole measured state.
    full = Controller(with_overrides(Config(), ["controller.feedback=full"]))
    full.step(start, window())
    np.testing.assert_allclose(full.step(wrong, window()).state.base, wrong.base)


def test_one_mass_moves_body_with_base() -> None:
    ctrl = Controller(with_overrides(Config(), ["controller.model=one_mass"]))
    plan = ctrl.step(RobotState.at_rest(np.zeros(2)), window())
    np.testing.assert_allclose(plan.command.body_jerk, plan.command.base_jerk)
    h = plan.horizon()
    np.testing.assert_allclose(h["body"], h["base"])


def test_follow_path_turns_toward_the_path_within_limits() -> None:
    cfg = with_overrides(
        Config(),
        ["controller.yaw=follow_path", "limits.yaw_rate=1.5", "limits.yaw_acceleration=3.0"],
    )
    ctrl = Controller(cfg)
    plan = ctrl.step(RobotState.at_rest(np.zeros(2)), window(direction=(0.0, 1.0)))
    yaw = plan.yaw
    rate = np.diff(np.concatenate([[0.0], yaw])) / 0.1
    assert yaw[-1] == pytest.approx(np.pi / 2, abs=1e-3)  # reached within the 2 s horizon
    assert yaw.max() <= np.pi / 2 + 1e-3  # no overshoot beyond the planner's wobble
    assert np.all(np.abs(rate) <= 1.5 + 1e-9)
    assert abs(plan.command.yaw_acceleration) <= 3.0 + 1e-12
    fixed = Controller(Config()).step(RobotState.at_rest(np.zeros(2)), window(direction=(0, 1)))
    np.testing.assert_allclose(fixed.yaw, 0.0)


class FailingBackend:
    name = "failing"

    def solve(self, g, lo, hi):
        return SolveResult(None, "numerics", 7, 1e-4)

    def update_constraints(self, A):
        pass


def test_failed_qp_falls_back_to_the_soft_qp_and_never_nan() -> None:
    ctrl = Controller(Config(), shortcut=False)
    ctrl.backend = FailingBackend()
    plan = ctrl.step(RobotState.at_rest(np.zeros(2)), window())
    assert plan.status == "fallback" and plan.solver_status == "numerics"
    assert np.isfinite(plan.x).all()
    # The soft QP's answer is the hard QP's where the hard one is feasible (slack ~ 0).
    ref = Controller(Config(), shortcut=False).step(RobotState.at_rest(np.zeros(2)), window())
    np.testing.assert_allclose(plan.x, ref.x, atol=1e-3 * np.abs(ref.x).max())


def test_infeasible_states_recover_through_the_soft_qp() -> None:
    """CoP outside D'', body outside H, base above its velocity limit: fallback, then normal."""
    from pepper_mpc.runner import Run
    from pepper_mpc.scenarios import Scenario

    cfg = Config()
    scenario = Scenario.named("sharp_turn")
    run = Run(cfg, scenario, duration=4.0)
    base = np.zeros((3, 2))
    base[1] = [2.5, 0.0]  # above the 1.4 m/s limit
    base[2] = [3.0, 0.0]  # CoP far behind
    body = base.copy()
    body[0] = [0.2, 0.15]  # outside H (0.1 m)
    run.simulator.reset(RobotState(base=base, body=body))
    statuses = [row[18] for row in run.rows()]
    assert statuses[0] == "fallback"
    assert statuses[-1] == "solved" and statuses.count("solved") > len(statuses) // 2
    assert run.metrics.result().qp_failures == statuses.count("fallback")


def test_non_finite_measurement_holds() -> None:
    ctrl = Controller(Config())
    ok = ctrl.step(RobotState.at_rest(np.zeros(2)), window())
    bad = RobotState.at_rest(np.array([np.nan, 0.0]))
    plan = ctrl.step(bad, window())
    assert plan.status == "hold" and np.isfinite(plan.x).all()
    np.testing.assert_allclose(plan.state.base, ok.state.base)


@pytest.mark.parametrize("horizon", [1, 3, 60])
def test_any_horizon_runs(horizon: int) -> None:
    cfg = dataclasses.replace(Config(), controller=ControllerConfig(horizon=horizon))
    plan = Controller(cfg).step(RobotState.at_rest(np.zeros(2)), window(N=horizon))
    assert plan.status == "solved" and plan.x.shape == (4 * horizon,)
