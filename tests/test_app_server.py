"""The real viser server on a free loopback port, driven from Python (no browser)."""

from __future__ import annotations

import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from app.cli import Dashboard, is_loopback
from pepper_mpc.config import default_config

from .helpers import wait_until

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def dashboard(tmp_path: Path):
    dash = Dashboard(
        "127.0.0.1", 0, tmp_path / "presets", default_config(), "default", playing=False
    )
    dash.start()
    dash.start_frame_thread()
    yield dash
    dash.stop()


def _wait(predicate, timeout: float = 30.0) -> bool:
    return wait_until(predicate, timeout, 0.02)


def test_page_is_served_on_loopback(dashboard: Dashboard) -> None:
    port = dashboard.port
    assert port > 0
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=5) as reply:
        assert reply.status == 200
        assert b"<html" in reply.read().lower()


def test_widgets_drive_the_session(dashboard: Dashboard) -> None:
    panel, session = dashboard.panel, dashboard.session
    # Setting a widget from Python runs its callback (client None), like a browser would.
    panel.weights.handles[("weights", "alpha3")].value = 4.0  # log10
    assert session.desired_config().weights.alpha3 == pytest.approx(1e4)
    assert _wait(lambda: session.main.controller.config.weights.alpha3 == pytest.approx(1e4))
    panel.controller.handles[("controller", "model")].value = "1-mass"
    assert _wait(lambda: session.main.controller.config.controller.model == "one_mass")
    # A refused value puts the widget back and says why.
    panel.advanced.handles[("limits", "base_velocity")].value = 0.1
    assert _wait(lambda: session.main.config.limits.base_velocity == pytest.approx(0.1))
    # Another preset loaded elsewhere: the widgets follow the session.
    session.update_config({"weights": {"alpha1": 100.0}})
    assert _wait(lambda: panel.weights.handles[("weights", "alpha1")].value == pytest.approx(2.0))


def test_robot_node_moves_while_playing(dashboard: Dashboard) -> None:
    session = dashboard.session
    start = np.array(dashboard.scene.robot.root.position)
    session.set_sim_speed(4.0)
    session.play()
    assert _wait(
        lambda: np.linalg.norm(np.array(dashboard.scene.robot.root.position) - start) > 0.2
    )


def test_cli_prints_url_serves_and_stops(tmp_path: Path) -> None:
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "pepper_mpc.cli",
            "dashboard",
            "--port",
            "0",
            "--max-seconds",
            "4",
            "--presets-dir",
            str(tmp_path / "p"),
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        url = None
        assert proc.stdout is not None
        for line in proc.stdout:
            if line.startswith("http://"):
                url = line.strip()
                break
        assert url is not None and url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(url, timeout=5) as reply:
            assert reply.status == 200
        assert proc.wait(timeout=30) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_loopback_detection() -> None:
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.2")


def test_bad_preset_exits_2(tmp_path: Path) -> None:
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "pepper_mpc.cli",
            "dashboard",
            "--preset",
            "nope",
            "--presets-dir",
            str(tmp_path),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert result.returncode == 2
    assert "nope" in result.stderr


def test_compare_and_drag_widgets(dashboard: Dashboard) -> None:
    panel, session = dashboard.panel, dashboard.session
    panel.compare.value = True  # ghost preset: paper_set2 by default
    assert _wait(lambda: session.ghost is not None)
    assert session.ghost.controller.config.weights.alpha3 == 5e4
    assert _wait(lambda: panel.ghost_weights is not None)
    panel.ghost_weights.handles[("weights", "alpha3")].value = 0.0  # log10: alpha_3 = 1
    assert _wait(lambda: session.ghost.controller.config.weights.alpha3 == pytest.approx(1.0))
    assert session.main.controller.config.weights.alpha3 == 1.0
    panel.compare.value = False
    assert _wait(lambda: session.ghost is None)
    # One drag gizmo per waypoint, rebuilt when the path changes.
    panel.drag_mode.value = True
    count = len(session.desired_config().path.waypoints)
    assert _wait(lambda: len(panel._gizmos) == count)
    session.add_waypoint((1.0, 3.0))
    assert _wait(lambda: len(panel._gizmos) == count + 1)
    panel.drag_mode.value = False
    assert _wait(lambda: not panel._gizmos)


def test_values_outside_a_slider_range_are_kept(dashboard: Dashboard) -> None:
    """A preset beyond a slider's range (alpha_1 = 0) shows at the slider's end and is not
    changed by the page (N = 150 is inside the horizon slider since its range goes to 200)."""
    session = dashboard.session
    session.update_config({"weights": {"alpha1": 0.0}, "controller": {"horizon": 150}})
    panel = dashboard.panel
    assert _wait(lambda: panel.weights.handles[("weights", "alpha1")].value == -3.0)
    assert _wait(lambda: panel.controller.handles[("controller", "horizon")].value == 150)
    time.sleep(0.3)
    assert session.desired_config().weights.alpha1 == 0.0
    assert session.desired_config().controller.horizon == 150
