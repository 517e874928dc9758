"""The QP of eqs 13-44: named objective residuals and constraint row groups, stacked in
exactly one function (:func:`stack`).

Decision vector (jerks, m/s^3), named blocks of N samples each:

* 2-mass model: ``X = [C'''x, C'''y, B'''x, B'''y]`` (size 4N; eq 41's working variable);
* 1-mass model: ``X = [B'''x, B'''y]`` (size 2N; c == b, only the base is controlled).

Per-period data is one parameter vector ``theta`` (see :class:`ParameterLayout`): the
initial states ``b_0, c_0`` and the reference ``B_ref, B'_ref`` over the horizon.

How the QP is built, top-down:

1. :class:`Signals`: the predicted trajectories per axis, each an affine expression
   ``A X + E theta`` (:class:`Affine`) from the prediction matrices of eqs 7-12;
2. :func:`objective_residuals`: O1-O3 as named residuals ``e`` on those signals (pink-style
   tasks); their weights come from the configuration by name, never by position;
3. :func:`constraint_groups`: the three constraint families as named row groups
   ``|rows| <= bound``;
4. :func:`stack`: the one function that stacks them into eq 41-44's QP. A residual weighted
   ``w`` adds ``w A^T A`` to the Hessian and ``w A^T E`` to the linear-term map: safer than
   transcribing the printed blocks, and it carries the errata of eqs 11-12, 14 and 24 by
   construction (docs/MATH_NOTES.md):

   * O1 = ||B' - B'_ref||^2 / 2 with the *velocity* matrices (eq 14's ``U_b`` is a misprint);
   * O2 = ||B - B_ref||^2 / 2;
   * O3 = zeta_f ||P - B||^2 / 2 + (1 - zeta_f) ||C - B||^2 / 2 (the minus sign of eq 24's
     base rows follows from ``C - B``);
   * O4 = ||X||^2 / 2.

Constraints, every row double-sided ``lo <= V X <= hi`` with ``lo, hi = -+bound - F theta``:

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
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .config import Config, WeightsConfig
from .errors import ShapeError
from .geometry import OCTAGON_NORMALS, octagon_half_widths
from .prediction import CopPrediction, Prediction

AXES = "xy"


def check_shape(name: str, array: np.ndarray, expected: tuple[int, ...]) -> None:
    """Raise :class:`ShapeError` naming ``name``, the expected and the given shape."""
    shape = np.shape(array)
    if shape != expected:
        raise ShapeError(f"{name}: expected shape {expected}, got {shape}")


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


# ----------------------------------------------------------------------------- blocks


@dataclass(frozen=True)
class Affine:
    """An affine expression ``A x + E theta`` (one row per sample): ``A`` (rows, variables),
    ``E`` (rows, theta). Dense arrays here; the sparse form (``sparse.py``) uses scipy
    sparse arrays, which the same operations accept."""

    A: np.ndarray
    E: np.ndarray

    def at(self, x: np.ndarray, theta: np.ndarray) -> np.ndarray:
        return self.A @ x + self.E @ theta


def combine(a: Affine, b: Affine, sa: np.ndarray | float, sb: np.ndarray | float) -> Affine:
    """Row-wise ``sa * a + sb * b`` (sa, sb scalars or (rows,) arrays)."""
    sa = np.asarray(sa, dtype=float).reshape(-1, 1)
    sb = np.asarray(sb, dtype=float).reshape(-1, 1)
    return Affine(a.A * sa + b.A * sb, a.E * sa + b.E * sb)


@dataclass(frozen=True)
class Signals:
    """The predicted trajectories that objectives and constraints are written on.

    Each field holds the x and y expressions, each (N rows) an :class:`Affine` in the
    decision vector and theta. Positions in m, velocities in m/s, accelerations in m/s^2.
    """

    base_position: tuple[Affine, Affine]  # B (eq 7)
    base_velocity: tuple[Affine, Affine]  # B' (eq 8)
    base_acceleration: tuple[Affine, Affine]  # B'' (eq 9)
    body_position: tuple[Affine, Affine]  # C; equals B in the 1-mass model
    cop_offset: tuple[Affine, Affine]  # P - B (eqs 10-12, 22)
    body_offset: tuple[Affine, Affine]  # C - B (eq 37); zero rows in the 1-mass model
    reference_position: tuple[Affine, Affine]  # B_ref, from theta
    reference_velocity: tuple[Affine, Affine]  # B'_ref, from theta


def condensed_signals(
    pred: Prediction, copm: CopPrediction, xl: VariableLayout, pl: ParameterLayout
) -> Signals:
    """The signals of the condensed QP: every trajectory through eqs 7-12 (X = jerks)."""
    N = pred.N

    def expr(x_terms=(), theta_terms=()) -> Affine:
        """Sum of ``matrix @ X[block]`` and ``matrix @ theta[block]`` terms."""
        A, E = np.zeros((N, xl.size)), np.zeros((N, pl.size))
        for block, matrix in x_terms:
            A[:, block] += matrix
        for block, matrix in theta_terms:
            E[:, block] += matrix
        return Affine(A, E)

    fields: dict[str, list[Affine]] = {name: [] for name in Signals.__dataclass_fields__}
    for ax in (0, 1):
        bx, bs = xl.base(ax), pl.base(ax)  # base jerk block, base state in theta
        cx = xl.body(ax)  # the body jerk block (the base's in the 1-mass model)
        cs = pl.body(ax) if xl.two_mass else pl.base(ax)
        U, S = pred.U_pos, pred.S_pos
        fields["base_position"].append(expr([(bx, U)], [(bs, S)]))
        fields["base_velocity"].append(expr([(bx, pred.U_vel)], [(bs, pred.S_vel)]))
        fields["base_acceleration"].append(expr([(bx, pred.U_acc)], [(bs, pred.S_acc)]))
        fields["body_position"].append(expr([(cx, U)], [(cs, S)]))
        # P - B = U_pc C''' + (U_pb - U) B''' + S_pc c0 + (S_pb - S) b0   (eqs 10, 22);
        # in the 1-mass model U_pc = S_pc = 0 and U_pb, S_pb are eq 5's.
        fields["cop_offset"].append(
            expr([(bx, copm.U_pb - U), (cx, copm.U_pc)], [(bs, copm.S_pb - S), (cs, copm.S_pc)])
        )
        # C - B = U C''' - U B''' + S c0 - S b0 (eq 37); identically 0 in the 1-mass model.
        fields["body_offset"].append(
            expr([(cx, U), (bx, -U)], [(cs, S), (bs, -S)]) if xl.two_mass else expr()
        )
        fields["reference_position"].append(expr((), [(pl.ref_pos(ax), np.eye(N))]))
        fields["reference_velocity"].append(expr((), [(pl.ref_vel(ax), np.eye(N))]))
    return Signals(**{name: tuple(pair) for name, pair in fields.items()})


#: The weight of each objective residual, by name (eq 41; zeta_f mixes O3, eq 17).
OBJECTIVE_WEIGHTS: dict[str, Callable[[WeightsConfig], float]] = {
    "O1": lambda w: w.alpha1,
    "O2": lambda w: w.alpha2,
    "O3p": lambda w: w.alpha3 * w.zeta_f,
    "O3c": lambda w: w.alpha3 * (1.0 - w.zeta_f),
}


@dataclass(frozen=True)
class Residual:
    """One weighted objective term ``weight ||e||^2 / 2`` on one axis.

    Attributes:
        objective: ``O1``, ``O2``, ``O3p`` (CoP part of O3) or ``O3c`` (body part of O3),
            a key of :data:`OBJECTIVE_WEIGHTS`.
        axis: 0 (x) or 1 (y).
        equation: where the paper writes it.
        residual: ``e`` (N rows).
    """

    objective: str
    axis: int
    equation: str
    residual: Affine

    @property
    def name(self) -> str:
        return self.objective + AXES[self.axis]

    def weight(self, weights: WeightsConfig) -> float:
        return OBJECTIVE_WEIGHTS[self.objective](weights)


@dataclass(frozen=True)
class RowGroup:
    """One constraint family: ``-bound_k <= rows_k <= bound_k`` for each of its row blocks.

    Attributes:
        name: ``cop``, ``base_velocity``, ``base_acceleration`` or ``body``.
        equation: where the paper writes it.
        blocks: (rows, bound) pairs: N unscaled rows and their half width (m, m/s or m/s^2).
    """

    name: str
    equation: str
    blocks: tuple[tuple[Affine, float], ...]

    @property
    def size(self) -> int:
        return sum(rows.A.shape[0] for rows, _ in self.blocks)

    def bound(self) -> np.ndarray:
        """(size,) half widths, row by row."""
        return np.concatenate([np.full(rows.A.shape[0], b) for rows, b in self.blocks])


def objective_residuals(s: Signals, two_mass: bool) -> list[Residual]:
    """O1-O3 as named residuals, x axis first (the order their Hessian terms are summed).

    O4 (eqs 25-26, ``||X||^2 / 2``) has the decision vector itself as residual: :func:`stack`
    adds it as ``alpha_4 I``.
    """
    out: list[Residual] = []
    for ax in (0, 1):
        out.append(
            Residual(
                "O1",
                ax,
                "eqs 13-15: B' - B'_ref, velocity matrices (eq 14 erratum)",
                combine(s.base_velocity[ax], s.reference_velocity[ax], 1, -1),
            )
        )
        out.append(
            Residual(
                "O2",
                ax,
                "eq 16: B - B_ref",
                combine(s.base_position[ax], s.reference_position[ax], 1, -1),
            )
        )
        out.append(Residual("O3p", ax, "eqs 17-22: P - B (eqs 11-12 erratum)", s.cop_offset[ax]))
        if two_mass:
            out.append(
                Residual("O3c", ax, "eqs 17, 23-24: C - B (eq 24 erratum)", s.body_offset[ax])
            )
    return out


def acceleration_blocks(s: Signals, config: Config) -> tuple[tuple[Affine, float], ...]:
    """Rows bounding B'' (eqs 33, 36): ``box`` (the paper) |B''_x|, |B''_y| <= a; ``polygon``
    the regular polygon of ``acceleration_sides`` (even) sides inscribed in the circle of
    radius a, as ``sides / 2`` double-sided rows ``|n_i . B''| <= a cos(pi / sides)``, n_i at
    angles ``2 pi i / sides`` (a vertex at angle pi / sides, on the circle)."""
    lim = config.limits
    a = lim.base_acceleration
    if lim.acceleration_shape == "box":
        return tuple((s.base_acceleration[ax], a) for ax in (0, 1))
    sides = lim.acceleration_sides
    rows = []
    for i in range(sides // 2):
        angle = 2.0 * math.pi * i / sides
        rows.append(
            (
                combine(
                    s.base_acceleration[0], s.base_acceleration[1], math.cos(angle), math.sin(angle)
                ),
                a * math.cos(math.pi / sides),
            )
        )
    return tuple(rows)


def constraint_groups(s: Signals, config: Config) -> list[RowGroup]:
    """The three constraint families (eqs 27-40) as named row groups, in row order."""
    lim, robot = config.limits, config.robot
    half = octagon_half_widths(robot.support_radius)

    octagon = tuple(
        (combine(s.cop_offset[0], s.cop_offset[1], nx, ny), half[k])
        for k, (nx, ny) in enumerate(OCTAGON_NORMALS)
    )
    groups = [
        RowGroup("cop", "eqs 27-31, 42 (V_1): P - B in the octagon D'' (world axes)", octagon),
        RowGroup(
            "base_velocity",
            "eqs 32, 34-36, 43 (V_2): |B'| <= v_max per axis",
            tuple((s.base_velocity[ax], lim.base_velocity) for ax in (0, 1)),
        ),
        RowGroup(
            "base_acceleration",
            "eqs 33-36, 43 (V_2): |B''| <= a_max per axis (box) or in a polygon",
            acceleration_blocks(s, config),
        ),
    ]
    if config.controller.model == "two_mass":
        reach = (robot.body_reach_x, robot.body_reach_y)
        groups.append(
            RowGroup(
                "body",
                "eqs 37-40, 44 (V_3): C - B in the rectangle H",
                tuple((s.body_offset[ax], reach[ax]) for ax in (0, 1)),
            )
        )
    return groups


def group_slices(groups: list[RowGroup]) -> dict[str, slice]:
    """Name -> slice of the stacked rows, groups in order."""
    out: dict[str, slice] = {}
    start = 0
    for g in groups:
        out[g.name] = slice(start, start + g.size)
        start += g.size
    return out


@dataclass(frozen=True)
class StackedQP:
    """Eqs 41-44 as arrays: ``min x^T H x / 2 + (G theta)^T x`` s.t.
    ``-bound - F theta <= V x <= bound - F theta`` (rows of V of unit length).

    Attributes:
        hessian: (n, n) ``alpha_4 I + sum_r w_r A_r^T A_r``, symmetrised.
        gradient_map: (n, theta) G, ``sum_r w_r A_r^T E_r``.
        constraint_matrix: (m, n) V, Fortran order.
        bound_map: (m, theta) F, scaled like V.
        bound: (m,) half widths, scaled like V.
        row_scale: (m,) 1 / norm of each unscaled row.
        row_groups: name -> slice of the rows of V.
    """

    hessian: np.ndarray
    gradient_map: np.ndarray
    constraint_matrix: np.ndarray
    bound_map: np.ndarray
    bound: np.ndarray
    row_scale: np.ndarray
    row_groups: dict[str, slice]


def stack(
    residuals: list[Residual], groups: list[RowGroup], weights: WeightsConfig, n: int
) -> StackedQP:
    """The one place the blocks become the QP (eqs 41-44), for ``n`` decision variables."""
    # Objective (eq 41): O4 = ||X||^2 / 2 (eqs 25-26) is alpha_4 I; then each residual.
    theta_size = residuals[0].residual.E.shape[1]
    H = weights.alpha4 * np.eye(n)
    G = np.zeros((n, theta_size))
    for r in residuals:
        weight = r.weight(weights)
        if weight != 0.0:
            A, E = r.residual.A, r.residual.E
            H += weight * A.T @ A
            G += weight * A.T @ E
    # Constraints (eqs 42-44: V_1 cop, V_2 base velocity and acceleration, V_3 body): the
    # groups in order, every row scaled to unit length.
    V = np.vstack([rows.A for g in groups for rows, _ in g.blocks])
    F = np.vstack([rows.E for g in groups for rows, _ in g.blocks])
    bound = np.concatenate([g.bound() for g in groups])
    row_groups = group_slices(groups)
    norms = np.linalg.norm(V, axis=1)
    row_scale = 1.0 / np.where(norms > 0, norms, 1.0)
    out = StackedQP(
        hessian=0.5 * (H + H.T),
        gradient_map=G,
        constraint_matrix=np.asfortranarray(V * row_scale[:, None]),
        bound_map=F * row_scale[:, None],
        bound=bound * row_scale,
        row_scale=row_scale,
        row_groups=row_groups,
    )
    for a in (out.hessian, out.constraint_matrix, out.bound_map, out.bound, out.row_scale):
        a.flags.writeable = False
    return out


# ----------------------------------------------------------------------------- the problem


class ProblemLayout:
    """What both forms of the QP share: the configuration, the layouts of X and theta,
    and the per-period entry points that only read them (``theta``, ``first_jerks``).

    Attributes:
        config: the configuration the problem was built for.
        N, T: horizon (samples) and period (s).
        two_mass: the 2-mass model (else the 1-mass model, c == b).
        variables, parameters: the layouts of X (jerks) and theta.
    """

    #: ``dense`` (condensed, this module) or ``sparse`` (lifted, ``sparse.py``).
    formulation = "dense"

    def __init__(self, config: Config) -> None:
        c = config.controller
        self.config = config
        self.N = N = c.horizon
        self.T = c.period
        self.two_mass = c.model == "two_mass"
        self.variables = xl = VariableLayout(N, self.two_mass)
        self.parameters = ParameterLayout(N)
        # Per-period constants: the size of X and the indices of the first jerks.
        self._n = xl.size
        self._first_base = np.array([xl.base(0).start, xl.base(1).start])
        self._first_body = np.array([xl.body(0).start, xl.body(1).start])

    @property
    def size(self) -> int:
        """n, the number of jerks in X."""
        return self.variables.size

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

    def theta(
        self, base0: np.ndarray, body0: np.ndarray, ref_pos: np.ndarray, ref_vel: np.ndarray
    ) -> np.ndarray:
        """Parameter vector from states (3, 2) and the reference over the horizon (N, 2)."""
        check_shape("theta: base0", base0, (3, 2))
        check_shape("theta: body0", body0, (3, 2))
        check_shape("theta: ref_pos", ref_pos, (self.N, 2))
        check_shape("theta: ref_vel", ref_vel, (self.N, 2))
        return np.concatenate(
            [base0.T.ravel(), body0.T.ravel(), ref_pos.T.ravel(), ref_vel.T.ravel()]
        )

    def check_theta(self, where: str, theta: np.ndarray) -> None:
        check_shape(f"{where}: theta", theta, (self.parameters.size,))

    def check_x_theta(self, where: str, x: np.ndarray, theta: np.ndarray) -> None:
        check_shape(f"{where}: x", x, (self.size,))
        self.check_theta(where, theta)

    def first_jerks(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Jerk of the first period for the base and the body, each (2,)."""
        check_shape("first_jerks: x", x, (self.size,))
        # Fancy indexing copies: the same (2,) arrays as picking the block starts one by one.
        return x[self._first_base], x[self._first_body]


class MPCProblem(ProblemLayout):
    """Everything of the QP that depends only on the configuration.

    Attributes:
        hessian: (n, n) positive definite, ``sum_i alpha_i Q_i``.
        gradient_map: (n, theta) the linear term is ``gradient_map @ theta``.
        constraint_matrix: (m, n) V with unit-length rows (fixed-yaw rows of H).
        row_groups: name -> slice of the rows of V.
        row_scale: (m,) the factor each row was scaled by.
        signals, residuals, groups: the named blocks the QP was stacked from.
        variables, parameters: the layouts of X and theta.
    """

    def __init__(self, config: Config) -> None:
        super().__init__(config)
        xl, pl = self.variables, self.parameters
        pred = Prediction.build(self.N, self.T)
        copm = (
            CopPrediction.build(pred, config.robot)
            if self.two_mass
            else CopPrediction.build_one_mass(pred, config.robot)
        )
        self.prediction, self.cop_prediction = pred, copm
        self.signals = condensed_signals(pred, copm, xl, pl)
        self.residuals = objective_residuals(self.signals, self.two_mass)
        self.groups = constraint_groups(self.signals, config)
        self._set_objective(config.weights)

    def _set_objective(self, w: WeightsConfig) -> None:
        """Stack the blocks for weights ``w`` (:func:`stack`) and keep what a period reads."""
        qp = stack(self.residuals, self.groups, w, self.variables.size)
        self.hessian = qp.hessian
        self.gradient_map = qp.gradient_map
        self.constraint_matrix = qp.constraint_matrix
        self.row_groups = qp.row_groups
        self.row_scale = qp.row_scale
        self._bound = qp.bound
        self._neg_bound = -qp.bound  # lo = -bound - shift, negated once
        self._neg_bound.flags.writeable = False
        self._bound_map = qp.bound_map
        # One matrix maps theta to [gradient; scaled F theta]: a period is one mat-vec.
        self._vector_map = np.vstack([qp.gradient_map, qp.bound_map])
        self._vector_map.flags.writeable = False

    def reweighted(self, config: Config) -> MPCProblem:
        """The problem for ``config``, which differs from this one's only in the weights or
        in keys the QP does not read (solver, formulation, loop, yaw, sim, path).

        The prediction and the named blocks are reused; only the stacking is redone. The
        result equals ``MPCProblem(config)`` bit for bit (the same function stacks).

        Raises:
            ValueError: ``config`` changes the model, horizon, period, robot or limits.
        """
        if not self.same_structure(config):
            raise ValueError("reweighted: the new configuration changes more than weights")
        new = copy.copy(self)
        new.config = config
        new._set_objective(config.weights)
        return new

    # ------------------------------------------------------------------ per period

    @property
    def rows(self) -> int:
        return self.constraint_matrix.shape[0]

    def vectors(
        self, theta: np.ndarray, vector_map: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Linear term ``g`` (n,) and bounds ``lo, hi`` (m,) for this period.

        ``vector_map`` is the one :meth:`turned` returns in ``follow_path`` yaw mode.
        """
        self.check_theta("vectors", theta)
        vmap = self._vector_map if vector_map is None else vector_map
        check_shape("vectors: vector_map", vmap, self._vector_map.shape)
        out = vmap @ theta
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
        check_shape("turned: yaw", yaw, (self.N,))
        if "body" not in self.row_groups:
            return self.constraint_matrix, self._vector_map
        c, s = np.cos(yaw), np.sin(yaw)
        offset = self.signals.body_offset
        along = combine(offset[0], offset[1], c, s)
        across = combine(offset[0], offset[1], -s, c)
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
        self.check_x_theta("objective", x, theta)
        g = self.gradient_map @ theta
        return float(0.5 * x @ self.hessian @ x + g @ x)

    def objective_terms(self, x: np.ndarray, theta: np.ndarray) -> dict[str, float]:
        """Each weighted residual's value ``w ||e||^2 / 2`` (by name: ``O1x`` ...) plus O4."""
        self.check_x_theta("objective_terms", x, theta)
        w = self.config.weights
        out = {"O4": 0.5 * w.alpha4 * float(x @ x)}
        for r in self.residuals:
            e = r.residual.at(x, theta)
            out[r.name] = 0.5 * r.weight(w) * float(e @ e)
        return out

    def gradient(self, x: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """Gradient of :meth:`objective`: ``H x + g``."""
        self.check_x_theta("gradient", x, theta)
        return self.hessian @ x + self.gradient_map @ theta

    def horizon(self, x: np.ndarray, theta: np.ndarray) -> dict[str, np.ndarray]:
        """Predicted base, body and CoP positions (N, 2) from a solution ``x``."""
        self.check_x_theta("horizon", x, theta)

        def ev(pair: tuple[Affine, Affine]) -> np.ndarray:
            return np.stack([e.at(x, theta) for e in pair], axis=1)

        base = ev(self.signals.base_position)
        return {
            "base": base,
            "body": ev(self.signals.body_position),
            "cop": base + ev(self.signals.cop_offset),
        }
