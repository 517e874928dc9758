"""What a study searches and measures, checked before it starts; and one trial's evaluation.

Nothing here imports Optuna: the spec is plain data (stored as JSON in the study, so that a
resumed study, a worker on another machine and the export all see the same settings), and
:func:`evaluate` is the pure function a trial calls.

* An :class:`Objective` is a metric key of ``pepper-mpc run --json`` (minimised, or maximised
  with ``KEY:max``). Over several scenarios or paths a trial's value is its *worst case*: the
  largest over the runs of a minimised objective, the smallest of a maximised one.
* A :class:`Param` is a numeric configuration key with its search range. Weights ``alpha_i``
  are searched on a log scale, others linearly. Default ranges come from the configuration's
  own validation, with :data:`WEIGHT_RANGE` for the weights (unbounded above in practice).
* A :class:`Source` is a named scenario, or a ``--path`` file kept as its text, with the
  duration of its runs: the values a trial stores are those ``pepper-mpc run --scenario S
  --duration D`` (or ``--path FILE``) gives with the trial's preset.
* A trial is *infeasible* when a run fell or had QP failures (fallback plans).
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, get_type_hints

from ..config import SECTIONS, Config, config_from_dict, config_to_dict, parse_float
from ..errors import ConfigError
from ..files import read_regular_file
from ..metrics import Metrics
from ..runner import simulate
from ..scenarios import MAX_PATH_FILE_BYTES, Scenario

#: Default range of the weights alpha_1..alpha_4 (log scale), narrowed by their validation.
WEIGHT_RANGE = (1e-3, 1e6)
DEFAULT_OBJECTIVES = "tracking_rms,max_cop_octagon_ratio"
DEFAULT_PARAMS = "weights.alpha1,weights.alpha2,weights.alpha3,weights.zeta_f"
#: Metrics that are not objectives: ``fell`` is a constraint, ``periods`` is fixed by the run.
NOT_OBJECTIVES = ("fell", "periods")
OBJECTIVE_KEYS = tuple(f.name for f in dataclasses.fields(Metrics) if f.name not in NOT_OBJECTIVES)
#: Objectives measured in wall-clock time: a rerun does not give the same values.
TIMING_KEYS = ("solve_us_median", "solve_us_p99")


@dataclass(frozen=True)
class Objective:
    key: str
    maximize: bool = False

    @property
    def label(self) -> str:
        """The name in files and on the command line (``KEY`` or ``KEY:max``)."""
        return f"{self.key}:max" if self.maximize else self.key

    def worst(self, values: list[float]) -> float:
        """Worst case over runs: the largest of a minimised value, the smallest of a maximised."""
        return min(values) if self.maximize else max(values)


@dataclass(frozen=True)
class Param:
    key: str
    low: float
    high: float
    log: bool = False
    integer: bool = False


@dataclass(frozen=True)
class Source:
    """A scenario by name (``kind == "scenario"``) or a path file's text (``"path"``)."""

    kind: str
    name: str
    label: str
    duration: float
    text: str = ""
    suffix: str = ""

    def run_args(self, path_file: str) -> list[str]:
        """The ``pepper-mpc run`` arguments that give this source's run (``path_file``: where
        the path's text was exported)."""
        where = ["--scenario", self.name] if self.kind == "scenario" else ["--path", path_file]
        return where + ["--duration", repr(self.duration)]


@dataclass(frozen=True)
class TuneSpec:
    """Everything a trial needs, and everything a resumed study must agree with."""

    config: Config
    sources: tuple[Source, ...]
    objectives: tuple[Objective, ...]
    params: tuple[Param, ...]

    def trial_config(self, values: dict[str, float]) -> Config:
        """The configuration with a trial's parameter values (validated)."""
        data: dict[str, dict[str, Any]] = {}
        for key, value in values.items():
            section, name = key.split(".")
            data.setdefault(section, {})[name] = value
        return config_from_dict(data, "trial", base=self.config)

    def base_values(self) -> dict[str, float]:
        """The starting preset's values of the parameters."""
        return {p.key: _get(self.config, p.key) for p in self.params}

    def to_dict(self) -> dict[str, Any]:
        return {
            "config": config_to_dict(self.config),
            "sources": [dataclasses.asdict(s) for s in self.sources],
            "objectives": [dataclasses.asdict(o) for o in self.objectives],
            "params": [dataclasses.asdict(p) for p in self.params],
        }

    @staticmethod
    def from_dict(data: dict[str, Any]) -> TuneSpec:
        return TuneSpec(
            config=config_from_dict(data["config"], "study", base=Config()),
            sources=tuple(Source(**s) for s in data["sources"]),
            objectives=tuple(Objective(**o) for o in data["objectives"]),
            params=tuple(Param(**p) for p in data["params"]),
        )


def _get(config: Config, key: str) -> float:
    section, name = key.split(".")
    return getattr(getattr(config, section), name)


# ----------------------------------------------------------------------------- parsing


def parse_objectives(text: str) -> tuple[Objective, ...]:
    """``KEY[:max],...`` into objectives; an unknown key is refused with the known ones."""
    out: list[Objective] = []
    for item in (part.strip() for part in text.split(",")):
        key, _, mode = item.partition(":")
        if key not in OBJECTIVE_KEYS:
            raise ConfigError(
                f"not a metric of pepper-mpc run --json (known: {', '.join(OBJECTIVE_KEYS)})",
                item,
                "--objectives",
            )
        if mode not in ("", "max", "min"):
            raise ConfigError("expected KEY, KEY:min or KEY:max", item, "--objectives")
        if any(o.key == key for o in out):
            raise ConfigError("given twice", key, "--objectives")
        out.append(Objective(key, mode == "max"))
    return tuple(out)


def numeric_keys() -> dict[str, tuple[dataclasses.Field, type]]:
    """Every numeric configuration key (``SECTION.NAME``) with its field and type."""
    out = {}
    for section, cls in SECTIONS.items():
        hints = get_type_hints(cls)
        for fld in dataclasses.fields(cls):
            if hints[fld.name] in (int, float):
                out[f"{section}.{fld.name}"] = (fld, hints[fld.name])
    return out


def _default_range(key: str, fld: dataclasses.Field, kind: type) -> tuple[float, float, bool]:
    lo, hi = fld.metadata.get("lo"), fld.metadata.get("hi")
    log = key.startswith("weights.alpha")
    if log:
        lo = max(WEIGHT_RANGE[0], lo or 0.0)
        hi = min(WEIGHT_RANGE[1], hi if hi is not None else math.inf)
    elif fld.metadata.get("lo_open"):
        lo = math.nextafter(float(lo), math.inf) if kind is float else lo + 1
    return float(lo), float(hi), log


def parse_params(text: str, ranges: list[str], config: Config) -> tuple[Param, ...]:
    """``--params`` and ``--range KEY=LOW:HIGH`` into parameters, each range checked by the
    configuration's own validation at both ends (so the key is named when it is refused)."""
    known = numeric_keys()
    params: dict[str, Param] = {}
    for key in (part.strip() for part in text.split(",")):
        if key not in known:
            raise ConfigError(
                f"not a numeric configuration key (known: {', '.join(known)})", key, "--params"
            )
        if key in params:
            raise ConfigError("given twice", key, "--params")
        fld, kind = known[key]
        lo, hi, log = _default_range(key, fld, kind)
        params[key] = Param(key, lo, hi, log, kind is int)
    for item in ranges:
        key, eq, bounds = item.partition("=")
        key = key.strip()
        low_text, colon, high_text = bounds.partition(":")
        if not eq or not colon:
            raise ConfigError(f"expected KEY=LOW:HIGH, got {item!r}", "", "--range")
        if key not in params:
            raise ConfigError("not among --params", key, "--range")
        param = params[key]
        low = _number(low_text, key, param.integer)
        high = _number(high_text, key, param.integer)
        if not low < high:
            raise ConfigError(f"needs LOW < HIGH, got {low_text}:{high_text}", key, "--range")
        if param.log and low <= 0.0:
            raise ConfigError(f"searched on a log scale: needs LOW > 0, got {low}", key, "--range")
        params[key] = dataclasses.replace(param, low=low, high=high)
    for param in params.values():  # both ends must be valid configurations
        for end in (param.low, param.high):
            value = int(end) if param.integer else end
            section, name = param.key.split(".")
            config_from_dict({section: {name: value}}, "--range", base=config)
    return tuple(params.values())


def _number(text: str, key: str, integer: bool) -> float:
    value = parse_float(text.strip(), key, "--range")
    if integer and not value.is_integer():
        raise ConfigError(f"an integer key: expected whole numbers, got {text}", key, "--range")
    return value


def parse_sources(items: list[tuple[str, str]], duration: float | None) -> tuple[Source, ...]:
    """``--scenario``/``--path`` arguments, in order, each with its run's duration (s)."""
    out: list[Source] = []
    labels: set[str] = set()
    for kind, value in items:
        if kind == "scenario":
            scenario = Scenario.named(value)
            text, suffix, name = "", "", value
        else:
            Scenario.from_file(value)  # its errors name the user's file
            raw = read_regular_file(value, MAX_PATH_FILE_BYTES)
            try:
                text = raw.decode("utf-8")
            except UnicodeDecodeError:
                raise ConfigError("not UTF-8 text", "", value) from None
            suffix, name = (Path(value).suffix or ".yaml"), Path(value).stem
            # The text read once is what the study stores and every trial parses.
            scenario = load_scenarios((Source("path", name, name, 0.0, text, suffix),))[0]
        label, n = name, 2
        while label in labels:
            label, n = f"{name}_{n}", n + 1
        labels.add(label)
        run_duration = float(scenario.duration if duration is None else duration)
        out.append(Source(kind, name, label, run_duration, text, suffix))
    return tuple(out)


# ----------------------------------------------------------------------------- evaluation


def load_scenarios(sources: tuple[Source, ...]) -> list[Scenario]:
    """The scenarios of the sources; a path's text is parsed by ``Scenario.from_file`` itself
    (through a temporary file), the same code as ``pepper-mpc run --path``."""
    out = []
    for src in sources:
        if src.kind == "scenario":
            out.append(Scenario.named(src.name))
            continue
        with tempfile.TemporaryDirectory(prefix="pepper-mpc-tune-") as folder:
            file = Path(folder) / f"{src.name}{src.suffix}"
            file.write_text(src.text, encoding="utf-8")
            out.append(Scenario.from_file(file))
    return out


@dataclass(frozen=True)
class Evaluation:
    """One configuration over every source: worst-case values and each run's metrics."""

    values: tuple[float, ...]
    metrics: dict[str, dict[str, Any]]  # source label -> Metrics.as_dict()
    fell: bool
    qp_failures: int

    @property
    def feasible(self) -> bool:
        return not self.fell and self.qp_failures == 0


def evaluate(spec: TuneSpec, config: Config, scenarios: list[Scenario]) -> Evaluation:
    """Run ``config`` on every source (all of them, even after a fall) and take the worst
    case of each objective."""
    metrics: dict[str, dict[str, Any]] = {}
    for src, scenario in zip(spec.sources, scenarios, strict=True):
        metrics[src.label] = simulate(config, scenario, src.duration, keep=False).metrics.as_dict()
    runs = list(metrics.values())
    values = tuple(float(o.worst([m[o.key] for m in runs])) for o in spec.objectives)
    fell = any(m["fell"] for m in runs)
    failures = sum(int(m["qp_failures"]) for m in runs)
    return Evaluation(values, metrics, fell, failures)
