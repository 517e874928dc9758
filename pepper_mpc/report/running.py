"""Running the report's experiments: every run through :func:`pepper_mpc.runner.simulate`,
with a progress bar over all their control periods.

A run whose plant cannot be made here (:func:`plant_unavailable`: an optional simulator not
installed) is reported as not run, saying why; a run on a plant other than the controller's
own model that raises is reported as failed, with the error, and the rest of the report is
still made. Nothing is put in their place.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable
from pathlib import Path as FilePath

from ..runner import simulate
from ..sim import SIMULATORS
from .spec import Experiment, Results

#: How to get a plant that is an optional extra.
INSTALL_HINTS = {"mujoco": "MuJoCo is not installed: pip install 'pepper-mpc[mujoco]'"}


def plant_unavailable(kind: str) -> str | None:
    """Why runs on the plant ``kind`` (``sim.kind``) cannot be made here (it is not in the
    simulator registry), or None."""
    if kind in SIMULATORS:
        return None
    return f"not run: {INSTALL_HINTS.get(kind, f'no simulator {kind!r} is registered')}"


class Progress:
    """A progress bar over the control periods of all runs: tqdm if installed, else a
    line on stderr per run."""

    def __init__(self, total: int, runs: int, enabled: bool = True) -> None:
        self.enabled = enabled
        self.runs = runs
        self.index = 0
        self._done = 0
        self._bar = None
        if not enabled:
            return
        try:
            from tqdm import tqdm
        except ImportError:
            self._bar = None
        else:
            self._bar = tqdm(
                total=total, unit="period", desc="report", file=sys.stderr, dynamic_ncols=True
            )

    def start(self, key: str) -> None:
        self.index += 1
        self._done = 0
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.set_postfix_str(f"run {self.index}/{self.runs} {key}")
        else:
            print(f"report: run {self.index}/{self.runs} {key}", file=sys.stderr, flush=True)

    def update(self, done: int, total: int) -> None:
        if self._bar is not None:
            self._bar.update(done - self._done)
        self._done = done

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def run_experiments(
    exps: Iterable[Experiment],
    progress: bool = True,
    runs_dir: FilePath | None = None,
    quick: bool = False,
) -> Results:
    """Make every run of ``exps`` (those whose plant is available) and their computations.

    Args:
        progress: show a progress bar on stderr.
        runs_dir: write each run's CSV there (``<key>.csv``).
        quick: passed to the experiments' ``compute``.
    """
    exps = list(exps)
    results = Results()
    todo = []
    for spec in (spec for exp in exps for spec in exp.runs):
        why = plant_unavailable(spec.config.sim.kind)
        if why is not None:
            results.missing[spec.key] = why
        else:
            todo.append(spec)
    bar = Progress(sum(s.periods() for s in todo), len(todo), progress)
    try:
        for spec in todo:
            bar.start(spec.key)
            csv_path = runs_dir / f"{spec.key}.csv" if runs_dir is not None else None
            try:
                log = simulate(
                    spec.config,
                    spec.scenario_object(),
                    spec.duration,
                    csv_path=csv_path,
                    progress=bar.update,
                )
            except Exception as exc:  # noqa: BLE001 - reported in the table, see below
                if spec.config.sim.kind == "kinematic":
                    raise  # the controller's own model: a failure here is a bug
                # A plant more faithful than the model: say in the report that this run
                # failed, and why, instead of losing the rest.
                results.missing[spec.key] = f"run failed: {type(exc).__name__}: {exc}"
                continue
            results.logs[spec.key] = log
    finally:
        bar.close()
    for exp in exps:
        if exp.compute is not None:
            results.computed[exp.key] = exp.compute(quick)
    return results
