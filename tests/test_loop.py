"""ClosedLoop: the one control period, against a loop written out by hand."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import pepper_mpc as pm
from pepper_mpc.config import with_overrides
from pepper_mpc.controller import Controller, PlanStatus
from pepper_mpc.loop import ClosedLoop, Cursor
from pepper_mpc.model import RobotState
from pepper_mpc.reference import Path
from pepper_mpc.sim import make_simulator

PATH = Path([[0.0, 0.0], [1.5, 0.0], [1.5, 1.0]], speed=0.6)


def _by_hand(config, path, periods):
    """The period written out from the library's pieces (time cursor): base positions."""
    sim = make_simulator(config)
    sim.reset(RobotState.at_rest(path.at_distance(0.0)[0]))
    controller = Controller(config)
    T, N = config.controller.period, config.controller.horizon
    out = []
    for k in range(periods):
        out.append(sim.truth().base[0].copy())
        plan = controller.step(sim.measure(), path.window(k * T, N, T))
        sim.step(plan.command)
    return np.array(out)


@pytest.mark.parametrize("preset", ["default", "paper_open_loop"])
def test_time_cursor_matches_the_loop_by_hand(preset) -> None:
    config = pm.resolve_preset(preset)
    loop = ClosedLoop(config, PATH)
    got = [loop.plan().truth.base[0].copy()]
    for _ in range(29):
        period = loop.advance()
        got.append(period.truth.base[0].copy())
        assert period.index == len(got) - 1
        assert period.time == period.index * config.controller.period
    np.testing.assert_array_equal(np.array(got), _by_hand(config, PATH, 30))


@pytest.mark.parametrize("loop_kind", ["closed", "open"])
def test_replanning_a_period_starts_from_where_it_was_first_planned(loop_kind) -> None:
    """retune (same config) and repath (same path) give the period's plan again, bit for
    bit: the open-loop prediction is not advanced twice."""
    config = with_overrides(pm.resolve_preset("default"), ["sim.kind=dynamic"])
    config = with_overrides(config, [f"controller.loop={loop_kind}"])
    loop = ClosedLoop(config, PATH, Cursor.DISTANCE)
    loop.plan()
    for _ in range(12):
        first = loop.advance()
    again = loop.repath(PATH)
    np.testing.assert_array_equal(first.plan.x, again.plan.x)
    retuned = loop.retune(dataclasses.replace(config))
    np.testing.assert_array_equal(first.plan.x, retuned.plan.x)
    after = loop.advance()
    reference = ClosedLoop(config, PATH, Cursor.DISTANCE)
    reference.plan()
    for _ in range(13):
        expected = reference.advance()
    np.testing.assert_array_equal(after.plan.x, expected.plan.x)


def test_distance_cursor_keeps_the_reference_point_when_the_speed_changes() -> None:
    config = pm.resolve_preset("default")
    loop = ClosedLoop(config, PATH, Cursor.DISTANCE)
    loop.plan()
    for _ in range(5):
        loop.advance()
    before = loop.current.reference.position
    faster = Path(PATH.waypoints, 1.2)
    period = loop.repath(faster)
    np.testing.assert_array_equal(period.reference.position, before)
    after = loop.advance()
    assert after.distance == pytest.approx(period.distance + 1.2 * config.controller.period)
    assert after.time == pytest.approx(6 * config.controller.period)


def test_an_exception_in_the_controller_becomes_its_hold_plan() -> None:
    config = pm.resolve_preset("default")
    loop = ClosedLoop(config, PATH)
    loop.plan()
    calls = {"n": 0}
    original = loop.controller.step

    def failing(measured, reference):
        calls["n"] += 1
        if calls["n"] == 2:
            raise RuntimeError("backend made to fail")
        return original(measured, reference)

    loop.controller.step = failing
    a = loop.advance()
    assert a.error == "" and a.plan.status == PlanStatus.SOLVED
    b = loop.advance()
    assert b.error == "RuntimeError: backend made to fail"
    assert b.plan.status == PlanStatus.HOLD and b.plan.solver_status == b.error
    assert not b.plan.x.any() and not b.plan.command.base_jerk.any()
    c = loop.advance()  # the loop goes on
    assert c.error == "" and c.plan.status == PlanStatus.SOLVED


def test_push_reaches_the_plant_and_restart_clears_it() -> None:
    config = with_overrides(pm.resolve_preset("default"), ["sim.kind=dynamic"])
    loop = ClosedLoop(config, PATH, Cursor.DISTANCE)
    loop.plan()
    loop.push(0.3, (0.0, 50.0))
    period = loop.advance()
    np.testing.assert_array_equal(period.push_force, [0.0, 50.0])
    period = loop.restart()
    assert period.index == 0 and period.time == 0.0
    np.testing.assert_array_equal(period.push_force, [0.0, 0.0])
