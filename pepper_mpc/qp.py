"""The QP of eqs 13-44, assembled in exactly one place.

Decision vector (jerks, m/s^3), named blocks of N samples each:

* 2-mass model: ``X = [C'''x, C'''y, B'''x, B'''y]`` (size 4N; eq 41's working variable);
* 1-mass model: ``X = [B'''x, B'''y]`` (size 2N; c == b, only the base is controlled).

Per-period data is one parameter vector ``theta`` (see :class:`ParameterLayout`): the
initial states ``b_0, c_0`` and the reference ``B_ref, B'_ref`` over the horizon.

Every objective is written as a residual that is affine in ``X`` and ``theta``,
``e = A X + E theta``, so that ``||e||^2 / 2`` has Hessian ``A^T A`` and linear term
``A^T E theta`` (docs/MATH_NOTES.md: safer than transcribing the printed blocks, and it
carries the errata of eqs 11-12, 14 and 24 by construction):

* O1 = ||B' - B'_ref||^2 / 2, with the *velocity* matrices (eq 14's ``U_b`` is a misprint);
* O2 = ||B - B_ref||^2 / 2;
* O3 = zeta_f ||P - B||^2 / 2 + (1 - zeta_f) ||C - B||^2 / 2 (the minus sign of eq 24's
  base rows follows from ``C - B``);
* O4 = ||X||^2 / 2.

Constraints, every row double-sided ``lo <= V X <= hi`` with ``lo, hi = const - F theta``:

* ``cop`` (4N rows): P - B in the octagon D'' in world axes (eqs 28-31);
* ``base_velocity``, ``base_acceleration`` (2N rows each): eqs 32-36;
* ``body`` (2N rows, 2-mass only): C - B in the rectangle H (eqs 37-40); in
  ``follow_path`` yaw mode its rows are turned by the predicted yaw and rebuilt each period.

Every row of V is scaled to unit length (bounds scaled alike): the feasible set is the same,
and solvers' tolerances then act in metres-like units on every row (docs/QP_SOLVERS.md).

What is constant for a configuration (Hessian, V, the matrices that map theta to the linear
term and to the bounds) is built once here; :meth:`MPCProblem.vectors` is the per-period
work: one matrix-vector product.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from .config import Config, WeightsConfig
from .geometry import OCTAGON_NORMALS, octagon_half_widths
from .prediction import CopPrediction, Prediction


@dataclass(frozen=True)
class ParameterLayout:
    """Slices of the per-period parameter vector ``theta``.

    ``theta = [b0x (3), b0y (3), c0x (3), c0y (3), Bref_x (N), Bref_y (N), dBref_x (N),
    dBref_y (N)]``; the states are (position, velocity, acceleration).
    """

    N: int

    @property
    def size(self) -> int:
        return 12 + 4 * self.N

    def base(self, axis: int) -> slice:
        return slice(3 * axis, 3 * axis + 3)

    def body(self, axis: int) -> slice:
        return slice(6 + 3 * axis, 9 + 3 * axis)

    def ref_pos(self, axis: int) -> slice:
        return slice(12 + axis * self.N, 12 + (axis + 1) * self.N)

    def ref_vel(self, axis: int) -> slice:
        return slice(12 + (2 + axis) * self.N, 12 + (3 + axis) * self.N)


@dataclass(frozen=True)
class VariableLayout:
    """Slices of the decision vector X (jerk blocks of N samples)."""

    N: int
    two_mass: bool

    @property
    def size(self) -> int:
        return (4 if self.two_mass else 2) * self.N

    def base(self, axis: int) -> slice:
        offset = 2 if self.two_mass else 0
        return slice((offset + axis) * self.N, (offset + axis + 1) * self.N)

    def body(self, axis: int) -> slice:
        """Body jerk block; in the 1-mass model the body moves with the base."""
        if not self.two_mass:
            return self.base(axis)
        return slice(axis * self.N, (axis + 1) * self.N)


class _Affine:
    """An affine expression ``A X + E theta`` with N rows, built block by block."""

    def __init__(self, N: int, xl: VariableLayout, pl: ParameterLayout) -> None:
        self.A = np.zeros((N, xl.size))
        self.E = np.zeros((N, pl.size))


def _combine(
    a: _Affine,
    b: _Affine,
    sa: np.ndarray | float,
    sb: np.ndarray | float,
    xl: VariableLayout,
    pl: ParameterLayout,
) -> _Affine:
    """Row-wise ``sa * a + sb * b`` (sa, sb scalars or (N,) arrays)."""
    out = _Affine(a.A.shape[0], xl, pl)
    sa = np.asarray(sa, dtype=float).reshape(-1, 1)
    sb = np.asarray(sb, dtype=float).reshape(-1, 1)
    out.A = sa * a.A + sb * b.A
    out.E = sa * a.E + sb * b.E
    return out


def _acceleration_rows(
    base_acc: list[_Affine], lim, xl: VariableLayout, pl: ParameterLayout
) -> list[tuple[_Affine, float]]:
    """Rows bounding B'' (eqs 33, 36): ``box`` (the paper) |B''_x|, |B''_y| <= a; ``polygon``
    the regular polygon of ``acceleration_sides`` (even) sides inscribed in the circle of
    radius a, as ``sides / 2`` double-sided rows ``|n_i . B''| <= a cos(pi / sides)``, n_i at
    angles ``2 pi i / sides`` (a vertex at angle pi / sides, on the circle)."""
    a = lim.base_acceleration
    if lim.acceleration_shape == "box":
        return [(base_acc[0], a), (base_acc[1], a)]
    sides = lim.acceleration_sides
    rows = []
    for i in range(sides // 2):
        angle = 2.0 * math.pi * i / sides
        rows.append(
            (
                _combine(base_acc[0], base_acc[1], math.cos(angle), math.sin(angle), xl, pl),
                a * math.cos(math.pi / sides),
            )
        )
    return rows


class MPCProblem:
    """Everything of the QP that depends only on the configuration.

    Attributes:
        hessian: (n, n) positive definite, ``sum_i alpha_i Q_i``.
        constraint_matrix: (m, n) V with unit-length rows (fixed-yaw rows of H).
        row_groups: name -> slice of the rows of V.
        variables, parameters: the layouts of X and theta.
    """

    def __init__(self, config: Config) -> None:
        c = config.controller
        self.config = config
        self.N = N = c.horizon
        self.T = T = c.period
        self.two_mass = c.model == "two_mass"
        self.variables = xl = VariableLayout(N, self.two_mass)
        self.parameters = pl = ParameterLayout(N)
        pred = Prediction.build(N, T)
        copm = (
            CopPrediction.build(pred, config.robot)
            if self.two_mass
            else CopPrediction.build_one_mass(pred, config.robot)
        )
        self.prediction, self.cop_prediction = pred, copm

        # ---- affine expressions per axis (the whole model lives here) ----
        def expr(x_terms=(), theta_terms=()) -> _Affine:
            """Sum of ``matrix @ X[block]`` and ``matrix @ theta[block]`` terms."""
            e = _Affine(N, xl, pl)
            for block, matrix in x_terms:
                e.A[:, block] += matrix
            for block, matrix in theta_terms:
                e.E[:, block] += matrix
            return e

        base_pos, base_vel, base_acc, body_pos, cop_rel, body_rel, ref_p, ref_v = (
            [],
            [],
            [],
            [],
            [],
            [],
            [],
            [],
        )
        for ax in (0, 1):
            bx, bs = xl.base(ax), pl.base(ax)  # base jerk block, base state in theta
            cx = xl.body(ax)  # the body jerk block (the base's in the 1-mass model)
            cs = pl.body(ax) if self.two_mass else pl.base(ax)
            U, S = pred.U_pos, pred.S_pos
            base_pos.append(expr([(bx, U)], [(bs, S)]))
            base_vel.append(expr([(bx, pred.U_vel)], [(bs, pred.S_vel)]))
            base_acc.append(expr([(bx, pred.U_acc)], [(bs, pred.S_acc)]))
            body_pos.append(expr([(cx, U)], [(cs, S)]))
            # P - B = U_pc C''' + (U_pb - U) B''' + S_pc c0 + (S_pb - S) b0   (eqs 10, 22);
            # in the 1-mass model U_pc = S_pc = 0 and U_pb, S_pb are eq 5's.
            cop_rel.append(
                expr([(bx, copm.U_pb - U), (cx, copm.U_pc)], [(bs, copm.S_pb - S), (cs, copm.S_pc)])
            )
            # C - B = U C''' - U B''' + S c0 - S b0 (eq 37); identically 0 in the 1-mass model.
            body_rel.append(
                expr([(cx, U), (bx, -U)], [(cs, S), (bs, -S)]) if self.two_mass else expr()
            )
            ref_p.append(expr((), [(pl.ref_pos(ax), np.eye(N))]))
            ref_v.append(expr((), [(pl.ref_vel(ax), np.eye(N))]))
        self._base_pos, self._body_pos, self._cop_rel, self._body_rel = (
            base_pos,
            body_pos,
            cop_rel,
            body_rel,
        )

        # ---- objectives: residuals (their weights are applied in _set_objective) ----
        exprs: list[_Affine] = []
        for ax in (0, 1):
            exprs.append(_combine(base_vel[ax], ref_v[ax], 1, -1, xl, pl))
            exprs.append(_combine(base_pos[ax], ref_p[ax], 1, -1, xl, pl))
            exprs.append(cop_rel[ax])
            if self.two_mass:
                exprs.append(body_rel[ax])
        self._residual_exprs = exprs
        n = xl.size

        # ---- constraints ----
        lim, robot = config.limits, config.robot
        half = octagon_half_widths(robot.support_radius)
        groups: list[tuple[str, _Affine, np.ndarray]] = []
        octagon = []
        for k, (nx, ny) in enumerate(OCTAGON_NORMALS):
            octagon.append((_combine(cop_rel[0], cop_rel[1], nx, ny, xl, pl), half[k]))
        groups.append(("cop", *self._rows(octagon)))
        groups.append(
            (
                "base_velocity",
                *self._rows([(base_vel[0], lim.base_velocity), (base_vel[1], lim.base_velocity)]),
            )
        )
        groups.append(("base_acceleration", *self._rows(_acceleration_rows(base_acc, lim, xl, pl))))
        if self.two_mass:
            groups.append(
                (
                    "body",
                    *self._rows(
                        [(body_rel[0], robot.body_reach_x), (body_rel[1], robot.body_reach_y)]
                    ),
                )
            )
        V = np.vstack([g[1][0] for g in groups])
        F = np.vstack([g[1][1] for g in groups])
        bound = np.concatenate([g[2] for g in groups])
        self.row_groups: dict[str, slice] = {}
        start = 0
        for name, (A, _), _b in groups:
            self.row_groups[name] = slice(start, start + A.shape[0])
            start += A.shape[0]
        norms = np.linalg.norm(V, axis=1)
        self.row_scale = 1.0 / np.where(norms > 0, norms, 1.0)
        self.constraint_matrix = np.asfortranarray(V * self.row_scale[:, None])
        self._bound = bound * self.row_scale
        self._neg_bound = -self._bound  # lo = -bound - shift, negated once
        self._bound_map = F * self.row_scale[:, None]
        for a in (
            self.constraint_matrix,
            self._bound,
            self._neg_bound,
            self._bound_map,
            self.row_scale,
        ):
            a.flags.writeable = False
        self._set_objective(config.weights)
        # Per-period constants: the size of X and the indices of the first jerks.
        self._n = n
        self._first_base = np.array([xl.base(0).start, xl.base(1).start])
        self._first_body = np.array([xl.body(0).start, xl.body(1).start])

    def _weighted_residuals(self, w: WeightsConfig) -> list[tuple[float, _Affine]]:
        """(weight, residual) pairs of O1-O3, per axis: O1, O2, O3 CoP, O3 body (2-mass)."""
        per_axis = 4 if self.two_mass else 3
        weights = (w.alpha1, w.alpha2, w.alpha3 * w.zeta_f, w.alpha3 * (1.0 - w.zeta_f))
        return [(weights[k % per_axis], r) for k, r in enumerate(self._residual_exprs)]

    def _set_objective(self, w: WeightsConfig) -> None:
        """Hessian, gradient map and the per-period vector map for weights ``w``."""
        residuals = self._weighted_residuals(w)
        n, pl = self.variables.size, self.parameters
        H = w.alpha4 * np.eye(n)
        G = np.zeros((n, pl.size))
        for weight, r in residuals:
            if weight != 0.0:
                H += weight * r.A.T @ r.A
                G += weight * r.A.T @ r.E
        self.hessian = 0.5 * (H + H.T)
        self.gradient_map = G
        self._residuals = residuals
        # One matrix maps theta to [gradient; scaled F theta]: a period is one mat-vec.
        self._vector_map = np.vstack([G, self._bound_map])
        for a in (self.hessian, self._vector_map):
            a.flags.writeable = False

    def reweighted(self, config: Config) -> MPCProblem:
        """The problem for ``config``, which differs from this one's only in the weights or
        in keys the QP does not read (solver, loop, yaw, sim, path).

        Only the Hessian and the linear-term map are rebuilt: the prediction, the
        constraints and their bounds do not depend on the weights. The result equals
        ``MPCProblem(config)`` bit for bit (the same code computes the objective).

        Raises:
            ValueError: ``config`` changes the model, horizon, period, robot or limits.
        """
        if not self.same_structure(config):
            raise ValueError("reweighted: the new configuration changes more than weights")
        new = copy.copy(self)
        new.config = config
        new._set_objective(config.weights)
        return new

    def same_structure(self, config: Config) -> bool:
        """Whether ``config`` gives this problem's constraints and prediction (everything
        but the weights): same robot, limits, horizon, period and model."""
        a, b = self.config, config
        return (
            a.robot == b.robot
            and a.limits == b.limits
            and a.controller.horizon == b.controller.horizon
            and a.controller.period == b.controller.period
            and a.controller.model == b.controller.model
        )

    @staticmethod
    def _rows(
        items: list[tuple[_Affine, float]],
    ) -> tuple[tuple[np.ndarray, np.ndarray], np.ndarray]:
        A = np.vstack([e.A for e, _ in items])
        E = np.vstack([e.E for e, _ in items])
        bound = np.concatenate([np.full(e.A.shape[0], b) for e, b in items])
        return (A, E), bound

    # ------------------------------------------------------------------ per period

    @property
    def size(self) -> int:
        return self.variables.size

    @property
    def rows(self) -> int:
        return self.constraint_matrix.shape[0]

    def theta(
        self, base0: np.ndarray, body0: np.ndarray, ref_pos: np.ndarray, ref_vel: np.ndarray
    ) -> np.ndarray:
        """Parameter vector from states (3, 2) and the reference over the horizon (N, 2)."""
        return np.concatenate(
            [base0.T.ravel(), body0.T.ravel(), ref_pos.T.ravel(), ref_vel.T.ravel()]
        )

    def vectors(
        self, theta: np.ndarray, vector_map: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Linear term ``g`` (n,) and bounds ``lo, hi`` (m,) for this period.

        ``vector_map`` is the one :meth:`turned` returns in ``follow_path`` yaw mode.
        """
        out = (self._vector_map if vector_map is None else vector_map) @ theta
        n = self._n
        g, shift = out[:n], out[n:]
        return g, self._neg_bound - shift, self._bound - shift

    def turned(self, yaw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Constraint matrix and vector map with H's rows turned by the predicted yaw (N,).

        For ``follow_path`` yaw mode: in the base frame ``R(-yaw_i) (C_i - B_i)`` must lie in
        ``[-k, k]``. Row norms do not change with yaw (the x and y rows act on separate
        blocks with equal norms), so the scale is reused. 1-mass problems have no H rows and
        are returned unchanged.
        """
        if "body" not in self.row_groups:
            return self.constraint_matrix, self._vector_map
        c, s = np.cos(yaw), np.sin(yaw)
        xl, pl = self.variables, self.parameters
        along = _combine(self._body_rel[0], self._body_rel[1], c, s, xl, pl)
        across = _combine(self._body_rel[0], self._body_rel[1], -s, c, xl, pl)
        rows = self.row_groups["body"]
        scale = self.row_scale[rows][:, None]
        V = np.array(self.constraint_matrix, order="F")
        V[rows] = np.vstack([along.A, across.A]) * scale
        vector_map = np.array(self._vector_map)
        n = self.size
        vector_map[n + rows.start : n + rows.stop] = np.vstack([along.E, across.E]) * scale
        return V, vector_map

    # ------------------------------------------------------------------ evaluation

    def objective(self, x: np.ndarray, theta: np.ndarray) -> float:
        """The cost of eq 41 up to a constant: ``x^T H x / 2 + g^T x``."""
        g = self.gradient_map @ theta
        return float(0.5 * x @ self.hessian @ x + g @ x)

    def objective_terms(self, x: np.ndarray, theta: np.ndarray) -> dict[str, float]:
        """Each weighted residual's value ``w ||e||^2 / 2`` plus O4, for inspection."""
        out = {"O4": 0.5 * self.config.weights.alpha4 * float(x @ x)}
        names = ["O1x", "O2x", "O3px", "O3cx", "O1y", "O2y", "O3py", "O3cy"]
        per_axis = 4 if self.two_mass else 3
        for k, (weight, r) in enumerate(self._residuals):
            e = r.A @ x + r.E @ theta
            name = names[(k // per_axis) * 4 + k % per_axis]
            out[name] = 0.5 * weight * float(e @ e)
        return out

    def gradient(self, x: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """Gradient of :meth:`objective`: ``H x + g``."""
        return self.hessian @ x + self.gradient_map @ theta

    def horizon(self, x: np.ndarray, theta: np.ndarray) -> dict[str, np.ndarray]:
        """Predicted base, body and CoP positions (N, 2) from a solution ``x``."""

        def ev(exprs: list[_Affine]) -> np.ndarray:
            return np.stack([e.A @ x + e.E @ theta for e in exprs], axis=1)

        base = ev(self._base_pos)
        return {"base": base, "body": ev(self._body_pos), "cop": base + ev(self._cop_rel)}

    def first_jerks(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Jerk of the first period for the base and the body, each (2,)."""
        # Fancy indexing copies: the same (2,) arrays as picking the block starts one by one.
        return x[self._first_base], x[self._first_body]
