"""Prediction matrices over the horizon (eqs 7-12), one horizontal axis.

With the jerk ``J = [j_0 .. j_{N-1}]`` (constant over each period) and the state
``s_0 = (x, x', x'')``, the samples ``i = 1..N`` are

    X = U J + S s_0,   X' = U' J + S' s_0,   X'' = U'' J + S'' s_0,

with ``d = i - j >= 0`` (1-based rows i, columns j; zero above the diagonal):

    U[i,j]   = (1 + 3d + 3d^2) T^3 / 6     S[i]   = [1, iT, (iT)^2 / 2]
    U'[i,j]  = (1 + 2d) T^2 / 2            S'[i]  = [0, 1, iT]
    U''[i,j] = T                           S''[i] = [0, 0, 1]

The CoP matrices (eqs 10-12) use the *acceleration* matrices (the paper's ``U_{\\dot b}`` in
eqs 11-12 is a misprint: eq 4 has ``b''`` and ``c''``):

    U_pb = m_b (g U - l U'') / (M g),   U_pc = m_c (g U - h U'') / (M g),  same for S.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import RobotConfig


@dataclass(frozen=True)
class Prediction:
    """Prediction matrices for horizon ``N`` and period ``T`` (s); U are (N, N), S (N, 3)."""

    N: int
    T: float
    U_pos: np.ndarray
    U_vel: np.ndarray
    U_acc: np.ndarray
    S_pos: np.ndarray
    S_vel: np.ndarray
    S_acc: np.ndarray

    @staticmethod
    def build(N: int, T: float) -> Prediction:
        i = np.arange(1, N + 1, dtype=float)[:, None]
        j = np.arange(1, N + 1, dtype=float)[None, :]
        d = i - j
        lower = d >= 0
        U_pos = np.where(lower, (1 + 3 * d + 3 * d * d) * T**3 / 6.0, 0.0)
        U_vel = np.where(lower, (1 + 2 * d) * T**2 / 2.0, 0.0)
        U_acc = np.where(lower, T, 0.0)
        iT = i[:, 0] * T
        ones, zeros = np.ones(N), np.zeros(N)
        S_pos = np.stack([ones, iT, iT * iT / 2.0], axis=1)
        S_vel = np.stack([zeros, ones, iT], axis=1)
        S_acc = np.stack([zeros, zeros, ones], axis=1)
        arrays = (U_pos, U_vel, U_acc, S_pos, S_vel, S_acc)
        for a in arrays:
            a.flags.writeable = False
        return Prediction(N, T, *arrays)


@dataclass(frozen=True)
class CopPrediction:
    """CoP matrices of eqs 10-12: ``P = U_pb J_b + U_pc J_c + S_pb b_0 + S_pc c_0``."""

    U_pb: np.ndarray
    U_pc: np.ndarray
    S_pb: np.ndarray
    S_pc: np.ndarray

    @staticmethod
    def build(pred: Prediction, robot: RobotConfig) -> CopPrediction:
        g, M = robot.gravity, robot.total_mass
        kb = robot.base_mass / (M * g)
        kc = robot.body_mass / (M * g)
        base_h, body_h = robot.base_height, robot.body_height
        return CopPrediction(
            U_pb=kb * (g * pred.U_pos - base_h * pred.U_acc),
            U_pc=kc * (g * pred.U_pos - body_h * pred.U_acc),
            S_pb=kb * (g * pred.S_pos - base_h * pred.S_acc),
            S_pc=kc * (g * pred.S_pos - body_h * pred.S_acc),
        )

    @staticmethod
    def build_one_mass(pred: Prediction, robot: RobotConfig) -> CopPrediction:
        """1-mass model (c == b): ``P = U_p J + S_p b_0`` with the combined height; the body
        blocks are zero."""
        g, h = robot.gravity, robot.combined_height
        U_p = pred.U_pos - (h / g) * pred.U_acc
        S_p = pred.S_pos - (h / g) * pred.S_acc
        return CopPrediction(U_pb=U_p, U_pc=np.zeros_like(U_p), S_pb=S_p, S_pc=np.zeros_like(S_p))
