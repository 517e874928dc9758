"""The lifted (sparse) QP against the condensed one: same jerks, same runs, KKT, structure.

Tolerances: jerks within 1e-3 of the largest jerk of the period (test_solvers.py allows piqp
1e-4 against daqp). Measured worst cases: 1.5e-7 on most preset x scenario runs at N = 20;
3.3e-5 on realistic x sharp_turn; 6.6e-4 on paper_set2 (alpha_3 = 5e4) x high_speed, where
the sparse form is 8.4e-7 from daqp's exact answer and the dense piqp 6.6e-4; 2.4e-6 at
N = 100 against the dense piqp; 1.4e-5 at N = 200 against daqp. That is piqp's own accuracy
at its settings (the dense piqp is 1.1e-5 off daqp at N = 100), not a difference of the
problems, whose KKT conditions are checked below to 1e-5. Run columns (positions,
velocities, accelerations, CoP) within 1e-6 in their units, the same status every period.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from pepper_mpc import sparse as sparse_module
from pepper_mpc.config import Config, load_config, shipped_presets, with_overrides
from pepper_mpc.controller import Controller
from pepper_mpc.model import RobotState
from pepper_mpc.qp import MPCProblem
from pepper_mpc.runner import simulate
from pepper_mpc.scenarios import SCENARIOS, Scenario
from pepper_mpc.sim import make_simulator
from pepper_mpc.solvers import SolveResult
from pepper_mpc.sparse import SparseProblem, resolved_formulation

from .helpers import kkt_residual

JERK_TOL = 1e-3  # of the period's largest jerk (see the module docstring)


def shadow(config: Config, periods: int | None = None, scenario: str = "sharp_turn") -> float:
    """Drive the plant with the dense controller; plan every period with both forms from
    the same measurement. Returns the worst relative jerk difference; asserts statuses."""
    dense = Controller(with_overrides(config, ["controller.formulation=dense"]))
    lifted = Controller(with_overrides(config, ["controller.formulation=sparse"]))
    assert (dense.formulation, lifted.formulation) == ("dense", "sparse")
    sc = Scenario.named(scenario)
    sim = make_simulator(config)
    sim.reset(RobotState.at_rest(sc.path.at_distance(0.0)[0]))
    for push in sc.pushes:
        sim.add_push(push)
    T, N = config.controller.period, config.controller.horizon
    count = periods or int(round(sc.duration / T)) + 1
    worst = 0.0
    for k in range(count):
        measured, window = sim.measure(), sc.path.window(k * T, N, T)
        a, b = dense.step(measured, window), lifted.step(measured, window)
        assert a.status == b.status, (k, a.status, a.solver_status, b.status, b.solver_status)
        if a.status != "solved":  # the soft QPs differ (sparse.soft_rho): not compared
            sim.step(a.command)
            continue
        worst = max(worst, float(np.abs(a.x - b.x).max() / max(1.0, np.abs(a.x).max())))
        sim.step(a.command)
    return worst


@pytest.mark.parametrize("preset", sorted(shipped_presets()))
def test_same_jerks_on_every_preset_and_scenario(preset: str) -> None:
    """Every shipped preset (closed and open loop, both models, both plants) x scenario."""
    config = load_config(shipped_presets()[preset])
    for scenario in SCENARIOS:
        assert shadow(config, scenario=scenario) < JERK_TOL, scenario


@pytest.mark.parametrize(
    "N, overrides",
    [
        (40, ["controller.yaw=follow_path"]),
        (40, ["controller.model=one_mass", "controller.loop=open"]),
        (100, []),
        (200, ["controller.yaw=follow_path", "controller.solver=daqp"]),
    ],
)
def test_same_jerks_at_long_horizons(N: int, overrides: list[str]) -> None:
    """Long horizons, both yaw modes, both loops, both models. At N = 200 the dense
    reference is daqp (exact, and the dense piqp costs 0.6 s a period there); the sparse
    side is always piqp (``formulation=sparse`` with daqp means dense, so it is set apart)."""
    config = with_overrides(Config(), [f"controller.horizon={N}", *overrides])
    if config.controller.solver == "daqp":
        dense = Controller(config)
        lifted = Controller(
            with_overrides(config, ["controller.solver=piqp", "controller.formulation=sparse"])
        )
        assert (dense.formulation, lifted.formulation) == ("dense", "sparse")
        sc = Scenario.named("sharp_turn")
        sim = make_simulator(config)
        sim.reset(RobotState.at_rest(sc.path.at_distance(0.0)[0]))
        T = config.controller.period
        for k in range(12):
            measured, window = sim.measure(), sc.path.window(k * T, N, T)
            a, b = dense.step(measured, window), lifted.step(measured, window)
            assert a.status == b.status == "solved"
            # The applied jerks agree; over the whole 20 s horizon the late jerks barely move
            # the cost (measured up to 1.2e-3 of the largest jerk apart), so the optimum is
            # compared by its value, on the condensed problem, and by feasibility.
            scale = max(1.0, np.abs(a.x).max())
            d = dense.problem
            pairs = zip(d.first_jerks(a.x), d.first_jerks(b.x), strict=True)
            for u, v in pairs:
                np.testing.assert_allclose(v, u, atol=JERK_TOL * scale)
            costs = [d.objective(x, a.theta) for x in (a.x, b.x)]
            assert costs[1] == pytest.approx(costs[0], rel=1e-6, abs=1e-9)
            _g, lo, hi = d.vectors(a.theta, d.turned(a.yaw)[1])
            v = d.turned(a.yaw)[0] @ b.x
            assert np.all(v >= lo - 1e-5) and np.all(v <= hi + 1e-5)
            sim.step(a.command)
        return
    assert shadow(config, periods=25) < JERK_TOL


def test_same_csv_as_dense() -> None:
    """A whole run: every column within 1e-6 (m, m/s, m/s^2, rad), same statuses."""
    config = with_overrides(Config(), ["controller.horizon=30"])
    runs = [
        simulate(with_overrides(config, [f"controller.formulation={f}"]), Scenario.named("complex"))
        for f in ("dense", "sparse")
    ]
    a, b = (r.columns for r in runs)
    assert list(a["qp_status"]) == list(b["qp_status"])
    for name, column in a.items():
        if name in ("qp_status", "solve_us", "qp_iterations"):
            continue
        np.testing.assert_allclose(b[name], column, atol=1e-6, err_msg=name)


def test_auto_picks_by_horizon_and_daqp_stays_dense() -> None:
    cut = sparse_module.AUTO_SPARSE_FROM
    for N, want in ((cut - 1, "dense"), (cut, "sparse"), (200, "sparse")):
        cfg = with_overrides(Config(), [f"controller.horizon={N}"])
        assert resolved_formulation(cfg) == want
        daqp = with_overrides(cfg, ["controller.solver=daqp", "controller.formulation=sparse"])
        assert resolved_formulation(daqp) == "dense"
    forced = with_overrides(Config(), ["controller.formulation=sparse"])
    assert Controller(forced).formulation == "sparse"
    assert isinstance(Controller(forced).problem, SparseProblem)


def test_built_once_per_configuration_and_a_weight_change_reuses_the_structure(
    monkeypatch,
) -> None:
    calls = {"dynamics": 0, "lifted_signals": 0}
    for name in calls:
        real = getattr(sparse_module, name)

        def counted(*args, _real=real, _name=name):
            calls[_name] += 1
            return _real(*args)

        monkeypatch.setattr(sparse_module, name, counted)
    config = with_overrides(
        Config(), ["controller.formulation=sparse", "controller.yaw=follow_path"]
    )
    ctrl = Controller(config)
    solver = ctrl._lifted.backend
    setups, updates = [], []
    real_setup, real_update = solver._solver.setup, solver._solver.update

    class Spy:  # the piqp solver with its calls recorded
        def __getattr__(self, name):
            return getattr(real_solver, name)

        def setup(self, *args, **kwargs):
            setups.append(sorted(kwargs))
            return real_setup(*args, **kwargs)

        def update(self, **kwargs):
            updates.append(sorted(kwargs))
            return real_update(**kwargs)

    real_solver = solver._solver
    solver._solver = Spy()
    sc = Scenario.named("sharp_turn")
    sim = make_simulator(config)
    sim.reset(RobotState.at_rest(sc.path.at_distance(0.0)[0]))
    for k in range(40):
        window = sc.path.window(k * 0.1, 20, 0.1)
        sim.step(ctrl.step(sim.measure(), window).command)
    assert calls == {"dynamics": 1, "lifted_signals": 1}
    assert len(setups) == 1 and updates  # set up once, then only updated
    # A period updates vectors (and, turning H, the values of G in the same pattern).
    assert all(set(u) <= {"c", "b", "h_l", "h_u", "G"} for u in updates)
    assert not any("P" in u or "A" in u for u in updates)
    # A weight change: a new Hessian on the same matrices (nothing rebuilt but the stacking).
    retuned = ctrl.retuned(with_overrides(config, ["weights.alpha3=50"]))
    assert calls == {"dynamics": 1, "lifted_signals": 1}
    p, q = ctrl.problem, retuned.problem
    assert q.equality_matrix is p.equality_matrix and q.signals is p.signals
    assert q.groups is p.groups and q.residuals is p.residuals
    assert (q.hessian != p.hessian).nnz > 0
    fresh = SparseProblem(retuned.config)
    assert abs(fresh.hessian - q.hessian).max() == 0.0
    assert abs(fresh.constraint_matrix - q.constraint_matrix).max() == 0.0


def random_states(rng: np.random.Generator, N: int, T: float):
    base0 = np.zeros((3, 2))
    base0[1] = rng.uniform(-0.8, 0.8, 2)
    body0 = base0.copy()
    body0[0] += rng.uniform(-0.03, 0.03, 2)
    t = np.arange(1, N + 1)[:, None] * T
    direction = rng.normal(size=2)
    ref_v = np.repeat(direction[None] / np.linalg.norm(direction), N, 0) * 1.2
    ref_p = t * ref_v + rng.normal(size=2) * 0.3
    return base0, body0, ref_p, ref_v


@pytest.mark.parametrize("model", ["two_mass", "one_mass"])
def test_kkt_of_the_sparse_solution(model: str, rng: np.random.Generator) -> None:
    """The lifted solution satisfies the lifted KKT conditions (multipliers fitted on the
    active rows), its states follow eq 6, and its jerks satisfy the condensed QP's KKT."""
    config = with_overrides(
        Config(), [f"controller.model={model}", "controller.formulation=sparse"]
    )
    p, d = SparseProblem(config), MPCProblem(config)
    from pepper_mpc.solvers import PiqpSparseBackend

    backend = PiqpSparseBackend(p.hessian, p.equality_matrix, p.constraint_matrix)
    active_cases = 0
    for _ in range(15):
        theta = p.theta(*random_states(rng, p.N, p.T))
        c, b = p.vectors(theta)
        lo, hi = p.bounds(theta)
        res = backend.solve(c, b, lo, hi)
        assert res.ok
        z = res.x
        E, V = p.equality_matrix, p.constraint_matrix
        assert np.abs(E @ z - b).max() < 1e-8  # eq 6 holds
        v = V @ z
        assert np.all(v >= lo - 1e-6) and np.all(v <= hi + 1e-6)
        active = (v <= lo + 1e-7) | (v >= hi - 1e-7)
        active_cases += bool(active.any())
        sign = np.where(v[active] >= hi[active] - 1e-7, 1.0, -1.0)
        # P z + c + E^T lam + V_a^T mu = 0, mu >= 0 (fitted by least squares).
        Va = V.toarray()[active].T * sign
        M = np.hstack([E.toarray().T, Va])
        r = p.hessian @ z + c
        sol, *_ = np.linalg.lstsq(M, -r, rcond=None)
        mu = sol[E.shape[0] :]
        assert mu.size == 0 or mu.min() > -1e-6 * max(1.0, np.abs(mu).max())
        assert np.linalg.norm(r + M @ sol) / max(1.0, np.linalg.norm(c)) < 1e-5
        # The jerks are the condensed QP's optimum too.
        g, dlo, dhi = d.vectors(theta)
        assert kkt_residual(d, z[: p.size], g, dlo, dhi) < 1e-5
    assert active_cases >= 5


def test_turned_rows_are_the_condensed_ones(rng: np.random.Generator) -> None:
    """follow_path: H's turned rows on the lifted z equal the condensed rows on x."""
    config = with_overrides(Config(), ["controller.horizon=12", "controller.yaw=follow_path"])
    p, d = SparseProblem(config), MPCProblem(config)
    turned = sparse_module.TurnedRows(p)
    pattern = turned.matrix.indices.copy(), turned.matrix.indptr.copy()
    for _ in range(3):
        yaw = rng.uniform(-3, 3, size=p.N)
        theta = p.theta(*random_states(rng, p.N, p.T))
        x = rng.normal(size=p.size)
        V_s = turned.turn(yaw)
        assert np.array_equal(V_s.indices, pattern[0]) and np.array_equal(V_s.indptr, pattern[1])
        V_d, vmap = d.turned(yaw)
        _g, lo, hi = d.vectors(theta, vmap)
        dense_rows = (V_d @ x - (lo + hi) / 2.0) / d.row_scale
        sparse_rows = (V_s @ p.lift(x, theta)) / p.stacked.row_scale
        np.testing.assert_allclose(sparse_rows, dense_rows, atol=1e-10)
    # yaw = 0 gives the fixed rows back.
    np.testing.assert_allclose(
        turned.turn(np.zeros(p.N)).toarray(), p.constraint_matrix.toarray(), atol=1e-15
    )


def test_horizon_is_the_condensed_prediction(rng: np.random.Generator) -> None:
    config = with_overrides(Config(), ["controller.horizon=15"])
    p, d = SparseProblem(config), MPCProblem(config)
    theta = p.theta(*random_states(rng, p.N, p.T))
    x = rng.normal(size=p.size)
    a, b = p.horizon(x, theta), d.horizon(x, theta)
    for key in ("base", "body", "cop"):
        np.testing.assert_allclose(a[key], b[key], atol=1e-9)


def test_fallbacks_in_the_sparse_form(monkeypatch) -> None:
    config = with_overrides(Config(), ["controller.formulation=sparse"])
    window = Scenario.named("sharp_turn").path.window(0.0, 20, 0.1)
    # Body far outside H: the hard QP is infeasible, the soft QP recovers (as dense does).
    state = RobotState.at_rest(np.zeros(2))
    body = state.body.copy()
    body[0] += 0.3
    bad = state.replace(body=body)
    plans = [
        Controller(with_overrides(config, [f"controller.formulation={f}"])).step(bad, window)
        for f in ("dense", "sparse")
    ]
    assert [pl.status for pl in plans] == ["fallback", "fallback"]
    assert np.isfinite(plans[1].x).all()  # its own soft QP (sparse.soft_rho): other jerks
    # The soft QP failing too: the unconstrained optimum.
    ctrl = Controller(config)
    ctrl._lifted._solve_soft = lambda *args: None
    plan = ctrl.step(bad, window)
    assert plan.status == "fallback_unconstrained" and np.isfinite(plan.x).all()
    # A state that is not finite: hold.
    nan = state.replace(base=np.full((3, 2), np.nan))
    plan = Controller(config).step(nan, window)
    assert plan.status == "hold" and not plan.x.any()
    # A backend failure is a status, never an exception.
    ctrl = Controller(config)
    monkeypatch.setattr(
        ctrl._lifted.backend, "solve", lambda c, b, lo, hi: SolveResult(None, "numerics", 0, 0.0)
    )
    plan = ctrl.step(bad, window)
    assert plan.status == "fallback" and plan.solver_status == "numerics"


def test_wrong_shapes_and_patterns_are_refused() -> None:
    from pepper_mpc.solvers import PiqpSparseBackend

    p = SparseProblem(Config())
    backend = PiqpSparseBackend(p.hessian, p.equality_matrix, p.constraint_matrix)
    theta = np.zeros(p.parameters.size)
    c, b = p.vectors(theta)
    lo, hi = p.bounds(theta)
    with pytest.raises(ValueError, match="expected c"):
        backend.solve(c[:-1], b, lo, hi)
    with pytest.raises(ValueError, match="set-up pattern"):
        backend.update_constraints(sp.csc_array(p.constraint_matrix.toarray() + 1.0))
    assert backend.solve(c, b, lo, hi).ok
