"""The compiled per-cycle kernel of the haptic loop: warm forward kinematics, handle terms, rendering.

The haptic cycle's arithmetic is small (a 14-joint tree, ten closure rows, 4 x 4 maps), so in
Python and numpy it is almost all call overhead. :class:`CycleKernel` compiles it with ``numba``
(``nopython``, cached on disk after the first use) and keeps the results of the Python path:

* :meth:`CycleKernel.warm` is :meth:`nhh_pin.kinematics.ForwardKinematics.warm_checked`: the
  same Newton on the reduced closures ``(beta1, phi_p)``, the same mode and limit checks, the
  same analytic completion of the tree (the same operations, in the same order);
* :meth:`CycleKernel.terms` is :func:`nhh_pin.model.handle_terms` of a
  :class:`~nhh_pin.closed_chain.ChainState` update. It runs the kinematics of the Pinocchio tree
  itself from the model's constants, read once from the ``pinocchio.Model`` (joint placements,
  axes, inertias, the handle frame, the closures' ``RigidConstraintModel`` placements): joint
  placements and world Jacobians as ``computeJointJacobians``, the closure Jacobian as
  ``getConstraintsJacobian`` (``LOCAL`` reference, 3-D and 6-D contacts, the chain's structural
  rows), the handle Jacobian as ``getFrameJacobian(LOCAL_WORLD_ALIGNED)``, the generalised
  gravity as ``computeGeneralizedGravity`` (each subtree's weight through the joint's motion
  subspace); then the velocity map through the inverse of the passive closure Jacobian
  (Gauss-Jordan with partial pivoting), the singularity estimate, the
  :class:`~nhh_pin.model.handle.SingularityBlend` of the gravity compensation and its fade;
* :meth:`CycleKernel.pre_pose` and :meth:`CycleKernel.pre_terms` are the first half of a normal
  cycle of :meth:`~nhh_pin.HapticLoop.step` in two calls (readings checked and unwrapped, the
  clock, the warm step; the terms and the gravity fallback), and the module functions :func:`update_rates`,
  :func:`limit_wrench_into`, :func:`render_exact` and :func:`output_into` are the rest of it
  (the rate filters, :func:`~nhh_pin.control.safety.limit_wrench`, the exact path of
  :meth:`~nhh_pin.control.wrench.WrenchRenderer.command`, the clip and the slew limit).

The tests compare all of it with the Python path to 1e-12 over a recorded gesture and at random
configurations. Units: the model's (m, rad, kg, N, N m); frames: Pinocchio's (placements and the
gravity vector in the base frame, the closure rows in the first constraint frame, the handle
Jacobian ``LOCAL_WORLD_ALIGNED``).

Supported models: every joint one-dimensional, revolute or prismatic about a frame axis
(Pinocchio's ``RX``, ``RY``, ``RZ``, ``PX``, ``PY``, ``PZ``), closures as ``LOCAL`` contacts. Any
other model raises :class:`~nhh_pin.errors.InputError` at construction, and the loop then keeps
the Python path (``HapticLoop(compiled=False)`` forces it).
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..errors import InputError, SingularConfigurationError
from ..kinematics import WarmResult
from ..kinematics.conventions import TREE_JOINTS
from ..kinematics.ik import home_wrap_centers
from ..kinematics.rrr import rrr_constants
from ..model import Device, HandleTerms
from ..model.handle import SingularityBlend
from .qp import BoxLeastSquares, QPResult
from .wrench import _TARGET_CAP, _TIE_BREAK, WrenchRenderer

__all__ = ["PRE_CODES", "CycleKernel", "ExactBoxQP", "box_qp_exact", "jump_bounds", "limit_wrench_into", "output_into",
           "qp_finish", "qp_prepare", "render_exact", "render_saturated", "stillness_into", "update_rates"]

Vector = NDArray[np.float64]
IntVector = NDArray[np.int64]
_WARM_STATUS = ("ok", "no_convergence", "mode_change", "limits")
#: Codes of :meth:`CycleKernel.pre_pose` and :meth:`CycleKernel.pre_terms`: 0 a normal cycle, otherwise why the
#: general path must run it.
PRE_CODES = ("ok", "non_finite_encoder", "encoder_out_of_range", "clock", "no_convergence", "mode_change", "limits",
             "singular", "non_finite_terms", "near_singular")
_JOINT_CODES = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2, "JointModelPX": 3, "JointModelPY": 4,
                "JointModelPZ": 5}
_TWO_PI = 2.0 * math.pi
_HUGE = 1e150  # as in wrench.py: larger requests take the renderer's scaled path
#: Layout of the packed outputs of :meth:`CycleKernel.pre_terms`.
_O_JH, _O_JT, _O_TG, _O_R, _O_P, _O_INDEX, _O_FADE, _O_GFB, _O_SIZE = 0, 24, 40, 44, 53, 56, 57, 58, 62
_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


# ---------------------------------------------------------------------------- packed constants
@_jit
def _int_views(ci: IntVector) -> tuple[IntVector, IntVector, IntVector, IntVector, IntVector, IntVector, IntVector,
                                       IntVector]:
    """``jtype, parent, support (nj, nv), cint (nc, 3), rows, act, pas, ki`` from the packed ints."""
    nj, nc, m, na, npas = ci[0], ci[1], ci[2], ci[3], ci[4]
    nv = nj - 1
    o = 8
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
    o += npas
    ki = ci[o:o + 16]
    return jtype, parent, support, cint, rows, act, pas, ki


@_jit
def _float_views(ci: IntVector, cf: Vector) -> tuple[Vector, Vector, Vector, Vector, Vector, Vector, Vector, Vector,
                                                     Vector, Vector, Vector, Vector, Vector, Vector]:
    """``jR, jp, mass, lever, gravity, cR, cp, hR, hp, blend, kf, home, lo_q, hi_q`` from the packed floats."""
    nj, nc = ci[0], ci[1]
    nq = nj - 1
    o = 0
    jR = cf[o:o + nj * 9].reshape((nj, 3, 3))
    o += nj * 9
    jp = cf[o:o + nj * 3].reshape((nj, 3))
    o += nj * 3
    mass = cf[o:o + nj]
    o += nj
    lever = cf[o:o + nj * 3].reshape((nj, 3))
    o += nj * 3
    gravity = cf[o:o + 3]
    o += 3
    cR = cf[o:o + nc * 18].reshape((nc, 2, 3, 3))
    o += nc * 18
    cp = cf[o:o + nc * 6].reshape((nc, 2, 3))
    o += nc * 6
    hR = cf[o:o + 9].reshape((3, 3))
    o += 9
    hp = cf[o:o + 3]
    o += 3
    blend = cf[o:o + 5]
    o += 5
    kf = cf[o:o + 17]
    o += 17
    home = cf[o:o + 4]
    o += 4
    lo_q = cf[o:o + nq]
    o += nq
    hi_q = cf[o:o + nq]
    return jR, jp, mass, lever, gravity, cR, cp, hR, hp, blend, kf, home, lo_q, hi_q


# ---------------------------------------------------------------------------- warm forward kinematics
@_jit
def _legs23(kf: Vector, b: Vector, beta1: float, phi: float, out: Vector) -> None:
    """``legs23_closure`` of :mod:`nhh_pin.kinematics.rrr` into ``out`` (6,), the same operations.

    ``kf = (A (6), v (4), alpha (3), L1, L2, L3, H)``; ``b`` the elbows (6,) [m].
    """
    L2 = kf[14]
    cb, sb = math.cos(beta1), math.sin(beta1)
    c1x, c1y = b[0] + L2 * cb, b[1] + L2 * sb
    cp, sp = math.cos(phi), math.sin(phi)
    for j in range(2):
        vx0, vy0 = kf[6 + 2 * j], kf[7 + 2 * j]
        bx, by = b[2 + 2 * j], b[3 + 2 * j]
        vx, vy = cp * vx0 - sp * vy0, sp * vx0 + cp * vy0
        wx, wy = c1x + vx - bx, c1y + vy - by
        out[j] = wx * wx + wy * wy - L2 * L2
        out[2 + 2 * j] = 2.0 * L2 * (wy * cb - wx * sb)
        out[3 + 2 * j] = 2.0 * (wy * vx - wx * vy)


@_jit
def _determinant(kf: Vector, b: Vector, beta1: float, phi: float, f: Vector) -> float:
    _legs23(kf, b, beta1, phi, f)
    return f[2] * f[5] - f[3] * f[4]


@_jit
def _wrap(x: float, center: float) -> float:
    return center - ((center - x + math.pi) % _TWO_PI - math.pi)


@_jit
def _warm(kf: Vector, ki: IntVector, home: Vector, lo: Vector, hi: Vector, qa: Vector, q_guess: Vector,
          max_step: float, q: Vector) -> tuple[int, float]:
    """``ForwardKinematics.warm_checked`` into ``q``: ``(status code, determinant)`` (codes: ``_WARM_STATUS``)."""
    L1, L2, L3, H = kf[13], kf[14], kf[15], kf[16]
    a1 = kf[10]
    b = np.empty(6)
    f = np.empty(6)
    for leg in range(3):
        b[2 * leg] = kf[2 * leg] + L1 * math.cos(qa[leg])
        b[2 * leg + 1] = kf[2 * leg + 1] + L1 * math.sin(qa[leg])
    beta1 = q_guess[ki[0]] + q_guess[ki[1]]  # reduced coordinates of the guess
    phi = q_guess[ki[2]] + beta1 - a1 - math.pi
    det0 = _determinant(kf, b, beta1, phi, f)
    tol = 1e-14  # solve_reduced
    b0, p0 = beta1, phi
    f_tol = tol * L2 * L2
    ok = False
    for i in range(20):
        _legs23(kf, b, beta1, phi, f)
        f2, f3, j2b, j2p, j3b, j3p = f[0], f[1], f[2], f[3], f[4], f[5]
        if i > 0 and abs(f2) < f_tol and abs(f3) < f_tol:
            ok = True
            break
        det = j2b * j3p - j2p * j3b
        if det == 0.0 or not math.isfinite(det):
            break
        db = (j3p * f2 - j2p * f3) / det
        dp = (j2b * f3 - j3b * f2) / det
        beta1, phi = beta1 - db, phi - dp
        if abs(beta1 - b0) > max_step or abs(phi - p0) > max_step:
            break
        if abs(db) < tol and abs(dp) < tol:
            ok = True
            break
    if not ok:
        return 1, det0
    det = _determinant(kf, b, beta1, phi, f)
    if det * det0 < 0.0:
        return 2, det
    # ForwardKinematics.tree
    c1x = kf[0] + L1 * math.cos(qa[0]) + L2 * math.cos(beta1)
    c1y = kf[1] + L1 * math.sin(qa[0]) + L2 * math.sin(beta1)
    px, py = c1x - L3 * math.cos(phi + a1), c1y - L3 * math.sin(phi + a1)
    n = math.sqrt(px * px + py * py + H * H)
    sx, sy, sz = px / n, py / n, H / n
    cp, sp = math.cos(phi), math.sin(phi)
    mx, my = cp * sx + sp * sy, -sp * sx + cp * sy
    u2 = math.asin(max(-1.0, min(1.0, mx)))
    u1 = math.atan2(-my, sz)
    c1, s1, c2, s2 = math.cos(u1), math.sin(u1), math.cos(u2), math.sin(u2)
    r00, r01 = cp * c2 - sp * s1 * s2, -sp * c1
    for leg in range(3):
        ax, ay = kf[2 * leg], kf[2 * leg + 1]
        bx, by = ax + L1 * math.cos(qa[leg]), ay + L1 * math.sin(qa[leg])
        ang = phi + kf[10 + leg]
        cx, cy = px + L3 * math.cos(ang), py + L3 * math.sin(ang)
        beta = math.atan2(cy - by, cx - bx)
        q[ki[3 + 2 * leg]] = qa[leg]
        q[ki[4 + 2 * leg]] = _wrap(beta - qa[leg], home[leg])
        if leg == 0:
            q[ki[2]] = _wrap(phi + a1 + math.pi - beta, home[3])
    q[ki[9]], q[ki[10]] = u1, u2
    q[ki[11]] = math.atan2(-sy, sz)
    q[ki[12]] = math.asin(max(-1.0, min(1.0, sx)))
    q[ki[13]] = math.atan2(-r01, r00)
    q[ki[14]] = H / sz
    q[ki[15]] = qa[3]
    for j in range(q.size):
        if not (q[j] >= lo[j] and q[j] <= hi[j]):
            return 3, det
    return 0, det


# ---------------------------------------------------------------------------- the tree and its closures
@_jit
def _cross(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> tuple[float, float, float]:
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@_jit
def _solve_inplace(A: Vector, B: Vector) -> bool:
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
def _terms(ci: IntVector, cf: Vector, q: Vector, gravity_on: bool, out: Vector) -> int:
    """The handle terms at ``q`` packed into ``out`` (layout ``_O_*``): 0, or 1 at a singular ``J_p``."""
    jtype, parent, support, cint, rows, act, pas, _ = _int_views(ci)
    jR, jp, mass, lever, grav, cR, cpl, hR, hp, blend, _, _, _, _ = _float_views(ci, cf)
    nj = parent.size  # joints including the universe (0)
    nv = nj - 1
    oR = np.empty((nj, 3, 3))
    op = np.empty((nj, 3))
    for r in range(3):
        for c in range(3):
            oR[0, r, c] = 1.0 if r == c else 0.0
        op[0, r] = 0.0
    J = np.zeros((6, nv))  # world-frame joint Jacobian columns [v; w] (computeJointJacobians)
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
            w0, w1, w2 = oR[i, 0, ax], oR[i, 1, ax], oR[i, 2, ax]
            v0, v1, v2 = _cross(op[i, 0], op[i, 1], op[i, 2], w0, w1, w2)
            J[0, i - 1], J[1, i - 1], J[2, i - 1] = v0, v1, v2
            J[3, i - 1], J[4, i - 1], J[5, i - 1] = w0, w1, w2
        else:  # prismatic along axis ax
            for r in range(3):
                for c in range(3):
                    oR[i, r, c] = R0[r, c]
                op[i, r] = p0[r] + R0[r, ax] * x
            J[0, i - 1], J[1, i - 1], J[2, i - 1] = R0[0, ax], R0[1, ax], R0[2, ax]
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
        for s in range(2):
            jid = cint[k, 1 + s]
            for r in range(3):
                for c in range(3):
                    oM[s, r, c] = (oR[jid, r, 0] * cR[k, s, 0, c] + oR[jid, r, 1] * cR[k, s, 1, c]
                                   + oR[jid, r, 2] * cR[k, s, 2, c])
                om[s, r] = (op[jid, r] + oR[jid, r, 0] * cpl[k, s, 0] + oR[jid, r, 1] * cpl[k, s, 1]
                            + oR[jid, r, 2] * cpl[k, s, 2])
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
    if not _solve_inplace(work, inv):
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
    R_out = out[_O_R:_O_R + 9].reshape((3, 3))
    p_out = out[_O_P:_O_P + 3]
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
    J_h = out[_O_JH:_O_JH + 24].reshape((6, 4))
    Jt = out[_O_JT:_O_JT + 16].reshape((4, 4))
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
    out[_O_INDEX] = index
    out[_O_FADE] = fade
    tau_g = out[_O_TG:_O_TG + 4]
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
    if not _solve_inplace(JtJ, rhs):
        return 1
    for c in range(na):
        acc = 0.0
        for k in range(npas):
            acc += rhs[k, c] * g[pas[k]]
        damped = g[act[c]] - acc
        tau_g[c] = damped if fade <= 0.0 else fade * exact[c] + (1.0 - fade) * damped
    return 0


@_jit
def _warm_entry(ci: IntVector, cf: Vector, qa: Vector, q_guess: Vector, max_step: float, q: Vector
                ) -> tuple[int, float]:
    _, _, _, _, _, _, _, ki = _int_views(ci)
    _, _, _, _, _, _, _, _, _, _, kf, home, lo_q, hi_q = _float_views(ci, cf)
    return _warm(kf, ki, home, lo_q, hi_q, qa, q_guess, max_step, q)


@_jit
def _pre_pose(ci: IntVector, cf: Vector, ca: Vector, qa: Vector, t: float, t_prev: float, q_guess: Vector,
              q: Vector) -> int:
    """The pose of a normal cycle (:meth:`CycleKernel.pre_pose`): a :data:`PRE_CODES` index.

    ``ca = (centres (3), lower (4), upper (4), range_margin, min_dt, stale_timeout, max_step,
    uncertain_below, ratios (4), limits (4))``.
    """
    for j in range(4):
        if not math.isfinite(qa[j]):
            return 1
    for j in range(3):  # unwrap into the limit branch, home +- pi
        c = ca[j]
        qa[j] = c - ((c - qa[j] + math.pi) % _TWO_PI - math.pi)
    margin = ca[11]
    for j in range(4):
        if not (qa[j] >= ca[3 + j] - margin and qa[j] <= ca[7 + j] + margin):
            return 2
    for j in range(4):  # a count or two past a mechanical stop reads at the stop
        qa[j] = min(max(qa[j], ca[3 + j]), ca[7 + j])
    dt = t - t_prev
    if not (ca[12] <= dt <= ca[13]):
        return 3
    _, _, _, _, _, _, _, ki = _int_views(ci)
    _, _, _, _, _, _, _, _, _, _, kf, home, lo_q, hi_q = _float_views(ci, cf)
    code, _ = _warm(kf, ki, home, lo_q, hi_q, qa, q_guess, ca[14], q)
    return 3 + code if code else 0


@_jit
def _pre_terms(ci: IntVector, cf: Vector, ca: Vector, q: Vector, out: Vector, J_h: Vector, Jt: Vector, tau_g: Vector,
               R: Vector, p: Vector, gfb: Vector) -> int:
    """The terms of a normal cycle (:meth:`CycleKernel.pre_terms`): a :data:`PRE_CODES` index.

    Packed into ``out`` and copied into the arrays ``J_h`` (6, 4), ``Jt`` (4, 4), ``tau_g`` (4,),
    ``R`` (3, 3), ``p`` (3,) and ``gfb`` (4,) (the gravity fallback, clipped to the limits).
    """
    if _terms(ci, cf, q, True, out):
        return 7
    for j in range(_O_INDEX):
        if not math.isfinite(out[j]):
            return 8
    if out[_O_INDEX] < ca[15]:
        return 9
    for j in range(4):
        lim = ca[20 + j]
        gfb[j] = min(max(out[_O_TG + j] / ca[16 + j], -lim), lim)
        tau_g[j] = out[_O_TG + j]
        for c in range(4):
            Jt[j, c] = out[_O_JT + 4 * j + c]
    for r in range(6):
        for c in range(4):
            J_h[r, c] = out[_O_JH + 4 * r + c]
    for r in range(3):
        p[r] = out[_O_P + r]
        for c in range(3):
            R[r, c] = out[_O_R + 3 * r + c]
    return 0


# ---------------------------------------------------------------------------- the rest of a normal cycle
@_jit
def update_rates(qa: Vector, qa_prev: Vector, has_qa_prev: bool, dtq: float, cutoff_q: float, rates: Vector,
                 p: Vector, p_prev: Vector, w: Vector, has_placement_prev: bool, dtp: float, cutoff_t: float,
                 twist: Vector) -> float:
    """The rate filters of a cycle (:class:`~nhh_pin.control.filters.LowPassFilter`, in place); the handle speed.

    ``rates`` (4,) [rad/s, m/s] follows ``(qa - qa_prev) / dtq`` when ``has_qa_prev``; ``twist``
    (6,) [m/s, rad/s] follows ``((p - p_prev) / dtp, w / dtp)`` (``w = log3(R R_prev^T)`` [rad])
    when ``has_placement_prev``; each with its filter's gain ``1 - exp(-2 pi f_c dt)``. Returns
    ``|twist[:3]|`` [m/s].
    """
    if has_qa_prev:
        a = 1.0 - math.exp(-2.0 * math.pi * cutoff_q * dtq)
        for j in range(4):
            rates[j] += a * ((qa[j] - qa_prev[j]) / dtq - rates[j])
    if has_placement_prev:
        a = 1.0 - math.exp(-2.0 * math.pi * cutoff_t * dtp)
        for j in range(3):
            twist[j] += a * ((p[j] - p_prev[j]) / dtp - twist[j])
            twist[3 + j] += a * (w[j] / dtp - twist[3 + j])
    return math.sqrt(twist[0] * twist[0] + twist[1] * twist[1] + twist[2] * twist[2])


@_jit
def stillness_into(qa: Vector, seen: Vector, t: float, has_old: bool, t_old: float, qa_old: Vector,
                   window_time: float, still_since: Vector, rate_at_change: Vector) -> float:
    """The frozen-encoder bookkeeping of a reading (``HapticLoop._observe_stillness``), in place.

    Per joint: ``still_since`` [s] is the stamp of the first sample showing the current reading
    (``t`` where it differs from ``seen``, the previous one); where a reading changes,
    ``rate_at_change`` becomes its rate [rad/s, m/s] against the oldest reading of the window
    (``qa_old`` at ``t_old``, when ``has_old`` and ``t > t_old``), over at least ``window_time``
    [s]. Returns the longest time [s] a reading has been unchanged.
    """
    changed = False
    for j in range(4):
        if qa[j] != seen[j]:
            changed = True
    if changed and has_old and t > t_old:
        for j in range(4):
            if qa[j] != seen[j]:
                rate_at_change[j] = abs(qa[j] - qa_old[j]) / max(t - t_old, window_time)
    top = 0.0
    for j in range(4):
        if qa[j] != seen[j]:
            still_since[j] = t
        top = max(top, t - still_since[j])
    return top


@_jit
def jump_bounds(qa: Vector, qa_accepted: Vector, rates: Vector, elapsed: float, p: Vector, p_accepted: Vector,
                settled: bool, twist: Vector, jump_speed: float, max_acceleration: float, tau_filter: float,
                J_h: Vector, resolution: Vector, offset: Vector) -> tuple[float, float]:
    """The impossible-step check of the haptic loop: ``(d, bound)`` [m], and the readings' ``offset`` (4,).

    ``d = |p - p_accepted|``; the bound ``min(jump_speed dt, |v| dt + a (tau + dt / 2) dt)`` (the
    second once the velocity estimate has ``settled``) plus one count of every encoder through the
    handle Jacobian; ``offset = qa - (qa_accepted + rates dt)``, the readings' departure from their
    extrapolation (``dt = elapsed`` [s]).
    """
    for j in range(4):
        offset[j] = qa[j] - (qa_accepted[j] + rates[j] * elapsed)
    dx, dy, dz = p[0] - p_accepted[0], p[1] - p_accepted[1], p[2] - p_accepted[2]
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    reach = jump_speed * elapsed
    if settled:
        vn = math.sqrt(twist[0] * twist[0] + twist[1] * twist[1] + twist[2] * twist[2])
        reach = min(reach, vn * elapsed + max_acceleration * (tau_filter + 0.5 * elapsed) * elapsed)
    quantum = 0.0
    for c in range(4):
        quantum += math.sqrt(J_h[0, c] * J_h[0, c] + J_h[1, c] * J_h[1, c] + J_h[2, c] * J_h[2, c]) * resolution[c]
    return d, reach + quantum


@_jit
def _norm3(x0: float, x1: float, x2: float) -> float:
    """``|x|`` without overflow (as ``math.hypot``)."""
    m = max(abs(x0), abs(x1), abs(x2))
    if m == 0.0 or not math.isfinite(m):
        return m
    y0, y1, y2 = x0 / m, x1 / m, x2 / m
    return m * math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)


@_jit
def limit_wrench_into(F: Vector, fade: float, ramp: float, v: Vector, speed: float, limits: Vector, out: Vector
                      ) -> bool:
    """:func:`~nhh_pin.control.safety.limit_wrench` of the faded wrench ``F`` into ``out`` (6,) [N, N m].

    ``fade`` scales the overspeed damping too (``F`` comes faded); ``limits = (speed_limit [m/s],
    overspeed_damping [N s/m], max_force [N], max_torque [N m])``. False (``out`` untouched) if
    ``F`` is not finite.
    """
    for j in range(6):
        if not math.isfinite(F[j]):
            return False
    for j in range(6):
        out[j] = F[j] * ramp if ramp < 1.0 else F[j]
    if speed > limits[0]:
        k = fade * limits[1] * (1.0 - limits[0] / speed)
        for j in range(3):
            out[j] -= k * v[j]
    nf = _norm3(out[0], out[1], out[2])
    nm = _norm3(out[3], out[4], out[5])
    if nf > limits[2]:
        s = limits[2] / nf
        for j in range(3):
            out[j] *= s
    if nm > limits[3]:
        s = limits[3] / nm
        for j in range(3, 6):
            out[j] *= s
    return True


@_jit
def render_exact(terms: Vector, F: Vector, ratios: Vector, limits: Vector, tau: Vector) -> int:
    """The exact path of :meth:`~nhh_pin.control.wrench.WrenchRenderer.command` on packed terms.

    Returns 0 with ``tau`` (4,) [N m] the gravity share plus ``J_h^T F`` through the capstans when
    that fits the limits, 1 with ``tau`` the clipped gravity share when gravity alone exceeds a
    limit (``"gravity_clipped"``), 2 when the request saturates (the renderer's QP must run), 3
    for a request the renderer handles in scaled units (above 1e150) or a non-finite one.
    """
    big = 0.0
    for j in range(6):
        a = abs(F[j])
        if not a <= _HUGE:
            return 3
        big = max(big, a)
    clipped = False
    fits = True
    for c in range(4):
        lim = limits[c]
        g_raw = terms[_O_TG + c] / ratios[c]
        g_m = min(max(g_raw, -lim), lim)
        if g_m != g_raw:
            clipped = True
        acc = 0.0
        for r in range(6):
            acc += terms[_O_JH + 4 * r + c] * F[r]
        x = acc / ratios[c]
        if not (x >= -lim - g_m and x <= lim - g_m):
            fits = False
        tau[c] = g_m + x
    if clipped:
        for c in range(4):
            lim = limits[c]
            tau[c] = min(max(terms[_O_TG + c] / ratios[c], -lim), lim)
        return 1
    return 0 if fits else 2


#: Layout of :func:`qp_prepare`'s buffer: Px (10), q, l, u, lower, upper, gravity share (4 each), A (16), target (4).
_Q_PX, _Q_Q, _Q_L, _Q_U, _Q_LO, _Q_HI, _Q_GM, _Q_A, _Q_T, _Q_SIZE = 0, 10, 14, 18, 22, 26, 30, 34, 50, 54


@_jit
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
            Jt[r, c] = terms[_O_JT + 4 * r + c]
    if not _solve_inplace(Jt, inv):
        return 1
    tau_w = np.empty(4)
    for c in range(4):
        lim = limits[c]
        g_m = min(max(terms[_O_TG + c] / ratios[c], -lim), lim)
        buf[_Q_GM + c] = g_m
        buf[_Q_LO + c] = -lim - g_m
        buf[_Q_HI + c] = lim - g_m
        acc = 0.0
        for r in range(6):
            acc += terms[_O_JH + 4 * r + c] * F[r]
        tau_w[c] = acc
    A = buf[_Q_A:_Q_A + 16].reshape((4, 4))
    target = buf[_Q_T:_Q_T + 4]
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
        reach += acc ** 0.5 * max(abs(buf[_Q_LO + c]), abs(buf[_Q_HI + c]))
    if big > target_cap * reach:
        return 1  # a request far beyond the motors: the renderer's own path caps it (and resets the warm start)
    ridge = (tie_break * col ** 0.5) ** 2
    k = 0
    for j in range(4):
        for i in range(j + 1):
            acc = 0.0
            for r in range(4):
                acc += A[r, i] * A[r, j]
            buf[_Q_PX + k] = acc + ridge if i == j else acc
            k += 1
        acc = 0.0
        for r in range(4):
            acc += A[r, j] * target[r]
        buf[_Q_Q + j] = -acc
        buf[_Q_L + j] = buf[_Q_LO + j]
        buf[_Q_U + j] = buf[_Q_HI + j]
    return 0


@_jit
def qp_finish(x: Vector, buf: Vector, limits: Vector, tau: Vector) -> bool:
    """The motor torques ``tau`` (4,) [N m] of OSQP's solution ``x`` [N m]; False if not finite."""
    for c in range(4):
        v = x[c]
        if not math.isfinite(v):
            return False
        v = min(max(v, buf[_Q_LO + c]), buf[_Q_HI + c])
        lim = limits[c]
        tau[c] = min(max(buf[_Q_GM + c] + v, -lim), lim)
    return True


@_jit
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
    tol = 1e-10 * max(1.0, scale)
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
            if not _solve_inplace(Af, bf):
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
        """``min x^T P x / 2 + q^T x`` within ``[lb, ub]`` (see :meth:`BoxLeastSquares.solve_normal`)."""
        x = np.empty(4)
        ok = box_qp_exact(np.ascontiguousarray(Px, dtype=float), np.ascontiguousarray(q, dtype=float),
                          np.ascontiguousarray(lb, dtype=float), np.ascontiguousarray(ub, dtype=float), x)
        if not np.isfinite(x).all():
            return QPResult(np.full(4, np.nan), "failed", 0)
        return QPResult(x, "solved" if ok else "inaccurate", 1)

    def reset(self) -> None:
        """Nothing to forget (no warm start)."""
        self.resets += 1


def render_saturated(renderer: WrenchRenderer, packed: Vector, F: Vector, terms: HandleTerms) -> tuple[Vector, str]:
    """:meth:`~nhh_pin.control.wrench.WrenchRenderer.command` for a saturating request, the QP formed compiled.

    ``renderer`` a :class:`~nhh_pin.control.wrench.WrenchRenderer` with its persistent
    :class:`~nhh_pin.control.qp.BoxLeastSquares` (OSQP, through its public API); ``packed`` the
    kernel's outputs of ``terms``. The same problem, solved by the same OSQP workspace, as the
    renderer's own path; its fallbacks (OSQP not successful) through the renderer's
    :meth:`~nhh_pin.control.wrench.WrenchRenderer.qp_outcome`.
    """
    buf = np.empty(_Q_SIZE)
    lim = renderer.limits
    if qp_prepare(packed, F, renderer.ratios, lim, renderer.weights, _TIE_BREAK, _TARGET_CAP, buf):
        cmd = renderer.command(terms, F)
        return cmd.motor_torques, cmd.status
    res = renderer.qp.solve_normal(buf[_Q_PX:_Q_Q], buf[_Q_Q:_Q_L], buf[_Q_L:_Q_U], buf[_Q_U:_Q_LO])
    tau = np.empty(4)
    if res.solved and qp_finish(res.x, buf, lim, tau):
        return tau, "qp"
    b = renderer.budget(terms, F)
    x, status = renderer.qp_outcome(res, buf[_Q_A:_Q_T].reshape(4, 4), buf[_Q_T:_Q_SIZE].copy(), b)
    return np.minimum(np.maximum(b.gravity_motor + x, -lim), lim), status


@_jit
def output_into(tau: Vector, command: Vector, limits: Vector, step: float) -> None:
    """The final command in place: ``tau``, non-finite entries zeroed, clipped, slew-limited from ``command``, clipped."""
    for j in range(4):
        lim = limits[j]
        x = tau[j] if math.isfinite(tau[j]) else 0.0
        x = min(max(x, -lim), lim)
        x = min(max(x, command[j] - step), command[j] + step)
        command[j] = min(max(x, -lim), lim)


def _read_only(a: Vector) -> Vector:
    """A read-only copy of ``a`` (compiled functions are typed by writability too: warm both up)."""
    b = np.array(a, dtype=float)
    b.flags.writeable = False
    return b


# ---------------------------------------------------------------------------- the kernel object
class CycleKernel:
    """The compiled per-cycle kinematics of a :class:`~nhh_pin.Device` (module docstring).

    Parameters
    ----------
    device : Device
        The device; its model's constants are read once.
    blend : SingularityBlend, optional
        The blend of the gravity compensation near parallel singularities (as for
        :func:`~nhh_pin.model.handle_terms`); without it the compensation is exact and
        ``fade = 1``.

    Raises
    ------
    InputError
        A model the kernel does not support (module docstring).
    """

    def __init__(self, device: Device, blend: SingularityBlend | None = None) -> None:
        self.device = device
        self.blend = blend
        model, chain = device.model, device.chain
        nj, nv = model.njoints, model.nv
        if model.nq != nv or nv != nj - 1:
            raise InputError("CycleKernel: expected one-dimensional joints only (nq = nv = njoints - 1)")
        jtype = np.full(nj, -1, dtype=np.int64)
        jR, jp, mass, lever = np.zeros((nj, 3, 3)), np.zeros((nj, 3)), np.zeros(nj), np.zeros((nj, 3))
        for i in range(1, nj):
            short = model.joints[i].shortname()
            if short not in _JOINT_CODES or model.joints[i].idx_q != i - 1 or model.joints[i].idx_v != i - 1:
                raise InputError(f"CycleKernel: joint {model.names[i]!r} ({short}) is not supported: expected a "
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
                raise InputError("CycleKernel: closures must be LOCAL 3-D or 6-D contacts")
            cint[k] = (3 if cm.type == pin.ContactType.CONTACT_3D else 6, cm.joint1_id, cm.joint2_id)
            cR[k, 0], cp[k, 0] = cm.joint1_placement.rotation, cm.joint1_placement.translation
            cR[k, 1], cp[k, 1] = cm.joint2_placement.rotation, cm.joint2_placement.translation
        rows = np.asarray(chain.rows, dtype=np.int64)
        act = np.asarray(chain.actuated_v, dtype=np.int64)
        pas = np.asarray(chain.passive_v, dtype=np.int64)
        frame = model.frames[device.handle_frame]
        kin = device.kinematics
        index = kin.q_index
        order = ["leg1_theta", "leg1_elbow", "leg1_platform", "leg1_theta", "leg1_elbow", "leg2_theta", "leg2_elbow",
                 "leg3_theta", "leg3_elbow", "platform_ux", "platform_uy", "cor_x", "cor_y", "self_rotation", "slide",
                 "translation"]
        ki = np.array([index[n] for n in order], dtype=np.int64)
        if len(TREE_JOINTS) != nv:
            raise InputError(f"CycleKernel: expected the {len(TREE_JOINTS)} joints of the nHH tree, got {nv}")
        header = np.array([nj, len(cms), rows.size, act.size, pas.size, int(frame.parentJoint), 0, 0], dtype=np.int64)
        self._ci = np.concatenate([header, jtype, model.parents, support.ravel(), cint.ravel(), rows, act, pas,
                                   ki]).astype(np.int64)
        blend_v = np.array([0.0, 1.0, 1.0, 0.0, 1.0])
        if blend is not None:
            blend_v[:4] = (blend.zero, blend.full, blend.damping, 1.0)
        rc = rrr_constants(kin.geometry)
        kf = np.array([*rc.A[0], *rc.A[1], *rc.A[2], *rc.v[0], *rc.v[1], *rc.alpha, rc.L1, rc.L2, rc.L3,
                       kin.geometry.H])
        home = home_wrap_centers(kin.geometry)
        home_v = np.array([home["leg1_elbow"], home["leg2_elbow"], home["leg3_elbow"], home["leg1_platform"]])
        self._cf = np.concatenate([jR.ravel(), jp.ravel(), mass, lever.ravel(), np.asarray(model.gravity.linear),
                                   cR.ravel(), cp.ravel(), frame.placement.rotation.ravel(),
                                   frame.placement.translation, blend_v, kf, home_v, chain.lower - 1e-9,
                                   chain.upper + 1e-9]).astype(float)
        self._nq = nv
        self._ca: Vector | None = None
        q_home = device.home()
        self.warm(device.actuated(q_home), q_home)  # compile (or load the cache) now, not in a cycle
        self.terms(q_home)
        self.terms(q_home, gravity=False)
        z4, z6 = np.zeros(4), np.zeros(6)
        r4, r3 = _read_only(z4), _read_only(z4[:3])  # the loop hands the previous cycle's arrays read-only
        for a4, a3 in ((z4, z4[:3]), (r4, r3)):
            update_rates(z4, a4, True, 1e-3, 100.0, np.zeros(4), z4[:3], a3, z4[:3], True, 1e-3, 100.0, np.zeros(6))
            jump_bounds(z4, a4, z4, 1e-3, z4[:3], a3, True, np.zeros(6), 1.0, 1.0, 1.0, np.zeros((6, 4)), z4,
                        np.zeros(4))
        self.warm(device.actuated(q_home), _read_only(q_home))
        limit_wrench_into(z6, 1.0, 1.0, z4[:3], 0.0, np.ones(4), np.zeros(6))
        limit_wrench_into(z6, 1.0, 1.0, r3, 0.0, np.ones(4), np.zeros(6))
        render_exact(np.zeros(_O_SIZE), z6, np.ones(4), np.ones(4), np.zeros(4))
        output_into(z4, np.zeros(4), np.ones(4), 1.0)
        stillness_into(z4, z4, 1.0, True, 0.0, z4, 0.02, np.zeros(4), np.zeros(4))
        buf = np.zeros(_Q_SIZE)
        qp_prepare(np.zeros(_O_SIZE), z6, np.ones(4), np.ones(4), np.ones(4), _TIE_BREAK, _TARGET_CAP, buf)
        qp_finish(z4, buf, np.ones(4), np.zeros(4))

    def warm(self, qa: Vector, q_guess: Vector, max_step: float = 0.3) -> WarmResult:
        """:meth:`~nhh_pin.kinematics.ForwardKinematics.warm_checked` (same arguments, same results)."""
        q = np.empty(self._nq)
        code, det = _warm_entry(self._ci, self._cf, qa, q_guess, float(max_step), q)
        return WarmResult(q if code == 0 else None, _WARM_STATUS[code], det)  # type: ignore[arg-type]

    @staticmethod
    def unpack(out: Vector) -> HandleTerms:
        """The :class:`~nhh_pin.model.HandleTerms` of packed outputs (views of ``out``, the placement a copy)."""
        return HandleTerms(out[_O_JH:_O_JT].reshape(6, 4), out[_O_JT:_O_TG].reshape(4, 4), out[_O_TG:_O_R],
                           pin.SE3(out[_O_R:_O_P].reshape(3, 3), out[_O_P:_O_INDEX]), float(out[_O_INDEX]),
                           float(out[_O_FADE]))

    def terms(self, q: Vector, gravity: bool = True) -> HandleTerms:
        """:func:`~nhh_pin.model.handle_terms` at the assembled configuration ``q`` (nq,) (not checked).

        Raises
        ------
        SingularConfigurationError
            At a parallel singularity (the passive closure Jacobian cannot be inverted).
        """
        out = np.empty(_O_SIZE)
        if _terms(self._ci, self._cf, q, gravity, out):
            raise SingularConfigurationError("parallel singularity: the passive joints are not determined by the "
                                             "actuated ones at this q (singular passive closure Jacobian)")
        return self.unpack(out)

    def configure(self, centers: Vector, lower: Vector, upper: Vector, range_margin: float, min_dt: float,
                  stale_timeout: float, max_step: float, uncertain_below: float, ratios: Vector, limits: Vector
                  ) -> None:
        """The loop's constants for :meth:`pre_pose` (see :class:`~nhh_pin.HapticLoop`; SI units)."""
        self._ca = np.concatenate([centers, lower, upper, [range_margin, min_dt, stale_timeout, max_step,
                                                           uncertain_below], ratios, limits]).astype(float)
        q_home = self.device.home()
        self.pre_pose(self.device.actuated(q_home), 1e-3, 0.0, q_home)  # compile (or load the cache) now
        self.pre_pose(self.device.actuated(q_home), 1e-3, 0.0, _read_only(q_home))
        self.pre_terms(q_home)
        self.pre_terms(_read_only(q_home))

    def pre_pose(self, qa: Vector, t: float, t_prev: float, q_guess: Vector) -> tuple[int, Vector]:
        """The pose of a normal cycle: ``(code, q)``.

        ``qa`` (4,) is checked (finite, within the range margin) and unwrapped in place, the time
        step ``t - t_prev`` [s] checked and the warm step taken from ``q_guess``. Code 0
        (:data:`PRE_CODES`) for a normal cycle; otherwise the caller runs the general path.
        Needs :meth:`configure`.
        """
        if self._ca is None:
            raise InputError("CycleKernel.pre_pose: call configure() first")
        q = np.empty(self._nq)
        return _pre_pose(self._ci, self._cf, self._ca, qa, t, t_prev, q_guess, q), q

    def pre_terms(self, q: Vector) -> tuple[int, Vector, HandleTerms | None, Vector, Vector, Vector]:
        """The terms of a normal cycle at ``q``: ``(code, packed, terms, R, p, gravity fallback)``.

        Code 0 (:data:`PRE_CODES`) when the terms are finite and away from a parallel singularity
        (index at least the tracker's ``uncertain_below``); ``packed`` the kernel's outputs (for
        :func:`render_exact`, :func:`qp_prepare`), ``terms`` the
        :class:`~nhh_pin.model.HandleTerms` (None unless code 0), ``R`` (3, 3) and ``p`` (3,) the
        handle placement [m] (arrays of their own), the gravity fallback (4,) [N m] clipped to the
        limits.
        """
        if self._ca is None:
            raise InputError("CycleKernel.pre_terms: call configure() first")
        out = np.empty(_O_SIZE)
        J_h, Jt, tau_g = np.empty((6, 4)), np.empty((4, 4)), np.empty(4)
        R, p, gfb = np.empty((3, 3)), np.empty(3), np.empty(4)
        code = _pre_terms(self._ci, self._cf, self._ca, q, out, J_h, Jt, tau_g, R, p, gfb)
        if code:
            return code, out, None, R, p, gfb
        return code, out, HandleTerms(J_h, Jt, tau_g, pin.SE3(R, p), float(out[_O_INDEX]), float(out[_O_FADE])), R, p, gfb
