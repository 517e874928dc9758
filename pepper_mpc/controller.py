"""The MPC controller: a state and a reference window in, a plan and a command out.

Each period (Section IV, Fig. 4):

1. pick the state to plan from: the measured one (closed loop) or the controller's own
   prediction of it from the previous plan (open loop, the paper's Fig. 8);
2. plan the yaw (``yaw.py``; constant in ``fixed`` mode) and, in ``follow_path`` mode,
   turn H's rows;
3. compute the QP's linear term and bounds (one mat-vec, ``qp.MPCProblem.vectors``);
4. solve. *Exact shortcut*: the unconstrained optimum ``x_u = K theta`` (``K = -H^-1 G``,
   built once) is the QP's optimum whenever it satisfies every row, so it is taken then
   without calling the solver (``shortcut=True``, the default);
5. turn the first jerk into velocity commands (``model.Command``: the eq 6 profile).

Failure never stops the loop and never yields NaN. The fallbacks, in order:

* ``fallback``: the solver failed or its answer violates a row by more than 1e-6 (rows are
  unit length, so metres-like): solve the *soft* QP, in which every row may be violated
  by a slack ``s`` costing ``rho ||s||^2 / 2`` (rho = 1e7 x the largest diagonal of H).
  It is always feasible; this is what recovers from states the hard constraints cannot
  hold (CoP outside D'', body outside H, base above its velocity limit);
* ``fallback_unconstrained``: the soft QP failed too: take ``x_u``;
* ``hold``: the state itself was not finite: zero jerk from the last finite state.

``Plan.status`` says which; ``Plan.solver_status`` what the backend said.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from .blas import single_blas_thread
from .config import Config
from .model import Command, RobotState, integrate
from .qp import MPCProblem, ProblemLayout
from .reference import ReferenceWindow
from .solvers import PiqpBackend, make_backend
from .sparse import LiftedSolver, SparseProblem, resolved_formulation
from .yaw import desired_headings, plan_yaw, plan_yaw_to

#: Largest row violation (unit-length rows, so about metres) accepted from a solver.
FEASIBILITY_TOLERANCE = 1e-6


class PlanStatus(StrEnum):
    """What a period's plan is (a ``str``: the CSV's ``qp_status`` text is the value)."""

    SOLVED = "solved"
    FALLBACK = "fallback"
    FALLBACK_UNCONSTRAINED = "fallback_unconstrained"
    HOLD = "hold"


#: Plan statuses that count as a QP failure in the metrics.
FAILURE_STATUSES = (PlanStatus.FALLBACK, PlanStatus.FALLBACK_UNCONSTRAINED, PlanStatus.HOLD)


@dataclass(frozen=True)
class Plan:
    """One period's decision.

    Attributes:
        status: ``solved``, ``fallback``, ``fallback_unconstrained`` or ``hold``.
        solver_status: the backend's word for the hard QP (``shortcut`` if not called).
        iterations: solver iterations (0 for the shortcut).
        solve_time: wall time (s) of building the vectors and solving, fallbacks included.
        command: the velocity commands for this period.
        state: the state the plan started from.
        x: (n,) the jerks over the horizon (see ``qp.VariableLayout``).
        yaw: (N,) planned yaw at the horizon's samples (rad).
    """

    status: PlanStatus
    solver_status: str
    iterations: int
    solve_time: float
    command: Command
    state: RobotState
    x: np.ndarray
    theta: np.ndarray
    yaw: np.ndarray
    problem: ProblemLayout = field(repr=False)  # MPCProblem, or SparseProblem (sparse form)

    def horizon(self) -> dict[str, np.ndarray]:
        """Predicted positions (N, 2) of ``base``, ``body`` and ``cop`` (for drawing)."""
        return self.problem.horizon(self.x, self.theta)


@dataclass(frozen=True)
class ControllerMemory:
    """What a controller carries from one period to the next (:meth:`Controller.memory`).

    Attributes:
        predicted: the open-loop prediction of the state at the coming period's start, or
            None; prediction_inputs: or, in closed loop, what it is integrated from when
            first read (see ``Controller._predicted``).
        last_finite: the last finite state planned from (the ``hold`` fallback's state).
        reference_yaw: the heading held in ``fixed`` yaw mode (None before the first step).
    """

    predicted: RobotState | None
    prediction_inputs: tuple | None
    last_finite: RobotState | None
    reference_yaw: float | None


def _is_finite(state: RobotState) -> bool:
    """``state.is_finite()``, cheaper: math for the scalars, count_nonzero for the arrays
    (np.all / ndarray.all go through a Python wrapper; this runs every period)."""
    if not (math.isfinite(state.yaw) and math.isfinite(state.yaw_rate)):
        return False
    base, body = np.isfinite(state.base), np.isfinite(state.body)
    return np.count_nonzero(base) == base.size and np.count_nonzero(body) == body.size


def _positions_from(measured: RobotState, predicted: RobotState) -> RobotState:
    """``predicted`` with the positions of b and c and the yaw of ``measured``."""
    base, body = predicted.base.copy(), predicted.body.copy()
    base[0], body[0] = measured.base[0], measured.body[0]
    return RobotState(base=base, body=body, yaw=measured.yaw, yaw_rate=predicted.yaw_rate)


class _SoftQP:
    """The always-feasible fallback QP: ``lo <= V x - s <= hi`` with slack cost rho/2 |s|^2."""

    def __init__(self, H: np.ndarray, V: np.ndarray) -> None:
        n, m = H.shape[0], V.shape[0]
        self.n = n
        rho = 1e7 * max(1.0, float(np.max(np.diag(H))))
        Hs = np.zeros((n + m, n + m))
        Hs[:n, :n] = H
        Hs[n:, n:] = rho * np.eye(m)
        self._backend = PiqpBackend(Hs, np.hstack([V, -np.eye(m)]))

    def update_constraints(self, V: np.ndarray) -> None:
        self._backend.update_constraints(np.hstack([V, -np.eye(V.shape[0])]))

    def solve(self, g: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:
        result = self._backend.solve(np.concatenate([g, np.zeros(len(lo))]), lo, hi)
        return result.x[: self.n] if result.ok else None


class Controller:
    """Linear MPC of the paper for one configuration; build a new one when it changes.

    Args:
        config: the whole configuration (weights, model, horizon, period, limits, solver).
        shortcut: take the unconstrained optimum when it satisfies every row (exact).
        problem: the QP for ``config`` if already built (``MPCProblem.reweighted``; see
            :meth:`retuned`); built from ``config`` when None.

    ``controller.formulation`` (``sparse.resolved_formulation``) picks the condensed QP
    (``qp.MPCProblem``, this module's solve) or the lifted one (``sparse.SparseProblem``,
    solved with its own ``LiftedSolver``: the same fallback chain). ``formulation`` says
    which.

    Attributes:
        last_build_time: wall time (s) of the last step's yaw plan, linear term and bounds;
            ``Plan.solve_time`` minus it is the shortcut check and the solve.
    """

    @single_blas_thread  # one-off linear algebra: docs in blas.py
    def __init__(
        self, config: Config, shortcut: bool = True, problem: MPCProblem | None = None
    ) -> None:
        self.config = config
        self.shortcut = shortcut
        if problem is not None and problem.config != config:
            raise ValueError("problem was built for another configuration")
        self.formulation = resolved_formulation(config)
        if problem is not None and problem.formulation != self.formulation:
            raise ValueError(f"problem is {problem.formulation}, config asks {self.formulation}")
        self.last_build_time = 0.0
        self._lifted: LiftedSolver | None = None
        if self.formulation == "sparse":  # hook: the lifted QP has its own solve (sparse.py)
            self.problem = p = SparseProblem(config) if problem is None else problem
            follow = config.controller.yaw == "follow_path"
            self._lifted = LiftedSolver(p, follow, FEASIBILITY_TOLERANCE)
        else:
            self.problem = p = MPCProblem(config) if problem is None else problem
            self.backend = make_backend(config.controller.solver, p.hessian, p.constraint_matrix)
            # Unconstrained optimum x_u = K theta (one mat-vec per period).
            self._unconstrained_map = -np.linalg.solve(p.hessian, p.gradient_map)
            self._soft: _SoftQP | None = None
            self._constraints = p.constraint_matrix
        self._predicted_state: RobotState | None = None
        self._prediction_inputs: tuple | None = None
        self._last_finite: RobotState | None = None
        self._reference_yaw: float | None = None

    @single_blas_thread
    def retuned(self, config: Config) -> Controller:
        """A new controller for ``config``, equal to ``Controller(config, self.shortcut)``.

        When ``config`` changes only the weights (or keys the QP does not read: solver,
        loop, yaw, sim), the prediction and constraint matrices are reused
        (``MPCProblem.reweighted``): about half the cost of a rebuild at N = 20 (bench). This is
        the path for a weight slider. The new controller starts fresh (no held heading, no
        open-loop prediction), as a constructed one does.
        """
        same_form = resolved_formulation(config) == self.formulation
        if same_form and self.problem.same_structure(config):
            return Controller(config, self.shortcut, self.problem.reweighted(config))
        return Controller(config, self.shortcut)

    # ----------------------------------------------------------------- state

    def reset(self) -> None:
        """Forget the open-loop prediction and the held heading (a new run)."""
        self._predicted = None
        self._last_finite = None
        self._reference_yaw = None

    @property
    def _predicted(self) -> RobotState | None:
        """The controller's prediction of the state at the start of the next period."""
        if self._prediction_inputs is not None:
            base, body, base_jerk, body_jerk, yaw, yaw_rate, T = self._prediction_inputs
            self._predicted_state = RobotState(
                base=integrate(base, base_jerk, T),
                body=integrate(body, body_jerk, T),
                yaw=yaw,
                yaw_rate=yaw_rate,
            )
            self._prediction_inputs = None
        return self._predicted_state

    @_predicted.setter
    def _predicted(self, state: RobotState | None) -> None:
        self._predicted_state = state
        self._prediction_inputs = None

    def memory(self) -> ControllerMemory:
        """The loop state now (a record of references: :meth:`step` replaces its parts,
        never mutates them, so this stays valid after further steps)."""
        return ControllerMemory(
            self._predicted_state, self._prediction_inputs, self._last_finite, self._reference_yaw
        )

    def restore(self, memory: ControllerMemory) -> None:
        """Take the loop state ``memory`` (of this or another controller of the same run):
        re-plan a period from where it was first planned, or let a retuned controller go on."""
        self._predicted_state = memory.predicted
        self._prediction_inputs = memory.prediction_inputs
        self._last_finite = memory.last_finite
        self._reference_yaw = memory.reference_yaw

    def continue_from(self, previous: Controller) -> None:
        """Carry the loop state of ``previous`` over (a retuned controller, same run): the
        open-loop prediction and the heading held in ``fixed`` yaw mode."""
        self.restore(previous.memory())

    def _planning_state(self, measured: RobotState) -> tuple[RobotState, bool]:
        """The state to plan from, and whether it is usable (finite).

        Open loop: the prediction (the measurement at the first period). Closed loop,
        ``feedback: full``: the measurement. Closed loop, ``feedback: position``: the
        measured positions of b and c and the measured yaw, with the velocities,
        accelerations and yaw rate of the prediction (the measurement at the first period).
        Positions are what wheel odometry and joint encoders give; planning from the
        measured rates instead restarts every period's velocity profile from the lagging,
        short wheel velocity (README, "Feedback").
        """
        ctrl = self.config.controller
        predicted = self._predicted if ctrl.loop == "open" or ctrl.feedback == "position" else None
        if predicted is None:
            state = measured
        elif ctrl.loop == "open":
            state = predicted
        else:
            state = _positions_from(measured, predicted)
        if not _is_finite(state):
            if self._last_finite is None:
                return RobotState.at_rest(np.zeros(2)), False
            return self._last_finite, False
        if ctrl.model == "one_mass":
            # c == b in the 1-mass model: the body is held straight above the base.
            state = state.replace(body=state.base.copy())
        self._last_finite = state
        return state, True

    # ----------------------------------------------------------------- step

    def step(self, measured: RobotState, reference: ReferenceWindow) -> Plan:
        """One control period: plan from ``measured`` toward ``reference``."""
        cfg = self.config
        T = cfg.controller.period
        p = self.problem
        state, usable = self._planning_state(measured)
        if self._reference_yaw is None:
            self._reference_yaw = state.yaw

        start = time.perf_counter()
        # Yaw over the horizon (planned before the QP, so H's rows stay linear).
        limits = (T, cfg.limits.yaw_rate, cfg.limits.yaw_acceleration)
        if cfg.controller.yaw == "follow_path":
            desired = desired_headings(reference.velocities, state.yaw)
            yaw, yaw_acc = plan_yaw(state.yaw, state.yaw_rate, desired, *limits)
        else:
            yaw, yaw_acc = plan_yaw_to(state.yaw, state.yaw_rate, self._reference_yaw, p.N, *limits)
        vector_map = None
        if self._lifted is not None:  # hook: the sparse form turns, builds and solves in sparse.py
            if cfg.controller.yaw == "follow_path":
                self._lifted.turn(yaw)
            theta = p.theta(state.base, state.body, reference.positions, reference.velocities)
            self.last_build_time = time.perf_counter() - start
            x, word, solver_status, iterations = self._lifted.solve(theta, usable, self.shortcut)
            status = PlanStatus(word)
        elif cfg.controller.yaw == "follow_path" and p.two_mass:
            # H turns with the base: its rows use the planned yaw at each sample.
            self._constraints, vector_map = p.turned(yaw)
            self.backend.update_constraints(self._constraints)
            if self._soft is not None:
                self._soft.update_constraints(self._constraints)

        if self._lifted is None:
            theta = p.theta(state.base, state.body, reference.positions, reference.velocities)
            g, lo, hi = p.vectors(theta, vector_map)
            self.last_build_time = time.perf_counter() - start
            x, status, solver_status, iterations = self._solve(theta, g, lo, hi, usable)
        elapsed = time.perf_counter() - start

        base_jerk, body_jerk = p.first_jerks(x)
        command = Command(
            duration=T,
            base_start=state.base,
            body_start=state.body,
            base_jerk=base_jerk,
            body_jerk=body_jerk,
            yaw_rate=state.yaw_rate,
            yaw_acceleration=float(yaw_acc[0]),
            lag_compensation=cfg.controller.wheel_lag_compensation,
            gain_compensation=cfg.controller.wheel_gain_compensation,
        )
        # Open loop feeds back its own prediction of the next state. Closed loop only needs
        # it if a retuned open-loop controller takes the run over (continue_from): there it
        # is kept as its inputs (copied) and integrated when first read (_predicted),
        # which saves two integrations and a RobotState a period; same values.
        yaw_next, rate_next = float(yaw[0]), state.yaw_rate + float(yaw_acc[0]) * T
        if cfg.controller.loop == "open":
            self._predicted = RobotState(
                base=integrate(state.base, base_jerk, T),
                body=integrate(state.body, body_jerk, T),
                yaw=yaw_next,
                yaw_rate=rate_next,
            )
        else:
            self._prediction_inputs = (
                state.base.copy(),
                state.body.copy(),
                base_jerk,
                body_jerk,
                yaw_next,
                rate_next,
                T,
            )
        return Plan(status, solver_status, iterations, elapsed, command, state, x, theta, yaw, p)

    def hold(self, measured: RobotState, reference: ReferenceWindow, why: str) -> Plan:
        """The ``hold`` plan of a period whose :meth:`step` raised (a bug, or a backend made
        to fail): zero jerk from ``measured`` (from rest at the origin if it is not
        finite), status ``hold``, ``solver_status`` ``why``. The loop state is unchanged."""
        T, p = self.config.controller.period, self.problem
        state = measured if measured.is_finite() else RobotState.at_rest(np.zeros(2))
        command = Command(
            duration=T,
            base_start=state.base,
            body_start=state.body,
            base_jerk=np.zeros(2),
            body_jerk=np.zeros(2),
            yaw_rate=state.yaw_rate,
        )
        theta = p.theta(state.base, state.body, reference.positions, reference.velocities)
        yaw = np.full(self.config.controller.horizon, state.yaw)
        return Plan(PlanStatus.HOLD, why, 0, 0.0, command, state, np.zeros(p.size), theta, yaw, p)

    def _solve(
        self, theta: np.ndarray, g: np.ndarray, lo: np.ndarray, hi: np.ndarray, usable: bool
    ) -> tuple[np.ndarray, PlanStatus, str, int]:
        """(x, status, solver_status, iterations), never a non-finite x."""
        n = self.problem.size
        if not usable:
            return np.zeros(n), PlanStatus.HOLD, "not solved: state not finite", 0
        x_u = self._unconstrained_map @ theta
        if self.shortcut and self._feasible(x_u, lo, hi):
            return x_u, PlanStatus.SOLVED, "shortcut", 0
        result = self.backend.solve(g, lo, hi)
        if result.ok and self._feasible(result.x, lo, hi, FEASIBILITY_TOLERANCE):
            return result.x, PlanStatus.SOLVED, result.status, result.iterations
        solver_status = result.status if not result.ok else "violates rows"
        if self._soft is None:
            self._soft = _SoftQP(self.problem.hessian, self._constraints)
        x_soft = self._soft.solve(g, lo, hi)
        if x_soft is not None and np.isfinite(x_soft).all():
            return x_soft, PlanStatus.FALLBACK, solver_status, result.iterations
        if np.isfinite(x_u).all():
            return x_u, PlanStatus.FALLBACK_UNCONSTRAINED, solver_status, result.iterations
        return np.zeros(n), PlanStatus.HOLD, solver_status, result.iterations

    def _feasible(self, x: np.ndarray, lo: np.ndarray, hi: np.ndarray, tol: float = 1e-9) -> bool:
        v = self._constraints @ x
        # Every row within [lo - tol, hi + tol] (NaN fails): count_nonzero is the cheapest
        # numpy reduction (np.all / ndarray.all go through a Python wrapper), same test.
        m = v.shape[0]
        return np.count_nonzero(v >= lo - tol) == m and np.count_nonzero(v <= hi + tol) == m
