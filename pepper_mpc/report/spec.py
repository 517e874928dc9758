"""The report's vocabulary: what a run changes (:class:`Setting`), one run (:class:`RunSpec`),
a section (:class:`Experiment`: its runs, its claims, its figure), a verdict (:class:`Claim`)
and what the runs gave (:class:`Results`).

An experiment carries its own functions: ``check(exp, results) -> list[Claim]`` computes its
verdicts, ``plot(exp, results, path)`` draws its figure, and the optional
``compute(quick) -> object`` makes what is not a plain run (kept in ``Results.computed``).
Nothing in the report dispatches on an experiment's key.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path as FilePath
from typing import Any

from ..config import Config, config_from_dict, resolve_preset
from ..runner import RunLog
from ..scenarios import Scenario


@dataclass(frozen=True)
class Setting:
    """One configuration value a run changes from its preset.

    Attributes:
        key: ``SECTION.NAME``, as ``pepper-mpc run --set`` spells it (``"weights.alpha3"``).
        value: the typed value (float, int or str).
    """

    key: str
    value: float | int | str

    def __post_init__(self) -> None:
        section, _, name = self.key.partition(".")
        if not section or not name:
            raise ValueError(f"a setting's key is SECTION.NAME, got {self.key!r}")

    def __str__(self) -> str:
        """``KEY=VALUE`` (floats with ``:g``), for the table and metrics.json."""
        if isinstance(self.value, float):
            return f"{self.key}={self.value:g}"
        return f"{self.key}={self.value}"

    def applied(self, config: Config) -> Config:
        """``config`` with this value, validated as a preset's value is."""
        section, name = self.key.split(".", 1)
        return config_from_dict({section: {name: self.value}}, f"report setting {self}", config)


@dataclass(frozen=True)
class RunSpec:
    """One simulation of the report.

    Attributes:
        key: unique name (also the CSV's file name).
        label: legend label.
        preset: shipped preset name.
        scenario: named scenario.
        settings: what the run changes from the preset, applied in order.
        duration: s, or None for the scenario's own.
        no_pushes: run the scenario without its pushes.
    """

    key: str
    label: str
    preset: str
    scenario: str
    settings: tuple[Setting, ...] = ()
    duration: float | None = None
    no_pushes: bool = False

    @functools.cached_property
    def config(self) -> Config:
        """The preset with :attr:`settings` applied (built once)."""
        config = resolve_preset(self.preset)
        for setting in self.settings:
            config = setting.applied(config)
        return config

    def scenario_object(self) -> Scenario:
        """The named scenario, without its pushes if ``no_pushes``."""
        scenario = Scenario.named(self.scenario)
        return dataclasses.replace(scenario, pushes=()) if self.no_pushes else scenario

    def periods(self) -> int:
        """Control periods (rows) of the run."""
        duration = self.duration if self.duration is not None else self.scenario_object().duration
        return int(round(duration / self.config.controller.period)) + 1

    def describe(self) -> str:
        """``preset [settings]``, for the table."""
        words = [str(s) for s in self.settings] + (["no pushes"] if self.no_pushes else [])
        extra = ", ".join(words)
        return f"{self.preset} [{extra}]" if extra else self.preset


@dataclass(frozen=True)
class Claim:
    """A statement of the paper, checked on the metrics.

    Attributes:
        key: stable id (``"fig6.cop_vs_tracking"``), used by the tests.
        experiment: the key of the experiment it belongs to.
        paper: what the paper reports, in words.
        holds: True / False from the numbers; None when its runs could not be made.
        evidence: the numbers, as a sentence.
    """

    key: str
    experiment: str
    paper: str
    holds: bool | None
    evidence: str

    def sentence(self) -> str:
        word = {True: "Reproduced", False: "Not reproduced", None: "Not checked"}[self.holds]
        return f"**{word}** ({self.paper}): {self.evidence}"


@dataclass
class Results:
    """What the runs gave.

    Attributes:
        logs: run key -> log (absent when the run could not be made).
        missing: run key -> why it was not made.
        computed: experiment key -> what its ``compute`` returned.
    """

    logs: dict[str, RunLog] = field(default_factory=dict)
    missing: dict[str, str] = field(default_factory=dict)
    computed: dict[str, Any] = field(default_factory=dict)

    def get(self, key: str) -> RunLog | None:
        return self.logs.get(key)

    def gone(self, keys: list[str] | tuple[str, ...]) -> str | None:
        """Why some of ``keys`` have no log (``"key (reason); ..."``), or None if all ran."""
        lost = [f"{k} ({self.missing.get(k, 'not run')})" for k in keys if k not in self.logs]
        return "; ".join(lost) if lost else None


@dataclass(frozen=True)
class Experiment:
    """A section of the report: its runs, what the paper reports, its claims and figure.

    Attributes:
        key: stable id (claims name it).
        label, title: the section's heading.
        paper: what the paper reports, in words.
        runs: its simulations.
        figure: file name of its figure.
        check: ``check(exp, results)`` -> its claims.
        plot: ``plot(exp, results, path)`` draws its figure (called when at least one of its
            runs exists).
        compute: optional ``compute(quick)`` for what is not a plain run; the result is
            ``results.computed[key]``.
    """

    key: str
    label: str
    title: str
    paper: str
    runs: tuple[RunSpec, ...]
    figure: str
    check: Callable[[Experiment, Results], list[Claim]]
    plot: Callable[[Experiment, Results, FilePath], None]
    compute: Callable[[bool], Any] | None = None

    def claims(self, results: Results) -> list[Claim]:
        """Its claims, verdicts as plain bools (or None)."""
        return [
            dataclasses.replace(c, holds=None if c.holds is None else bool(c.holds))
            for c in self.check(self, results)
        ]

    def run(self, key: str) -> RunSpec:
        """Its run ``key``."""
        return next(s for s in self.runs if s.key == key)
