"""QP backends behind one small interface.

Each backend solves ``min x^T H x / 2 + g^T x  s.t.  lo <= A x <= hi`` where ``H`` and ``A``
are set up once and only ``g, lo, hi`` change from one solve to the next.

* ``piqp``: interior point (``piqp.DenseSolver``), the default; no warm start. Settings
  validated on this problem: ``preconditioner_iter = 0`` (rows are already unit length),
  ``eps_abs = 1e-9`` and ``eps_rel = 1e-12`` (defaults 1e-8, 1e-9). The Hessian's smallest
  eigenvalue is about alpha_4 = 1e-5, so the defaults left jerks off by up to 2e-3
  relative to an exact active-set answer (daqp); these agree to about 3e-6 for one more
  iteration, and still converge with bounds of 1e6 (a smaller eps_abs does not).
* ``piqp`` on the lifted QP (``sparse.py``): :class:`PiqpSparseBackend`
  (``piqp.SparseSolver``), same settings, with equality rows for the dynamics.
* ``daqp``: dual active set (``daqp.Model``), warm-started from the previous active set;
  an optional extra (``pip install pepper-mpc[daqp]``).

Results report a status (``solved``, ``max_iter``, ``infeasible``, ``numerics``,
``failed``), the iteration count and the wall time. No backend exception leaks out.
"""

from __future__ import annotations

import importlib.util
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from .errors import SolverUnavailableError

SOLVED = "solved"


@dataclass(frozen=True)
class SolveResult:
    """One solve: ``x`` (n,) is a private copy, or None when nothing usable came out."""

    x: np.ndarray | None
    status: str
    iterations: int
    solve_time: float  # s, wall time of the update and solve

    @property
    def ok(self) -> bool:
        return self.status == SOLVED and self.x is not None


class QPBackend(ABC):
    """A QP with fixed ``H`` (n, n) and ``A`` (m, n); each solve takes new ``g, lo, hi``."""

    name: str = ""

    def __init__(self, H: np.ndarray, A: np.ndarray) -> None:
        self.n = H.shape[0]
        self.m = A.shape[0]
        if H.shape != (self.n, self.n) or A.shape[1] != self.n:
            raise ValueError(f"H {H.shape} and A {A.shape} do not fit")

    def solve(self, g: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> SolveResult:
        """Solve with this period's vectors; shapes are checked before the backend sees them
        (piqp silently corrupts its workspace on a wrong size)."""
        if g.shape != (self.n,) or lo.shape != (self.m,) or hi.shape != (self.m,):
            raise ValueError(
                f"expected g ({self.n},), bounds ({self.m},); got {g.shape}, {lo.shape}, {hi.shape}"
            )
        start = time.perf_counter()
        try:
            x, status, iterations = self._solve(g, lo, hi)
        except Exception as exc:  # a backend's own error becomes a status, never a crash
            return SolveResult(
                None, f"failed: {type(exc).__name__}", 0, time.perf_counter() - start
            )
        elapsed = time.perf_counter() - start
        # count_nonzero: the cheapest "all finite" (np.all has a Python wrapper).
        if x is not None and np.count_nonzero(np.isfinite(x)) != x.size:
            return SolveResult(None, "numerics", iterations, elapsed)
        return SolveResult(x, status, iterations, elapsed)

    @abstractmethod
    def _solve(
        self, g: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> tuple[np.ndarray | None, str, int]:
        """Backend-specific solve: (x copy or None, status, iterations)."""

    @abstractmethod
    def update_constraints(self, A: np.ndarray) -> None:
        """Replace the constraint matrix (same shape), e.g. turned rows of H."""


class PiqpBackend(QPBackend):
    """piqp's dense interior-point solver, set up once."""

    name = "piqp"

    def __init__(
        self,
        H: np.ndarray,
        A: np.ndarray,
        preconditioner_iter: int = 0,
        eps_abs: float = 1e-9,
        eps_rel: float = 1e-12,
    ) -> None:
        super().__init__(H, A)
        import piqp

        self._piqp = piqp
        self._status = _piqp_statuses(piqp)
        self._H = np.array(H, dtype=float, order="F")
        self._A = np.array(A, dtype=float, order="F")
        self._solver = piqp.DenseSolver()
        settings = self._solver.settings
        settings.preconditioner_iter = preconditioner_iter
        settings.verbose = False
        settings.eps_abs = settings.eps_duality_gap_abs = eps_abs
        settings.eps_rel = settings.eps_duality_gap_rel = eps_rel
        self._setup = False

    def _solve(self, g, lo, hi):
        if not self._setup:
            self._solver.setup(self._H, g, G=self._A, h_l=lo, h_u=hi)
            self._setup = True
        else:
            self._solver.update(c=g, h_l=lo, h_u=hi)
        status = self._solver.solve()
        label = self._status.get(status, f"failed: piqp status {status}")
        result = self._solver.result
        x = np.array(result.x) if label == SOLVED else None
        return x, label, int(result.info.iter)

    def update_constraints(self, A):
        if A.shape != self._A.shape:
            raise ValueError(f"expected A {self._A.shape}, got {A.shape}")
        self._A = np.array(A, dtype=float, order="F")
        if self._setup:
            self._solver.update(G=self._A)


class DaqpBackend(QPBackend):
    """daqp's dual active-set solver, set up once and warm-started from the last active set."""

    name = "daqp"

    def __init__(self, H: np.ndarray, A: np.ndarray) -> None:
        super().__init__(H, A)
        import daqp

        # Private writable copies: daqp refuses read-only buffers.
        self._H = np.array(H, dtype=float, order="C")
        self._A = np.array(A, dtype=float, order="C")
        self._model = daqp.Model()
        self._setup = False

    def _solve(self, g, lo, hi):
        if not self._setup:
            g = np.ascontiguousarray(g)
            lo = np.ascontiguousarray(lo)
            hi = np.ascontiguousarray(hi)
            flag = self._model.setup(self._H, g, self._A, hi, lo)
            if isinstance(flag, tuple):
                flag = flag[0]
            if flag is not None and flag < 0:
                return None, f"failed: daqp setup {flag}", 0
            self._setup = True
        else:
            # Model.update makes its own contiguous copies where needed.
            flag = self._model.update(f=g, bupper=hi, blower=lo)
            if flag is not None and flag < 0:
                return None, f"failed: daqp update {flag}", 0
        x, _fval, exitflag, info = self._model.solve()
        iterations = int(info.get("iterations", 0)) if isinstance(info, dict) else 0
        if exitflag > 0:
            return np.array(x, dtype=float), SOLVED, iterations
        # daqp exit flags: -1 infeasible, -2 cycling, -3 unbounded, -4 iteration limit.
        label = {-1: "infeasible", -2: "numerics", -3: "numerics", -4: "max_iter"}.get(
            exitflag, f"failed: daqp exitflag {exitflag}"
        )
        return None, label, iterations

    def update_constraints(self, A):
        if A.shape != self._A.shape:
            raise ValueError(f"expected A {self._A.shape}, got {A.shape}")
        self._A = np.array(A, dtype=float, order="C")
        if self._setup:
            self._model.update(A=self._A)


class PiqpSparseBackend:
    """piqp's sparse interior-point solver for the lifted QP (``sparse.py``), set up once:
    ``min z^T P z / 2 + c^T z  s.t.  A z = b,  lo <= G z <= hi``.

    ``P``, ``A`` and ``G`` are scipy sparse (CSC; only P's upper triangle is passed). A solve
    takes new ``c, b, lo, hi``; :meth:`update_constraints` new values of ``G`` in the same
    pattern. Shapes and patterns are checked before piqp sees them (a wrong-sized update
    corrupts its workspace silently). Same settings and statuses as :class:`PiqpBackend`.

    ``order`` (a permutation of the variables: solver position -> caller's index) hands piqp
    the variables stage by stage, which its multistage KKT solver needs to see the banded
    structure; results come back in the caller's order.
    """

    name = "piqp"

    def __init__(
        self,
        P,
        A,
        G,
        order: np.ndarray | None = None,
        preconditioner_iter: int = 0,
        eps_abs: float = 1e-9,
        eps_rel: float = 1e-12,
    ) -> None:
        import piqp
        import scipy.sparse as sp

        self.n = P.shape[0]
        self.p, self.m = A.shape[0], G.shape[0]
        if P.shape != (self.n, self.n) or A.shape[1] != self.n or G.shape[1] != self.n:
            raise ValueError(f"P {P.shape}, A {A.shape} and G {G.shape} do not fit")
        self._piqp = piqp
        self._status = _piqp_statuses(piqp)
        self._order = np.arange(self.n) if order is None else np.asarray(order)
        if sorted(self._order) != list(range(self.n)):
            raise ValueError(f"order must be a permutation of {self.n} variables")
        o = self._order
        self._P = sp.csc_matrix(sp.triu(sp.csc_array(P)[o][:, o], format="csc"))
        self._A = sp.csc_matrix(sp.csc_array(A)[:, o])
        self._G = sp.csc_matrix(sp.csc_array(G)[:, o])
        self._solver = piqp.SparseSolver()
        settings = self._solver.settings
        settings.preconditioner_iter = preconditioner_iter
        settings.verbose = False
        settings.eps_abs = settings.eps_duality_gap_abs = eps_abs
        settings.eps_rel = settings.eps_duality_gap_rel = eps_rel
        # The KKT solver for multistage (MPC) structure: the general sparse LDL^T stalled
        # at max_iter on 12 of 46 constrained periods of sharp_turn at N = 20 (this Hessian
        # has zero diagonals on the states O1-O3 do not read); this one converged on all in
        # 7-9 iterations, jerks within 1.4e-7 of the condensed QP's.
        settings.kkt_solver = piqp.KKTSolver.sparse_multistage
        self._setup = False

    def solve(self, c: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> SolveResult:
        """Solve with this period's vectors (shapes checked first)."""
        if (
            c.shape != (self.n,)
            or b.shape != (self.p,)
            or lo.shape != (self.m,)
            or hi.shape != (self.m,)
        ):
            raise ValueError(
                f"expected c ({self.n},), b ({self.p},), bounds ({self.m},); "
                f"got {c.shape}, {b.shape}, {lo.shape}, {hi.shape}"
            )
        start = time.perf_counter()
        c = c[self._order]
        try:
            if not self._setup:
                self._solver.setup(self._P, c, A=self._A, b=b, G=self._G, h_l=lo, h_u=hi)
                self._setup = True
            else:
                self._solver.update(c=c, b=b, h_l=lo, h_u=hi)
            status = self._solver.solve()
        except Exception as exc:  # a backend's own error becomes a status, never a crash
            return SolveResult(
                None, f"failed: {type(exc).__name__}", 0, time.perf_counter() - start
            )
        label = self._status.get(status, f"failed: piqp status {status}")
        result = self._solver.result
        x = None
        if label == SOLVED:
            x = np.empty(self.n)
            x[self._order] = result.x
        iterations = int(result.info.iter)
        elapsed = time.perf_counter() - start
        if x is not None and np.count_nonzero(np.isfinite(x)) != x.size:
            return SolveResult(None, "numerics", iterations, elapsed)
        return SolveResult(x, label, iterations, elapsed)

    def update_constraints(self, G) -> None:
        """New values of ``G``: same shape and same sparsity pattern (checked)."""
        import scipy.sparse as sp

        G = sp.csc_matrix(sp.csc_array(G)[:, self._order])
        if (
            G.shape != self._G.shape
            or G.nnz != self._G.nnz
            or not np.array_equal(G.indptr, self._G.indptr)
            or not np.array_equal(G.indices, self._G.indices)
        ):
            raise ValueError(
                f"expected G {self._G.shape} with {self._G.nnz} entries in the set-up "
                f"pattern, got {G.shape} with {G.nnz}"
            )
        self._G = G
        if self._setup:
            self._solver.update(G=G)


def _piqp_statuses(piqp) -> dict:
    return {
        piqp.PIQP_SOLVED: SOLVED,
        piqp.PIQP_MAX_ITER_REACHED: "max_iter",
        piqp.PIQP_PRIMAL_INFEASIBLE: "infeasible",
        piqp.PIQP_DUAL_INFEASIBLE: "infeasible",
        piqp.PIQP_NUMERICS: "numerics",
    }


BACKENDS = {"piqp": PiqpBackend, "daqp": DaqpBackend}


def available_backends() -> list[str]:
    """Names of the backends whose package is installed."""
    return [name for name in BACKENDS if importlib.util.find_spec(name) is not None]


def make_backend(name: str, H: np.ndarray, A: np.ndarray) -> QPBackend:
    """A backend by name; raises :class:`SolverUnavailableError` if its package is missing."""
    if name not in BACKENDS:
        raise SolverUnavailableError(f"unknown QP solver {name!r} (known: {', '.join(BACKENDS)})")
    if importlib.util.find_spec(name) is None:
        raise SolverUnavailableError(
            f"QP solver {name!r} is not installed (pip install 'pepper-mpc[{name}]')"
        )
    return BACKENDS[name](H, A)
