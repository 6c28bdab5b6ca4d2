"""The wrench-rendering laws on packed handle terms, compiled: the exact path and the box QP's set-up.

The same arithmetic as :meth:`~nhh_pin.control.wrench.WrenchRenderer.command`, on the packed outputs
of :func:`~nhh_pin.model.compiled_terms.chain_terms` (layout ``O_*``), for the renderer's fast path and
the haptic loop's compiled cycle: :func:`render_exact` (the gravity share plus ``J_h^T F`` through the
capstans when it fits the limits), :func:`qp_prepare` (the box-constrained least squares that shares a
saturating request among the motors, formed for OSQP) and :func:`qp_finish` (its solution as motor
torques within the limits). Units: N, N m (wrench, motor torques), the capstan ratios of
:class:`~nhh_pin.model.Transmission`.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from ..model.compiled_terms import O_JH, O_JT, O_TG, solve_inplace

__all__ = ["HUGE", "Q_A", "Q_GM", "Q_HI", "Q_L", "Q_LO", "Q_PX", "Q_Q", "Q_SIZE", "Q_T", "Q_U", "TARGET_CAP",
           "TIE_BREAK", "qp_finish", "qp_prepare", "render_exact"]

Vector = NDArray[np.float64]
#: Requests above this [N, N m] are handled in units of their size (``J_h^T F`` must not overflow).
HUGE = 1e150
#: Relative ridge of the box QP (ties broken towards the gravity share).
TIE_BREAK = 1e-7
#: A box-QP target beyond this many times the budget's reach is shrunk to it
#: (:func:`~nhh_pin.control.wrench.capped_target`).
TARGET_CAP = 1e6
_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


def render_exact(terms: Vector, F: Vector, ratios: Vector, limits: Vector, tau: Vector) -> int:
    """The exact path of :meth:`~nhh_pin.control.wrench.WrenchRenderer.command` on packed terms.

    Returns 0 with ``tau`` (4,) [N m] the gravity share plus ``J_h^T F`` through the capstans when
    that fits the limits, 1 with ``tau`` the clipped gravity share when gravity alone exceeds a
    limit (``"gravity_clipped"``), 2 when the request saturates (the renderer's QP must run), 3
    for a request the renderer handles in scaled units (above 1e150) or a non-finite one, 4 when
    the terms (``J_h``, the gravity compensation) are not finite (nothing can be rendered; checked
    first, whatever the request).
    """
    for j in range(24):  # first: no request may reach terms that are not finite
        if not math.isfinite(terms[O_JH + j]):
            return 4
    for c in range(4):
        if not math.isfinite(terms[O_TG + c]):
            return 4
    for j in range(6):
        if not abs(F[j]) <= HUGE:
            return 3
    clipped = False
    fits = True
    for c in range(4):
        lim = limits[c]
        g_raw = terms[O_TG + c] / ratios[c]
        g_m = min(max(g_raw, -lim), lim)
        if g_m != g_raw:
            clipped = True
        acc = 0.0
        for r in range(6):
            acc += terms[O_JH + 4 * r + c] * F[r]
        x = acc / ratios[c]
        if not (x >= -lim - g_m and x <= lim - g_m):
            fits = False
        tau[c] = g_m + x
    if clipped:
        for c in range(4):
            lim = limits[c]
            tau[c] = min(max(terms[O_TG + c] / ratios[c], -lim), lim)
        return 1
    if not fits:
        return 2
    for c in range(4):  # within the limits up to round-off: clipped so that not even an ulp exceeds them
        tau[c] = min(max(tau[c], -limits[c]), limits[c])
    return 0


#: Layout of :func:`qp_prepare`'s buffer: Px (10), q, l, u, lower, upper, gravity share (4 each), A (16), target (4).
Q_PX, Q_Q, Q_L, Q_U, Q_LO, Q_HI, Q_GM, Q_A, Q_T, Q_SIZE = 0, 10, 14, 18, 22, 26, 30, 34, 50, 54


def qp_prepare(terms: Vector, F: Vector, ratios: Vector, limits: Vector, weights: Vector, tie_break: float,
               target_cap: float, buf: Vector) -> int:
    """The box QP of :meth:`~nhh_pin.control.wrench.WrenchRenderer._box_qp` for OSQP, formed in ``buf``.

    For a request that saturates (:func:`render_exact` code 2): the budget, ``A = W Jt^-T R``, the
    target, the ridge, then ``P = A^T A + ridge I`` (upper triangle, column by column),
    ``q = -A^T target`` and the bounds [N m]. Returns 0, or 1 when ``Jt`` cannot be inverted, ``A`` /
    the target is not finite or the target is beyond ``target_cap`` times the budget's reach
    (:func:`~nhh_pin.control.wrench.capped_target`): the renderer's own path then runs.
    """
    inv = np.zeros((4, 4))
    Jt = np.empty((4, 4))
    for r in range(4):
        inv[r, r] = 1.0
        for c in range(4):
            Jt[r, c] = terms[O_JT + 4 * r + c]
    if not solve_inplace(Jt, inv):
        return 1
    tau_w = np.empty(4)
    for c in range(4):
        lim = limits[c]
        g_m = min(max(terms[O_TG + c] / ratios[c], -lim), lim)
        buf[Q_GM + c] = g_m
        buf[Q_LO + c] = -lim - g_m
        buf[Q_HI + c] = lim - g_m
        acc = 0.0
        for r in range(6):
            acc += terms[O_JH + 4 * r + c] * F[r]
        tau_w[c] = acc
    A = buf[Q_A:Q_A + 16].reshape((4, 4))
    target = buf[Q_T:Q_T + 4]
    big = 0.0
    for r in range(4):
        acc = 0.0
        for c in range(4):
            A[r, c] = (weights[r] * inv[c, r]) * ratios[c]
            if not math.isfinite(A[r, c]):
                return 1
            acc += inv[c, r] * tau_w[c]
        target[r] = weights[r] * acc
        if not math.isfinite(target[r]):
            return 1
        big = max(big, abs(target[r]))
    col = 0.0
    reach = 0.0
    for c in range(4):
        acc = 0.0
        for r in range(4):
            acc += A[r, c] * A[r, c]
        col = max(col, acc)
        reach += acc ** 0.5 * max(abs(buf[Q_LO + c]), abs(buf[Q_HI + c]))
    if big > target_cap * reach:
        return 1  # a request far beyond the motors: the renderer's own path caps it (and resets the warm start)
    ridge = (tie_break * col ** 0.5) ** 2
    k = 0
    for j in range(4):
        for i in range(j + 1):
            acc = 0.0
            for r in range(4):
                acc += A[r, i] * A[r, j]
            buf[Q_PX + k] = acc + ridge if i == j else acc
            k += 1
        acc = 0.0
        for r in range(4):
            acc += A[r, j] * target[r]
        buf[Q_Q + j] = -acc
        buf[Q_L + j] = buf[Q_LO + j]
        buf[Q_U + j] = buf[Q_HI + j]
    return 0


def qp_finish(x: Vector, buf: Vector, limits: Vector, tau: Vector) -> bool:
    """The motor torques ``tau`` (4,) [N m] of OSQP's solution ``x`` [N m]; False if not finite."""
    for c in range(4):
        v = x[c]
        if not math.isfinite(v):
            return False
        v = min(max(v, buf[Q_LO + c]), buf[Q_HI + c])
        lim = limits[c]
        tau[c] = min(max(buf[Q_GM + c] + v, -lim), lim)
    return True


# Compiled here, not by decorators: mutmut mutates undecorated functions only, and under
# NUMBA_DISABLE_JIT=1 (how mutation testing runs them) _jit returns each function as it is.
render_exact = _jit(render_exact)
qp_prepare = _jit(qp_prepare)
qp_finish = _jit(qp_finish)
