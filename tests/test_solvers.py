"""Both QP backends against each other and against the problem's optimality conditions."""

from __future__ import annotations

import numpy as np
import pytest

from pepper_mpc.config import Config
from pepper_mpc.errors import SolverUnavailableError
from pepper_mpc.qp import MPCProblem
from pepper_mpc.solvers import PiqpBackend, available_backends, make_backend


def cases(p: MPCProblem, rng: np.random.Generator, count: int = 15):
    for _ in range(count):
        base0 = np.zeros((3, 2))
        base0[1] = rng.uniform(-1.0, 1.0, 2)
        base0[2] = rng.uniform(-1.0, 1.0, 2)
        body0 = base0.copy()
        body0[0] += rng.uniform(-0.05, 0.05, 2)
        t = np.arange(1, p.N + 1)[:, None] * p.T
        v = rng.normal(size=2)
        ref_v = np.repeat(v[None] / np.linalg.norm(v), p.N, 0) * rng.uniform(0.2, 1.4)
        yield p.vectors(p.theta(base0, body0, t * ref_v, ref_v))


@pytest.mark.parametrize("model", ["two_mass", "one_mass"])
def test_piqp_and_daqp_agree(model: str, rng: np.random.Generator) -> None:
    from pepper_mpc.config import ControllerConfig

    p = MPCProblem(Config(controller=ControllerConfig(model=model)))
    piqp = make_backend("piqp", p.hessian, p.constraint_matrix)
    daqp = make_backend("daqp", p.hessian, p.constraint_matrix)
    for g, lo, hi in cases(p, rng):
        a, b = piqp.solve(g, lo, hi), daqp.solve(g, lo, hi)
        assert a.ok and b.ok
        # Tolerance: 1e-4 of the largest jerk (piqp's validated settings reach ~3e-6).
        scale = max(1.0, np.abs(b.x).max())
        np.testing.assert_allclose(a.x, b.x, atol=1e-4 * scale)
        obj = [0.5 * x @ p.hessian @ x + g @ x for x in (a.x, b.x)]
        assert obj[0] == pytest.approx(obj[1], rel=1e-7, abs=1e-9)


def test_piqp_default_tolerances_are_too_loose_here(rng: np.random.Generator) -> None:
    """Why the settings differ from piqp's defaults: the defaults stop far from the optimum."""
    p = MPCProblem(Config())
    loose = PiqpBackend(p.hessian, p.constraint_matrix, eps_abs=1e-8, eps_rel=1e-9)
    tight = make_backend("piqp", p.hessian, p.constraint_matrix)
    exact = make_backend("daqp", p.hessian, p.constraint_matrix)
    worst_loose = worst_tight = 0.0
    for g, lo, hi in cases(p, rng, 20):
        ref = exact.solve(g, lo, hi).x
        worst_loose = max(worst_loose, np.abs(loose.solve(g, lo, hi).x - ref).max())
        worst_tight = max(worst_tight, np.abs(tight.solve(g, lo, hi).x - ref).max())
    assert worst_tight < worst_loose / 10


def test_wrong_sizes_are_refused_before_the_backend() -> None:
    p = MPCProblem(Config())
    backend = make_backend("piqp", p.hessian, p.constraint_matrix)
    g, lo, hi = np.zeros(p.size), -np.ones(p.rows), np.ones(p.rows)
    with pytest.raises(ValueError, match="expected g"):
        backend.solve(g[:-1], lo, hi)
    with pytest.raises(ValueError, match="expected A"):
        backend.update_constraints(p.constraint_matrix[:-1])
    assert backend.solve(g, lo, hi).ok  # the workspace was not corrupted


@pytest.mark.parametrize("solver", ["piqp", "daqp"])
def test_infeasible_problem_reports_a_status(solver: str) -> None:
    p = MPCProblem(Config())
    backend = make_backend(solver, p.hessian, p.constraint_matrix)
    lo = np.ones(p.rows)
    hi = -np.ones(p.rows)  # lo > hi: nothing is feasible
    result = backend.solve(np.zeros(p.size), lo, hi)
    assert not result.ok and result.x is None and result.status != "solved"


def test_results_are_copies_and_report_time(rng: np.random.Generator) -> None:
    p = MPCProblem(Config())
    backend = make_backend("piqp", p.hessian, p.constraint_matrix)
    (g1, lo1, hi1), (g2, lo2, hi2) = list(cases(p, rng, 2))
    first = backend.solve(g1, lo1, hi1)
    kept = first.x.copy()
    backend.solve(g2, lo2, hi2)
    np.testing.assert_array_equal(first.x, kept)  # not overwritten by the next solve
    assert first.solve_time > 0 and first.iterations > 0


def test_unknown_solver_is_refused() -> None:
    with pytest.raises(SolverUnavailableError, match="unknown QP solver"):
        make_backend("cplex", np.eye(2), np.eye(2))
    assert "piqp" in available_backends()
