"""Headless tests of the dashboard's session (app/backend.py): no server, no browser.

Most tests drive the session period by period with ``step_once`` (the loop thread is not
started) and check it against an independent rollout of the library's controller and
kinematic simulator. Tolerances: 1e-12 m where the same arithmetic is repeated, otherwise
stated next to the assertion.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest

from app.backend import (
    DASHBOARD_PATH,
    DRAW_AREA,
    HISTORY_ROWS,
    TRAIL_POINTS,
    Pose,
    Session,
    draw_refusal,
    ground_point,
)
from pepper_mpc.config import Config, PathConfig, default_config, resolve_preset
from pepper_mpc.controller import Controller
from pepper_mpc.errors import ConfigError
from pepper_mpc.geometry import octagon_vertices, triangle_vertices
from pepper_mpc.model import RobotState
from pepper_mpc.reference import Path
from pepper_mpc.runner import COLUMNS
from pepper_mpc.scenarios import Scenario
from pepper_mpc.sim.kinematic import KinematicSimulator
from pepper_mpc.solvers import SolveResult

from .helpers import wait_until

STRAIGHT = PathConfig(waypoints=((0.0, 0.0), (3.0, 0.0)), speed=0.5, closed=False)


def _session(config: Config | None = None, path: PathConfig = STRAIGHT) -> Session:
    config = config or default_config()
    return Session(dataclasses.replace(config, path=path), playing=False)


def _rollout(configs: list[Config], path: Path, periods: int) -> np.ndarray:
    """Independent loop of the library's pieces; base positions (periods + 1, 2).

    ``configs[i]`` is used for period i (a new Controller whenever the config changes).
    """
    sim = KinematicSimulator(configs[0])
    sim.reset(RobotState.at_rest(path.at_distance(0.0)[0]))
    s = 0.0
    controller = Controller(configs[0])
    current = configs[0]
    out = [sim.truth().base[0].copy()]
    for k in range(periods):
        if configs[k] != current:
            controller, current = Controller(configs[k]), configs[k]
        T, N = current.controller.period, current.controller.horizon
        plan = controller.step(sim.measure(), path.window_at(s, N, path.speed * T))
        sim.step(plan.command)
        s = min(s + path.speed * T, path.length)
        out.append(sim.truth().base[0].copy())
    return np.array(out)


def test_snapshot_matches_independent_rollout() -> None:
    session = _session()
    for _ in range(30):
        session.step_once()
    config = dataclasses.replace(default_config(), path=STRAIGHT)
    expected = _rollout([config] * 30, Path.from_config(STRAIGHT), 30)
    bases = np.array(
        [[r[COLUMNS.index("base_x")], r[COLUMNS.index("base_y")]] for r in session.main.rows]
    )
    np.testing.assert_allclose(bases, expected, atol=1e-12)
    snap = session.snapshot()
    assert snap.time == pytest.approx(3.0)
    np.testing.assert_allclose(snap.main.pose.base, expected[-1], atol=1e-12)


def test_weight_change_applies_at_the_next_period() -> None:
    session = _session()
    for _ in range(10):
        session.step_once()
    new = session.update_config({"weights": {"alpha3": 5e4}})
    assert new.weights.alpha3 == 5e4
    # Recorded, not applied: the controller still has the old weight until the loop runs.
    assert session.main.controller.config.weights.alpha3 == 1.0
    for _ in range(10):
        session.step_once()
    assert session.main.controller.config.weights.alpha3 == 5e4
    base = dataclasses.replace(default_config(), path=STRAIGHT)
    changed = dataclasses.replace(base, weights=dataclasses.replace(base.weights, alpha3=5e4))
    expected = _rollout([base] * 10 + [changed] * 10, Path.from_config(STRAIGHT), 20)
    bases = np.array(
        [[r[COLUMNS.index("base_x")], r[COLUMNS.index("base_y")]] for r in session.main.rows]
    )
    np.testing.assert_allclose(bases, expected, atol=1e-12)
    # And the change did matter (5e4 vs 1 moves the robot differently), by > 1 um.
    unchanged = _rollout([base] * 20, Path.from_config(STRAIGHT), 20)
    assert np.abs(unchanged - expected).max() > 1e-6


def test_horizon_and_period_changes_rebuild_the_qp() -> None:
    session = _session()
    session.step_once()
    session.update_config({"controller": {"horizon": 33, "period": 0.05}})
    session.step_once()
    assert session.main.controller.problem.N == 33
    snap = session.snapshot()
    assert snap.main.horizon_base.shape == (33, 2)
    assert snap.main.reference_horizon.shape == (33, 2)
    # Period 0.1 then 0.05: 0.15 s of simulated time.
    assert snap.time == pytest.approx(0.15)


def test_refused_change_keeps_the_configuration() -> None:
    session = _session()
    before = session.desired_config()
    with pytest.raises(ConfigError, match="weights.alpha4"):
        session.update_config({"weights": {"alpha4": 0.0}})
    with pytest.raises(ConfigError, match="controller.horizon"):
        session.update_config({"controller": {"horizon": 100000}})
    with pytest.raises(ConfigError, match="unknown"):
        session.update_config({"weights": {"alpha9": 1.0}})
    assert session.desired_config() is before


def test_changes_from_two_threads_compose() -> None:
    """Two tabs change two weights before the next period: both apply, whole."""
    session = _session()
    session.update_config({"weights": {"alpha1": 3.0}})
    session.update_config({"weights": {"alpha2": 7.0}})
    session.step_once()
    w = session.main.controller.config.weights
    assert (w.alpha1, w.alpha2) == (3.0, 7.0)


def test_loop_survives_failing_solver(monkeypatch: pytest.MonkeyPatch) -> None:
    session = _session(path=DASHBOARD_PATH)
    for _ in range(5):
        session.step_once()
    controller = session.main.controller
    controller.shortcut = False  # make every period call the backend
    monkeypatch.setattr(
        controller.backend, "solve", lambda g, lo, hi: SolveResult(None, "numerics", 0, 0.0)
    )
    for _ in range(5):
        session.step_once()
    statuses = [r[COLUMNS.index("qp_status")] for r in session.main.rows]
    assert statuses[-5:] == ["fallback"] * 5  # the soft QP took over
    assert session.main.failures == 5
    assert np.isfinite(session.snapshot().main.pose.base).all()


def test_loop_survives_controller_exceptions(monkeypatch: pytest.MonkeyPatch) -> None:
    session = _session()
    session.step_once()

    def broken(measured, window):
        raise RuntimeError("backend exploded")

    monkeypatch.setattr(session.main.controller, "step", broken)
    for _ in range(3):
        session.step_once()
    numbers = session.snapshot().main.numbers
    assert numbers.status == "hold" and numbers.errors == 3
    assert "backend exploded" in numbers.error
    assert session.snapshot().time == pytest.approx(0.4)
    # The next configuration change builds a working controller again.
    session.update_config({"weights": {"alpha1": 11.0}})
    session.step_once()
    assert session.snapshot().main.numbers.status == "solved"


def test_loop_thread_plays_and_survives_failures(monkeypatch: pytest.MonkeyPatch) -> None:
    session = _session(path=DASHBOARD_PATH)
    session.set_sim_speed(8.0)
    session.play()
    session.start()
    try:
        deadline = time.monotonic() + 10.0
        while session.snapshot().time < 1.0 and time.monotonic() < deadline:
            time.sleep(0.02)
        monkeypatch.setattr(
            session.main.controller,
            "step",
            lambda m, w: (_ for _ in ()).throw(RuntimeError("boom")),
        )
        t0 = session.snapshot().time
        while session.snapshot().time < t0 + 1.0 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert session.snapshot().time >= t0 + 1.0, "the loop stopped advancing"
        assert session.snapshot().main.numbers.errors > 0
        assert session._thread is not None and session._thread.is_alive()
        session.update_config({"weights": {"alpha3": 100.0}})
        while (
            session.main.controller.config.weights.alpha3 != 100.0 and time.monotonic() < deadline
        ):
            time.sleep(0.01)
        assert session.main.controller.config.weights.alpha3 == 100.0
        assert len(session.latencies) >= 1
    finally:
        session.stop()
    assert session._thread is None


def test_pause_step_reset() -> None:
    session = _session()
    session.start()
    try:
        session.step()
        session.step()
        deadline = time.monotonic() + 5.0
        while session.snapshot().time < 0.19 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert session.snapshot().time == pytest.approx(0.2)
        session.reset()
        while session.snapshot().time > 0.0 and time.monotonic() < deadline:
            time.sleep(0.01)
        snap = session.snapshot()
        assert snap.time == 0.0 and len(session.main.rows) == 1
        np.testing.assert_allclose(snap.main.pose.base, [0.0, 0.0], atol=1e-12)
    finally:
        session.stop()
    with pytest.raises(ConfigError):
        session.set_sim_speed(100.0)


def test_pause_and_speed_are_published_at_once() -> None:
    """Play/pause and the sim speed reach the snapshot (what the page shows) without a
    period having to run (issue 13: the page said 'playing' for 8-20 s after Pause)."""
    session = _session()
    session.play()
    session.apply_pending()
    assert session.snapshot().playing and session.snapshot().time == 0.0
    session.pause()
    session.apply_pending()
    assert not session.snapshot().playing
    session.set_sim_speed(2.0)
    session.apply_pending()
    assert session.snapshot().sim_speed == 2.0 and session.snapshot().time == 0.0


def _wait_until(predicate, timeout: float = 30.0) -> bool:
    return wait_until(predicate, timeout, 0.01)


def test_paused_time_is_not_in_the_real_time_factor() -> None:
    """The factor's window restarts on resume: every wall sample is after the resume (before:
    0.35 at 1x after a pause, the paused seconds counted)."""
    session = _session(path=DASHBOARD_PATH)
    session.set_sim_speed(2.0)
    session.start()
    try:
        session.play()
        assert _wait_until(lambda: session.snapshot().time >= 0.5)
        session.pause()
        assert _wait_until(lambda: not session.snapshot().playing)
        time.sleep(1.0)
        resumed = time.monotonic()
        t0 = session.snapshot().time
        session.play()
        assert _wait_until(lambda: session.snapshot().time >= t0 + 0.5)
        samples = list(session._rtf)
        assert len(samples) >= 2 and min(w for w, _ in samples) >= resumed
    finally:
        session.stop()


def test_drawing_is_bounded_to_the_floor_grid() -> None:
    x0, x1, y0, y1 = DRAW_AREA
    assert draw_refusal(np.array([0.5 * (x0 + x1), 0.5 * (y0 + y1)])) == ""
    assert "outside the drawing area" in draw_refusal(np.array([18.0, 0.0]))
    assert "outside the drawing area" in draw_refusal(np.array([0.0, y0 - 0.01]))
    assert "missed the floor" in draw_refusal(None)
    # A ray toward the horizon meets the floor far away: refused; one into the sky misses.
    far = ground_point((0.0, 0.0, 1.5), (1.0, 0.0, -0.08))
    assert far is not None and far[0] > 18 and draw_refusal(far)
    assert ground_point((0.0, 0.0, 1.5), (1.0, 0.0, 0.1)) is None


def test_start_path_begins_at_the_reference_point() -> None:
    session = _session(path=DASHBOARD_PATH)
    for _ in range(10):
        session.step_once()
    reference = np.array(session.snapshot().main.reference)
    path = session.start_path((1.0, 1.5))
    assert not path.closed and len(path.waypoints) == 2
    np.testing.assert_allclose(path.waypoints[0], reference, atol=1e-12)
    np.testing.assert_allclose(path.waypoints[1], (1.0, 1.5))


def test_snapshot_shapes_come_from_geometry() -> None:
    session = _session(path=DASHBOARD_PATH)
    for _ in range(25):
        session.step_once()
    view = session.snapshot().main
    r = view.support_radius
    np.testing.assert_allclose(view.triangle, triangle_vertices(view.pose.base, view.pose.yaw, r))
    np.testing.assert_allclose(view.octagon, view.pose.base + octagon_vertices(r))
    # D'' is in world axes: its first vertex is (3r~, -r~) from b whatever the yaw.
    np.testing.assert_allclose(
        view.octagon[0] - view.pose.base, [3 * r / np.sqrt(10), -r / np.sqrt(10)]
    )
    assert view.rectangle.shape == (4, 2) and view.circle.shape[1] == 2
    assert 0.0 <= view.cop_ratio <= 1.0 + 1e-9


def test_frame_interpolates_between_periods() -> None:
    session = _session()
    for _ in range(5):
        session.step_once()
    session.play()  # interpolation is only for a playing loop
    session.step_once()
    snap = session.snapshot()
    prev, cur = snap.prev_main, snap.main.pose
    assert prev is not None and not np.allclose(prev.base, cur.base)
    start = session.frame(snap.published)
    end = session.frame(snap.published + snap.interval * 2)
    half = session.frame(snap.published + snap.interval / 2)
    np.testing.assert_allclose(start.main.pose.base, prev.base, atol=1e-12)
    np.testing.assert_allclose(end.main.pose.base, cur.base, atol=1e-12)
    np.testing.assert_allclose(half.main.pose.base, (prev.base + cur.base) / 2, atol=1e-12)
    # The shapes follow the drawn robot.
    np.testing.assert_allclose(half.main.triangle.mean(axis=0), half.main.pose.base, atol=1e-12)


def test_pose_lerp() -> None:
    a = Pose(np.zeros(2), np.zeros(2), 0.0, np.zeros(2), 0.0, -1)
    b = Pose(np.ones(2), np.full(2, 2.0), 1.0, np.full(2, 3.0), 0.0, -1)
    m = a.lerp(b, 0.25)
    np.testing.assert_allclose(
        [*m.base, *m.body, m.yaw, *m.cop], [0.25, 0.25, 0.5, 0.5, 0.25, 0.75, 0.75]
    )


def test_histories_are_bounded() -> None:
    session = _session(path=DASHBOARD_PATH)
    lane = session.main
    assert lane.rows.maxlen == HISTORY_ROWS
    assert lane.trail_base.maxlen == TRAIL_POINTS and lane.trail_cop.maxlen == TRAIL_POINTS
    for _ in range(TRAIL_POINTS + 10):
        session.step_once()
    assert len(session.snapshot().main.trail_base) == TRAIL_POINTS
    assert session.latencies.maxlen is not None


def test_csv_uses_the_command_line_format() -> None:
    session = _session()
    for _ in range(12):
        session.step_once()
    text = session.csv()
    lines = text.strip().split("\n")
    assert lines[0].split(",") == list(COLUMNS)
    assert len(lines) == 1 + 13  # rows for t = 0 .. 1.2 s
    last = dict(zip(COLUMNS, lines[-1].split(","), strict=True))
    assert float(last["t"]) == pytest.approx(1.2)
    assert float(last["base_x"]) == pytest.approx(
        session.main.rows[-1][COLUMNS.index("base_x")], rel=1e-9
    )
    assert last["qp_status"] == "solved"


def test_ground_point() -> None:
    np.testing.assert_allclose(ground_point((0.0, 0.0, 2.0), (1.0, 0.0, -1.0)), [2.0, 0.0])
    assert ground_point((0.0, 0.0, 2.0), (1.0, 0.0, 0.5)) is None


def test_scenario_load_restarts_on_its_path() -> None:
    session = _session()
    for _ in range(5):
        session.step_once()
    session.load_scenario("sharp_turn")
    session.apply_pending()
    snap = session.snapshot()
    expected = Scenario.named("sharp_turn").path
    np.testing.assert_allclose(snap.path_waypoints, expected.waypoints)
    assert snap.time == 0.0
    with pytest.raises(ConfigError):
        session.load_scenario("nope")


def test_preset_without_path_keeps_the_current_path() -> None:
    session = _session(path=DASHBOARD_PATH)
    session.set_config(resolve_preset("paper_set2"), preset="paper_set2")
    session.step_once()
    assert session.config.path == DASHBOARD_PATH
    assert session.main.controller.config.weights.alpha3 == 5e4


def test_open_loop_weight_change_continues_the_prediction() -> None:
    """In open loop the retuned controller keeps feeding back its own prediction."""
    config = dataclasses.replace(default_config(), path=STRAIGHT)
    config = dataclasses.replace(
        config, controller=dataclasses.replace(config.controller, loop="open")
    )
    session = Session(config, playing=False)
    for _ in range(10):
        session.step_once()
    session.update_config({"weights": {"alpha2": 1.0}})
    for _ in range(10):
        session.step_once()
    # Independent rollout: the same change made before planning period 10.
    path = Path.from_config(STRAIGHT)
    sim = KinematicSimulator(config)
    sim.reset(RobotState.at_rest(np.zeros(2)))
    controller, s, bases = Controller(config), 0.0, [np.zeros(2)]
    for k in range(20):
        if k == 10:
            changed = dataclasses.replace(
                config, weights=dataclasses.replace(config.weights, alpha2=1.0)
            )
            new = controller.retuned(changed)
            new.continue_from(controller)
            controller = new
        plan = controller.step(sim.measure(), path.window_at(s, 20, 0.05))
        sim.step(plan.command)
        s += 0.05
        bases.append(sim.truth().base[0].copy())
    got = np.array(
        [[r[COLUMNS.index("base_x")], r[COLUMNS.index("base_y")]] for r in session.main.rows]
    )
    np.testing.assert_allclose(got, np.array(bases), atol=1e-12)


def test_push_on_the_dynamic_plant_tips_and_fells_the_robot() -> None:
    config = dataclasses.replace(default_config(), path=STRAIGHT)
    session = Session(config, playing=False)
    session.update_config({"sim": {"kind": "dynamic"}})
    for _ in range(5):
        session.step_once()
    assert session.main.simulator.__class__.__name__ == "DynamicSimulator"
    session.push(90.0, 60.0, 0.2)  # 60 N to the left for 0.2 s
    session.step_once()
    rows = list(session.main.rows)
    assert rows[-1][COLUMNS.index("push_fy")] == pytest.approx(60.0)
    assert not session.snapshot().main.fallen
    session.push(90.0, 2000.0, 0.5)  # far beyond what the robot can take
    tilts, fallen = [], False
    for _ in range(30):
        session.step_once()
        view = session.snapshot().main
        tilts.append(view.pose.tilt)
        fallen = fallen or view.fallen
    assert fallen and max(tilts) > 1.0
    assert session.snapshot().main.pose.tilt_edge >= 0
    # Reset stands it up again.
    session.reset()
    session.apply_pending()
    assert not session.snapshot().main.fallen and session.snapshot().main.pose.tilt == 0.0
