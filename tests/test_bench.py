"""The benchmark (functional only: no timing asserts) and the fast paths it measures.

The quick bench runs once for the module (about 10-20 s here) through the CLI; the other
tests check that each fast path of the control period gives what the slow path gave.
"""

from __future__ import annotations

import inspect
import json
import math
from pathlib import Path

import numpy as np
import pytest

from pepper_mpc import yaw as yaw_module
from pepper_mpc.bench import HORIZONS, TARGETS
from pepper_mpc.cli import main
from pepper_mpc.config import Config, with_overrides
from pepper_mpc.controller import Controller
from pepper_mpc.geometry import octagon_half_widths, octagon_ratio, support_margin
from pepper_mpc.metrics import point_octagon_ratio, point_support_margin
from pepper_mpc.model import RobotState, integrate
from pepper_mpc.qp import MPCProblem
from pepper_mpc.reference import Path as RefPath
from pepper_mpc.scenarios import Scenario

VARIANTS = (
    "baseline",
    "rebuild_daqp",
    "piqp_noshortcut",
    "piqp",
    "daqp_noshortcut",
    "daqp",
    "floor",
)
#: Base trajectories of the fast variants against the baseline (m). piqp stops at
#: eps_abs = 1e-9 (jerks within ~3e-6 of the exact optimum, solvers.py); over the 91
#: periods of sharp_turn that moves the base by nanometres (7e-10 m measured), so 1 um
#: leaves three decades of margin and still catches any wrong answer (a wrong active set
#: moves the base by millimetres; the unconstrained floor is 0.1 m off).
TRAJECTORY_TOLERANCE = 1e-6


@pytest.fixture(scope="module")
def bench(tmp_path_factory) -> tuple[dict, str]:
    """The quick bench's JSON and printed table."""
    out = tmp_path_factory.mktemp("bench") / "bench.json"
    import contextlib
    import io

    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = main(["bench", "--quick", "--json", str(out)])
    assert code == 0
    return json.loads(out.read_text(encoding="utf-8")), printed.getvalue()


def _stats_ok(entry: dict) -> None:
    assert set(entry) >= {"median", "p99"}
    assert 0.0 < entry["median"] <= entry["p99"] and math.isfinite(entry["p99"])


def test_quick_bench_writes_every_promised_key(bench) -> None:
    result, printed = bench
    assert set(result) >= {
        "meta",
        "variants",
        "max_trajectory_diff",
        "throughput",
        "horizons",
        "changes",
        "changes_blas_1_thread",
        "import",
        "targets",
    }
    assert result["meta"]["quick"] is True and result["meta"]["scenario"] == "sharp_turn"
    assert set(result["variants"]) == set(VARIANTS)
    for key, entry in result["variants"].items():
        for part in ("total_us", "build_us", "solve_us", "cpu_us"):
            _stats_ok(entry[part])
        assert entry["speedup_vs_baseline"] > 0 and entry["ratio_to_floor"] > 0
        assert entry["samples"] == 2 * result["meta"]["periods_per_round"], key
        assert entry["failures"] == 0, key
    assert result["variants"]["baseline"]["speedup_vs_baseline"] == 1.0
    assert result["variants"]["floor"]["ratio_to_floor"] == 1.0
    # The shortcut is taken only by the variants that have it.
    assert result["variants"]["daqp"]["shortcut_share"] > 0
    assert result["variants"]["daqp_noshortcut"]["shortcut_share"] == 0
    for key in ("daqp", "piqp"):  # the two kinds of period, apart
        _stats_ok(result["variants"][key]["shortcut_periods_us"])
        _stats_ok(result["variants"][key]["solver_periods_us"])
    for kind in ("kinematic", "dynamic"):
        for solver in ("daqp", "piqp"):
            e = result["throughput"][kind][solver]
            assert e["periods_per_s"] > 0 and e["real_time_factor"] == pytest.approx(
                e["periods_per_s"] * 0.1
            )
    assert set(result["horizons"]) == {str(N) for N in HORIZONS}
    for changes in (result["changes"], result["changes_blas_1_thread"]):
        for solver in ("daqp", "piqp"):
            w = changes["weight_change_ms"][solver]
            assert set(w) == {"rebuild", "rebuild_first_period", "retuned", "retuned_first_period"}
            assert set(changes["horizon_change_ms"][solver]) == {str(N) for N in HORIZONS}
    assert 0 < result["import"]["median"] < 60 and not result["import"]["imports_viser"]
    assert [t["key"] for t in result["targets"]] == [t[0] for t in TARGETS]
    assert all(t["met"] in (True, False) for t in result["targets"])
    # The printed table has every section.
    for heading in (
        "| variant |",
        "| closed loop (runner) |",
        "| N |",
        "| change (ms",
        "| target |",
        "import pepper_mpc:",
    ):
        assert heading in printed


def test_fast_variants_give_the_baselines_trajectory(bench) -> None:
    result, _ = bench
    variants = result["variants"]
    for key in VARIANTS[1:-1]:
        assert variants[key]["max_trajectory_diff_m"] <= TRAJECTORY_TOLERANCE, key
    assert result["max_trajectory_diff"]["m"] <= TRAJECTORY_TOLERANCE
    # The floor ignores the constraints: on the sharp turn it must leave the baseline.
    assert variants["floor"]["max_trajectory_diff_m"] > 1e-3


# ----------------------------------------------------------------------------- fast paths


def _loop_only(function):
    """``plan_yaw`` with its fast path switched off (the original loop)."""
    source = inspect.getsource(function).replace("if rate == 0.0 and", "if False and")
    namespace = dict(vars(yaw_module))
    exec(compile(source, "<plan_yaw loop>", "exec"), namespace)  # noqa: S102 - test only
    return namespace[function.__name__]


def test_plan_yaw_fast_path_is_the_loop_to_the_bit(rng: np.random.Generator) -> None:
    loop = _loop_only(yaw_module.plan_yaw)
    for _ in range(500):
        yaw = float(rng.normal() * 3)
        desired = np.full(int(rng.integers(1, 81)), yaw)
        args = (
            float(rng.uniform(1e-3, 1.0)),
            float(rng.uniform(0.01, 100)),
            float(rng.uniform(0.01, 1000)),
        )
        fast, slow = yaw_module.plan_yaw(yaw, 0.0, desired, *args), loop(yaw, 0.0, desired, *args)
        np.testing.assert_array_equal(fast[0], slow[0])
        np.testing.assert_array_equal(fast[1], slow[1])


def test_scalar_metrics_equal_the_vectorised_geometry(rng: np.random.Generator) -> None:
    r = 0.09
    half = tuple(octagon_half_widths(r).tolist())
    for _ in range(2000):  # inside and outside D (the outside branch calls geometry)
        point, center = rng.normal(size=2) * 0.12, rng.normal(size=2) * 0.05
        yaw = float(rng.uniform(-7, 7))
        assert point_support_margin(point, center, yaw, r) == float(
            support_margin(point, center, yaw, r)
        )
        rel = point - center
        assert point_octagon_ratio(
            float(point[0] - center[0]), float(point[1] - center[1]), half
        ) == float(octagon_ratio(rel, r))


def _naive_at_distance(path: RefPath, s: float) -> tuple[np.ndarray, np.ndarray]:
    """Walk the segments one by one (an independent reading of the docstring)."""
    pts = path.waypoints
    chain = np.vstack([pts, pts[:1]]) if path.closed and len(pts) > 1 else pts
    pairs = zip(chain[:-1], chain[1:], strict=True)
    segments = [(a, b) for a, b in pairs if np.linalg.norm(b - a) > 1e-12]
    total = sum(np.linalg.norm(b - a) for a, b in segments)
    if path.closed:
        s = s % total
    s = max(s, 0.0)
    for a, b in segments:
        length = np.linalg.norm(b - a)
        if s < length:
            return a + s * (b - a) / length, (b - a) / length
        s -= length
    if path.closed:
        a, b = segments[-1]
        length = np.linalg.norm(b - a)
        return a + (s + length) * (b - a) / length, (b - a) / length
    return chain[-1].copy(), np.zeros(2)


@pytest.mark.parametrize("closed", [False, True])
def test_path_sampling_matches_a_segment_walk(rng: np.random.Generator, closed: bool) -> None:
    for _ in range(30):
        points = np.cumsum(rng.normal(size=(int(rng.integers(2, 7)), 2)), axis=0)
        path = RefPath(points, speed=0.7, closed=closed)
        s = rng.uniform(-0.5, 1.5 * path.length, size=25)
        got_p, got_t = path.at_distance(s)
        for k, sk in enumerate(s):
            want_p, want_t = _naive_at_distance(path, float(sk))
            np.testing.assert_allclose(got_p[k], want_p, atol=1e-9)  # m, round-off of sums
            np.testing.assert_allclose(got_t[k], want_t, atol=1e-12)
        window = path.window(0.3, 20, 0.1)
        np.testing.assert_allclose(
            window.positions, path.at_distance(0.7 * 0.3 + 0.07 * np.arange(1, 21))[0], atol=1e-12
        )


@pytest.mark.parametrize("model", ["two_mass", "one_mass"])
def test_reweighted_problem_is_a_rebuild_to_the_bit(model: str) -> None:
    base = with_overrides(Config(), [f"controller.model={model}"])
    new = with_overrides(
        base,
        [
            "weights.alpha1=3.5",
            "weights.alpha3=0",
            "weights.zeta_f=0.2",
            "controller.solver=daqp",
            "sim.kind=dynamic",
        ],
    )
    fast, slow = MPCProblem(base).reweighted(new), MPCProblem(new)
    for name in ("hessian", "gradient_map", "constraint_matrix"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name))
    theta = np.linspace(-1.0, 1.0, slow.parameters.size)
    for a, b in zip(fast.vectors(theta), slow.vectors(theta), strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError):
        MPCProblem(base).reweighted(with_overrides(base, ["controller.horizon=10"]))


def test_retuned_controller_plans_like_a_new_one() -> None:
    cfg = with_overrides(Config(), ["controller.solver=daqp"])
    new = with_overrides(cfg, ["weights.alpha2=50", "weights.alpha4=1e-4"])
    path = Scenario.named("sharp_turn").path
    retuned, fresh = Controller(cfg).retuned(new), Controller(new)
    assert retuned.config == new and retuned.shortcut == fresh.shortcut
    state = RobotState.at_rest(np.zeros(2))
    for k in range(15):
        window = path.window(0.1 * k, 20, 0.1)
        a, b = retuned.step(state, window), fresh.step(state, window)
        np.testing.assert_array_equal(a.x, b.x)
        assert (a.status, a.solver_status) == (b.status, b.solver_status)
        state = RobotState(base=a.command.base_end(), body=a.command.body_end())
    # A horizon change is a full rebuild.
    other = Controller(cfg).retuned(with_overrides(cfg, ["controller.horizon=10"]))
    assert other.problem.N == 10


def test_bench_json_goes_to_an_existing_folder_only(tmp_path: Path, capsys) -> None:
    code = main(["bench", "--quick", "--json", str(tmp_path / "missing" / "b.json")])
    assert code == 2 and "missing" in capsys.readouterr().err


def test_closed_loop_keeps_the_prediction_an_open_loop_successor_needs() -> None:
    """Closed loop integrates its prediction only when read (continue_from): the same state
    as the eager eq 6 integration of the plan's first jerks, to the bit."""
    cfg = with_overrides(Config(), ["controller.solver=daqp", "controller.yaw=follow_path"])
    controller = Controller(cfg)
    path = Scenario.named("sharp_turn").path
    state = RobotState.at_rest(np.zeros(2))
    T = cfg.controller.period
    for k in range(40):
        plan = controller.step(state, path.window(T * k, 20, T))
        cmd = plan.command
        want = RobotState(
            base=integrate(plan.state.base, cmd.base_jerk, T),
            body=integrate(plan.state.body, cmd.body_jerk, T),
            yaw=float(plan.yaw[0]),
            yaw_rate=plan.state.yaw_rate + cmd.yaw_acceleration * T,
        )
        successor = controller.retuned(with_overrides(cfg, ["controller.loop=open"]))
        successor.continue_from(controller)
        got = successor._predicted
        np.testing.assert_array_equal(got.base, want.base)
        np.testing.assert_array_equal(got.body, want.body)
        assert (got.yaw, got.yaw_rate) == (want.yaw, want.yaw_rate)
        state = RobotState(
            base=cmd.base_end(), body=cmd.body_end(), yaw=want.yaw, yaw_rate=want.yaw_rate
        )
