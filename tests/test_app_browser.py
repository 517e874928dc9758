"""Real-browser tests of the dashboard: headless Chromium (Debian's) driven by Playwright.

They skip when ``/usr/bin/chromium`` or Playwright is missing, except when the environment
sets ``PEPPER_MPC_REQUIRE_BROWSER=1`` (CI): then a missing browser fails the run. The server
runs in this process on a free loopback port; one browser serves every test of the module.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from pepper_mpc.config import PathConfig, default_config
from pepper_mpc.runner import COLUMNS

from .helpers import input_id as _input_id
from .helpers import wait_until

pytestmark = pytest.mark.browser


class _Running:
    """A dashboard with its frame loop in a thread."""

    def __init__(self, presets: Path, path: PathConfig | None = None) -> None:
        import dataclasses

        from app.cli import Dashboard

        config = (
            default_config() if path is None else dataclasses.replace(default_config(), path=path)
        )
        self.dash = Dashboard("127.0.0.1", 0, presets, config, "default", playing=False)
        self.dash.start()
        self.dash.start_frame_thread()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.dash.port}/"

    def stop(self) -> None:
        self.dash.stop()


@pytest.fixture
def running(tmp_path: Path):
    r = _Running(tmp_path / "presets")
    yield r
    r.stop()


@pytest.fixture
def page(browser, running):
    context = browser.new_context(viewport={"width": 1400, "height": 900}, accept_downloads=True)
    context.set_default_timeout(60_000)  # a loaded CI machine renders WebGL in software
    pg = context.new_page()
    pg.goto(running.url)
    pg.wait_for_function("() => !document.body.innerText.includes('Connecting...')", timeout=60_000)
    pg.wait_for_function(
        "() => window.__viserMutable && "
        "window.__viserMutable.nodeRefFromName['/robot'] !== undefined",
        timeout=60_000,
    )
    yield pg
    context.close()


def _wait(predicate, timeout: float = 40.0) -> bool:
    return wait_until(predicate, timeout, 0.05)


def _robot_xy(page) -> np.ndarray:
    xy = page.evaluate(
        "() => { const n = window.__viserMutable.nodeRefFromName['/robot'];"
        " return [n.position.x, n.position.y]; }"
    )
    return np.array(xy, dtype=float)


def test_page_connects(page) -> None:
    assert "Pepper MPC" in page.inner_text("body")
    assert page.locator("canvas").count() >= 1


def test_alpha3_slider_changes_the_weight(page, running) -> None:
    session = running.dash.session
    assert session.desired_config().weights.alpha3 == 1.0
    slider = page.locator(f'[id="{_input_id(page, "alpha_3")}"]').get_by_role("slider")
    slider.focus()
    page.keyboard.press("End")
    assert _wait(lambda: session.desired_config().weights.alpha3 == pytest.approx(1e6))
    assert _wait(lambda: session.main.controller.config.weights.alpha3 == pytest.approx(1e6))


def test_drawn_robot_moves_while_playing(page, running) -> None:
    start = _robot_xy(page)
    running.dash.session.set_sim_speed(4.0)
    page.get_by_role("button", name="Play").click()
    assert _wait(lambda: running.dash.session.playing)
    assert _wait(lambda: np.linalg.norm(_robot_xy(page) - start) > 0.3), (
        f"the robot stayed at {start}"
    )


def test_saving_a_preset_writes_the_file(page, running) -> None:
    # A text input's id is not its label's "for": take the input of the label's row.
    name_input = page.locator(
        "xpath=//label[text()='preset name']/ancestor::div"
        "[contains(@class, 'mantine-Flex-root')][1]//input"
    )
    name_input.fill("from_browser")
    name_input.press("Enter")
    page.get_by_role("button", name="Save preset").click()
    file = running.dash.store.user_dir / "from_browser.yaml"
    assert _wait(file.exists), "the preset file was not written"
    from pepper_mpc.config import load_config

    assert load_config(file) == running.dash.session.desired_config()
    # Saving again under the same name asks first, and overwrites only when confirmed.
    running.dash.session.update_config({"weights": {"alpha1": 42.0}})
    page.get_by_role("button", name="Save preset").click()
    page.get_by_role("button", name="Overwrite").click()
    assert _wait(lambda: load_config(file).weights.alpha1 == 42.0)


def _click_checkbox(page, label: str) -> None:
    page.locator(f'[id="{_input_id(page, label)}"]').check()


def test_clicks_on_the_ground_add_waypoints_and_the_robot_follows(page, running) -> None:
    session = running.dash.session
    _click_checkbox(page, "draw mode")
    assert _wait(lambda: running.dash.panel._draw_callback is not None)
    page.get_by_role("button", name="Clear").click()
    assert _wait(lambda: len(session.desired_config().path.waypoints) == 1)
    # The 3D view is the largest canvas (the uPlot charts are canvases too).
    boxes = [c.bounding_box() for c in page.locator("canvas").all()]
    box = max((b for b in boxes if b), key=lambda b: b["width"] * b["height"])
    # Two clicks in the free middle of the view (the panels cover its sides).
    for fx, fy in ((0.5, 0.5), (0.44, 0.6)):
        page.mouse.click(box["x"] + fx * box["width"], box["y"] + fy * box["height"])
        time.sleep(0.3)
    assert _wait(lambda: len(session.desired_config().path.waypoints) == 3), (
        session.desired_config().path.waypoints
    )
    target = np.array(session.desired_config().path.waypoints[1])
    start = _robot_xy(page)
    session.set_sim_speed(4.0)
    session.play()
    assert _wait(
        lambda: np.linalg.norm(_robot_xy(page) - target) < np.linalg.norm(start - target) - 0.3
    ), (start, target, _robot_xy(page))


def test_csv_download(page, running) -> None:
    session = running.dash.session
    for _ in range(5):
        session.step()
    assert _wait(lambda: session.snapshot().time >= 0.5 - 1e-9)
    with page.expect_download(timeout=60_000) as info:
        page.get_by_role("button", name="Download run CSV").click()
    download = info.value
    assert download.suggested_filename == "run.csv"
    lines = Path(download.path()).read_text().strip().splitlines()
    assert lines[0].split(",") == list(COLUMNS)
    assert len(lines) == 1 + 6  # t = 0 .. 0.5 s


def test_upload_refuses_a_bad_file_and_loads_a_good_one(page, running, tmp_path) -> None:
    session = running.dash.session
    bad = tmp_path / "bad.yaml"
    bad.write_text("weights: {alpha4: 0}\n")
    with page.expect_file_chooser() as chooser:
        page.get_by_role("button", name="Upload YAML").click()
    chooser.value.set_files(str(bad))
    assert _wait(lambda: "weights.alpha4" in page.inner_text("body"))
    assert session.desired_config().weights.alpha4 == 1e-5
    good = tmp_path / "good.yaml"
    good.write_text("weights: {alpha3: 250}\n")
    with page.expect_file_chooser() as chooser:
        page.get_by_role("button", name="Upload YAML").click()
    chooser.value.set_files(str(good))
    assert _wait(lambda: session.main.controller.config.weights.alpha3 == 250.0)
