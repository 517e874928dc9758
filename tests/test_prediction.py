"""Prediction matrices (eqs 7-12) against step-by-step rollouts of eq 6."""

from __future__ import annotations

import numpy as np
import pytest

from pepper_mpc.config import RobotConfig
from pepper_mpc.model import cop
from pepper_mpc.prediction import CopPrediction, Prediction

from .helpers import rollout


@pytest.mark.parametrize("N,T", [(1, 0.1), (5, 0.05), (20, 0.1), (37, 0.2)])
def test_matrices_match_rollout(N: int, T: float, rng: np.random.Generator) -> None:
    pred = Prediction.build(N, T)
    for _ in range(5):
        s0 = rng.normal(size=3)
        jerks = rng.normal(size=N) * 10
        states = rollout(s0, jerks, T)
        # Tolerance: round-off, 1e-10 relative to the magnitudes involved.
        np.testing.assert_allclose(
            pred.U_pos @ jerks + pred.S_pos @ s0, states[:, 0], rtol=1e-10, atol=1e-10
        )
        np.testing.assert_allclose(
            pred.U_vel @ jerks + pred.S_vel @ s0, states[:, 1], rtol=1e-10, atol=1e-10
        )
        np.testing.assert_allclose(
            pred.U_acc @ jerks + pred.S_acc @ s0, states[:, 2], rtol=1e-10, atol=1e-10
        )


def test_printed_corner_entries() -> None:
    """The paper's printed last rows: (1 - 3N + 3N^2) T^3/6 and (2N - 1) T^2/2."""
    N, T = 20, 0.1
    pred = Prediction.build(N, T)
    assert pred.U_pos[-1, 0] == pytest.approx((1 - 3 * N + 3 * N * N) * T**3 / 6)
    assert pred.U_vel[-1, 0] == pytest.approx((2 * N - 1) * T**2 / 2)
    assert pred.U_acc[-1, 0] == pytest.approx(T)
    assert np.allclose(np.triu(pred.U_pos, 1), 0.0)


def test_cop_matrices_match_eq4_on_rollouts(rng: np.random.Generator) -> None:
    """Erratum eqs 11-12: the CoP uses the acceleration matrices (eq 4)."""
    robot = RobotConfig()
    N, T = 15, 0.1
    pred = Prediction.build(N, T)
    cp = CopPrediction.build(pred, robot)
    b0, c0 = rng.normal(size=3), rng.normal(size=3)
    jb, jc = rng.normal(size=N), rng.normal(size=N)
    sb, sc = rollout(b0, jb, T), rollout(c0, jc, T)
    expected = cop(sb[:, 0], sb[:, 2], sc[:, 0], sc[:, 2], robot)
    got = cp.U_pb @ jb + cp.U_pc @ jc + cp.S_pb @ b0 + cp.S_pc @ c0
    np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-12)


def test_one_mass_cop_is_eq5_with_combined_height(rng: np.random.Generator) -> None:
    robot = RobotConfig()
    N, T = 10, 0.1
    pred = Prediction.build(N, T)
    cp = CopPrediction.build_one_mass(pred, robot)
    b0, jb = rng.normal(size=3), rng.normal(size=N)
    sb = rollout(b0, jb, T)
    # c == b: eq 4 with both masses on the same trajectory equals eq 5 with h_eff.
    expected = cop(sb[:, 0], sb[:, 2], sb[:, 0], sb[:, 2], robot)
    np.testing.assert_allclose(cp.U_pb @ jb + cp.S_pb @ b0, expected, rtol=1e-10, atol=1e-12)
    h_eff = (16.5 * 0.13 + 13.5 * 0.73) / 30.0
    assert robot.combined_height == pytest.approx(h_eff)
