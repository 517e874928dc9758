"""What a new user sees in the first minutes (issue 13), in headless Chromium.

Each test reads the page as a person would: the button's label and the status line, the camera
of the 3D view, the message line. They skip without Chromium or Playwright, like
``test_app_browser.py`` (CI requires the browser).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from pepper_mpc.config import default_config

from .helpers import input_id as _input_id
from .helpers import wait_until

pytestmark = pytest.mark.browser


@pytest.fixture
def dash(tmp_path: Path):
    from app.cli import Dashboard

    d = Dashboard("127.0.0.1", 0, tmp_path / "presets", default_config(), "default", False)
    d.start()
    d.start_frame_thread()
    yield d
    d.stop()


def _open(browser, dash, width: int = 1400, height: int = 900):
    viewport = {"width": width, "height": height}
    context = browser.new_context(viewport=viewport, accept_downloads=True)
    context.set_default_timeout(60_000)  # software WebGL on a loaded machine
    page = context.new_page()
    page.goto(f"http://127.0.0.1:{dash.port}/")
    page.wait_for_function("() => !document.body.innerText.includes('Connecting...')")
    page.wait_for_function(
        "() => window.__viserMutable && window.__viserMutable.cameraControl &&"
        " window.__viserMutable.nodeRefFromName['/robot'] !== undefined"
    )
    return context, page


def _wait(predicate, timeout: float = 30.0) -> bool:
    return wait_until(predicate, timeout, 0.05)


def _body(page) -> str:
    return page.inner_text("body")


_CAMERA = """() => { const m = window.__viserMutable, c = m.camera.position,
  t = m.cameraControl.getTarget(c.clone());
  return [c.x, c.y, c.z, t.x, t.y, t.z]; }"""

#: The robot's base and a point 1.1 m above it (its head), on the screen: [x, y] pixels
#: of each and the height of the 3D view.
_ROBOT_ON_SCREEN = """() => { const m = window.__viserMutable, n = m.nodeRefFromName['/robot'];
  const rect = m.canvas.getBoundingClientRect(), out = [];
  for (const z of [0.0, 1.1]) {
    const p = n.parent.localToWorld(n.position.clone().setZ(n.position.z + z)).project(m.camera);
    out.push(rect.left + (p.x + 1) / 2 * rect.width, rect.top + (1 - p.y) / 2 * rect.height);
  }
  return [...out, rect.height]; }"""


_ROBOT_WORLD = """() => { const n = window.__viserMutable.nodeRefFromName['/robot'];
  const p = n.parent.localToWorld(n.position.clone()); return [p.x, p.y, p.z]; }"""


def _robot_xy(page) -> np.ndarray:
    return np.array(
        page.evaluate(
            "() => { const n = window.__viserMutable.nodeRefFromName['/robot'];"
            " return [n.position.x, n.position.y]; }"
        )
    )


def test_pause_and_speed_show_at_once(browser, dash) -> None:
    """Pause: the button says Play and the status line 'paused' without waiting for another
    publication (before: 8-20 s, until something else published)."""
    context, page = _open(browser, dash)
    try:
        dash.session.set_sim_speed(0.25)
        page.get_by_role("button", name="Play").click()
        assert _wait(lambda: "playing" in _body(page))
        page.get_by_role("button", name="Pause").click()
        assert _wait(lambda: page.get_by_role("button", name="Play").count() == 1, 10)
        assert _wait(lambda: "paused" in _body(page), 10)
        # A change of sim speed while paused shows in the status line too.
        dash.session.set_sim_speed(2.0)
        assert _wait(lambda: "x2 ·" in _body(page), 10), _body(page)
    finally:
        context.close()


def test_first_view_keys_and_follow(browser, dash) -> None:
    """The first view is close (robot a large part of the view); arrow keys on a slider move
    the slider, not the camera; the camera follows the robot and keeps the user's orbit."""
    context, page = _open(browser, dash)
    try:
        # Five ArrowRight on a focused slider: the weight moves (0.1 in log10 each), the
        # camera does not.
        camera = np.array(page.evaluate(_CAMERA))
        slider = page.locator(f'[id="{_input_id(page, "alpha_2")}"]').get_by_role("slider")
        slider.focus()
        for _ in range(5):
            page.keyboard.press("ArrowRight")
        session = dash.session
        want = default_config().weights.alpha2 * 10**0.5
        assert _wait(lambda: session.desired_config().weights.alpha2 == pytest.approx(want))
        time.sleep(0.5)
        np.testing.assert_allclose(page.evaluate(_CAMERA), camera, atol=1e-6)
        x0, y0, x1, y1, height = page.evaluate(_ROBOT_ON_SCREEN)
        assert (y0 - y1) / height > 0.3, "the robot is a speck in the first view"
        # The user orbits (as a drag does), then the robot drives off: the camera keeps its
        # offset to the target and the target moves with the robot.
        page.evaluate("() => window.__viserMutable.cameraControl.rotate(0.6, 0, false)")
        page.wait_for_timeout(300)
        c0 = np.array(page.evaluate(_CAMERA))
        start, start3 = _robot_xy(page), np.array(page.evaluate(_ROBOT_WORLD))
        session.set_sim_speed(4.0)
        session.play()
        assert _wait(lambda: np.linalg.norm(_robot_xy(page) - start) > 0.5)
        session.pause()

        def followed() -> bool:  # the page's frames come slowly in software WebGL: poll
            c1 = np.array(page.evaluate(_CAMERA))
            moved = np.array(page.evaluate(_ROBOT_WORLD)) - start3  # in three.js's axes
            return np.allclose(c1[3:] - c0[3:], moved, atol=0.03) and np.allclose(
                c1[:3] - c1[3:], c0[:3] - c0[3:], atol=0.03
            )

        assert _wait(followed), (c0, page.evaluate(_CAMERA), page.evaluate(_ROBOT_WORLD))
        # Follow off: the camera stays where it is.
        page.locator(f'[id="{_input_id(page, "follow robot")}"]').uncheck()
        assert _wait(lambda: not dash.panel.follow.value)
        c2 = np.array(page.evaluate(_CAMERA))
        start = _robot_xy(page)
        session.play()
        assert _wait(lambda: np.linalg.norm(_robot_xy(page) - start) > 0.3)
        session.pause()
        time.sleep(1.0)
        np.testing.assert_allclose(page.evaluate(_CAMERA), c2, atol=1e-6)
    finally:
        context.close()


def test_narrow_window_shows_the_robot(browser, dash) -> None:
    """At 1024 x 768 the robot is large and in the open, not under a panel."""
    context, page = _open(browser, dash, 1024, 768)
    try:
        x0, y0, x1, y1, height = page.evaluate(_ROBOT_ON_SCREEN)
        assert (y0 - y1) / height > 0.3
        for x, y in ((x0, y0), (x1, y1), ((x0 + x1) / 2, (y0 + y1) / 2)):
            tag = page.evaluate(f"() => document.elementFromPoint({x}, {y}).tagName")
            assert tag == "CANVAS", f"a {tag} covers the robot at ({x:.0f}, {y:.0f})"
    finally:
        context.close()


def test_draw_mode_starts_a_new_path_and_says_where(browser, dash) -> None:
    context, page = _open(browser, dash)
    session, panel = dash.session, dash.panel
    try:
        assert "Drawing:" not in _body(page)
        page.locator(f'[id="{_input_id(page, "draw mode")}"]').check()
        assert _wait(lambda: "Drawing: the first click" in _body(page))  # the hint
        boxes = [c.bounding_box() for c in page.locator("canvas").all()]
        box = max((b for b in boxes if b), key=lambda b: b["width"] * b["height"])
        reference = np.array(session.snapshot().main.reference)
        page.mouse.click(box["x"] + 0.5 * box["width"], box["y"] + 0.75 * box["height"])
        assert _wait(lambda: len(session.desired_config().path.waypoints) == 2)
        path = session.desired_config().path
        np.testing.assert_allclose(path.waypoints[0], reference, atol=1e-9)
        assert not path.closed
        # The sky: refused, and the page says so.
        page.mouse.click(box["x"] + 0.5 * box["width"], box["y"] + 0.03 * box["height"])
        assert _wait(lambda: "missed the floor" in _body(page))
        assert len(session.desired_config().path.waypoints) == 2
        # Extend is the explicit choice once a path was started: clicks add to it.
        page.mouse.click(box["x"] + 0.6 * box["width"], box["y"] + 0.8 * box["height"])
        assert _wait(lambda: len(session.desired_config().path.waypoints) == 3)
        assert _wait(lambda: "missed the floor" not in _body(page))  # no longer applies
        # Draw mode off and on again: a new path, unless extend is ticked.
        page.locator(f'[id="{_input_id(page, "draw mode")}"]').uncheck()
        assert _wait(lambda: panel._draw_callback is None)
        assert _wait(lambda: "Drawing:" not in _body(page))
        page.locator(f'[id="{_input_id(page, "draw mode")}"]').check()
        page.locator(f'[id="{_input_id(page, "extend")}"]').check()
        assert _wait(lambda: panel.extend.value and panel._draw_callback is not None)
        page.mouse.click(box["x"] + 0.45 * box["width"], box["y"] + 0.8 * box["height"])
        assert _wait(lambda: len(session.desired_config().path.waypoints) == 4)
    finally:
        context.close()


def test_messages_one_place_cleared_and_download_named(browser, dash, tmp_path) -> None:
    context, page = _open(browser, dash)
    session = dash.session
    try:
        bad = tmp_path / "bad.yaml"
        bad.write_text("weights: {alpha4: 0}\n")
        with page.expect_file_chooser() as chooser:
            page.get_by_role("button", name="Upload YAML").click()
        chooser.value.set_files(str(bad))
        assert _wait(lambda: "weights.alpha4" in _body(page))
        body = _body(page)
        assert body.count("weights.alpha4") == 1, body  # one place, said once
        assert "Refused" not in body and "successfully" not in body, body
        # The next accepted change clears the refusal.
        slider = page.locator(f'[id="{_input_id(page, "alpha_1")}"]').get_by_role("slider")
        slider.focus()
        page.keyboard.press("ArrowRight")
        assert _wait(lambda: "weights.alpha4" not in _body(page))
        # Download YAML is named after the preset just loaded.
        dash.panel.preset.value = "paper_set1 (shipped)"
        page.get_by_role("button", name="Load preset").click()
        assert _wait(lambda: session.preset == "paper_set1")
        with page.expect_download() as info:
            page.get_by_role("button", name="Download YAML").click()
        assert info.value.suggested_filename == "paper_set1.yaml"
    finally:
        context.close()
