"""The QP (eqs 13-44) against costs and constraints computed directly from rollouts."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pepper_mpc.config import Config, ControllerConfig, WeightsConfig
from pepper_mpc.geometry import octagon_half_widths
from pepper_mpc.model import cop
from pepper_mpc.qp import MPCProblem
from pepper_mpc.solvers import make_backend

from .helpers import kkt_residual, rollout


def make_config(model: str = "two_mass", N: int = 8, **weights) -> Config:
    w = dataclasses.replace(
        WeightsConfig(alpha1=2.0, alpha2=3.0, alpha3=5.0, alpha4=0.7, zeta_f=0.3), **weights
    )
    return Config(weights=w, controller=ControllerConfig(model=model, horizon=N))


def random_theta(p: MPCProblem, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    base0 = rng.normal(size=(3, 2)) * np.array([[0.5], [0.3], [0.5]])
    body0 = base0 + rng.normal(size=(3, 2)) * np.array([[0.03], [0.05], [0.2]])
    ref_p = rng.normal(size=(p.N, 2))
    ref_v = rng.normal(size=(p.N, 2))
    return base0, body0, ref_p, ref_v


def direct(p: MPCProblem, x: np.ndarray, base0, body0, ref_p, ref_v) -> dict:
    """Trajectories and the cost of eq 41, by rolling out eq 6 (independent of qp.py)."""
    cfg, T = p.config, p.T
    xl = p.variables
    base = np.stack([rollout(base0[:, a], x[xl.base(a)], T) for a in (0, 1)], axis=2)
    if p.two_mass:
        body = np.stack([rollout(body0[:, a], x[xl.body(a)], T) for a in (0, 1)], axis=2)
    else:
        body = base
    P = cop(base[:, 0], base[:, 2], body[:, 0], body[:, 2], cfg.robot)
    w = cfg.weights
    O1 = 0.5 * np.sum((base[:, 1] - ref_v) ** 2)
    O2 = 0.5 * np.sum((base[:, 0] - ref_p) ** 2)
    O3 = w.zeta_f * 0.5 * np.sum((P - base[:, 0]) ** 2) + (1 - w.zeta_f) * 0.5 * np.sum(
        (body[:, 0] - base[:, 0]) ** 2
    )
    O4 = 0.5 * x @ x
    cost = w.alpha1 * O1 + w.alpha2 * O2 + w.alpha3 * O3 + w.alpha4 * O4
    return {"base": base, "body": body, "cop": P, "cost": cost}


@pytest.mark.parametrize("model", ["two_mass", "one_mass"])
def test_objective_matches_rollout_cost(model: str, rng: np.random.Generator) -> None:
    p = MPCProblem(make_config(model))
    for _ in range(5):
        args = random_theta(p, rng)
        theta = p.theta(*args)
        x0 = np.zeros(p.size)
        c0 = direct(p, x0, *args)["cost"]
        for _ in range(3):
            x = rng.normal(size=p.size)
            # objective() drops the constant: compare differences. Tolerance 1e-9 relative.
            got = p.objective(x, theta) - p.objective(x0, theta)
            want = direct(p, x, *args)["cost"] - c0
            assert got == pytest.approx(want, rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("model", ["two_mass", "one_mass"])
def test_gradient_matches_finite_differences(model: str, rng: np.random.Generator) -> None:
    """Each objective on its own (one weight at a time) against central differences."""
    for only in ("alpha1", "alpha2", "alpha3", "alpha4"):
        weights = {k: (1.0 if k == only else 0.0) for k in ("alpha1", "alpha2", "alpha3")}
        weights["alpha4"] = 1.0 if only == "alpha4" else 1e-12
        for zeta in (0.0, 0.4, 1.0):
            p = MPCProblem(make_config(model, N=6, zeta_f=zeta, **weights))
            args = random_theta(p, rng)
            theta = p.theta(*args)
            x = rng.normal(size=p.size)
            grad = p.gradient(x, theta)
            h = 1e-6
            fd = np.array(
                [
                    (direct(p, x + h * e, *args)["cost"] - direct(p, x - h * e, *args)["cost"])
                    / (2 * h)
                    for e in np.eye(p.size)
                ]
            )
            # Central differences of a quadratic are exact up to round-off (~1e-9 here).
            np.testing.assert_allclose(
                grad, fd, rtol=1e-6, atol=1e-7, err_msg=f"{model} {only} zeta={zeta}"
            )


def test_erratum_eq24_sign_of_base_rows(rng: np.random.Generator) -> None:
    """p_3c's base rows carry -U_b^T (S_c c0 - S_b b0); the printed + sign is wrong."""
    p = MPCProblem(make_config(zeta_f=0.0, alpha1=0.0, alpha2=0.0, alpha3=1.0))
    base0, body0, ref_p, ref_v = random_theta(p, rng)
    g = p.gradient(np.zeros(p.size), p.theta(base0, body0, ref_p, ref_v))
    U, S = p.prediction.U_pos, p.prediction.S_pos
    for a in (0, 1):
        offset = S @ body0[:, a] - S @ base0[:, a]
        np.testing.assert_allclose(g[p.variables.body(a)], U.T @ offset, atol=1e-12)
        np.testing.assert_allclose(g[p.variables.base(a)], -U.T @ offset, atol=1e-12)
        assert not np.allclose(g[p.variables.base(a)], U.T @ offset)


def test_erratum_eq14_velocity_tracking_uses_velocity_matrices(rng) -> None:
    p = MPCProblem(make_config(alpha1=1.0, alpha2=0.0, alpha3=0.0))
    base0, body0, ref_p, ref_v = random_theta(p, rng)
    g = p.gradient(np.zeros(p.size), p.theta(base0, body0, ref_p, ref_v))
    Uv, Sv = p.prediction.U_vel, p.prediction.S_vel
    for a in (0, 1):
        np.testing.assert_allclose(
            g[p.variables.base(a)], Uv.T @ (Sv @ base0[:, a] - ref_v[:, a]), atol=1e-12
        )


@pytest.mark.parametrize("model", ["two_mass", "one_mass"])
def test_constraint_rows_match_rollout(model: str, rng: np.random.Generator) -> None:
    cfg = make_config(model)
    p = MPCProblem(cfg)
    args = random_theta(p, rng)
    theta = p.theta(*args)
    x = rng.normal(size=p.size)
    _g, lo, hi = p.vectors(theta)
    shift = -(lo + hi) / 2.0
    value = (p.constraint_matrix @ x + shift) / p.row_scale  # unscaled row expressions
    d = direct(p, x, *args)
    rel = d["cop"] - d["base"][:, 0]
    rows = p.row_groups
    octagon = np.concatenate([rel[:, 0], rel[:, 1], rel[:, 0] + rel[:, 1], rel[:, 0] - rel[:, 1]])
    np.testing.assert_allclose(value[rows["cop"]], octagon, atol=1e-10)
    np.testing.assert_allclose(value[rows["base_velocity"]], d["base"][:, 1].T.ravel(), atol=1e-10)
    np.testing.assert_allclose(
        value[rows["base_acceleration"]], d["base"][:, 2].T.ravel(), atol=1e-10
    )
    half = (hi - lo) / 2.0 / p.row_scale
    N, r = p.N, cfg.robot.support_radius
    np.testing.assert_allclose(half[rows["cop"]], np.repeat(octagon_half_widths(r), N))
    if model == "two_mass":
        offset = d["body"][:, 0] - d["base"][:, 0]
        np.testing.assert_allclose(value[rows["body"]], offset.T.ravel(), atol=1e-10)
        assert p.rows == 10 * N
    else:
        assert "body" not in rows and p.rows == 8 * N
    np.testing.assert_allclose(np.linalg.norm(p.constraint_matrix, axis=1), 1.0)


def test_turned_rows_are_body_offset_in_base_frame(rng: np.random.Generator) -> None:
    p = MPCProblem(make_config())
    args = random_theta(p, rng)
    theta = p.theta(*args)
    yaw = rng.uniform(-3, 3, size=p.N)
    V, vmap = p.turned(yaw)
    x = rng.normal(size=p.size)
    _g, lo, hi = p.vectors(theta, vmap)
    value = (V @ x - (lo + hi) / 2.0) / p.row_scale
    d = direct(p, x, *args)
    off = d["body"][:, 0] - d["base"][:, 0]
    along = np.cos(yaw) * off[:, 0] + np.sin(yaw) * off[:, 1]
    across = -np.sin(yaw) * off[:, 0] + np.cos(yaw) * off[:, 1]
    np.testing.assert_allclose(
        value[p.row_groups["body"]], np.concatenate([along, across]), atol=1e-10
    )


@pytest.mark.parametrize("solver", ["piqp", "daqp"])
def test_kkt_and_feasibility_on_random_states(solver: str, rng: np.random.Generator) -> None:
    cfg = Config(controller=ControllerConfig(solver=solver))
    p = MPCProblem(cfg)
    backend = make_backend(solver, p.hessian, p.constraint_matrix)
    solved = active_cases = 0
    for _ in range(20):
        base0 = np.zeros((3, 2))
        base0[1] = rng.uniform(-0.8, 0.8, 2)
        body0 = base0.copy()
        body0[0] += rng.uniform(-0.03, 0.03, 2)
        t = np.arange(1, p.N + 1)[:, None] * p.T
        direction = rng.normal(size=2)
        ref_v = np.repeat(direction[None] / np.linalg.norm(direction), p.N, 0) * 1.2
        ref_p = t * ref_v + rng.normal(size=2) * 0.3
        theta = p.theta(base0, body0, ref_p, ref_v)
        g, lo, hi = p.vectors(theta)
        res = backend.solve(g, lo, hi)
        if not res.ok:
            continue
        solved += 1
        v = p.constraint_matrix @ res.x
        assert np.all(v >= lo - 1e-6) and np.all(v <= hi + 1e-6)
        active_cases += bool(np.any((v <= lo + 1e-7) | (v >= hi - 1e-7)))
        assert kkt_residual(p, res.x, g, lo, hi) < 1e-5
    assert solved == 20
    assert active_cases >= 5  # the test really exercised active constraints


def test_unconstrained_case_is_a_direct_solve(rng: np.random.Generator) -> None:
    p = MPCProblem(make_config())
    backend = make_backend("piqp", p.hessian, p.constraint_matrix)
    args = random_theta(p, rng)
    args = (args[0] * 0.01, args[0] * 0.01, args[2] * 0.01, args[3] * 0.01)
    g, lo, hi = p.vectors(p.theta(*args))
    big = 1e3  # every row inactive
    res = backend.solve(g, lo - big, hi + big)
    np.testing.assert_allclose(res.x, np.linalg.solve(p.hessian, -g), rtol=1e-6, atol=1e-9)


def test_blocks_are_named_and_weighted_by_name() -> None:
    """Residuals and row groups carry names and equations; weights attach by name."""
    p = MPCProblem(make_config())
    assert [r.name for r in p.residuals] == ["O1x", "O2x", "O3px", "O3cx"] + [
        "O1y",
        "O2y",
        "O3py",
        "O3cy",
    ]
    assert [g.name for g in p.groups] == ["cop", "base_velocity", "base_acceleration", "body"]
    assert all("eq" in r.equation for r in p.residuals) and all(
        "eq" in g.equation for g in p.groups
    )
    # Only alpha2 changes: the Hessian changes by the O2 terms alone, (alpha2' - alpha2) U^T U.
    q = p.reweighted(make_config(alpha2=4.0))
    U = p.prediction.U_pos
    diff = q.hessian - p.hessian
    for a in (0, 1):
        block = p.variables.base(a)
        np.testing.assert_allclose(diff[block, block], U.T @ U, rtol=1e-9, atol=1e-12)
    diff[p.variables.base(0), p.variables.base(0)] = 0.0
    diff[p.variables.base(1), p.variables.base(1)] = 0.0
    np.testing.assert_allclose(diff, 0.0, atol=1e-12)
    one = MPCProblem(make_config("one_mass"))
    assert [r.name for r in one.residuals] == ["O1x", "O2x", "O3px", "O1y", "O2y", "O3py"]


def test_public_entry_points_state_expected_and_given_shapes() -> None:
    from pepper_mpc.errors import ShapeError

    p = MPCProblem(make_config(N=8))
    ok = np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((8, 2)), np.zeros((8, 2))
    with pytest.raises(ShapeError, match=r"ref_pos: expected shape \(8, 2\), got \(2, 8\)"):
        p.theta(ok[0], ok[1], np.zeros((2, 8)), ok[3])
    with pytest.raises(ShapeError, match=r"base0: expected shape \(3, 2\), got \(3,\)"):
        p.theta(np.zeros(3), *ok[1:])
    theta = p.theta(*ok)
    with pytest.raises(ShapeError, match=r"theta: expected shape \(44,\), got \(43,\)"):
        p.vectors(theta[:-1])
    with pytest.raises(ShapeError, match=r"x: expected shape \(32,\), got \(31,\)"):
        p.objective(np.zeros(31), theta)
    with pytest.raises(ShapeError, match=r"yaw: expected shape \(8,\), got \(7,\)"):
        p.turned(np.zeros(7))
    with pytest.raises(ValueError):  # ShapeError is a ValueError too
        p.first_jerks(np.zeros(5))
