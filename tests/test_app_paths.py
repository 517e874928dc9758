"""Headless tests of drawing, reference continuity, path export and compare mode (app/backend.py).

Reference points are checked against :class:`pepper_mpc.reference.Path` computed here
independently; equalities to 1e-12 m (the same arithmetic), trajectories of identical lanes
to 1e-12 m.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path as FilePath

import numpy as np
import pytest

from app.backend import Session
from pepper_mpc.cli import main as cli_main
from pepper_mpc.config import PathConfig, default_config, resolve_preset
from pepper_mpc.errors import ConfigError
from pepper_mpc.reference import Path
from pepper_mpc.runner import COLUMNS
from pepper_mpc.scenarios import Scenario

STRAIGHT = PathConfig(waypoints=((0.0, 0.0), (2.0, 0.0)), speed=0.5, closed=False)


def _session(path: PathConfig = STRAIGHT) -> Session:
    return Session(dataclasses.replace(default_config(), path=path), playing=False)


def _ref(session: Session) -> np.ndarray:
    return np.array(session.snapshot().main.reference)


def _run(session: Session, periods: int) -> None:
    for _ in range(periods):
        session.step_once()


# ----------------------------------------------------------------------------- drawing


def test_add_undo_close_move_clear() -> None:
    session = _session()
    session.add_waypoint((2.0, 1.0))
    session.add_waypoint((0.0, 1.0))
    assert session.desired_config().path.waypoints == (
        (0.0, 0.0),
        (2.0, 0.0),
        (2.0, 1.0),
        (0.0, 1.0),
    )
    session.undo_waypoint()
    assert session.desired_config().path.waypoints[-1] == (2.0, 1.0)
    session.close_path(True)
    assert session.desired_config().path.closed
    session.move_waypoint(1, (2.5, -0.5))
    assert session.desired_config().path.waypoints[1] == (2.5, -0.5)
    with pytest.raises(ConfigError, match="no waypoint 7"):
        session.move_waypoint(7, (0.0, 0.0))
    _run(session, 3)
    session.clear_path()
    session.step_once()
    path = session.config.path
    assert len(path.waypoints) == 1 and not path.closed
    # Undo never removes the last waypoint.
    session.undo_waypoint()
    assert len(session.desired_config().path.waypoints) == 1
    with pytest.raises(ConfigError):
        session.add_waypoint((float("nan"), 0.0))
    with pytest.raises(ConfigError, match="10 km"):
        session.add_waypoint((1e5, 0.0))


def test_clear_then_draw_starts_at_the_reference_point() -> None:
    session = _session()
    _run(session, 10)  # the reference is at s = 0.5 m
    before = _ref(session)
    session.clear_path()
    session.add_waypoint((0.5, 1.0))
    session.apply_pending()
    np.testing.assert_allclose(_ref(session), before, atol=1e-12)
    _run(session, 10)
    # Then it moves 0.5 m/s x 1 s toward the new waypoint, straight up from (0.5, 0).
    np.testing.assert_allclose(_ref(session), [0.5, 0.5], atol=1e-12)


def test_robot_follows_a_drawn_path() -> None:
    session = _session()
    session.clear_path()
    for point in [(1.0, 0.0), (1.0, 1.0)]:
        session.add_waypoint(point)
    _run(session, 80)  # 8 s: 2 m of path at 0.5 m/s and time to settle
    np.testing.assert_allclose(session.snapshot().main.pose.base, [1.0, 1.0], atol=0.02)


# ----------------------------------------------------------------------------- continuity


def test_speed_change_keeps_the_reference_point() -> None:
    session = _session()
    _run(session, 6)  # s = 0.3 m
    before = _ref(session)
    session.set_speed(0.2)
    session.apply_pending()
    np.testing.assert_allclose(_ref(session), before, atol=1e-12)
    session.step_once()
    # One period at the new speed: 0.2 m/s x 0.1 s further along +x.
    np.testing.assert_allclose(_ref(session), before + [0.02, 0.0], atol=1e-12)
    assert session.snapshot().main.numbers.status == "solved"


def test_path_edit_restarts_at_the_projection() -> None:
    session = _session()
    _run(session, 8)  # s = 0.4 m, reference at (0.4, 0)
    before = _ref(session)
    # Extending the path does not move the reference point.
    session.add_waypoint((2.0, 2.0))
    session.apply_pending()
    np.testing.assert_allclose(_ref(session), before, atol=1e-12)
    # Moving the first waypoint: the reference restarts at the projection of the old point.
    session.move_waypoint(0, (0.0, 0.4))
    session.apply_pending()
    new_path = Path([[0.0, 0.4], [2.0, 0.0], [2.0, 2.0]], 0.5)
    expected = new_path.at_distance(new_path.project(before))[0]
    np.testing.assert_allclose(_ref(session), expected, atol=1e-12)
    # The nearest point of the new path: at |v x d| / |d| from the old one (hand calculation,
    # v = (0.4, -0.4) from the new first waypoint, d = (2, -0.4) along the new segment).
    assert np.linalg.norm(_ref(session) - before) == pytest.approx(0.64 / np.sqrt(4.16), abs=1e-12)


def test_closing_a_finished_path_laps() -> None:
    session = _session(PathConfig(waypoints=((0.0, 0.0), (1.0, 0.0), (1.0, 1.0)), speed=1.0))
    _run(session, 30)  # past the end (2 m in 2 s): the reference waits at (1, 1)
    np.testing.assert_allclose(_ref(session), [1.0, 1.0], atol=1e-12)
    session.close_path(True)
    _run(session, 5)  # along the closing segment (1, 1) -> (0, 0), 0.5 m of it
    expected = np.array([1.0, 1.0]) - 0.5 * np.array([1.0, 1.0]) / np.sqrt(2.0)
    np.testing.assert_allclose(_ref(session), expected, atol=1e-12)


# ----------------------------------------------------------------------------- export


def test_path_export_reproduces_headless(tmp_path: FilePath) -> None:
    session = _session()
    session.set_path([[0.0, 0.0], [1.0, 0.0], [1.0, 0.8]], closed=False, speed=0.4)
    file = tmp_path / "drawn.yaml"
    file.write_text(session.path_yaml())
    scenario = Scenario.from_file(file)
    np.testing.assert_allclose(scenario.path.waypoints, [[0, 0], [1, 0], [1, 0.8]])
    assert scenario.path.speed == 0.4 and not scenario.path.closed
    out = tmp_path / "run.csv"
    assert (
        cli_main(
            [
                "run",
                "--preset",
                "default",
                "--path",
                str(file),
                "--duration",
                "1",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    header = out.read_text().splitlines()[0].split(",")
    assert header == list(COLUMNS)
    # The headless run and the dashboard agree period by period (same path, same preset).
    session.apply_pending()
    session.reset()
    session.apply_pending()
    _run(session, 10)
    rows = [line.split(",") for line in out.read_text().splitlines()[1:]]
    ix = COLUMNS.index("base_x")
    headless = np.array([float(r[ix]) for r in rows])
    dashboard = np.array([r[ix] for r in session.main.rows], dtype=float)
    np.testing.assert_allclose(dashboard, headless, atol=1e-9)  # CSV keeps 10 digits


# ----------------------------------------------------------------------------- compare


def test_ghost_with_the_same_preset_matches_the_main_lane() -> None:
    session = _session()
    _run(session, 5)
    session.set_compare(dataclasses.replace(default_config()), preset="default")
    _run(session, 20)
    main, ghost = session.main.rows, session.ghost.rows
    assert len(main) == len(ghost)
    ix = [COLUMNS.index(c) for c in ("t", "base_x", "base_y", "cop_x", "body_y")]
    np.testing.assert_allclose(
        np.array([[r[i] for i in ix] for r in ghost]),
        np.array([[r[i] for i in ix] for r in main]),
        atol=1e-12,
    )


def test_ghost_with_another_preset_differs_and_takes_changes() -> None:
    session = _session()
    session.set_compare(resolve_preset("paper_set2"), preset="paper_set2")
    _run(session, 20)
    assert session.ghost.controller.config.weights.alpha3 == 5e4
    assert session.main.controller.config.weights.alpha3 == 1.0
    snap = session.snapshot()
    assert snap.ghost is not None and snap.ghost.preset == "paper_set2"
    assert np.linalg.norm(snap.ghost.pose.base - snap.main.pose.base) > 1e-4
    assert snap.ghost_plots is not None and len(snap.ghost_plots.cop_rel_x) > 0
    # A weight change on the ghost side applies at the next period; the main is untouched.
    session.update_config({"weights": {"alpha3": 2.0}}, ghost=True)
    session.step_once()
    assert session.ghost.controller.config.weights.alpha3 == 2.0
    assert session.main.controller.config.weights.alpha3 == 1.0
    # Both lanes follow a path edit.
    session.set_path([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0]])
    session.step_once()
    assert session.main.config.path.waypoints[-1] == (2.0, 1.0)
    assert session.ghost.ref.positions.shape[0] == 20
    session.set_compare(None)
    session.step_once()
    assert session.ghost is None and session.snapshot().ghost is None
    with pytest.raises(ConfigError, match="compare"):
        session.update_config({"weights": {"alpha3": 2.0}}, ghost=True)


def test_ghost_with_another_period_keeps_time() -> None:
    session = _session()
    fast = dataclasses.replace(
        default_config(), controller=dataclasses.replace(default_config().controller, period=0.05)
    )
    session.set_compare(fast, preset="fast")
    _run(session, 10)
    assert session.ghost.t == pytest.approx(session.main.t)
    assert session.ghost.periods == 2 * session.main.periods - 1
    session.reset()
    session.apply_pending()
    assert session.ghost.t == 0.0 and session.main.t == 0.0
    assert session.ghost.csv().splitlines()[0].split(",") == list(COLUMNS)
