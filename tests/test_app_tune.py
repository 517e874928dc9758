"""The dashboard's Tune folder in the real browser, and its GUI-free job.

A small study on the current path runs in worker processes; its points reach the page; a
front point applied from the page changes the backend's weights. Skipped without a browser
(except in CI) or without Optuna.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

pytest.importorskip("optuna")

from pepper_mpc.config import PathConfig, default_config  # noqa: E402

from .helpers import wait_until

SHORT_PATH = PathConfig(waypoints=((0.0, 0.0), (1.0, 0.0), (1.0, 0.8)), speed=0.6)


def _wait(predicate, timeout: float = 120.0) -> bool:
    return wait_until(predicate, timeout, 0.1)


def _config():
    config = default_config()
    return dataclasses.replace(
        config,
        path=SHORT_PATH,
        controller=dataclasses.replace(config.controller, solver="daqp"),
    )


def test_job_runs_in_workers_and_applies_a_front_point(tmp_path: Path) -> None:
    from app.tune import TuneJob

    job = TuneJob(tmp_path / "tune")
    spec = job.make_spec(_config(), SHORT_PATH, [], "tracking_rms,max_cop_octagon_ratio",
                         "weights.alpha1,weights.alpha3", duration=2.0)  # fmt: skip
    name = job.start(spec, 4, jobs=2, seed=0)
    assert _wait(lambda: not job.state().running)
    state = job.state()
    assert state.done == 4 and state.failed == 0 and len(state.points) == 4
    assert state.front and state.start_trial == 0
    start = next(p for p in state.points if p.trial == 0)
    assert start.params == {"weights.alpha1": 10.0, "weights.alpha3": 1.0}  # the current weights
    config = job.trial_config(state.front[-1], _config())
    point = next(p for p in state.points if p.trial == state.front[-1])
    assert config.weights.alpha1 == point.params["weights.alpha1"]
    other = TuneJob(tmp_path / "tune")
    other.open(job.storage_url, name)  # as a study made by the command line would be
    assert other.state().front == state.front


@pytest.mark.browser
def test_tune_folder_in_the_browser(browser, tmp_path: Path) -> None:
    from app.cli import Dashboard

    dash = Dashboard("127.0.0.1", 0, tmp_path / "presets", _config(), "default", playing=False)
    dash.start()
    dash.start_frame_thread()
    context = browser.new_context(viewport={"width": 1400, "height": 1000})
    context.set_default_timeout(60_000)
    try:
        assert dash.tune is not None
        page = context.new_page()
        page.goto(f"http://127.0.0.1:{dash.port}/")
        page.wait_for_function(
            "() => !document.body.innerText.includes('Connecting...')", timeout=60_000
        )
        page.get_by_text("Tune", exact=True).click()
        trials = page.locator(
            f'[id="{page.locator("label", has_text="trials").first.get_attribute("for")}"]'
        )
        trials.fill("4")
        trials.press("Enter")
        assert _wait(lambda: dash.tune.trials.value == 4)
        page.get_by_role("button", name="Start", exact=True).click()
        assert _wait(lambda: dash.tune.job.state().running or dash.tune.job.state().done)
        assert _wait(lambda: not dash.tune.job.state().running, timeout=300)
        state = dash.tune.job.state()
        assert state.done == 4 and state.front, state.message
        # the page shows the study's progress and the front's points
        assert _wait(lambda: "4/4 trials" in page.inner_text("body"))
        assert _wait(lambda: len(dash.tune.plot.data[0]) >= 4)  # the scatter got the points
        choice = (
            next(t for t in state.front if t != state.start_trial)
            if len(state.front) > 1
            else state.front[0]
        )
        point = next(p for p in state.points if p.trial == choice)
        page.locator(
            f'[id="{page.locator("label", has_text="front point").first.get_attribute("for")}"]'
        ).click()
        page.get_by_role("option", name=f"trial {choice}", exact=False).first.click()
        assert _wait(lambda: dash.tune._selected() == choice)
        page.get_by_role("button", name="Apply", exact=True).click()
        weights = lambda: dash.session.desired_config().weights  # noqa: E731
        assert _wait(lambda: weights().alpha1 == point.params["weights.alpha1"])
        assert weights().alpha3 == point.params["weights.alpha3"]
        assert _wait(
            lambda: (
                dash.session.main.controller.config.weights.alpha1 == point.params["weights.alpha1"]
            )
        )
        # Apply to ghost: compare mode starts with the candidate
        page.get_by_role("button", name="Apply to ghost", exact=True).click()
        ghost = lambda: dash.session.desired_ghost()[0]  # noqa: E731
        assert _wait(lambda: ghost() is not None)
        assert ghost().weights.alpha3 == point.params["weights.alpha3"]
    finally:
        context.close()
        dash.stop()
