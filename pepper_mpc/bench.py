"""``pepper-mpc bench``: the cost of a control period, against its alternatives, in one run.

Everything runs the ``sharp_turn`` scenario closed loop on the kinematic plant with the
default preset (the paper's weight set 1, N = 20, T = 0.1 s, fixed yaw). It measures:

* **per-period cost** (median and p99, us) of each variant, split into *build* (what is
  computed before the solver: the rebuilt matrices, linear term and bounds for the rebuild
  variants; yaw plan, theta, linear term and bounds for the controller) and *solve* (solver
  set-up, shortcut check, solve, feasibility check). *Total* is the wall time of the whole
  step, command included. Variants:

  - ``baseline``: every period rebuild the prediction matrices, Hessian and constraints
    (``qp.MPCProblem``) and solve with a freshly set-up piqp solver;
  - ``rebuild_daqp``: the same rebuild, solved by ``daqp.solve`` (one-shot);
  - ``piqp_noshortcut``, ``piqp``: the project's controller with piqp, without and with the
    exact shortcut (the unconstrained optimum when it satisfies every row);
  - ``daqp_noshortcut``, ``daqp``: the same with daqp;
  - ``floor``: the unconstrained optimum of the same Hessian with a cached Cholesky factor
    (``scipy.linalg.cho_solve``; without scipy, a cached inverse: then the JSON says so).
    It ignores the constraints, so its trajectory is not the others'.

* each variant's ratio to the baseline and to the floor (medians of this run);
* the largest base-trajectory difference between variants, each run closed loop on its own;
* closed-loop throughput of the runner (periods/s, real-time factor), kinematic and dynamic;
* the per-period cost against the horizon N = 10, 20, 40, 80;
* the cost of a weight change (``Controller(config)`` and ``Controller.retuned``) and of a
  horizon change (a new ``Controller``), each alone and with its first period;
* ``import pepper_mpc`` in a fresh interpreter.

Variants are timed in rounds, round-robin, so that a slow spell of this shared machine falls
on all of them alike. ``--quick`` is the short run CI uses; ``--json FILE`` writes the same
numbers (by the rule of ``files.py``: atomically for a regular file).

Size: about 900 lines, over the house's ~500, because its three sections (variants,
measuring, output) exchange one untyped result record that only this command reads and
writes to JSON; they would split along the section markers below, with that record made a
dataclass first (not done yet).
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.metadata
import importlib.util
import json
import math
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .config import Config, default_config, with_overrides
from .controller import Controller, Plan, PlanStatus
from .errors import ConfigError
from .files import write_text
from .loop import ClosedLoop, Cursor
from .model import Command, RobotState
from .qp import MPCProblem
from .reference import ReferenceWindow
from .runner import Run
from .scenarios import Scenario
from .sim import make_simulator
from .solvers import PiqpBackend

SCENARIO = "sharp_turn"
HORIZONS = (10, 20, 40, 80)
#: The N-table of the two forms of the QP (issue 15); ``--quick`` runs the first three.
FORM_HORIZONS = (10, 20, 40, 80, 100, 150, 200)
#: (key, solver, controller.formulation) of the N-table's columns.
FORMS = (
    ("piqp_dense", "piqp", "dense"),
    ("piqp_sparse", "piqp", "sparse"),
    ("daqp_dense", "daqp", "dense"),
)

#: Targets of issue 6: (key, description, unit, limit, kind); a ``max`` target is met by a
#: value at most the limit, a ``min`` target (throughput, speed-up) by one at least it.
TARGETS = (
    ("daqp_median_us", "daqp controller median per period", "us", 40.0, "max"),
    ("daqp_p99_us", "daqp controller p99 per period", "us", 200.0, "max"),
    ("piqp_median_us", "piqp controller median per period (shortcut)", "us", 800.0, "max"),
    ("piqp_noshortcut_median_us", "piqp controller median, no shortcut", "us", 800.0, "max"),
    ("best_speedup", "best variant vs baseline (medians)", "x", 50.0, "min"),
    ("kinematic_daqp_periods_per_s", "closed loop daqp, kinematic", "periods/s", 10000.0, "min"),
    ("dynamic_daqp_periods_per_s", "closed loop daqp, dynamic", "periods/s", 2000.0, "min"),
    ("weight_change_ms", "weight change (retuned + first period, daqp)", "ms", 2.0, "max"),
    ("horizon_change_ms", "horizon change to N = 40 (+ first period, daqp)", "ms", 20.0, "max"),
    ("import_s", "import pepper_mpc", "s", 0.3, "max"),
)


@dataclasses.dataclass(frozen=True)
class Effort:
    """How long each part runs: rounds of the scenario and repetitions."""

    rounds: int  # closed-loop rounds of the scenario per variant
    horizon_rounds: int
    throughput_rounds: int
    change_repeats: int
    import_repeats: int

    @staticmethod
    def of(quick: bool) -> Effort:
        if quick:
            return Effort(
                rounds=2, horizon_rounds=1, throughput_rounds=2, change_repeats=3, import_repeats=3
            )
        return Effort(
            rounds=15, horizon_rounds=4, throughput_rounds=10, change_repeats=15, import_repeats=7
        )


# ----------------------------------------------------------------------------- variants


class Variant:
    """One way of computing a period's command: :meth:`step` returns the command and the
    build and solve times (s)."""

    key = ""
    label = ""
    same_problem = True  # solves the constrained QP (its trajectory is comparable)

    def __init__(self, config: Config) -> None:
        self.config = config
        self.T = config.controller.period
        self.failures = 0
        self.shortcuts = 0
        self.took_shortcut: list[bool] = []  # per step, for the controller variants

    def reset(self) -> None:
        """A new run starts."""

    def step(self, state: RobotState, window: ReferenceWindow) -> tuple[Command, float, float]:
        raise NotImplementedError

    def _command(self, problem: MPCProblem, state: RobotState, x: np.ndarray) -> Command:
        # Fixed yaw, heading held and zero yaw rate (this scenario): no yaw acceleration.
        base_jerk, body_jerk = problem.first_jerks(x)
        return Command(
            duration=self.T,
            base_start=state.base,
            body_start=state.body,
            base_jerk=base_jerk,
            body_jerk=body_jerk,
            yaw_rate=state.yaw_rate,
        )


class RebuildVariant(Variant):
    """A first implementation: rebuild the whole QP every period, then a fresh solver."""

    def __init__(self, config: Config, solver: str) -> None:
        super().__init__(config)
        self.solver = solver
        self.key = "baseline" if solver == "piqp" else "rebuild_daqp"
        self.label = (
            "baseline: rebuild + new piqp" if solver == "piqp" else "rebuild + daqp one-shot"
        )
        if solver == "daqp":
            import daqp

            self._daqp = daqp

    def step(self, state, window):
        start = time.perf_counter()
        p = MPCProblem(self.config)
        theta = p.theta(state.base, state.body, window.positions, window.velocities)
        g, lo, hi = p.vectors(theta)
        built = time.perf_counter()
        if self.solver == "piqp":
            result = PiqpBackend(p.hessian, p.constraint_matrix).solve(g, lo, hi)
            x = result.x if result.ok else None
        else:
            # daqp.solve takes writable C-ordered buffers: the copies are part of one-shot use.
            x, _fval, flag, _info = self._daqp.solve(
                np.array(p.hessian),
                np.array(g),
                np.array(p.constraint_matrix, order="C"),
                np.array(hi),
                np.array(lo),
            )
            x = np.array(x) if flag > 0 else None
        solved = time.perf_counter()
        if x is None:
            self.failures += 1
            x = np.zeros(p.size)
        return self._command(p, state, x), built - start, solved - built


class ControllerVariant(Variant):
    """The project's controller (``controller.Controller``)."""

    def __init__(self, config: Config, solver: str, shortcut: bool) -> None:
        config = with_overrides(config, [f"controller.solver={solver}"])
        super().__init__(config)
        self.controller = Controller(config, shortcut=shortcut)
        self.key = solver if shortcut else f"{solver}_noshortcut"
        self.label = f"controller {solver}" + (" + shortcut" if shortcut else ", no shortcut")

    def reset(self):
        self.controller.reset()

    def step(self, state, window):
        plan = self.controller.step(state, window)
        build = self.controller.last_build_time
        self.failures += plan.status != PlanStatus.SOLVED
        shortcut = plan.solver_status == "shortcut"
        self.shortcuts += shortcut
        self.took_shortcut.append(shortcut)
        return plan.command, build, plan.solve_time - build


class FloorVariant(Variant):
    """The unconstrained optimum with a cached Cholesky factor of the same Hessian."""

    key = "floor"
    label = "floor: unconstrained, cached Cholesky"
    same_problem = False

    def __init__(self, config: Config) -> None:
        super().__init__(config)
        self.problem = p = MPCProblem(config)
        try:
            from scipy.linalg import cho_factor
            from scipy.linalg.lapack import dpotrs
        except ImportError:  # the bench extra brings scipy; without it, a cached inverse
            inverse = np.linalg.inv(p.hessian)
            self.method = "cached inverse (scipy not installed)"
            self._solve: Callable[[np.ndarray], np.ndarray] = lambda g: inverse @ g
        else:
            # LAPACK's dpotrs on the cached factor: the two triangular solves that
            # scipy.linalg.cho_solve makes, without its argument checks.
            factor, lower = cho_factor(p.hessian)
            self.method = "cached Cholesky factor (scipy cho_factor), LAPACK dpotrs"
            self._solve = lambda g: dpotrs(factor, g, lower=lower)[0]

    def step(self, state, window):
        p = self.problem
        start = time.perf_counter()
        theta = p.theta(state.base, state.body, window.positions, window.velocities)
        g = p.gradient_map @ theta
        built = time.perf_counter()
        x = -self._solve(g)
        solved = time.perf_counter()
        return self._command(p, state, x), built - start, solved - built


def make_variants(config: Config) -> list[Variant]:
    """Every variant of the comparison, baseline first."""
    variants: list[Variant] = [RebuildVariant(config, "piqp")]
    have_daqp = importlib.util.find_spec("daqp") is not None
    if have_daqp:
        variants.append(RebuildVariant(config, "daqp"))
    variants += [ControllerVariant(config, "piqp", False), ControllerVariant(config, "piqp", True)]
    if have_daqp:
        variants += [
            ControllerVariant(config, "daqp", False),
            ControllerVariant(config, "daqp", True),
        ]
    variants.append(FloorVariant(config))
    return variants


# ----------------------------------------------------------------------------- measuring


class _VariantPlanner:
    """A bench variant as the planner of a :class:`~pepper_mpc.loop.ClosedLoop`: its
    command wrapped in a Plan, and the times of each step (total wall, build, solve, thread
    CPU) recorded around the variant's step only. Variants keep no loop state to restore
    (they run closed loop on the kinematic plant and are never re-planned)."""

    def __init__(self, variant: Variant) -> None:
        self.variant = variant
        self.times: list[tuple[float, float, float, float]] = []

    def reset(self) -> None:
        self.variant.reset()

    def memory(self) -> None:
        return None

    def restore(self, memory: None) -> None:
        pass

    def hold(self, measured: RobotState, reference: ReferenceWindow, why: str) -> Plan:
        raise RuntimeError(f"bench variant {self.variant.key} failed: {why}")

    def step(self, measured: RobotState, reference: ReferenceWindow) -> Plan:
        clock, cpu = time.perf_counter, time.thread_time
        cpu_start = cpu()
        start = clock()
        command, build, solve = self.variant.step(measured, reference)
        end = clock()
        self.times.append((end - start, build, solve, cpu() - cpu_start))
        empty = np.zeros(0)
        return Plan(
            PlanStatus.SOLVED, self.variant.key, 0, end - start, command, measured, empty,
            empty, empty, None,
        )  # fmt: skip


def closed_loop(
    variant: Variant, config: Config, scenario: Scenario, periods: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """One closed-loop run of ``variant`` on the kinematic plant (a ClosedLoop, time cursor).

    Returns:
        The base positions (periods, 2) at the start of each period, and the times (s) of
        each period, (periods, 4): total (wall), build, solve, and the total in CPU time of
        this thread (what the period costs when other processes share the cores).
    """
    T = config.controller.period
    periods = min(periods or 10**9, int(round(scenario.duration / T)) + 1)
    kinematic = dataclasses.replace(config, sim=dataclasses.replace(config.sim, kind="kinematic"))
    planner = _VariantPlanner(variant)
    loop = ClosedLoop(
        config, scenario.path, Cursor.TIME, controller=planner, simulator=make_simulator(kinematic)
    )
    base = np.empty((periods, 2))
    period = loop.plan()
    for k in range(periods):
        base[k] = period.measured.base[0]
        if k + 1 < periods:
            period = loop.advance()
    return base, np.array(planner.times)


def _stats(values_s: np.ndarray) -> dict[str, float]:
    """Median and p99 of times given in s, in us."""
    v = np.asarray(values_s) * 1e6
    return {"median": float(np.median(v)), "p99": float(np.percentile(v, 99))}


def _trajectory_difference(a: np.ndarray, b: np.ndarray) -> float:
    """Largest distance (m) between two base trajectories (periods, 2)."""
    return float(np.max(np.hypot(*(a - b).T)))


def measure_variants(config: Config, scenario: Scenario, rounds: int) -> dict[str, Any]:
    """Per-period cost of every variant, their ratios and trajectory differences."""
    variants = make_variants(config)
    times: dict[str, list[np.ndarray]] = {v.key: [] for v in variants}
    trajectories: dict[str, np.ndarray] = {}
    for _ in range(rounds):
        for v in variants:  # round-robin: a slow spell falls on every variant alike
            base, t = closed_loop(v, config, scenario)
            times[v.key].append(t)
            trajectories.setdefault(v.key, base)
    reference = trajectories["baseline"]
    out: dict[str, Any] = {}
    for v in variants:
        t = np.concatenate(times[v.key])
        out[v.key] = {
            "label": v.label,
            "total_us": _stats(t[:, 0]),
            "build_us": _stats(t[:, 1]),
            "solve_us": _stats(t[:, 2]),
            "cpu_us": _stats(t[:, 3]),
            "samples": int(len(t)),
            "failures": v.failures,
            "shortcut_share": v.shortcuts / len(t),
            "same_problem": v.same_problem,
            "max_trajectory_diff_m": _trajectory_difference(trajectories[v.key], reference),
        }
        if isinstance(v, FloorVariant):
            out[v.key]["method"] = v.method
        if v.shortcuts:  # the two kinds of period apart: the median falls between them
            taken = np.array(v.took_shortcut)
            out[v.key]["shortcut_periods_us"] = _stats(t[taken, 0])
            out[v.key]["solver_periods_us"] = _stats(t[~taken, 0])
    base_median = out["baseline"]["total_us"]["median"]
    floor_median = out["floor"]["total_us"]["median"]
    for entry in out.values():
        median = entry["total_us"]["median"]
        entry["speedup_vs_baseline"] = base_median / median
        entry["ratio_to_floor"] = median / floor_median
    comparable = [v.key for v in variants if v.same_problem]
    worst = (0.0, "", "")
    for i, a in enumerate(comparable):
        for b in comparable[i + 1 :]:
            d = _trajectory_difference(trajectories[a], trajectories[b])
            if d > worst[0]:
                worst = (d, a, b)
    return {
        "variants": out,
        "max_trajectory_diff": {"m": worst[0], "between": [worst[1], worst[2]], "over": comparable},
    }


def measure_horizons(config: Config, scenario: Scenario, rounds: int) -> dict[str, Any]:
    """Per-period cost of the controller (shortcut on) for each horizon N."""
    out: dict[str, Any] = {}
    solvers = ["daqp", "piqp"] if importlib.util.find_spec("daqp") else ["piqp"]
    for N in HORIZONS:
        cfg = with_overrides(config, [f"controller.horizon={N}"])
        row: dict[str, Any] = {}
        for solver in solvers:
            v = ControllerVariant(cfg, solver, True)
            t = np.concatenate([closed_loop(v, cfg, scenario)[1] for _ in range(rounds)])
            row[solver] = {
                **_stats(t[:, 0]),
                "shortcut_share": v.shortcuts / len(t),
                "failures": v.failures,
            }
        out[str(N)] = row
    return out


def _exponent(horizons: list[int], values: list[float]) -> float:
    """Least-squares slope of log(value) against log(N): cost ~ N^slope."""
    return float(np.polyfit(np.log(horizons), np.log(values), 1)[0])


def measure_formulations(
    config: Config, scenario: Scenario, horizons: tuple[int, ...], periods: int | None
) -> dict[str, Any]:
    """Per-period cost (wall and thread CPU time, shortcut on) of the dense and the sparse
    QP with piqp and of the dense QP with daqp, for each N, with the fitted growth exponent.

    Every form runs the scenario closed loop on its own (one round; ``periods`` caps the
    periods per run, so that the dense piqp at N = 200, about 0.6 s a period, stays short).
    """
    have_daqp = importlib.util.find_spec("daqp") is not None
    forms = [f for f in FORMS if f[1] != "daqp" or have_daqp]
    per_n: dict[str, Any] = {}
    for N in horizons:
        row: dict[str, Any] = {}
        for key, solver, form in forms:
            cfg = with_overrides(
                config, [f"controller.horizon={N}", f"controller.formulation={form}"]
            )
            v = ControllerVariant(cfg, solver, True)
            assert v.controller.formulation == form
            t = closed_loop(v, cfg, scenario, periods)[1]
            row[key] = {
                **_stats(t[:, 0]),
                "cpu": _stats(t[:, 3]),
                "shortcut_share": v.shortcuts / len(t),
                "failures": v.failures,
                "periods": len(t),
            }
        per_n[str(N)] = row
    exponents: dict[str, Any] = {}
    for key, _solver, _form in forms:
        medians = [per_n[str(N)][key]["median"] for N in horizons]
        cpu = [per_n[str(N)][key]["cpu"]["median"] for N in horizons]
        exponents[key] = {
            "wall": _exponent(list(horizons), medians),
            "cpu": _exponent(list(horizons), cpu),
        }
    return {"per_N": per_n, "exponent": exponents, "periods_cap": periods}


def measure_throughput(config: Config, scenario: Scenario, rounds: int) -> dict[str, Any]:
    """Closed-loop periods per second of the runner (controller, plant, metrics, rows)."""
    out: dict[str, Any] = {}
    have_dynamic = importlib.util.find_spec("pepper_mpc.sim.dynamic") is not None
    solvers = ["daqp", "piqp"] if importlib.util.find_spec("daqp") else ["piqp"]
    T = config.controller.period
    for kind in ("kinematic", "dynamic"):
        if kind == "dynamic" and not have_dynamic:
            out[kind] = "not available"
            continue
        out[kind] = {}
        for solver in solvers:
            cfg = with_overrides(config, [f"sim.kind={kind}", f"controller.solver={solver}"])
            controller = Controller(cfg)
            rates, cpu_rates = [], []
            for _ in range(rounds):
                run = Run(cfg, scenario, controller=controller)
                cpu_start = time.thread_time()
                start = time.perf_counter()
                for _row in run.rows():
                    pass
                rates.append(run.periods / (time.perf_counter() - start))
                cpu_rates.append(run.periods / (time.thread_time() - cpu_start))
            rate = float(np.median(rates))
            out[kind][solver] = {
                "periods_per_s": rate,
                "real_time_factor": rate * T,
                "periods_per_cpu_s": float(np.median(cpu_rates)),
            }
    return out


def _first_period(controller: Controller, state: RobotState, window: ReferenceWindow) -> float:
    start = time.perf_counter()
    controller.step(state, window)
    return time.perf_counter() - start


def measure_changes(config: Config, scenario: Scenario, repeats: int) -> dict[str, Any]:
    """Cost (ms) of a weight change and of a horizon change, alone and with the first
    period of the new controller (solvers set up lazily on their first solve)."""
    state = RobotState.at_rest(scenario.path.at_distance(0.0)[0])
    solvers = ["daqp", "piqp"] if importlib.util.find_spec("daqp") else ["piqp"]
    weights: dict[str, Any] = {}
    horizon: dict[str, Any] = {}
    for solver in solvers:
        cfg = with_overrides(config, [f"controller.solver={solver}"])
        current = Controller(cfg)
        window = scenario.path.window(0.0, cfg.controller.horizon, cfg.controller.period)
        samples: dict[str, list[float]] = {
            "rebuild": [],
            "rebuild_first_period": [],
            "retuned": [],
            "retuned_first_period": [],
        }
        for i in range(repeats):
            # A new weight each time (like a slider): alpha3 from 1 to about 10.
            new = with_overrides(cfg, [f"weights.alpha3={1.0 + 9.0 * (i + 1) / repeats}"])
            for way in ("rebuild", "retuned"):
                start = time.perf_counter()
                ctrl = Controller(new) if way == "rebuild" else current.retuned(new)
                built = time.perf_counter() - start
                samples[way].append(built)
                samples[f"{way}_first_period"].append(built + _first_period(ctrl, state, window))
        weights[solver] = {k: float(np.median(v)) * 1e3 for k, v in samples.items()}
        per_n: dict[str, Any] = {}
        for N in HORIZONS:
            new = with_overrides(cfg, [f"controller.horizon={N}"])
            w = scenario.path.window(0.0, N, cfg.controller.period)
            alone, first = [], []
            for _ in range(repeats if N <= 40 else max(1, repeats // 3)):
                start = time.perf_counter()
                ctrl = current.retuned(new)  # a horizon change rebuilds everything
                built = time.perf_counter() - start
                alone.append(built)
                first.append(built + _first_period(ctrl, state, w))
            per_n[str(N)] = {
                "build": float(np.median(alone)) * 1e3,
                "build_first_period": float(np.median(first)) * 1e3,
            }
        horizon[solver] = per_n
    return {"weight_change_ms": weights, "horizon_change_ms": horizon}


def measure_changes_single_thread(repeats: int) -> dict[str, Any] | str:
    """:func:`measure_changes` in a fresh interpreter with ``OPENBLAS_NUM_THREADS=1``.

    numpy's OpenBLAS starts one thread per core for the products that build the QP; on two
    busy cores they wait for each other, so a rebuild can take 100x longer than single
    threaded. The variable must be set before numpy is imported: hence the subprocess.
    """
    code = (
        "import json, sys; from pepper_mpc.bench import SCENARIO, measure_changes; "
        "from pepper_mpc.config import default_config; "
        "from pepper_mpc.scenarios import Scenario; "
        "print(json.dumps(measure_changes(default_config(), Scenario.named(SCENARIO), "
        "int(sys.argv[1]))))"
    )
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    done = subprocess.run(
        [sys.executable, "-c", code, str(repeats)],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    if done.returncode != 0:
        return f"failed: {done.stderr.strip().splitlines()[-1:]}"
    return json.loads(done.stdout)


def measure_import(repeats: int) -> dict[str, Any]:
    """``import pepper_mpc`` in fresh interpreters (s), and whether it pulls in viser."""
    code = (
        "import sys, time; t = time.perf_counter(); import pepper_mpc; "
        "print(time.perf_counter() - t, 'viser' in sys.modules)"
    )
    samples = []
    viser = False
    for _ in range(repeats):
        done = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
        )
        seconds, pulled = done.stdout.split()
        samples.append(float(seconds))
        viser = viser or pulled == "True"
    return {"median": float(np.median(samples)), "samples": samples, "imports_viser": viser}


def _versions() -> dict[str, str]:
    out = {"python": platform.python_version(), "numpy": np.__version__}
    for name in ("piqp", "daqp", "scipy"):
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def targets(result: dict[str, Any]) -> list[dict[str, Any]]:
    """Each target of the issue with its measured value and whether it is met."""
    v = result["variants"]
    values: dict[str, float | None] = {
        "daqp_median_us": v.get("daqp", {}).get("total_us", {}).get("median"),
        "daqp_p99_us": v.get("daqp", {}).get("total_us", {}).get("p99"),
        "piqp_median_us": v["piqp"]["total_us"]["median"],
        "piqp_noshortcut_median_us": v["piqp_noshortcut"]["total_us"]["median"],
        "best_speedup": max(
            e["speedup_vs_baseline"] for k, e in v.items() if e["same_problem"] and k != "baseline"
        ),
        "import_s": result["import"]["median"],
    }
    tp = result["throughput"]
    for kind in ("kinematic", "dynamic"):
        entry = tp.get(kind)
        values[f"{kind}_daqp_periods_per_s"] = (
            entry["daqp"]["periods_per_s"] if isinstance(entry, dict) and "daqp" in entry else None
        )
    changes = result["changes"]
    daqp_w = changes["weight_change_ms"].get("daqp")
    values["weight_change_ms"] = daqp_w["retuned_first_period"] if daqp_w else None
    daqp_h = changes["horizon_change_ms"].get("daqp")
    values["horizon_change_ms"] = daqp_h["40"]["build_first_period"] if daqp_h else None
    out = []
    for key, text, unit, limit, kind in TARGETS:
        value = values.get(key)
        met = None if value is None else (value <= limit if kind == "max" else value >= limit)
        out.append(
            {
                "key": key,
                "target": text,
                "unit": unit,
                "limit": limit,
                "kind": kind,
                "value": value,
                "met": met,
            }
        )
    return out


def measure(
    quick: bool = False,
    config: Config | None = None,
    progress: Callable[[str], None] | None = None,
    form_periods: int | None = None,
) -> dict[str, Any]:
    """Every measurement of the bench; the JSON written by ``--json``."""
    plan = Effort.of(quick)
    config = config or default_config()
    scenario = Scenario.named(SCENARIO)
    say = progress or (lambda _text: None)
    started = time.time()
    load_start = os.getloadavg()
    result: dict[str, Any] = {
        "meta": {
            "scenario": SCENARIO,
            "plant": "kinematic",
            "quick": quick,
            "horizon": config.controller.horizon,
            "period_s": config.controller.period,
            "periods_per_round": int(round(scenario.duration / config.controller.period)) + 1,
            "plan": dataclasses.asdict(plan),
            "versions": _versions(),
            "cpu_count": os.cpu_count(),
            "machine": platform.machine(),
            "openblas_num_threads": os.environ.get("OPENBLAS_NUM_THREADS", "unset"),
            "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(started)),
        },
    }
    say("variants")
    result.update(measure_variants(config, scenario, plan.rounds))
    say("throughput")
    result["throughput"] = measure_throughput(config, scenario, plan.throughput_rounds)
    say("horizons")
    result["horizons"] = measure_horizons(config, scenario, plan.horizon_rounds)
    say("dense and sparse QP against N")
    result["formulations"] = measure_formulations(
        config, scenario, FORM_HORIZONS[:3] if quick else FORM_HORIZONS, form_periods
    )
    say("weight and horizon changes")
    result["changes"] = measure_changes(config, scenario, plan.change_repeats)
    say("weight and horizon changes, BLAS single-threaded (subprocess)")
    result["changes_blas_1_thread"] = measure_changes_single_thread(plan.change_repeats)
    say("import")
    result["import"] = measure_import(plan.import_repeats)
    result["targets"] = targets(result)
    result["meta"]["load_average"] = {"start": list(load_start), "end": list(os.getloadavg())}
    result["meta"]["seconds"] = time.time() - started
    return result


# ----------------------------------------------------------------------------- output


def _fmt(value: float | None, digits: int = 0) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:,.{digits}f}"


def format_table(result: dict[str, Any]) -> str:
    """The human-readable report of :func:`measure`'s result (Markdown tables)."""
    meta = result["meta"]
    lines = [
        f"pepper-mpc bench: {meta['scenario']} closed loop, {meta['plant']} plant, "
        f"N = {meta['horizon']}, T = {meta['period_s']} s, "
        f"{meta['plan']['rounds']} rounds x {meta['periods_per_round']} periods"
        + (" (quick)" if meta["quick"] else ""),
        f"load average {meta['load_average']['start'][0]:.2f} -> "
        f"{meta['load_average']['end'][0]:.2f} on {meta['cpu_count']} cores; "
        + ", ".join(f"{k} {v}" for k, v in meta["versions"].items()),
        "",
        "| variant | total median / p99 (us) | build median / p99 | solve median / p99 "
        "| CPU median | x faster than baseline | x floor | max traj. diff (m) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for entry in result["variants"].values():
        t, b, s = entry["total_us"], entry["build_us"], entry["solve_us"]
        diff = _fmt_small(entry["max_trajectory_diff_m"])
        if not entry["same_problem"]:
            diff += " (no constraints)"
        note = ""
        if entry["shortcut_share"]:
            note = f" ({entry['shortcut_share']:.0%} shortcut)"
        if entry["failures"]:
            note += f" ({entry['failures']} failures)"
        lines.append(
            f"| {entry['label']}{note} | {_fmt(t['median'], 1)} / {_fmt(t['p99'], 1)} "
            f"| {_fmt(b['median'], 1)} / {_fmt(b['p99'], 1)} "
            f"| {_fmt(s['median'], 1)} / {_fmt(s['p99'], 1)} "
            f"| {_fmt(entry['cpu_us']['median'], 1)} "
            f"| {_fmt(entry['speedup_vs_baseline'], 1)} | {_fmt(entry['ratio_to_floor'], 1)} "
            f"| {diff} |"
        )
    worst = result["max_trajectory_diff"]
    lines += [
        "",
        f"Largest base-trajectory difference between constrained variants: "
        f"{_fmt_small(worst['m'])} m ({' vs '.join(worst['between'])}).",
    ]
    for entry in result["variants"].values():
        if "shortcut_periods_us" in entry:
            a, b = entry["shortcut_periods_us"], entry["solver_periods_us"]
            lines.append(
                f"{entry['label']}: shortcut periods {_fmt(a['median'], 1)} / "
                f"{_fmt(a['p99'], 1)} us, solver periods {_fmt(b['median'], 1)} / "
                f"{_fmt(b['p99'], 1)} us (median / p99)."
            )

    lines += [
        "",
        "| closed loop (runner) | solver | periods/s | real-time factor | periods per CPU-second |",
        "|---|---|---|---|---|",
    ]
    for kind, entry in result["throughput"].items():
        if not isinstance(entry, dict):
            lines.append(f"| {kind} | - | {entry} | - | - |")
            continue
        for solver, e in entry.items():
            lines.append(
                f"| {kind} | {solver} | {_fmt(e['periods_per_s'])} "
                f"| {_fmt(e['real_time_factor'])} | {_fmt(e['periods_per_cpu_s'])} |"
            )

    solvers = list(next(iter(result["horizons"].values())))
    lines += [
        "",
        "| N | " + " | ".join(f"{s} median / p99 (us)" for s in solvers) + " |",
        "|---|" + "---|" * len(solvers),
    ]
    for N, row in result["horizons"].items():
        cells = [f"{_fmt(row[s]['median'], 1)} / {_fmt(row[s]['p99'], 1)}" for s in solvers]
        lines.append(f"| {N} | " + " | ".join(cells) + " |")

    lines += [
        "",
        "| change (ms, median) | solver | build | build + first period "
        "| same, BLAS 1 thread: build | build + first period |",
        "|---|---|---|---|---|---|",
    ]
    ch, single = result["changes"], result["changes_blas_1_thread"]

    def other(group: str, solver: str, *keys: str) -> str:
        if not isinstance(single, dict):
            return f"| {single} | - |"
        e = single[group][solver]
        for k in keys[:-1]:
            e = e[k]
        return f"| {_fmt(e[keys[-1]], 2)} | {_fmt(e[keys[-1] + '_first_period'], 2)} |"

    for solver, e in ch["weight_change_ms"].items():
        lines.append(
            f"| weights: Controller(config) | {solver} | {_fmt(e['rebuild'], 2)} "
            f"| {_fmt(e['rebuild_first_period'], 2)} "
            + other("weight_change_ms", solver, "rebuild")
        )
        lines.append(
            f"| weights: Controller.retuned | {solver} | {_fmt(e['retuned'], 2)} "
            f"| {_fmt(e['retuned_first_period'], 2)} "
            + other("weight_change_ms", solver, "retuned")
        )
    for solver, per_n in ch["horizon_change_ms"].items():
        for N, e in per_n.items():
            lines.append(
                f"| horizon 20 -> {N} | {solver} | {_fmt(e['build'], 2)} "
                f"| {_fmt(e['build_first_period'], 2)} "
                + other("horizon_change_ms", solver, N, "build")
            )
    lines += ["", format_formulations(result["formulations"])]
    imp = result["import"]
    lines += [
        "",
        f"import pepper_mpc: {imp['median']:.3f} s (median of "
        f"{len(imp['samples'])} fresh interpreters; imports viser: {imp['imports_viser']})",
        "",
        "| target | limit | measured | met |",
        "|---|---|---|---|",
    ]
    for t in result["targets"]:
        sign = "<=" if t["kind"] == "max" else ">="
        met = {True: "yes", False: "NO", None: "not measured"}[t["met"]]
        digits = 3 if t["unit"] == "s" else (2 if t["unit"] == "ms" else 1)
        lines.append(
            f"| {t['target']} | {sign} {_fmt(t['limit'], digits)} {t['unit']} "
            f"| {_fmt(t['value'], digits)} | {met} |"
        )
    return "\n".join(lines)


def format_formulations(forms: dict[str, Any]) -> str:
    """The N-table of the dense and sparse QP (markdown)."""
    per_n = forms["per_N"]
    keys = list(next(iter(per_n.values())))
    cap = forms.get("periods_cap")
    lines = [
        "Per-period cost against N (closed loop, shortcut on; wall median / p99, then "
        "thread CPU median / p99, ms" + (f"; first {cap} periods" if cap else "") + "):",
        "",
        "| N | " + " | ".join(keys) + " |",
        "|---|" + "---|" * len(keys),
    ]
    for N, row in per_n.items():
        cells = [
            f"{row[k]['median'] / 1e3:.2f} / {row[k]['p99'] / 1e3:.2f} "
            f"(cpu {row[k]['cpu']['median'] / 1e3:.2f} / {row[k]['cpu']['p99'] / 1e3:.2f})"
            for k in keys
        ]
        lines.append(f"| {N} | " + " | ".join(cells) + " |")
    exps = forms["exponent"]
    lines.append(
        "| exponent (wall; cpu) | "
        + " | ".join(f"{exps[k]['wall']:.2f}; {exps[k]['cpu']:.2f}" for k in keys)
        + " |"
    )
    return "\n".join(lines)


def _fmt_small(value: float) -> str:
    return f"{value:.1e}" if value else "0"


# ----------------------------------------------------------------------------- CLI


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--quick", action="store_true", help="a short run (CI): fewer rounds and repetitions"
    )
    parser.add_argument("--json", metavar="FILE", help="also write the numbers as JSON")
    parser.add_argument(
        "--forms",
        action="store_true",
        help="only the N-table of the dense and the sparse QP (N = 10 .. 200)",
    )
    parser.add_argument(
        "--form-periods",
        type=int,
        default=None,
        metavar="K",
        help="periods per run of the N-table (default: the whole scenario)",
    )


#: What each optional package of the bench adds, and the command that installs it.
BENCH_EXTRAS = {
    "daqp": "the daqp variants, closed loops and change timings",
    "scipy": "the cached-Cholesky floor (a cached inverse without it)",
    "threadpoolctl": "one BLAS thread while a controller is built (pepper_mpc/blas.py)",
}
INSTALL_HINT = "pip install 'pepper-mpc[bench]'"


def install_hints() -> list[str]:
    """One line per optional package that is missing, with the install command."""
    missing = [name for name in BENCH_EXTRAS if importlib.util.find_spec(name) is None]
    return [
        f"{name} is not installed: {BENCH_EXTRAS[name]} not measured; install: {INSTALL_HINT}"
        for name in missing
    ]


def run(args: argparse.Namespace) -> int:
    def progress(text: str) -> None:
        print(f"bench: {text} ...", file=sys.stderr, flush=True)

    for hint in install_hints():  # before a minute of measuring, and again after the table
        print(f"bench: {hint}", file=sys.stderr, flush=True)

    if args.json:
        folder = Path(args.json).parent
        if not folder.is_dir():  # say so before a minute of measuring, not after
            raise ConfigError(f"folder {str(folder)!r} does not exist", "--json")
    if args.forms:
        progress("dense and sparse QP against N")
        horizons = FORM_HORIZONS[:3] if args.quick else FORM_HORIZONS
        forms = measure_formulations(
            default_config(), Scenario.named(SCENARIO), horizons, args.form_periods
        )
        result = {"formulations": forms, "meta": {"versions": _versions()}}
        print(format_formulations(forms))
    else:
        result = measure(quick=args.quick, progress=progress, form_periods=args.form_periods)
        print(format_table(result))
    for hint in install_hints():
        print(f"\n{hint}")
    if args.json:
        write_text(args.json, json.dumps(result, indent=2, allow_nan=False) + "\n")
    return 0
