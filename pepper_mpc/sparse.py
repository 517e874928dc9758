"""The same QP in sparse (lifted) form: jerks *and* states as variables (issue 15).

The condensed QP of ``qp.py`` eliminates the states through eqs 7-12, which makes its
Hessian and constraint matrix dense: an interior-point step costs O(N^3). Here the states
of b and c over the horizon stay variables and the dynamics of eq 6 become equality
constraints. The QP is larger (16N variables in the 2-mass model instead of 4N) but
banded, and piqp's sparse interior point (``piqp.SparseSolver``, a sparse LDL^T of the
KKT system) then does work proportional to N.

Decision vector ``z = [X; S]``:

* ``X``: the jerks, exactly ``qp.VariableLayout`` (so ``z[:n]`` is the condensed form's
  decision vector and everything downstream reads the same jerks);
* ``S``: per jerk block (C x, C y, B x, B y in the 2-mass model; B x, B y in the 1-mass
  model), 3N states: positions of samples 1..N, then velocities, then accelerations.

Dynamics (eq 6), per block and sample ``i = 1..N``: ``s_i - A s_{i-1} - B j_{i-1} = 0``
with ``s_0`` from theta: ``Aeq z = Deq theta``.

The objectives and the three constraint families are *the same named blocks*
(``qp.objective_residuals``, ``qp.constraint_groups``) written on the lifted signals
(:func:`lifted_signals`: selections of state variables instead of prediction matrices), so
the optimum is the condensed QP's, and the errata of eqs 11-12 (accelerations in the CoP),
14 (velocities in O1) and 24 (the sign of ``C - B``) hold by construction here too: the
CoP is eq 4 on the state variables, O1 reads the velocity states, O3's body term is
``C - B`` itself.

Built once per configuration (:class:`SparseProblem`): the Hessian, the constraint and
equality matrices, the maps from theta to the linear term and the equality right-hand
side, and a sparse LU factor of the equality-constrained KKT matrix (the exact
unconstrained optimum of the shortcut and of the ``fallback_unconstrained`` step, O(N) per
period). The bounds do not depend on theta in this form (every row is on states), so a
period updates only ``c`` and ``b``: two sparse mat-vecs.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .config import Config, WeightsConfig
from .model import transition
from .qp import (
    Affine,
    ParameterLayout,
    ProblemLayout,
    Residual,
    RowGroup,
    Signals,
    VariableLayout,
    constraint_groups,
    group_slices,
    objective_residuals,
)

#: Smallest horizon from which ``controller.formulation = auto`` picks the sparse form with
#: piqp (measured with ``pepper-mpc bench``: see the README's horizon table).
AUTO_SPARSE_FROM = 21


def resolved_formulation(config: Config) -> str:
    """``dense`` or ``sparse``: what ``controller.formulation`` means for ``config``.

    ``auto`` picks the sparse form with piqp from N = :data:`AUTO_SPARSE_FROM` on. daqp is
    a dense active-set solver: it always gets the condensed QP.
    """
    c = config.controller
    if c.solver != "piqp":
        return "dense"
    if c.formulation == "auto":
        return "sparse" if c.horizon >= AUTO_SPARSE_FROM else "dense"
    return c.formulation


@dataclass(frozen=True)
class StateLayout:
    """Indices of the state variables in ``z = [X; S]``.

    Attributes:
        jerks: the jerk layout ``X`` (``qp.VariableLayout``).
    """

    jerks: VariableLayout

    @property
    def N(self) -> int:
        return self.jerks.N

    @property
    def blocks(self) -> int:
        """Jerk blocks: 4 (C x, C y, B x, B y) or 2 (B x, B y)."""
        return self.jerks.size // self.N

    @property
    def size(self) -> int:
        return 4 * self.jerks.size  # per block: N jerks + 3N states

    def state(self, block: int, derivative: int) -> np.ndarray:
        """(N,) indices of samples 1..N of ``derivative`` (0 position, 1 velocity, 2
        acceleration) of jerk block ``block``."""
        N = self.N
        start = self.jerks.size + 3 * N * block + N * derivative
        return np.arange(start, start + N)

    def stages(self) -> np.ndarray:
        """The variables stage by stage (jerks of sample k, then the states they lead to),
        for the multistage KKT solver: position -> index in z."""
        order = []
        for k in range(self.N):
            order += [block * self.N + k for block in range(self.blocks)]
            order += [self.state(b, d)[k] for b in range(self.blocks) for d in range(3)]
        return np.array(order)

    def base_block(self, axis: int) -> int:
        return self.jerks.base(axis).start // self.N

    def body_block(self, axis: int) -> int:
        return self.jerks.body(axis).start // self.N


def lifted_signals(config: Config, sl: StateLayout, pl: ParameterLayout) -> Signals:
    """The trajectories as selections of state variables (scipy sparse ``Affine``s)."""
    N, nz, nt = sl.N, sl.size, pl.size
    robot = config.robot
    rows = np.arange(N)

    def select(indices: np.ndarray, size: int) -> sp.csr_array:
        return sp.csr_array((np.ones(N), (rows, indices)), shape=(N, size))

    def states(terms: list[tuple[float, int, int]]) -> Affine:
        """``sum coefficient * state(block, derivative)``, no theta."""
        A = sp.csr_array((N, nz))
        for coefficient, block, derivative in terms:
            A = A + coefficient * select(sl.state(block, derivative), nz)
        return Affine(sp.csr_array(A), sp.csr_array((N, nt)))

    def reference(indices: slice) -> Affine:
        return Affine(sp.csr_array((N, nz)), select(np.arange(nt)[indices], nt))

    fields: dict[str, list[Affine]] = {name: [] for name in Signals.__dataclass_fields__}
    g, M = robot.gravity, robot.total_mass
    two_mass = sl.jerks.two_mass
    for ax in (0, 1):
        b, c = sl.base_block(ax), sl.body_block(ax)
        fields["base_position"].append(states([(1.0, b, 0)]))
        fields["base_velocity"].append(states([(1.0, b, 1)]))
        fields["base_acceleration"].append(states([(1.0, b, 2)]))
        fields["body_position"].append(states([(1.0, c, 0)]))
        if two_mass:
            # P - B from eq 4 on the states (accelerations: the eqs 11-12 erratum).
            kb, kc = robot.base_mass / (M * g), robot.body_mass / (M * g)
            cop = [
                (kb * g - 1.0, b, 0),
                (-kb * robot.base_height, b, 2),
                (kc * g, c, 0),
                (-kc * robot.body_height, c, 2),
            ]
            body = [(1.0, c, 0), (-1.0, b, 0)]
        else:
            # eq 5: P - B = -h_eff B'' / g with the combined height; C == B.
            cop = [(-robot.combined_height / g, b, 2)]
            body = []
        fields["cop_offset"].append(states(cop))
        fields["body_offset"].append(states(body))
        fields["reference_position"].append(reference(pl.ref_pos(ax)))
        fields["reference_velocity"].append(reference(pl.ref_vel(ax)))
    return Signals(**{name: tuple(pair) for name, pair in fields.items()})


def dynamics(
    config: Config, sl: StateLayout, pl: ParameterLayout
) -> tuple[sp.csc_array, sp.csr_array]:
    """Eq 6 over the horizon as ``Aeq z = Deq theta`` (3N rows per jerk block)."""
    N, T = sl.N, config.controller.period
    A, B = transition(T)
    xl = sl.jerks
    two_mass = xl.two_mass
    r, c, v = [], [], []  # Aeq entries
    dr, dc, dv = [], [], []  # Deq entries
    row = 0
    for block in range(sl.blocks):
        axis = block % 2
        is_body = two_mass and block < 2
        s0 = pl.body(axis) if is_body else pl.base(axis)
        jerk0 = block * N
        idx = [sl.state(block, d) for d in range(3)]
        for i in range(N):
            for d in range(3):
                # s_i[d] - sum_e A[d, e] s_{i-1}[e] - B[d] j_{i-1} = 0
                r.append(row), c.append(idx[d][i]), v.append(1.0)
                r.append(row), c.append(jerk0 + i), v.append(-B[d])
                for e in range(3):
                    if A[d, e] == 0.0:
                        continue
                    if i == 0:
                        dr.append(row), dc.append(s0.start + e), dv.append(A[d, e])
                    else:
                        r.append(row), c.append(idx[e][i - 1]), v.append(-A[d, e])
                row += 1
    Aeq = sp.csc_array((v, (r, c)), shape=(row, sl.size))
    Deq = sp.csr_array((dv, (dr, dc)), shape=(row, pl.size))
    return Aeq, Deq


@dataclass(frozen=True)
class SparseStacked:
    """The lifted QP: ``min z^T P z / 2 + (Gm theta)^T z`` s.t. ``Aeq z = Deq theta``,
    ``-bound - F theta <= V z <= bound - F theta`` (rows of V of unit length).

    All matrices are scipy sparse, CSC where a solver reads them.
    """

    hessian: sp.csc_array  # (nz, nz), full symmetric
    gradient_map: sp.csr_array  # (nz, theta)
    constraint_matrix: sp.csc_array  # (m, nz)
    bound_map: sp.csr_array  # (m, theta), scaled like V
    bound: np.ndarray  # (m,)
    row_scale: np.ndarray  # (m,)
    row_groups: dict[str, slice]


def stack_lifted(
    residuals: list[Residual], groups: list[RowGroup], weights: WeightsConfig, sl: StateLayout
) -> SparseStacked:
    """The lifted form of ``qp.stack``: the same blocks, in the same roles."""
    nz = sl.size
    # O4 = ||X||^2 / 2 on the jerks only (eqs 25-26); then each weighted residual.
    jerk_mask = np.zeros(nz)
    jerk_mask[: sl.jerks.size] = 1.0
    H = sp.csc_array(sp.diags_array(weights.alpha4 * jerk_mask))
    G = sp.csr_array((nz, residuals[0].residual.E.shape[1]))
    for r in residuals:
        weight = r.weight(weights)
        if weight != 0.0:
            A, E = sp.csr_array(r.residual.A), sp.csr_array(r.residual.E)
            H = H + weight * (A.T @ A)
            G = G + weight * (A.T @ E)
    V = sp.vstack([sp.csr_array(rows.A) for g in groups for rows, _ in g.blocks], format="csr")
    F = sp.vstack([sp.csr_array(rows.E) for g in groups for rows, _ in g.blocks], format="csr")
    bound = np.concatenate([g.bound() for g in groups])
    norms = np.sqrt(np.asarray(V.multiply(V).sum(axis=1)).ravel())
    row_scale = 1.0 / np.where(norms > 0, norms, 1.0)
    scale = sp.diags_array(row_scale)
    return SparseStacked(
        hessian=sp.csc_array(H),
        gradient_map=sp.csr_array(G),
        constraint_matrix=sp.csc_array(scale @ V),
        bound_map=sp.csr_array(scale @ F),
        bound=bound * row_scale,
        row_scale=row_scale,
        row_groups=group_slices(groups),
    )


class SparseProblem(ProblemLayout):
    """Everything of the lifted QP that depends only on the configuration.

    Public interface of ``qp.MPCProblem`` where the controller, the runner and the app read
    it (``theta``, ``first_jerks``, ``horizon``, ``size``, ``same_structure``,
    ``reweighted``); ``x`` is always the jerks (n,), ``z`` the lifted vector.

    Attributes:
        states: the layout of ``z``.
        stacked: the lifted QP (:class:`SparseStacked`).
        equality_matrix, equality_map: ``Aeq`` and ``Deq`` of eq 6.
    """

    formulation = "sparse"

    def __init__(self, config: Config) -> None:
        super().__init__(config)
        self.states = sl = StateLayout(self.variables)
        self.signals = lifted_signals(config, sl, self.parameters)
        self.residuals = objective_residuals(self.signals, self.two_mass)
        self.groups = constraint_groups(self.signals, config)
        self.equality_matrix, self.equality_map = dynamics(config, sl, self.parameters)
        # States from jerks (for horizon()): Aeq's state columns are square and unit
        # lower-triangular in time, factorised once.
        n = self.size
        self._state_factor = spla.splu(sp.csc_array(self.equality_matrix[:, n:]))
        self._jerk_columns = sp.csr_array(self.equality_matrix[:, :n])
        self._set_objective(config.weights)

    def _set_objective(self, w: WeightsConfig) -> None:
        self.stacked = s = stack_lifted(self.residuals, self.groups, w, self.states)
        self.hessian = s.hessian
        self.constraint_matrix = s.constraint_matrix
        self.row_groups = s.row_groups
        # The exact unconstrained optimum: KKT of min z'Pz/2 + c'z s.t. Aeq z = b.
        E = self.equality_matrix
        kkt = sp.block_array([[s.hessian, E.T], [E, None]], format="csc")
        self._kkt = spla.splu(kkt)

    def reweighted(self, config: Config) -> SparseProblem:
        """The problem for ``config`` (new weights only): signals, blocks, dynamics and the
        state factor are reused; the stacking and the KKT factor are redone.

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
        """m, the inequality rows (the condensed QP's, on the states)."""
        return self.constraint_matrix.shape[0]

    @property
    def lifted_size(self) -> int:
        return self.states.size

    def vectors(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Linear term ``c`` (nz,) and equality right-hand side ``b`` for this period."""
        self.check_theta("vectors", theta)
        return self.stacked.gradient_map @ theta, self.equality_map @ theta

    def bounds(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``lo, hi`` (m,) of the inequality rows (constant: no row reads theta)."""
        shift = self.stacked.bound_map @ theta
        return -self.stacked.bound - shift, self.stacked.bound - shift

    def unconstrained(self, c: np.ndarray, b: np.ndarray) -> np.ndarray:
        """The optimum without inequality rows (z, (nz,)): one solve with the KKT factor."""
        sol = self._kkt.solve(np.concatenate([-c, b]))
        return sol[: self.lifted_size]

    def lift(self, x: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """``z`` of the jerks ``x`` (n,): the states they give through eq 6."""
        rhs = self.equality_map @ theta - self._jerk_columns @ x
        return np.concatenate([x, self._state_factor.solve(rhs)])

    def horizon(self, x: np.ndarray, theta: np.ndarray) -> dict[str, np.ndarray]:
        """Predicted base, body and CoP positions (N, 2) from the jerks ``x``."""
        self.check_x_theta("horizon", x, theta)
        z = self.lift(x, theta)

        def ev(pair: tuple[Affine, Affine]) -> np.ndarray:
            return np.stack([e.at(z, theta) for e in pair], axis=1)

        base = ev(self.signals.base_position)
        return {
            "base": base,
            "body": ev(self.signals.body_position),
            "cop": base + ev(self.signals.cop_offset),
        }


class TurnedRows:
    """The rows of H turned by the planned yaw, written into a CSC matrix in place.

    In the lifted form H's x and y rows act on different state columns, so the turned rows
    ``cos * row_x + sin * row_y`` and ``-sin * row_x + cos * row_y`` have a fixed pattern
    (the union of both). It is made explicit once (zeros kept), and a period only writes
    its values: the solver's matrix keeps its structure.
    """

    def __init__(self, problem: SparseProblem) -> None:
        V = problem.constraint_matrix
        rows = problem.row_groups["body"]
        N = problem.N
        (x_rows, _), (y_rows, _) = next(g for g in problem.groups if g.name == "body").blocks
        scale = problem.stacked.row_scale[rows.start : rows.start + N]
        X = sp.csr_array(sp.diags_array(scale) @ x_rows.A)
        Y = sp.csr_array(sp.diags_array(scale) @ y_rows.A)
        # The explicit pattern: every (row, column) that either row touches, twice.
        pattern = sp.csr_array(abs(X) + abs(Y)).tocoo()
        r = np.concatenate([pattern.row + rows.start, pattern.row + rows.start + N])
        c = np.concatenate([pattern.col, pattern.col])
        keep = sp.csr_array(V).tocoo()
        outside = (keep.row < rows.start) | (keep.row >= rows.stop)
        rr = np.concatenate([keep.row[outside], r])
        cc = np.concatenate([keep.col[outside], c])
        vv = np.concatenate([keep.data[outside], np.ones(len(r))])
        order = np.lexsort((rr, cc))  # CSC order: by column, then row
        rr, cc, vv = rr[order], cc[order], vv[order]
        m, nz = V.shape
        indptr = np.zeros(nz + 1, dtype=np.int64)
        np.add.at(indptr, cc + 1, 1)
        self.matrix = sp.csc_array((vv, rr, np.cumsum(indptr)), shape=(m, nz))
        # Where each turned entry lives in matrix.data, and its x and y coefficients.
        key = cc.astype(np.int64) * m + rr
        self._position = np.searchsorted(key, c.astype(np.int64) * m + r)
        self._sample = np.concatenate([pattern.row, pattern.row])
        self._across = np.repeat([False, True], len(pattern.row))
        Xd, Yd = X.toarray(), Y.toarray()
        self._x = np.concatenate([Xd[pattern.row, pattern.col]] * 2)
        self._y = np.concatenate([Yd[pattern.row, pattern.col]] * 2)
        self.turn(np.zeros(N))

    def turn(self, yaw: np.ndarray) -> sp.csc_array:
        """Write the rows for ``yaw`` (N,) (rad) and return the matrix (same object)."""
        cos, sin = np.cos(yaw)[self._sample], np.sin(yaw)[self._sample]
        along = cos * self._x + sin * self._y
        across = -sin * self._x + cos * self._y
        self.matrix.data[self._position] = np.where(self._across, across, along)
        return self.matrix


def _soft_order(order: np.ndarray, stage_of_row: np.ndarray, sl: StateLayout) -> np.ndarray:
    """The soft QP's variables ``[z; s]`` stage by stage: each stage of ``order``, then the
    slacks of the rows of that sample."""
    per_stage = len(order) // sl.N
    nz = sl.size
    out = []
    for k in range(sl.N):
        out.extend(order[k * per_stage : (k + 1) * per_stage])
        out.extend(nz + np.flatnonzero(stage_of_row == k))
    return np.array(out)


def _soft_constraints(V: sp.csc_array) -> sp.csc_array:
    """``[V, -I]`` in CSC with V's entries first (its explicit zeros kept), so that new
    values of V are the first ``V.nnz`` values of the result."""
    m, nz = V.shape
    data = np.concatenate([V.data, -np.ones(m)])
    indices = np.concatenate([V.indices, np.arange(m)])
    indptr = np.concatenate([V.indptr, V.nnz + np.arange(1, m + 1)])
    return sp.csc_array((data, indices, indptr), shape=(m, nz + m))


class LiftedSolver:
    """One controller's solvers for a :class:`SparseProblem`, and the fallback chain.

    The chain is the condensed controller's (``controller.py``): the exact shortcut (the
    unconstrained optimum when it satisfies every row), piqp's answer if it satisfies every
    row within ``tolerance``, else the soft QP (every inequality row may be violated by a
    slack costing ``rho |s|^2 / 2``, the dynamics stay exact; :func:`soft_rho`), else the
    unconstrained optimum, else a hold (zero jerk).

    Args:
        problem: the lifted QP.
        follow_path: H's rows turn with the planned yaw (:meth:`turn` each period).
        tolerance: largest row violation accepted from the solver.
    """

    def __init__(self, problem: SparseProblem, follow_path: bool, tolerance: float) -> None:
        from .solvers import PiqpSparseBackend

        self.problem = p = problem
        self.tolerance = tolerance
        self._turned = TurnedRows(p) if follow_path and "body" in p.row_groups else None
        self.constraints = self._turned.matrix if self._turned else p.constraint_matrix
        self._order = p.states.stages()
        self.backend = PiqpSparseBackend(
            p.hessian, p.equality_matrix, self.constraints, order=self._order
        )
        self._soft = None
        self._soft_G: sp.csc_array | None = None
        self._empty = np.zeros(0)

    def turn(self, yaw: np.ndarray) -> None:
        """H's rows for the planned yaw (N,) (rad), in the solvers' matrices."""
        if self._turned is None:
            return
        V = self._turned.turn(yaw)
        self.backend.update_constraints(V)
        if self._soft is not None:
            self._soft_G.data[: V.nnz] = V.data
            self._soft.update_constraints(self._soft_G)

    def solve(
        self, theta: np.ndarray, usable: bool, shortcut: bool
    ) -> tuple[np.ndarray, str, str, int]:
        """(jerks x (n,), status, solver_status, iterations), never a non-finite x."""
        p = self.problem
        n = p.size
        if not usable:
            return np.zeros(n), "hold", "not solved: state not finite", 0
        c, b = p.vectors(theta)
        lo, hi = p.bounds(theta)
        V = self.constraints
        z_u = p.unconstrained(c, b)
        if shortcut and rows_within(V, z_u, lo, hi, 1e-9):
            return z_u[:n], "solved", "shortcut", 0
        result = self.backend.solve(c, b, lo, hi)
        if result.ok and rows_within(V, result.x, lo, hi, self.tolerance):
            return result.x[:n], "solved", result.status, result.iterations
        solver_status = result.status if not result.ok else "violates rows"
        z_soft = self._solve_soft(c, b, lo, hi)
        if z_soft is not None:
            return z_soft[:n], "fallback", solver_status, result.iterations
        if is_finite(z_u):
            return z_u[:n], "fallback_unconstrained", solver_status, result.iterations
        return np.zeros(n), "hold", solver_status, result.iterations

    def _solve_soft(self, c, b, lo, hi) -> np.ndarray | None:
        from .solvers import PiqpSparseBackend

        p = self.problem
        m, nz = self.constraints.shape
        if self._soft is None:
            rho = soft_rho(p.hessian)
            P = sp.block_diag([p.hessian, rho * sp.eye_array(m)], format="csc")
            A = sp.hstack([p.equality_matrix, sp.csc_array((p.equality_matrix.shape[0], m))])
            self._soft_G = _soft_constraints(self.constraints)
            # Each slack joins the stage of its row's sample (rows are N per block).
            stage_of_row = np.tile(np.arange(p.N), m // p.N)
            order = _soft_order(self._order, stage_of_row, p.states)
            self._soft = PiqpSparseBackend(P, sp.csc_array(A), self._soft_G, order=order)
        result = self._soft.solve(np.concatenate([c, np.zeros(m)]), b, lo, hi)
        if result.ok and is_finite(result.x):
            return result.x[:nz]
        return None


def soft_rho(hessian: sp.csc_array) -> float:
    """Slack weight of the lifted soft QP: 1e5 x the largest diagonal of its Hessian.

    Not the condensed controller's (1e7 x the condensed Hessian's largest diagonal, on rows
    of other units): written in the lifted form that QP weighs a violation by the condensed
    row's norm (up to 4e3 times the lifted one at N = 20) and piqp's sparse solver stalled at
    its 250 iterations on it; with 1e5 here it converged in about 40 (sharp_turn, body
    0.3 m out of H). Fallback jerks therefore differ between the forms; statuses do not.
    """
    return 1e5 * max(1.0, float(hessian.diagonal().max()))


def rows_within(V: sp.csc_array, z: np.ndarray, lo: np.ndarray, hi: np.ndarray, tol: float) -> bool:
    """Every row of ``V z`` within ``[lo - tol, hi + tol]`` (NaN fails)."""
    v = V @ z
    m = v.shape[0]
    return bool(np.count_nonzero(v >= lo - tol) == m and np.count_nonzero(v <= hi + tol) == m)


def is_finite(x: np.ndarray) -> bool:
    return bool(np.count_nonzero(np.isfinite(x)) == x.size)
