"""The 4-variable box-constrained least squares solved exactly in compiled code (active-set enumeration).

:class:`ExactBoxQP` has the interface of :class:`~nhh_pin.control.qp.BoxLeastSquares` (the persistent
OSQP the design card specifies and the loop keeps by default): ``WrenchRenderer(qp=ExactBoxQP())``. The
benchmarks compare the two, and the tests use it as an independent solver of the same problems.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from ..model.compiled_terms import solve_inplace
from .qp import BoxLeastSquares, QPResult, as_float_array, box_data_ok

__all__ = ["ExactBoxQP", "box_qp_exact"]

Vector = NDArray[np.float64]
_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


def _dense_problem(Px: Vector, q: Vector, lb: Vector, ub: Vector) -> tuple[Vector, float]:
    """The box QP's ``P`` (n, n) from its upper triangle ``Px`` (column by column), and the KKT tests' tolerance.

    The tolerance is the round-off of the data: ``1e-10`` of its largest entry (at least 1).
    """
    n = q.size
    P = np.empty((n, n))
    k = 0
    for j in range(n):
        for i in range(j + 1):
            P[i, j] = Px[k]
            P[j, i] = Px[k]
            k += 1
    scale = 0.0
    for i in range(n):
        scale = max(scale, abs(q[i]), abs(lb[i]), abs(ub[i]))
        for j in range(n):
            scale = max(scale, abs(P[i, j]))
    return P, 1e-10 * max(1.0, scale)


def box_qp_exact(Px: Vector, q: Vector, lb: Vector, ub: Vector, x: Vector) -> bool:
    """The 4-variable box QP of :meth:`~nhh_pin.control.qp.BoxLeastSquares.solve_normal`, solved exactly.

    ``min x^T P x / 2 + q^T x`` subject to ``lb <= x <= ub`` (``P`` positive definite, its upper
    triangle ``Px`` column by column): every one of the 3^4 assignments of the variables to free,
    at the lower bound or at the upper bound is solved for the free ones, and the one meeting the
    KKT conditions (feasible, gradient signs of the bound ones) kept. For the benchmark's
    comparison with OSQP only (``nhh-bench-loop`` reports both); the loop keeps OSQP. Returns
    False when no assignment passes (then ``x`` is the feasible one of least objective).
    """
    n = 4
    P, tol = _dense_problem(Px, q, lb, ub)
    for i in range(n):  # what is returned if no assignment has a finite objective: 0 projected on the box
        x[i] = min(max(0.0, lb[i]), ub[i])
    best = np.inf
    cand = np.empty(n)
    A = np.empty((n, n))
    rhs = np.empty((n, 1))
    free = np.empty(n, dtype=np.int64)
    for code in range(81):
        c = code
        nf = 0
        for i in range(n):
            s = c % 3
            c //= 3
            if s == 0:
                free[nf] = i
                nf += 1
                cand[i] = 0.0
            else:
                cand[i] = lb[i] if s == 1 else ub[i]
        if nf:
            Af = A[:nf, :nf]
            bf = rhs[:nf]
            for a in range(nf):
                i = free[a]
                acc = -q[i]
                for j in range(n):
                    is_free = False
                    for b2 in range(nf):
                        if free[b2] == j:
                            is_free = True
                    if not is_free:
                        acc -= P[i, j] * cand[j]
                bf[a, 0] = acc
                for b2 in range(nf):
                    Af[a, b2] = P[i, free[b2]]
            if not solve_inplace(Af, bf):
                continue
            for a in range(nf):
                cand[free[a]] = bf[a, 0]
        feasible = True
        for i in range(n):
            if cand[i] < lb[i] - tol or cand[i] > ub[i] + tol:
                feasible = False
        if not feasible:
            continue
        obj = 0.0
        kkt = True
        c = code
        for i in range(n):
            s = c % 3
            c //= 3
            g = q[i]
            for j in range(n):
                g += P[i, j] * cand[j]
            obj += cand[i] * (0.5 * (g - q[i]) + q[i])
            if (s == 1 and g < -tol) or (s == 2 and g > tol):
                kkt = False
        if kkt:
            for i in range(n):
                x[i] = min(max(cand[i], lb[i]), ub[i])
            return True
        if obj < best:
            best = obj
            for i in range(n):
                x[i] = min(max(cand[i], lb[i]), ub[i])
    return False


def polish_box_qp(Px: Vector, q: Vector, lb: Vector, ub: Vector, x: Vector) -> bool:
    """OSQP's solution ``x`` (n,) of the box QP polished in place: the exact optimum of its active set, if it is one.

    The problem of :meth:`~nhh_pin.control.qp.BoxLeastSquares.solve_normal` (``P``'s upper triangle
    ``Px`` column by column, any ``n``). The variables within ``1e-6 (ub - lb)`` of a bound are taken
    at it, the others solved for exactly (``P_FF x_F = -(q_F + P_FA x_A)``); the result replaces
    ``x`` only if it meets the KKT conditions (within the box, the bound variables' gradient pointing
    out of it, to round-off). Returns whether it did (else ``x`` is OSQP's, untouched). What OSQP's
    own polishing does, which its embedded code leaves out. The shapes are not checked (compiled code
    does not check bounds): :class:`~nhh_pin.control.osqp_embedded.EmbeddedBoxQP` calls it on data it has
    checked.
    """
    n = q.size
    P, tol = _dense_problem(Px, q, lb, ub)
    state = np.zeros(n, dtype=np.int64)  # 0 free, 1 at lb, 2 at ub
    cand = np.empty(n)
    free = np.empty(n, dtype=np.int64)
    nf = 0
    for i in range(n):
        band = 1e-6 * (ub[i] - lb[i])
        if x[i] <= lb[i] + band:
            state[i], cand[i] = 1, lb[i]
        elif x[i] >= ub[i] - band:
            state[i], cand[i] = 2, ub[i]
        else:
            free[nf] = i
            nf += 1
    if nf:
        A = np.empty((nf, nf))
        b = np.empty((nf, 1))
        for a in range(nf):
            i = free[a]
            acc = -q[i]
            for j in range(n):
                if state[j] != 0:
                    acc -= P[i, j] * cand[j]
            b[a, 0] = acc
            for c in range(nf):
                A[a, c] = P[i, free[c]]
        if not solve_inplace(A, b):
            return False
        for a in range(nf):
            cand[free[a]] = b[a, 0]
    for i in range(n):
        if not (lb[i] - tol <= cand[i] <= ub[i] + tol):
            return False
        g = q[i]
        for j in range(n):
            g += P[i, j] * cand[j]
        if (state[i] == 1 and g < -tol) or (state[i] == 2 and g > tol):
            return False
    for i in range(n):
        x[i] = min(max(cand[i], lb[i]), ub[i])
    return True


def stage_box_qp(Px: Vector, q: Vector, lb: Vector, ub: Vector, data: Vector) -> bool:
    """The box QP's data copied into ``data`` (``Px``, ``q``, ``lb``, ``ub`` one after the other); :func:`box_data_ok`."""
    m, n = Px.size, q.size
    for k in range(m):
        data[k] = Px[k]
    for i in range(n):
        data[m + i] = q[i]
        data[m + n + i] = lb[i]
        data[m + 2 * n + i] = ub[i]
    return box_data_ok(Px, q, lb, ub)


# Compiled here, not by decorators: mutmut mutates undecorated functions only, and under
# NUMBA_DISABLE_JIT=1 (how mutation testing runs them) _jit returns each function as it is.
_dense_problem = _jit(_dense_problem)
box_qp_exact = _jit(box_qp_exact)
polish_box_qp = _jit(polish_box_qp)
stage_box_qp = _jit(stage_box_qp)


class ExactBoxQP(BoxLeastSquares):
    """The 4-variable box least squares of :class:`~nhh_pin.control.qp.BoxLeastSquares`, solved in compiled code.

    :func:`box_qp_exact` (active-set enumeration, exact to round-off) behind the same interface,
    for ``WrenchRenderer(qp=ExactBoxQP())``: an option the benchmark compares with the default
    persistent OSQP (which the design card specifies and the loop keeps by default).
    """

    def __init__(self, n: int = 4) -> None:
        if n != 4:
            raise InputError(f"ExactBoxQP: 4 variables only, got {n}")
        self.n = 4
        self.resets = 0
        order = np.array([[i, j] for j in range(4) for i in range(j + 1)])  # as BoxLeastSquares (no OSQP set up)
        self._rows, self._cols = order[:, 0], order[:, 1]
        self.solve_normal(np.array([1.0, 0, 1, 0, 0, 1, 0, 0, 0, 1]), np.zeros(4), -np.ones(4), np.ones(4))  # compile

    def solve_normal(self, Px: Vector, q: Vector, lb: Vector, ub: Vector) -> QPResult:
        """``min x^T P x / 2 + q^T x`` within ``[lb, ub]`` (see :meth:`BoxLeastSquares.solve_normal`).

        Data of the wrong size or not finite: ``"failed"`` (as OSQP's), never read past an array.
        """
        x = np.empty(4)
        Px, q, lb, ub = (as_float_array(a) for a in (Px, q, lb, ub))
        if (Px.shape != (10,) or q.shape != (4,) or lb.shape != (4,) or ub.shape != (4,)
                or not box_data_ok(Px, q, lb, ub)):
            return QPResult(np.full(4, np.nan), "failed", 0)
        ok = box_qp_exact(Px, q, lb, ub, x)
        if not np.isfinite(x).all():
            return QPResult(np.full(4, np.nan), "failed", 0)
        return QPResult(x, "solved" if ok else "inaccurate", 1)

    def reset(self) -> None:
        """Nothing to forget (no warm start)."""
        self.resets += 1
