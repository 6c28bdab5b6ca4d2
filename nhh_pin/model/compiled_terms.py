"""The handle terms and the closure residual of a closed chain, compiled: one call per configuration.

:func:`~nhh_pin.model.handle_terms` of a :class:`~nhh_pin.closed_chain.ChainState` costs tens of
microseconds of Python binding calls around a one-microsecond Pinocchio kernel. :class:`CompiledTerms`
computes the same results with ``numba`` (``nopython``, cached on disk after the first use) from the
model's constants, read once from the ``pinocchio.Model`` and the chain's ``RigidConstraintModel``
objects (joint placements, axes, masses and centres of mass, the gravity vector, the handle frame, the
closures' placements):

* joint placements and world Jacobians as ``computeJointJacobians``;
* the closure residual as :meth:`~nhh_pin.closed_chain.ClosedChain.closure_residual` after ``calc``
  (``-c1Mc2.translation`` for a point closure, ``-log6(c1Mc2)`` for a weld, the chain's structural rows);
* the closure Jacobian as ``getConstraintsJacobian`` (``LOCAL`` reference, 3-D and 6-D contacts);
* the handle Jacobian as ``getFrameJacobian(LOCAL_WORLD_ALIGNED)`` through the closures, the map to the
  rendered directions ``Jt`` and the handle placement;
* the generalised gravity as ``computeGeneralizedGravity`` (each subtree's weight through the joint's
  motion subspace) and its projection ``S^T g``, or its damped version in the blend zone of a
  :class:`~nhh_pin.model.handle.SingularityBlend`, the singularity estimate and the fade.

The tests compare every output with Pinocchio's to 1e-12 at random configurations, assembled or not.
Units: the model's (m, rad, kg, N, N m); frames: Pinocchio's (placements and gravity in the base frame,
closure rows in the first constraint frame, the handle Jacobian ``LOCAL_WORLD_ALIGNED``).

Supported chains: every joint one-dimensional, revolute or prismatic about a frame axis (Pinocchio's
``RX``, ``RY``, ``RZ``, ``PX``, ``PY``, ``PZ``) in tree order, closures as ``LOCAL`` 3-D or 6-D contacts.
Any other model raises :class:`~nhh_pin.errors.InputError` at construction; callers then keep the
Python path. The gravity vector is read from the model at every call; the other constants are a
snapshot: a change to the model's inertias or placements after construction is not seen (build a new
:class:`CompiledTerms`, or a new :class:`~nhh_pin.Device`).
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..closed_chain import ClosedChain
from ..errors import InputError, SingularConfigurationError
from .handle import HandleTerms, SingularityBlend

__all__ = ["O_FADE", "O_INDEX", "O_JH", "O_JT", "O_P", "O_R", "O_RES", "O_SIZE", "O_TG", "CompiledTerms",
           "chain_residual", "chain_terms", "kernel_array", "log3_into", "log6_into", "pack_terms", "read_only",
           "solve_inplace"]

Vector = NDArray[np.float64]
IntVector = NDArray[np.int64]
#: Layout of the packed outputs of :func:`chain_terms`: ``J_h`` (24, row-major), ``Jt`` (16), ``tau_g`` (4),
#: the handle rotation (9) and position (3), the singularity estimate, the fade, the largest closure residual.
O_JH, O_JT, O_TG, O_R, O_P, O_INDEX, O_FADE, O_RES, O_SIZE = 0, 24, 40, 44, 53, 56, 57, 58, 59
_JOINT_CODES = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2, "JointModelPX": 3, "JointModelPY": 4,
                "JointModelPZ": 5}
_HEADER = 8
_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


# ---------------------------------------------------------------------------- packed constants
@_jit
def _int_views(ci: IntVector) -> tuple[IntVector, IntVector, IntVector, IntVector, IntVector, IntVector, IntVector]:
    """``jtype, parent, support (nj, nv), cint (nc, 3), rows, act, pas`` from the packed ints."""
    nj, nc, m, na, npas = ci[0], ci[1], ci[2], ci[3], ci[4]
    nv = nj - 1
    o = _HEADER
    jtype = ci[o:o + nj]
    o += nj
    parent = ci[o:o + nj]
    o += nj
    support = ci[o:o + nj * nv].reshape((nj, nv))
    o += nj * nv
    cint = ci[o:o + nc * 3].reshape((nc, 3))
    o += nc * 3
    rows = ci[o:o + m]
    o += m
    act = ci[o:o + na]
    o += na
    pas = ci[o:o + npas]
    return jtype, parent, support, cint, rows, act, pas


@_jit
def _float_views(ci: IntVector, cf: Vector) -> tuple[Vector, Vector, Vector, Vector, Vector, Vector, Vector, Vector,
                                                     Vector]:
    """``jR, jp, mass, lever, cR, cp, hR, hp, blend`` from the packed floats."""
    nj, nc = ci[0], ci[1]
    o = 0
    jR = cf[o:o + nj * 9].reshape((nj, 3, 3))
    o += nj * 9
    jp = cf[o:o + nj * 3].reshape((nj, 3))
    o += nj * 3
    mass = cf[o:o + nj]
    o += nj
    lever = cf[o:o + nj * 3].reshape((nj, 3))
    o += nj * 3
    cR = cf[o:o + nc * 18].reshape((nc, 2, 3, 3))
    o += nc * 18
    cp = cf[o:o + nc * 6].reshape((nc, 2, 3))
    o += nc * 6
    hR = cf[o:o + 9].reshape((3, 3))
    o += 9
    hp = cf[o:o + 3]
    o += 3
    blend = cf[o:o + 5]
    return jR, jp, mass, lever, cR, cp, hR, hp, blend


# ---------------------------------------------------------------------------- small linear algebra
@_jit
def _cross(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> tuple[float, float, float]:
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@_jit
def solve_inplace(A: Vector, B: Vector) -> bool:
    """Gauss-Jordan with partial pivoting: ``B <- A^-1 B`` (``A`` destroyed); False if a pivot is 0."""
    n = A.shape[0]
    m = B.shape[1]
    for c in range(n):
        p = c
        best = abs(A[c, c])
        for r in range(c + 1, n):
            v = abs(A[r, c])
            if v > best:
                best, p = v, r
        if best == 0.0 or not math.isfinite(best):
            return False
        if p != c:
            for k in range(n):
                A[c, k], A[p, k] = A[p, k], A[c, k]
            for k in range(m):
                B[c, k], B[p, k] = B[p, k], B[c, k]
        inv = 1.0 / A[c, c]
        for k in range(n):
            A[c, k] *= inv
        for k in range(m):
            B[c, k] *= inv
        for r in range(n):
            if r != c:
                fac = A[r, c]
                if fac != 0.0:
                    for k in range(n):
                        A[r, k] -= fac * A[c, k]
                    for k in range(m):
                        B[r, k] -= fac * B[c, k]
    return True


@_jit
def log3_into(R: Vector, w: Vector) -> float:
    """``w = log3(R)`` (3,) [rad]; returns the angle [rad] in [0, pi].

    Away from pi, Pinocchio's formula (``w = theta / (2 sin theta) vee(R - R^T)``, its Taylor
    expansion below 1e-4 rad). Within 1e-2 rad of pi, where that formula loses its digits, the axis
    from the symmetric part of ``R`` (its largest component from the diagonal, the others from the
    off-diagonal sums) and its sign from the antisymmetric part (arbitrary at pi itself, where both
    signs give the same rotation).
    """
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr >= 3.0:
        theta = 0.0
    elif tr <= -1.0:
        theta = math.pi
    else:
        theta = math.acos((tr - 1.0) / 2.0)
    if theta < math.pi - 1e-2:
        t = (theta / math.sin(theta) if theta > 1e-4 else 1.0) / 2.0
        w[0] = t * (R[2, 1] - R[1, 2])
        w[1] = t * (R[0, 2] - R[2, 0])
        w[2] = t * (R[1, 0] - R[0, 1])
        return theta
    x0, x1, x2 = R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]
    theta = math.atan2(0.5 * math.sqrt(x0 * x0 + x1 * x1 + x2 * x2), (tr - 1.0) / 2.0)  # acos loses digits here
    c = math.cos(theta)
    k = 0
    for i in range(1, 3):
        if R[i, i] > R[k, k]:
            k = i
    ak = math.sqrt(max((R[k, k] - c) / (1.0 - c), 0.0))
    a = np.empty(3)
    for j in range(3):
        a[j] = ak if j == k else (R[j, k] + R[k, j]) / (2.0 * (1.0 - c) * ak)
    s = a[0] * x0 + a[1] * x1 + a[2] * x2
    sign = -1.0 if s < 0.0 else 1.0
    n = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    for j in range(3):
        w[j] = sign * theta * a[j] / n
    return theta


@_jit
def log6_into(R: Vector, p: Vector, w: Vector, v: Vector) -> None:
    """``log6((R, p)) = [v; w]`` into ``w``, ``v`` (3,) [rad, m] (Pinocchio's ``log6``).

    ``w = log3(R)`` and ``v = alpha p - w x p / 2 + beta (w . p) w`` with Pinocchio's ``alpha``,
    ``beta`` and their Taylor expansions below 1e-4 rad.
    """
    theta = log3_into(R, w)
    t2 = theta * theta
    if theta < 1e-4:
        alpha = 1.0 - t2 / 12.0 - t2 * t2 / 720.0
        beta = 1.0 / 12.0 + t2 / 720.0
    else:
        st, ct = math.sin(theta), math.cos(theta)
        alpha = theta * st / (2.0 * (1.0 - ct))
        beta = 1.0 / t2 - st / (2.0 * theta * (1.0 - ct))
    c0, c1, c2 = _cross(w[0], w[1], w[2], p[0], p[1], p[2])
    wp = w[0] * p[0] + w[1] * p[1] + w[2] * p[2]
    for r in range(3):
        v[r] = alpha * p[r] - 0.5 * (c0 if r == 0 else (c1 if r == 1 else c2)) + beta * wp * w[r]


# ---------------------------------------------------------------------------- kinematics of the tree
@_jit
def _placements(ci: IntVector, cf: Vector, q: Vector, oR: Vector, op: Vector, J: Vector, jacobian: bool) -> None:
    """World placements ``oR`` (nj, 3, 3), ``op`` (nj, 3) of every joint at ``q``; ``J`` (6, nv) their twists.

    ``J`` holds the world-frame joint Jacobian columns ``[v; w]`` (``computeJointJacobians``) when
    ``jacobian``.
    """
    jtype, parent, _, _, _, _, _ = _int_views(ci)
    jR, jp, _, _, _, _, _, _, _ = _float_views(ci, cf)
    nj = parent.size
    for r in range(3):
        for c in range(3):
            oR[0, r, c] = 1.0 if r == c else 0.0
        op[0, r] = 0.0
    R0 = np.empty((3, 3))
    p0 = np.empty(3)
    for i in range(1, nj):
        par = parent[i]
        x = q[i - 1]
        for r in range(3):  # parent placement * joint placement
            for c in range(3):
                R0[r, c] = oR[par, r, 0] * jR[i, 0, c] + oR[par, r, 1] * jR[i, 1, c] + oR[par, r, 2] * jR[i, 2, c]
            p0[r] = op[par, r] + oR[par, r, 0] * jp[i, 0] + oR[par, r, 1] * jp[i, 1] + oR[par, r, 2] * jp[i, 2]
        t = jtype[i]
        ax = t % 3
        if t < 3:  # revolute about axis ax: R0 Rot_ax(x)
            cx, sx = math.cos(x), math.sin(x)
            a, b = (ax + 1) % 3, (ax + 2) % 3
            for r in range(3):
                ca, cb = R0[r, a], R0[r, b]
                oR[i, r, a] = ca * cx + cb * sx
                oR[i, r, b] = -ca * sx + cb * cx
                oR[i, r, ax] = R0[r, ax]
                op[i, r] = p0[r]
            if jacobian:
                w0, w1, w2 = oR[i, 0, ax], oR[i, 1, ax], oR[i, 2, ax]
                v0, v1, v2 = _cross(op[i, 0], op[i, 1], op[i, 2], w0, w1, w2)
                J[0, i - 1], J[1, i - 1], J[2, i - 1] = v0, v1, v2
                J[3, i - 1], J[4, i - 1], J[5, i - 1] = w0, w1, w2
        else:  # prismatic along axis ax
            for r in range(3):
                for c in range(3):
                    oR[i, r, c] = R0[r, c]
                op[i, r] = p0[r] + R0[r, ax] * x
            if jacobian:
                J[0, i - 1], J[1, i - 1], J[2, i - 1] = R0[0, ax], R0[1, ax], R0[2, ax]
                J[3, i - 1], J[4, i - 1], J[5, i - 1] = 0.0, 0.0, 0.0


@_jit
def _constraint_frames(ci: IntVector, cf: Vector, oR: Vector, op: Vector, k: int, oM: Vector, om: Vector) -> None:
    """World placements ``oM`` (2, 3, 3), ``om`` (2, 3) of closure ``k``'s two frames."""
    _, _, _, cint, _, _, _ = _int_views(ci)
    _, _, _, _, cR, cpl, _, _, _ = _float_views(ci, cf)
    for s in range(2):
        jid = cint[k, 1 + s]
        for r in range(3):
            for c in range(3):
                oM[s, r, c] = (oR[jid, r, 0] * cR[k, s, 0, c] + oR[jid, r, 1] * cR[k, s, 1, c]
                               + oR[jid, r, 2] * cR[k, s, 2, c])
            om[s, r] = (op[jid, r] + oR[jid, r, 0] * cpl[k, s, 0] + oR[jid, r, 1] * cpl[k, s, 1]
                        + oR[jid, r, 2] * cpl[k, s, 2])


@_jit
def _residual_norm(ci: IntVector, cf: Vector, oR: Vector, op: Vector) -> float:
    """Largest absolute closure residual [m or rad] over the chain's structural rows (placements computed)."""
    _, _, _, cint, rows, _, _ = _int_views(ci)
    nc = cint.shape[0]
    oM = np.empty((2, 3, 3))
    om = np.empty((2, 3))
    c1R2 = np.empty((3, 3))
    t = np.empty(3)
    w = np.empty(3)
    v = np.empty(3)
    full = np.empty(6 * nc)
    row = 0
    for k in range(nc):
        _constraint_frames(ci, cf, oR, op, k, oM, om)
        for r in range(3):  # c1Mc2 = oM1^-1 oM2: rotation R1^T R2, translation R1^T (p2 - p1)
            t[r] = (oM[0, 0, r] * (om[1, 0] - om[0, 0]) + oM[0, 1, r] * (om[1, 1] - om[0, 1])
                    + oM[0, 2, r] * (om[1, 2] - om[0, 2]))
            for c in range(3):
                c1R2[r, c] = oM[0, 0, r] * oM[1, 0, c] + oM[0, 1, r] * oM[1, 1, c] + oM[0, 2, r] * oM[1, 2, c]
        if cint[k, 0] == 3:
            for r in range(3):
                full[row + r] = -t[r]
            row += 3
        else:
            log6_into(c1R2, t, w, v)
            for r in range(3):
                full[row + r] = -v[r]
                full[row + 3 + r] = -w[r]
            row += 6
    top = 0.0
    for r in range(rows.size):
        a = abs(full[rows[r]])
        if not a <= top:  # NaN propagates as NaN
            top = a
    return top


@_jit
def chain_residual(ci: IntVector, cf: Vector, q: Vector) -> float:
    """The largest absolute closure residual [m or rad] at ``q`` (nq,) (:attr:`ChainState.residual_norm`)."""
    nj = ci[0]
    oR = np.empty((nj, 3, 3))
    op = np.empty((nj, 3))
    J = np.empty((6, 0))
    _placements(ci, cf, q, oR, op, J, False)
    return _residual_norm(ci, cf, oR, op)


@_jit
def chain_terms(ci: IntVector, cf: Vector, grav: Vector, q: Vector, gravity_on: bool, out: Vector) -> int:
    """The handle terms at ``q`` packed into ``out`` (layout ``O_*``): a code.

    0: every entry of ``out`` written and finite; 1: a singular passive closure Jacobian; 2: the
    gravity vector ``grav`` (3,) [m/s^2] (base frame) is not finite; 3: terms computed but not all
    finite (an overflow near a singularity). ``out[O_RES]`` holds the largest closure residual at
    ``q`` [m or rad] for codes 0, 1 and 3.
    """
    for r in range(3):
        if not math.isfinite(grav[r]):
            return 2
    code = _chain_terms(ci, cf, grav, q, gravity_on, out)
    if code == 0:
        for j in range(O_RES):
            if not math.isfinite(out[j]):
                return 3
    return code


@_jit
def _chain_terms(ci: IntVector, cf: Vector, grav: Vector, q: Vector, gravity_on: bool, out: Vector) -> int:
    """:func:`chain_terms` without its checks: 0, or 1 at a singular ``J_p``."""
    jtype, parent, support, cint, rows, act, pas = _int_views(ci)
    _, _, mass, lever, _, _, hR, hp, blend = _float_views(ci, cf)
    nj = parent.size  # joints including the universe (0)
    nv = nj - 1
    oR = np.empty((nj, 3, 3))
    op = np.empty((nj, 3))
    J = np.zeros((6, nv))  # world-frame joint Jacobian columns [v; w] (computeJointJacobians)
    _placements(ci, cf, q, oR, op, J, True)
    out[O_RES] = _residual_norm(ci, cf, oR, op)
    # ---- the closure Jacobian, every row (RigidConstraintModel.jacobian, LOCAL), then the structural rows
    nc = cint.shape[0]
    nfull = 0
    for k in range(nc):
        nfull += 3 if cint[k, 0] == 3 else 6
    Jc = np.zeros((nfull, nv))
    oM = np.empty((2, 3, 3))
    om = np.empty((2, 3))
    c1R2 = np.empty((3, 3))
    loc = np.empty((2, 3))
    row = 0
    for k in range(nc):
        _constraint_frames(ci, cf, oR, op, k, oM, om)
        for r in range(3):  # c1Mc2.rotation = R1^T R2
            for c in range(3):
                c1R2[r, c] = oM[0, 0, r] * oM[1, 0, c] + oM[0, 1, r] * oM[1, 1, c] + oM[0, 2, r] * oM[1, 2, c]
        j1, j2 = cint[k, 1], cint[k, 2]
        dim = 3 if cint[k, 0] == 3 else 6
        for col in range(nv):
            s1, s2 = support[j1, col] != 0, support[j2, col] != 0
            if not (s1 or s2):
                continue
            sign = 0 if s1 == s2 else (1 if s1 else -1)
            vx, vy, vz, wx, wy, wz = J[0, col], J[1, col], J[2, col], J[3, col], J[4, col], J[5, col]
            if dim == 3:
                for s in range(2):  # oMc.actInv(J col).linear = R^T (v - p x w)
                    e0, e1, e2 = _cross(om[s, 0], om[s, 1], om[s, 2], wx, wy, wz)
                    d0, d1, d2 = vx - e0, vy - e1, vz - e2
                    for r in range(3):
                        loc[s, r] = oM[s, 0, r] * d0 + oM[s, 1, r] * d1 + oM[s, 2, r] * d2
                for r in range(3):
                    rot2 = c1R2[r, 0] * loc[1, 0] + c1R2[r, 1] * loc[1, 1] + c1R2[r, 2] * loc[1, 2]
                    if sign == 0:
                        Jc[row + r, col] = loc[0, r] - rot2
                    elif sign == 1:
                        Jc[row + r, col] = loc[0, r]
                    else:
                        Jc[row + r, col] = -rot2
            elif sign != 0:
                e0, e1, e2 = _cross(om[0, 0], om[0, 1], om[0, 2], wx, wy, wz)
                d0, d1, d2 = vx - e0, vy - e1, vz - e2
                for r in range(3):
                    Jc[row + r, col] = sign * (oM[0, 0, r] * d0 + oM[0, 1, r] * d1 + oM[0, 2, r] * d2)
                    Jc[row + 3 + r, col] = sign * (oM[0, 0, r] * wx + oM[0, 1, r] * wy + oM[0, 2, r] * wz)
        row += dim
    m = rows.size
    na, npas = act.size, pas.size
    Jp = np.empty((m, npas))
    Ja = np.empty((m, na))
    for r in range(m):
        for c in range(npas):
            Jp[r, c] = Jc[rows[r], pas[c]]
        for c in range(na):
            Ja[r, c] = Jc[rows[r], act[c]]
    # ---- the passive inverse and the velocity map G = Jp^-1 Ja
    work = Jp.copy()
    inv = np.zeros((npas, npas))
    for r in range(npas):
        inv[r, r] = 1.0
    if not solve_inplace(work, inv):
        return 1
    nJp, ninv = 0.0, 0.0
    for r in range(npas):
        for c in range(npas):
            if not math.isfinite(inv[r, c]):
                return 1
            nJp += Jp[r, c] * Jp[r, c]
            ninv += inv[r, c] * inv[r, c]
    G = np.empty((npas, na))
    for r in range(npas):
        for c in range(na):
            acc = 0.0
            for k in range(m):
                acc += inv[r, k] * Ja[k, c]
            G[r, c] = acc
    index = 1.0 / math.sqrt(nJp * ninv)
    # ---- the handle: placement, LOCAL_WORLD_ALIGNED Jacobian through the closures, rendered directions
    hj = ci[5]
    R_out = out[O_R:O_R + 9].reshape((3, 3))
    p_out = out[O_P:O_P + 3]
    for r in range(3):
        for c in range(3):
            R_out[r, c] = oR[hj, r, 0] * hR[0, c] + oR[hj, r, 1] * hR[1, c] + oR[hj, r, 2] * hR[2, c]
        p_out[r] = op[hj, r] + oR[hj, r, 0] * hp[0] + oR[hj, r, 1] * hp[1] + oR[hj, r, 2] * hp[2]
    Jf = np.zeros((6, nv))
    for col in range(nv):
        if support[hj, col] != 0:
            wx, wy, wz = J[3, col], J[4, col], J[5, col]
            e0, e1, e2 = _cross(p_out[0], p_out[1], p_out[2], wx, wy, wz)
            Jf[0, col], Jf[1, col], Jf[2, col] = J[0, col] - e0, J[1, col] - e1, J[2, col] - e2
            Jf[3, col], Jf[4, col], Jf[5, col] = wx, wy, wz
    J_h = out[O_JH:O_JH + 24].reshape((6, 4))
    Jt = out[O_JT:O_JT + 16].reshape((4, 4))
    for r in range(6):
        for c in range(na):
            acc = 0.0
            for k in range(npas):
                acc += Jf[r, pas[k]] * G[k, c]
            J_h[r, c] = Jf[r, act[c]] - acc
    for c in range(na):
        for r in range(3):
            Jt[r, c] = R_out[0, r] * J_h[0, c] + R_out[1, r] * J_h[1, c] + R_out[2, r] * J_h[2, c]
        Jt[3, c] = R_out[0, 2] * J_h[3, c] + R_out[1, 2] * J_h[4, c] + R_out[2, 2] * J_h[5, c]
    # ---- SingularityBlend (zero, full, damping, on, -): the fade by smoothstep
    zero, full, damping = blend[0], blend[1], blend[2]
    x = (index - zero) / (full - zero)
    if blend[3] == 0.0:
        fade = 1.0
    elif x <= 0.0:
        fade = 0.0
    elif x >= 1.0:
        fade = 1.0
    else:
        fade = x * x * (3.0 - 2.0 * x)
    out[O_INDEX] = index
    out[O_FADE] = fade
    tau_g = out[O_TG:O_TG + 4]
    if not gravity_on:
        tau_g[:] = 0.0
        return 0
    # ---- the generalised gravity: each subtree's weight through the joint's motion subspace
    mc = np.zeros((nj, 3))  # mass-weighted centres of mass [kg m] of the subtrees (base frame)
    ms = np.zeros(nj)
    for i in range(1, nj):
        ms[i] = mass[i]
        for r in range(3):
            mc[i, r] = mass[i] * (op[i, r] + oR[i, r, 0] * lever[i, 0] + oR[i, r, 1] * lever[i, 1]
                                  + oR[i, r, 2] * lever[i, 2])
    for i in range(nj - 1, 0, -1):
        par = parent[i]
        if par > 0:
            ms[par] += ms[i]
            for r in range(3):
                mc[par, r] += mc[i, r]
    g = np.empty(nv)
    gx, gy, gz = -grav[0], -grav[1], -grav[2]
    for i in range(1, nj):
        fx, fy, fz = ms[i] * gx, ms[i] * gy, ms[i] * gz
        nx, ny, nz = _cross(mc[i, 0], mc[i, 1], mc[i, 2], gx, gy, gz)
        col = i - 1
        g[col] = J[0, col] * fx + J[1, col] * fy + J[2, col] * fz + J[3, col] * nx + J[4, col] * ny + J[5, col] * nz
    exact = np.empty(na)
    for c in range(na):
        acc = 0.0
        for k in range(npas):
            acc += G[k, c] * g[pas[k]]
        exact[c] = g[act[c]] - acc
    if fade >= 1.0:
        for c in range(na):
            tau_g[c] = exact[c]
        return 0
    # the damped least squares (ChainState.damped_project): (Jp^T Jp + lambda^2 I)^-1 Jp^T Ja, lambda = d |Jp|_F
    lam2 = (damping * damping) * nJp
    JtJ = np.empty((npas, npas))
    rhs = np.empty((npas, na))
    for r in range(npas):
        for c in range(npas):
            acc = 0.0
            for k in range(m):
                acc += Jp[k, r] * Jp[k, c]
            JtJ[r, c] = acc
        JtJ[r, r] += lam2
        for c in range(na):
            acc = 0.0
            for k in range(m):
                acc += Jp[k, r] * Ja[k, c]
            rhs[r, c] = acc
    if not solve_inplace(JtJ, rhs):
        return 1
    for c in range(na):
        acc = 0.0
        for k in range(npas):
            acc += rhs[k, c] * g[pas[k]]
        damped = g[act[c]] - acc
        tau_g[c] = damped if fade <= 0.0 else fade * exact[c] + (1.0 - fade) * damped
    return 0


def pack_terms(terms: HandleTerms) -> Vector:
    """The packed form (layout ``O_*``, :func:`chain_terms`'s) of :class:`~nhh_pin.model.HandleTerms` (residual 0)."""
    out = np.empty(O_SIZE)
    out[O_JH:O_JT] = terms.J_h.ravel()
    out[O_JT:O_TG] = terms.Jt.ravel()
    out[O_TG:O_R] = terms.tau_g
    M = terms.placement
    out[O_R:O_P] = M.rotation.ravel()
    out[O_P:O_INDEX] = M.translation
    out[O_INDEX] = terms.singularity_index
    out[O_FADE] = terms.fade
    out[O_RES] = 0.0
    return out


def kernel_array(a: Vector) -> Vector:
    """``a`` itself when it is C-contiguous and writable, else a copy that is.

    The compiled functions are compiled for those arrays (at construction); a strided or read-only
    array would make numba compile a new variant, for seconds, in the middle of a call.
    """
    flags = a.flags
    return a if flags.c_contiguous and flags.writeable else np.array(a, dtype=np.float64)


def read_only(a: Vector) -> Vector:
    """A read-only copy of ``a`` (compiled functions are typed by writability too: warm both up)."""
    b = np.array(a, dtype=float)
    b.flags.writeable = False
    return b


# ---------------------------------------------------------------------------- the object
class CompiledTerms:
    """The compiled :func:`~nhh_pin.model.handle_terms` and closure residual of a closed chain (module docstring).

    Parameters
    ----------
    chain : ClosedChain
        The closed chain; its model's constants are read once.
    handle_frame : int
        Id of the frame whose terms are computed (the nHH's ``handle``).
    blend : SingularityBlend, optional
        The blend of the gravity compensation near parallel singularities (as for
        :func:`~nhh_pin.model.handle_terms`); without it the compensation is exact and ``fade = 1``.

    Attributes
    ----------
    ci, cf : numpy.ndarray
        The packed integer and float constants (read-only), the arguments of :func:`chain_terms` and
        :func:`chain_residual`.
    model : pinocchio.Model
        The model the constants were read from (kept alive; its gravity is read at every call).

    Raises
    ------
    InputError
        A chain the compiled code does not support (module docstring).
    """

    def __init__(self, chain: ClosedChain, handle_frame: int, blend: SingularityBlend | None = None) -> None:
        model = chain.model
        self.blend = blend
        nj, nv = model.njoints, model.nv
        if model.nq != nv or nv != nj - 1:
            raise InputError("CompiledTerms: expected one-dimensional joints only (nq = nv = njoints - 1)")
        jtype = np.full(nj, -1, dtype=np.int64)
        jR, jp, mass, lever = np.zeros((nj, 3, 3)), np.zeros((nj, 3)), np.zeros(nj), np.zeros((nj, 3))
        for i in range(1, nj):
            short = model.joints[i].shortname()
            if short not in _JOINT_CODES or model.joints[i].idx_q != i - 1 or model.joints[i].idx_v != i - 1:
                raise InputError(f"CompiledTerms: joint {model.names[i]!r} ({short}) is not supported: expected a "
                                 "revolute or prismatic joint about a frame axis, in tree order")
            jtype[i] = _JOINT_CODES[short]
            M = model.jointPlacements[i]
            jR[i], jp[i] = M.rotation, M.translation
            mass[i] = model.inertias[i].mass
            lever[i] = model.inertias[i].lever
        support = np.zeros((nj, nv), dtype=np.int64)
        for i in range(1, nj):
            j = i
            while j > 0:
                support[i, model.joints[j].idx_v] = 1
                j = model.parents[j]
        cms = list(chain.constraint_models)
        cint = np.zeros((len(cms), 3), dtype=np.int64)
        cR, cp = np.zeros((len(cms), 2, 3, 3)), np.zeros((len(cms), 2, 3))
        for k, cm in enumerate(cms):
            if cm.reference_frame != pin.LOCAL or cm.type not in (pin.ContactType.CONTACT_3D, pin.ContactType.CONTACT_6D):
                raise InputError("CompiledTerms: closures must be LOCAL 3-D or 6-D contacts")
            cint[k] = (3 if cm.type == pin.ContactType.CONTACT_3D else 6, cm.joint1_id, cm.joint2_id)
            cR[k, 0], cp[k, 0] = cm.joint1_placement.rotation, cm.joint1_placement.translation
            cR[k, 1], cp[k, 1] = cm.joint2_placement.rotation, cm.joint2_placement.translation
        rows = np.asarray(chain.rows, dtype=np.int64)
        act = np.asarray(chain.actuated_v, dtype=np.int64)
        pas = np.asarray(chain.passive_v, dtype=np.int64)
        if act.size != 4:
            raise InputError(f"CompiledTerms: expected 4 actuated joints (the handle terms are 4-wide), got {act.size}")
        frame = model.frames[handle_frame]
        header = np.array([nj, len(cms), rows.size, act.size, pas.size, int(frame.parentJoint), 0, 0], dtype=np.int64)
        ci = np.concatenate([header, jtype, model.parents, support.ravel(), cint.ravel(), rows, act, pas]).astype(np.int64)
        blend_v = np.array([0.0, 1.0, 1.0, 0.0, 1.0])
        if blend is not None:
            blend_v[:4] = (blend.zero, blend.full, blend.damping, 1.0)
        self.model = model
        # the binding returns a map of the model's memory: one view then follows every change of the gravity
        a, b = model.gravity.linear, model.gravity.linear
        live = (isinstance(a, np.ndarray) and a.dtype == np.float64 and a.flags.c_contiguous and a.flags.writeable
                and a.__array_interface__["data"][0] == b.__array_interface__["data"][0])
        self._gravity_view: Vector | None = a if live else None
        cf = np.concatenate([jR.ravel(), jp.ravel(), mass, lever.ravel(), cR.ravel(), cp.ravel(),
                             frame.placement.rotation.ravel(), frame.placement.translation, blend_v]).astype(float)
        ci.flags.writeable = False
        cf.flags.writeable = False
        self.ci, self.cf = ci, cf
        self.nq = int(nv)
        q0 = pin.neutral(model)
        for q in (q0, read_only(q0)):  # compile (or load the cache) now, not in a cycle
            chain_terms(ci, cf, self.gravity, q, True, np.empty(O_SIZE))
            chain_residual(ci, cf, q)

    def evaluate(self, q: Vector, gravity: bool = True) -> tuple[int, Vector]:
        """``(code, packed)`` at ``q`` (nq,) float64 (its values not checked): code 0, 1 at a parallel singularity.

        ``packed`` (layout ``O_*``) holds the terms (valid and finite for code 0) and the closure
        residual; code 3: terms that are not all finite (an overflow next to a singularity).

        Raises
        ------
        InputError
            The model's gravity vector is not finite.
        """
        out = np.empty(O_SIZE)
        g = self.gravity
        code = chain_terms(self.ci, self.cf, g, kernel_array(q), gravity, out)
        if code == 2:
            raise InputError(f"the model's gravity vector is not finite: {g.tolist()} [m/s^2]")
        return code, out

    def residual_norm(self, q: Vector) -> float:
        """Largest absolute closure residual [m or rad] at ``q`` (nq,) float64 (its values not checked)."""
        return float(chain_residual(self.ci, self.cf, kernel_array(q)))

    @property
    def gravity(self) -> Vector:
        """The model's gravity vector (3,) [m/s^2], as the model has it now (never a stale copy).

        A view of the model's own memory where Pinocchio's binding gives one (checked when built:
        the model is kept alive by this object), else read from the model at each call.
        """
        view = self._gravity_view
        return view if view is not None else np.asarray(self.model.gravity.linear, dtype=np.float64)

    @staticmethod
    def unpack(out: Vector) -> HandleTerms:
        """The :class:`~nhh_pin.model.HandleTerms` of packed outputs (views of ``out``, the placement a copy)."""
        return HandleTerms(out[O_JH:O_JT].reshape(6, 4), out[O_JT:O_TG].reshape(4, 4), out[O_TG:O_R],
                           pin.SE3(out[O_R:O_P].reshape(3, 3), out[O_P:O_INDEX]), float(out[O_INDEX]),
                           float(out[O_FADE]))

    def terms(self, q: Vector, gravity: bool = True) -> HandleTerms:
        """:func:`~nhh_pin.model.handle_terms` at the assembled configuration ``q`` (nq,) (not checked).

        Raises
        ------
        SingularConfigurationError
            At a parallel singularity (the passive closure Jacobian cannot be inverted).
        """
        code, out = self.evaluate(q, gravity)
        if code:
            raise SingularConfigurationError("parallel singularity: the passive joints are not determined by the "
                                             "actuated ones at this q (singular passive closure Jacobian)")
        return self.unpack(out)
