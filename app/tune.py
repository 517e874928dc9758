"""The dashboard's *Tune* folder: a study of the current path and/or named scenarios.

:class:`TuneJob` is GUI-free: it runs a ``pepper-mpc tune`` study (the same spec, storage and
worker code as the command line) from a supervisor thread that only starts worker
*processes* and collects their reports, so the control loop keeps its real-time rate (no trial
runs in the dashboard's process: the current weights are the study's first, enqueued trial).
:class:`TunePanel` draws it: settings, Start / Stop, progress, the front as a scatter plot
(the current weights marked), and a front point's *Apply* (main robot, next period), *Apply to
ghost* (compare mode) and *Save as preset*. *Open* shows a study started from the command
line on the same storage.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from pepper_mpc.config import Config, PathConfig
from pepper_mpc.errors import ConfigError
from pepper_mpc.tune.spec import (
    DEFAULT_PARAMS,
    Objective,
    Source,
    TuneSpec,
    parse_objectives,
    parse_params,
    parse_sources,
)

OBJECTIVE_CHOICES = (
    "tracking_rms,max_cop_octagon_ratio",
    "tracking_rms,min_support_margin:max",
    "max_tracking_error,max_cop_octagon_ratio",
)


@dataclass(frozen=True)
class TunePoint:
    """A complete trial: its parameter values, worst-case values and feasibility."""

    trial: int
    params: dict[str, float]
    values: tuple[float, ...]
    feasible: bool


@dataclass(frozen=True)
class TuneState:
    """What the page shows; a new object each change (read by the frame thread)."""

    version: int = 0
    running: bool = False
    study: str = ""
    total: int = 0
    done: int = 0
    failed: int = 0
    objectives: tuple[Objective, ...] = ()
    points: tuple[TunePoint, ...] = ()
    front: tuple[int, ...] = ()  # trial numbers on the front
    start_trial: int | None = None  # the trial of the weights the study started from
    message: str = ""

    @property
    def infeasible(self) -> int:
        return sum(not p.feasible for p in self.points)


def path_source(path: PathConfig, duration: float | None = None) -> Source:
    """The dashboard's path as a ``--path`` source (its YAML text stored in the study)."""
    from pepper_mpc import Scenario

    data = {
        "waypoints": [[float(x), float(y)] for x, y in path.waypoints],
        "speed": path.speed,
        "closed": path.closed,
    }
    text = yaml.safe_dump(data, default_flow_style=None, sort_keys=False)
    scenario = Scenario.from_dict(yaml.safe_load(text), "dashboard path", name="dashboard_path")
    length = float(scenario.duration if duration is None else duration)
    return Source("path", "dashboard_path", "dashboard_path", length, text, ".yaml")


class TuneJob:
    """One study at a time, in worker processes; thread-safe."""

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder).expanduser()
        self._lock = threading.Lock()
        self._state = TuneState()
        self._spec: TuneSpec | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def storage_url(self) -> str:
        return f"sqlite:///{(self.folder / 'dashboard.db').resolve()}"

    def state(self) -> TuneState:
        with self._lock:
            return self._state

    def spec(self) -> TuneSpec | None:
        with self._lock:
            return self._spec

    def _update(self, **changes: Any) -> None:
        with self._lock:
            self._state = dataclasses.replace(
                self._state, version=self._state.version + 1, **changes
            )

    def make_spec(
        self,
        config: Config,
        path: PathConfig | None,
        scenarios: list[str],
        objectives: str,
        params: str,
        duration: float | None = None,
    ) -> TuneSpec:
        """Validate the settings (ConfigError naming the key, as on the command line)."""
        sources = parse_sources([("scenario", s) for s in scenarios], duration)
        if path is not None:
            sources = (path_source(path, duration), *sources)
        if not sources:
            raise ConfigError("tune on the current path or on at least one scenario", "tune")
        config = dataclasses.replace(config, path=None)  # the tuning set is given apart
        return TuneSpec(
            config, sources, parse_objectives(objectives), parse_params(params, [], config)
        )

    def start(self, spec: TuneSpec, trials: int, jobs: int = 1, seed: int | None = None) -> str:
        """Start a new study of ``trials`` trials (the first one the starting weights)."""
        if self.state().running:
            raise ConfigError("a study is running: stop it first", "tune")
        if not 1 <= trials <= 100_000 or not 1 <= jobs <= 64:
            raise ConfigError("needs 1..100000 trials and 1..64 jobs", "tune")
        from pepper_mpc.tune import study as st

        self.folder.mkdir(parents=True, exist_ok=True)
        name = f"dashboard-{time.strftime('%Y%m%d-%H%M%S')}-{int(time.time() * 1000) % 1000:03d}"
        st.quiet_optuna()
        storage = st.open_storage(self.storage_url)
        study = st.create_study(storage, name, spec, None)
        study.enqueue_trial(spec.base_values(), skip_if_exists=True)
        self._stop.clear()
        with self._lock:
            self._spec = spec
            self._state = TuneState(
                version=self._state.version + 1,
                running=True,
                study=name,
                total=trials,
                objectives=spec.objectives,
                start_trial=len(study.trials) - 1,
                message=f"study {name}: starting {jobs} worker process(es)",
            )
        self._thread = threading.Thread(
            target=self._supervise, args=(name, spec, trials, jobs, seed), daemon=True
        )
        self._thread.start()
        return name

    def _supervise(self, name: str, spec: TuneSpec, trials: int, jobs: int, seed) -> None:
        from pepper_mpc.tune import study as st

        try:
            st.run_workers(
                self.storage_url, name, spec, trials, jobs, "nsga2", seed, self._on_report,
                stop=self._stop,
            )  # fmt: skip
            message = "stopped" if self._stop.is_set() else "done"
        except Exception as exc:  # noqa: BLE001 - shown in the page; the dashboard goes on
            message = f"failed: {exc}"
        state = self.state()
        self._update(running=False, message=f"study {name}: {message}, {state.done} trials")

    def _on_report(self, report) -> None:
        from pepper_mpc.tune.export import non_dominated

        state = self.state()
        points = state.points
        if report.state == "COMPLETE" and report.values is not None:
            points = (*points, TunePoint(report.number, report.params, report.values,
                                         report.feasible))  # fmt: skip
        self._update(
            done=state.done + 1,
            failed=state.failed + (report.state != "COMPLETE"),
            points=points,
            front=front_of(points, state.objectives, non_dominated),
            message=f"study {state.study}: {state.done + 1}/{state.total} trials",
        )

    def stop(self, timeout: float = 30.0) -> None:
        """Stop the workers (each fails its running trial, Optuna's rule) and wait."""
        self._stop.set()
        thread = self._thread
        if thread is not None:
            thread.join(timeout)

    def open(self, storage_url: str, name: str) -> None:
        """Show a study made elsewhere (``pepper-mpc tune`` on the same storage)."""
        from pepper_mpc.tune import study as st
        from pepper_mpc.tune.export import is_feasible, non_dominated

        if self.state().running:
            raise ConfigError("a study is running: stop it first", "tune")
        storage = st.open_storage(storage_url)
        study = st.find_study(storage, name)
        if study is None or st.SPEC_KEY not in study.user_attrs:
            raise ConfigError(f"no pepper-mpc study {name!r} there", "", "study")
        spec = TuneSpec.from_dict(study.user_attrs[st.SPEC_KEY])
        trials = study.get_trials(deepcopy=False)
        points = tuple(
            TunePoint(t.number, dict(t.params), tuple(t.values), is_feasible(t))
            for t in trials
            if t.state.name == "COMPLETE"
        )
        with self._lock:
            self._spec = spec
            self._state = TuneState(
                version=self._state.version + 1,
                study=name,
                total=len(trials),
                done=len(trials),
                failed=sum(t.state.name == "FAIL" for t in trials),
                objectives=spec.objectives,
                points=points,
                front=front_of(points, spec.objectives, non_dominated),
                message=f"study {name}: {len(trials)} trials (opened)",
            )

    def trial_config(self, trial: int, config: Config) -> Config:
        """``config`` with the parameters of ``trial`` (the page's current config otherwise)."""
        point = next((p for p in self.state().points if p.trial == trial), None)
        if point is None:
            raise ConfigError(f"no complete trial {trial}", "tune")
        spec = self.spec()
        assert spec is not None
        return dataclasses.replace(spec, config=config).trial_config(point.params)


def front_of(points, objectives, non_dominated) -> tuple[int, ...]:
    feasible = [p for p in points if p.feasible]
    keep = non_dominated([p.values for p in feasible], objectives)
    return tuple(sorted(feasible[i].trial for i in keep))


#: Where a point that is not in a series is put: far outside the plotted ranges (uPlot's
#: auto-ranging and drawing do not skip NaN in the typed arrays viser sends).
OFF_CHART = -1e12


def scatter_data(
    state: TuneState, current: tuple[float, ...] | None
) -> tuple[tuple[np.ndarray, ...], tuple[list[float], list[float]]]:
    """uPlot's aligned data for the scatter and the x and y ranges shown: x sorted; feasible,
    front, infeasible and the current weights as four y series (:data:`OFF_CHART` where a
    point is not in a series)."""
    pts = sorted(state.points, key=lambda p: p.values[0])
    front = set(state.front)
    n = len(pts) + (current is not None)
    x = np.zeros(n)
    ys = [np.full(n, OFF_CHART) for _ in range(4)]
    for k, p in enumerate(pts):
        x[k] = p.values[0]
        series = 1 if p.trial in front else (0 if p.feasible else 2)
        ys[series][k] = p.values[1] if len(p.values) > 1 else p.values[0]
    if current is not None:
        x[-1] = current[0]
        ys[3][-1] = current[1] if len(current) > 1 else current[0]
    order = np.argsort(x, kind="stable")
    shown = np.concatenate([y[y != OFF_CHART] for y in ys])
    return (x[order], *(y[order] for y in ys)), (_padded(x), _padded(shown))


def _padded(values: np.ndarray) -> list[float]:
    lo, hi = float(np.min(values)), float(np.max(values))
    pad = 0.05 * (hi - lo) if hi > lo else max(abs(lo) * 0.05, 1e-9)
    return [lo - pad, hi + pad]


DEFAULT_TUNE_PARAMS = DEFAULT_PARAMS
