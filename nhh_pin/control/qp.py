"""A persistent box-constrained least-squares solver on OSQP, through its public API only.

``min_x |A x - b|^2`` subject to ``lb <= x <= ub`` for a small dense ``A`` (n x n): the problem is
set up once with a dense upper-triangular ``P`` pattern and an identity constraint matrix,
then every solve updates ``P = A^T A``, ``q = -A^T b`` and the bounds in place
(``OSQP.update``) and warm-starts from the previous solution. The status is compared with
OSQP's own enum (``osqp.SolverStatus``). After a solve that does not succeed the iterate is
reset (``OSQP.warm_start`` at zero), so one bad request cannot affect the next.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numba
import numpy as np
import osqp
import scipy.sparse as sp
from numpy.typing import NDArray

__all__ = ["BoxLeastSquares", "QPResult", "QPStatus", "as_float_array", "box_data_ok"]

Vector = NDArray[np.float64]
QPStatus = Literal["solved", "inaccurate", "max_iter", "failed"]


@dataclass(frozen=True)
class QPResult:
    """Outcome of :meth:`BoxLeastSquares.solve`.

    Attributes
    ----------
    x : numpy.ndarray
        The solution (n,), or OSQP's last iterate when not solved (may be non-finite).
    status : {"solved", "inaccurate", "max_iter", "failed"}
        ``"solved"``: OSQP_SOLVED; ``"inaccurate"``: OSQP_SOLVED_INACCURATE; ``"max_iter"``:
        the iteration limit; ``"failed"``: anything else (infeasible, non-convex, an exception).
    iterations : int
        ADMM iterations.
    """

    x: Vector
    status: QPStatus
    iterations: int

    @property
    def solved(self) -> bool:
        """Whether OSQP reports success."""
        return self.status == "solved"


_STATUS: dict[int, QPStatus] = {
    int(osqp.SolverStatus.OSQP_SOLVED): "solved",
    int(osqp.SolverStatus.OSQP_SOLVED_INACCURATE): "inaccurate",
    int(osqp.SolverStatus.OSQP_MAX_ITER_REACHED): "max_iter",
}


def as_float_array(a: Any) -> Vector:
    """``a`` as a float64 array for the compiled code: itself if it is one already (no copy), else converted."""
    return a if type(a) is np.ndarray and a.dtype == np.float64 else np.ascontiguousarray(a, dtype=np.float64)


def box_data_ok(Px: Vector, q: Vector, lb: Vector, ub: Vector) -> bool:
    """Whether the box QP's data (of the right sizes, not checked here) is finite with ``lb <= ub``."""
    for k in range(Px.size):
        if not math.isfinite(Px[k]):
            return False
    for i in range(q.size):
        if not (math.isfinite(q[i]) and math.isfinite(lb[i]) and math.isfinite(ub[i]) and lb[i] <= ub[i]):
            return False
    return True


# compiled here, not by a decorator (mutmut mutates undecorated functions only)
box_data_ok = numba.njit(cache=True, nogil=True, error_model="numpy")(box_data_ok)


class BoxLeastSquares:
    """Persistent OSQP workspace for ``min |A x - b|^2, lb <= x <= ub`` with ``n`` variables.

    Parameters
    ----------
    n : int
        Number of variables.
    eps : float
        OSQP's absolute and relative tolerances.
    max_iter : int
        OSQP's iteration limit.
    """

    def __init__(self, n: int, eps: float = 1e-9, max_iter: int = 4000) -> None:
        self.n = int(n)
        self._solver = osqp.OSQP()
        self._solver.setup(P=sp.csc_matrix(np.triu(np.ones((n, n)))), q=np.zeros(n), A=sp.eye(n, format="csc"),
                           l=-np.ones(n), u=np.ones(n), verbose=False, warm_starting=True, polishing=True,
                           eps_abs=eps, eps_rel=eps, max_iter=max_iter, check_termination=5)
        # csc data order of a dense upper-triangular pattern: column by column
        order = np.array([[i, j] for j in range(n) for i in range(j + 1)])
        self._rows, self._cols = order[:, 0], order[:, 1]
        self.resets = 0

    def solve(self, A: Vector, b: Vector, lb: Vector, ub: Vector, ridge: float = 0.0) -> QPResult:
        """Solve ``min |A x - b|^2 + ridge |x|^2`` subject to ``lb <= x <= ub`` (needs ``lb <= ub``).

        ``ridge`` (>= 0, in the units of ``A^T A``) breaks ties between equally good solutions
        towards ``x = 0``; inputs are expected finite and of moderate size (the caller scales).
        """
        P = A.T @ A
        if ridge > 0.0:
            P[np.diag_indices_from(P)] += ridge
        return self.solve_normal(P[self._rows, self._cols], -(A.T @ b), lb, ub)

    def solve_normal(self, Px: Vector, q: Vector, lb: Vector, ub: Vector) -> QPResult:
        """Solve ``min x^T P x / 2 + q^T x`` subject to ``lb <= x <= ub`` from the upper triangle of ``P``.

        ``Px`` holds ``P``'s upper triangle column by column (``P[0, 0], P[0, 1], P[1, 1], P[0, 2],
        ...``: OSQP's CSC order of the pattern set up). :meth:`solve` is this with
        ``P = A^T A + ridge I`` and ``q = -A^T b``; callers that form those in compiled code call it
        directly.
        """
        n = self.n
        Px, q, lb, ub = (as_float_array(a) for a in (Px, q, lb, ub))
        if (Px.shape != (n * (n + 1) // 2,) or q.shape != (n,) or lb.shape != (n,) or ub.shape != (n,)
                or not box_data_ok(Px, q, lb, ub)):
            # OSQP takes a wrong-sized upper triangle silently, runs max_iter iterations on NaN data, and
            # refuses lb > ub by a message only (then solves the previous problem again)
            self.reset()
            return QPResult(np.full(n, np.nan), "failed", 0)
        try:
            self._solver.update(Px=Px, q=q, l=lb, u=ub)
            res = self._solver.solve(raise_error=False)
        except (ValueError, RuntimeError, osqp.OSQPException):
            self.reset()
            return QPResult(np.full(self.n, np.nan), "failed", 0)
        status = _STATUS.get(int(res.info.status_val), "failed")
        x = np.array(res.x, dtype=float)
        if status != "solved" or not np.all(np.isfinite(x)):
            self.reset()
        return QPResult(x, status, int(res.info.iter))

    def reset(self) -> None:
        """Forget the warm start (primal and dual iterates at zero)."""
        self.resets += 1
        self._solver.warm_start(x=np.zeros(self.n), y=np.zeros(self.n))
