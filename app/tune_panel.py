"""The *Tune* folder's widgets, bound to a :class:`~app.tune.TuneJob` and the session.

Callbacks only hand work over: Start gives the job the settings (it starts worker processes
from its own thread), Apply hands a configuration to the session (applied by the loop at the
next period). :meth:`TunePanel.sync`, called from the frame loop, redraws the progress, the
scatter and the front's dropdown when the job's state changed (at most twice a second).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
import viser

from pepper_mpc.errors import PepperMPCError

from .tune import DEFAULT_TUNE_PARAMS, OBJECTIVE_CHOICES, TuneJob, TuneState, scatter_data

NO_POINT = "(no front point yet)"


def _point_label(state: TuneState, trial: int) -> str:
    point = next(p for p in state.points if p.trial == trial)
    values = ", ".join(
        f"{o.label} {v:.4g}" for o, v in zip(state.objectives, point.values, strict=True)
    )
    start = " (start)" if trial == state.start_trial else ""
    return f"trial {trial}{start}: {values}"


def _dots(label: str, color: str, size: float) -> dict[str, Any]:
    """A scatter series: points only (the line is transparent: uPlot joins a series' points,
    and the ones off the chart too)."""
    return {
        "label": label,
        "stroke": "rgba(0,0,0,0)",
        "width": 0,
        "points": {"show": True, "size": size, "stroke": color, "fill": color},
    }


class TunePanel:
    """Builds the folder in ``gui``; ``say(text, error)`` shows a message in the page."""

    def __init__(
        self,
        gui: Any,
        session: Any,
        store: Any,
        job: TuneJob,
        say: Callable[[str, bool], None],
    ) -> None:
        self.session = session
        self.store = store
        self.job = job
        self.say = say
        self._seen = -1
        self._last = 0.0
        self._labels: dict[str, int] = {}
        with gui.add_folder("Tune", expand_by_default=False):
            self.objectives = gui.add_dropdown("objectives", OBJECTIVE_CHOICES)
            self.params = gui.add_text("parameters", initial_value=DEFAULT_TUNE_PARAMS)
            self.on_path = gui.add_checkbox("tune on the current path", True)
            self.scenarios = gui.add_text(
                "scenarios", initial_value="", hint="named scenarios, comma separated"
            )
            self.trials = gui.add_number("trials", 40, min=1, max=100_000, step=1)
            self.jobs = gui.add_number("worker processes", 1, min=1, max=64, step=1)
            self.buttons = gui.add_button_group("Study", ("Start", "Stop"))
            self.buttons.on_click(self._study_button)
            self.progress = gui.add_markdown("no study")
            self.plot = gui.add_uplot(
                data=tuple(np.zeros(1) for _ in range(5)),
                series=(
                    {"label": "objective 1"},
                    _dots("feasible", "#999999", 5),
                    _dots("front", "#1f6fd0", 8),
                    _dots("infeasible", "#d03030", 5),
                    _dots("current", "#000000", 12),
                ),
                scales={"x": {"time": False}},
                aspect=1.3,
            )
            self.point = gui.add_dropdown("front point", (NO_POINT,))
            self.point.on_update(lambda _: self._show_point())
            self.point_text = gui.add_markdown("")
            gui.add_button_group("Use", ("Apply", "Apply to ghost")).on_click(self._use)
            gui.add_button("Save as preset", icon=viser.Icon.DEVICE_FLOPPY).on_click(self._save)
            self.storage = gui.add_text("storage", initial_value=job.storage_url)
            self.study = gui.add_text("study", initial_value="")
            gui.add_button("Open study").on_click(self._open)

    # ----------------------------------------------------------------- callbacks

    def _study_button(self, event: Any) -> None:
        try:
            if event.target.value == "Stop":
                self.job.stop(timeout=0.0)  # the job's thread stops the workers
                return
            config = self.session.desired_config()
            scenarios = [s.strip() for s in self.scenarios.value.split(",") if s.strip()]
            spec = self.job.make_spec(
                config,
                config.path if self.on_path.value else None,
                scenarios,
                self.objectives.value,
                self.params.value,
            )
            name = self.job.start(spec, int(self.trials.value), int(self.jobs.value))
            self.study.value = name
        except PepperMPCError as exc:
            self.say(str(exc), True)

    def _selected(self) -> int | None:
        return self._labels.get(self.point.value)

    def _show_point(self) -> None:
        trial, state = self._selected(), self.job.state()
        point = next((p for p in state.points if p.trial == trial), None)
        if point is None:
            self.point_text.content = ""
            return
        params = ", ".join(f"`{k}` {v:.4g}" for k, v in point.params.items())
        self.point_text.content = f"{_point_label(state, point.trial)}  \n{params}"

    def _use(self, event: Any) -> None:
        trial = self._selected()
        if trial is None:
            self.say("pick a front point first", True)
            return
        try:
            ghost = event.target.value == "Apply to ghost"
            current, _ = self.session.desired_ghost() if ghost else (None, "")
            base = current or self.session.desired_config()
            config = self.job.trial_config(trial, base)
            if ghost and current is None:
                self.session.set_compare(config, f"trial {trial}")
            else:
                self.session.set_config(config, ghost=ghost)
            self.say(f"trial {trial} applied{' to the ghost' if ghost else ''}", False)
        except PepperMPCError as exc:
            self.say(str(exc), True)

    def _save(self, event: Any) -> None:
        trial = self._selected()
        if trial is None:
            self.say("pick a front point first", True)
            return
        try:
            name = f"{self.job.state().study}_trial_{trial}"
            config = self.job.trial_config(trial, self.session.desired_config())
            self.store.save(name, config, overwrite=True)
            self.say(f"saved preset {name!r}", False)
        except PepperMPCError as exc:
            self.say(str(exc), True)

    def _open(self, event: Any) -> None:
        try:
            self.job.open(self.storage.value.strip(), self.study.value.strip())
        except PepperMPCError as exc:
            self.say(str(exc), True)

    # ----------------------------------------------------------------- redraw

    def sync(self) -> None:
        """Redraw what changed (frame loop; cheap when nothing did)."""
        now = time.monotonic()
        state = self.job.state()
        if state.version == self._seen or now - self._last < 0.5:
            return
        self._seen, self._last = state.version, now
        self.progress.content = (
            f"{state.message}  \n{state.done}/{state.total} trials, {state.failed} failed, "
            f"{state.infeasible} infeasible, front of {len(state.front)}"
        )
        if state.points and state.objectives:
            current = self._current_values(state)
            data, (x_range, y_range) = scatter_data(state, current)
            labels = [o.label for o in state.objectives]
            self.plot.data = data
            self.plot.scales = {
                "x": {"time": False, "auto": False, "range": x_range},
                "y": {"auto": False, "range": y_range},
            }
            self.plot.title = f"{labels[-1]} against {labels[0]} (worst case)"
            if self.plot.series[0].get("label") != labels[0]:
                self.plot.series = ({"label": labels[0]}, *self.plot.series[1:])
        self._labels = {_point_label(state, t): t for t in state.front}
        options = tuple(self._labels) or (NO_POINT,)
        if tuple(self.point.options) != options:
            keep = self.point.value if self.point.value in options else options[0]
            self.point.options = options
            self.point.value = keep
        self._show_point()

    def _current_values(self, state: TuneState) -> tuple[float, ...] | None:
        """Values of the trial whose parameters are the session's now (the start trial if
        none is)."""
        spec = self.job.spec()
        if spec is None:
            return None
        config = self.session.desired_config()
        now = {p.key: getattr(getattr(config, p.key.split(".")[0]), p.key.split(".")[1])
               for p in spec.params}  # fmt: skip
        for p in state.points:
            if p.params == now:
                return p.values
        start = next((p for p in state.points if p.trial == state.start_trial), None)
        return start.values if start is not None else None


def attach_tune(gui: Any, session: Any, store: Any, folder, say) -> TunePanel | None:
    """The Tune folder, when Optuna is installed (``pip install 'pepper-mpc[tune]'``)."""
    import importlib.util

    if importlib.util.find_spec("optuna") is None:
        return None
    return TunePanel(gui, session, store, TuneJob(folder), lambda text, error: say(text, error))
