"""Reference paths: sampling rules of the issue, windows, projection, files, scenarios."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pepper_mpc.errors import ConfigError
from pepper_mpc.reference import Path
from pepper_mpc.scenarios import SCENARIOS, Scenario


def test_point_moves_at_speed_along_the_polyline() -> None:
    path = Path([[0, 0], [2, 0], [2, 3]], speed=0.5)
    p, v = path.sample(0.0)
    np.testing.assert_allclose(p, [0, 0])
    np.testing.assert_allclose(v, [0.5, 0])
    p, v = path.sample(3.0)  # 1.5 m along the first segment
    np.testing.assert_allclose(p, [1.5, 0])
    np.testing.assert_allclose(v, [0.5, 0])
    p, v = path.sample(4.0)  # exactly at the vertex: the outgoing segment counts
    np.testing.assert_allclose(p, [2, 0])
    np.testing.assert_allclose(v, [0, 0.5])
    p, v = path.sample(5.0)
    np.testing.assert_allclose(p, [2, 0.5])
    np.testing.assert_allclose(v, [0, 0.5])


def test_past_the_end_it_stays_with_zero_velocity() -> None:
    path = Path([[0, 0], [1, 0]], speed=1.0)
    for t in (1.0, 1.5, 100.0):
        p, v = path.sample(t)
        np.testing.assert_allclose(p, [1, 0])
        np.testing.assert_allclose(v, [0, 0])


def test_zero_length_segments_are_dropped_and_corners_stay_sharp() -> None:
    path = Path([[0, 0], [1, 0], [1, 0], [1, 0], [1, 1]], speed=1.0)
    assert path.length == pytest.approx(2.0)
    _p, v = path.sample(np.array([0.999, 1.0, 1.001]))
    np.testing.assert_allclose(v, [[1, 0], [0, 1], [0, 1]])  # no rounding of the corner


def test_degenerate_paths() -> None:
    single = Path([[3, 4]], speed=1.0)
    p, v = single.sample(5.0)
    np.testing.assert_allclose(p, [3, 4])
    np.testing.assert_allclose(v, [0, 0])
    still = Path([[0, 0], [1, 0]], speed=0.0)
    np.testing.assert_allclose(still.sample(10.0)[0], [0, 0])


def test_window_samples_at_t_plus_iT() -> None:
    path = Path([[0, 0], [10, 0]], speed=0.8)
    w = path.window(1.0, 5, 0.1)
    np.testing.assert_allclose(w.position, [0.8, 0])
    np.testing.assert_allclose(w.positions[:, 0], 0.8 * (1.0 + 0.1 * np.arange(1, 6)))
    np.testing.assert_allclose(w.velocities, np.tile([0.8, 0], (5, 1)))


def test_closed_path_laps() -> None:
    square = Path([[0, 0], [1, 0], [1, 1], [0, 1]], speed=1.0, closed=True)
    assert square.length == pytest.approx(4.0)
    np.testing.assert_allclose(square.sample(4.5)[0], [0.5, 0])
    np.testing.assert_allclose(square.sample(3.5)[1], [0, -1])


def test_projection_finds_the_nearest_arc_length() -> None:
    path = Path([[0, 0], [2, 0], [2, 2]], speed=1.0)
    assert path.project(np.array([1.2, 0.3])) == pytest.approx(1.2)
    assert path.project(np.array([2.5, 1.0])) == pytest.approx(3.0)
    assert path.project(np.array([-5.0, 0.0])) == pytest.approx(0.0)


def test_named_scenarios() -> None:
    assert set(SCENARIOS) == {"sharp_turn", "complex", "high_speed", "push", "loop"}
    turn = Scenario.named("sharp_turn")
    segs = np.diff(turn.path.waypoints, axis=0)
    cross = segs[0, 0] * segs[1, 1] - segs[0, 1] * segs[1, 0]
    angle = math.degrees(math.atan2(cross, segs[0] @ segs[1]))
    assert angle == pytest.approx(90.0)
    assert 1.2 <= Scenario.named("high_speed").path.speed <= 1.4
    assert Scenario.named("push").pushes
    with pytest.raises(ConfigError, match="unknown scenario"):
        Scenario.named("moon")


def test_path_files_yaml_and_json(tmp_path) -> None:
    yml = tmp_path / "p.yaml"
    yml.write_text("waypoints: [[0, 0], [3, 0], [3, 4]]\nspeed: 0.5\n")
    s = Scenario.from_file(yml)
    assert s.path.length == pytest.approx(7.0)
    assert s.duration == pytest.approx(7.0 / 0.5 + 3.0)  # length / speed + 3 s
    js = tmp_path / "p.json"
    js.write_text(
        json.dumps(
            {
                "waypoints": [[0, 0], [1, 1]],
                "speed": "1e-1",
                "pushes": [{"start": 1, "duration": 0.1, "force": [10, 0]}],
            }
        )
    )
    s = Scenario.from_file(js)
    assert s.path.speed == pytest.approx(0.1) and s.pushes[0].force == (10.0, 0.0)


@pytest.mark.parametrize(
    "text,key",
    [
        ("waypoints: []\nspeed: 1", "waypoints"),
        ("waypoints: [[0, 0], [1, nan]]\nspeed: 1", "waypoints[1]"),
        ("waypoints: [[0, 0]]\nspeed: -1", "speed"),
        ("waypoints: [[0, 0]]\nspeed: 1\ncolour: red", "colour"),
        ("waypoints: [[0, 0]]", "speed"),
        ("[1, 2]", ""),
    ],
)
def test_bad_path_files_are_refused(tmp_path, text: str, key: str) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError) as info:
        Scenario.from_file(f)
    assert info.value.key == key and str(f) in str(info.value)
