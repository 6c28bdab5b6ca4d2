"""The warm step of the forward kinematics, compiled: :meth:`ForwardKinematics.warm_checked` in ``numba``.

The warm path of :class:`~nhh_pin.kinematics.ForwardKinematics` (Newton on the two independent closure
equations of legs 2 and 3 in the reduced coordinates ``(beta1, phi_p)``, the mode and limit checks, the
analytic completion of the tree) is plain arithmetic on floats, which Python runs at call-overhead
speed. :class:`CompiledWarm` runs the same operations in the same order in compiled code
(``nopython``, cached on disk after the first use): :meth:`ForwardKinematics.solve` takes it for its
warm step, and the haptic loop's kernel for its cycles. The Python :meth:`ForwardKinematics.warm_checked`
stays as its oracle: the tests compare the two to 1e-12 along gestures, at random poses and on every
verdict (no convergence, mode change, limits).

Packed constants: ``wi`` (16 ints) the configuration index of each tree joint the step reads or writes;
``wf`` the geometry ``(A (6), v (4), alpha (3), L1, L2, L3, H)`` [m, rad], the home centres of the
wrapped joints (4) [rad] and the joint limits (nq, nq) widened by 1e-9.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Literal, NamedTuple

import numba
import numpy as np
from numpy.typing import NDArray

from .geometry import Geometry
from .ik import home_wrap_centers
from .rrr import rrr_constants

__all__ = ["STATUS", "CompiledWarm", "WarmResult", "WarmStatus", "warm_entry", "warm_step", "warm_views"]

Vector = NDArray[np.float64]
IntVector = NDArray[np.int64]
WarmStatus = Literal["ok", "no_convergence", "mode_change", "limits"]
#: Verdicts of :func:`warm_step`, by code.
STATUS: tuple[WarmStatus, ...] = ("ok", "no_convergence", "mode_change", "limits")


class WarmResult(NamedTuple):
    """Outcome of :meth:`ForwardKinematics.warm_checked` (and of its compiled :meth:`CompiledWarm.checked`).

    Attributes
    ----------
    q : numpy.ndarray or None
        The configuration (nq,), or None when the step is refused.
    status : {"ok", "no_convergence", "mode_change", "limits"}
        ``"no_convergence"``: Newton did not converge within its step bound; ``"mode_change"``:
        the kernel determinant changed sign (another assembly mode, or a parallel singularity was
        crossed); ``"limits"``: the result leaves the joint limits.
    determinant : float
        The kernel determinant at the solution (at the guess when refused) [m^4/rad^2].
    """

    q: Vector | None
    status: WarmStatus
    determinant: float
_TWO_PI = 2.0 * math.pi
_jit = numba.njit(cache=True, nogil=True, error_model="numpy")
#: The tree joints :func:`warm_step` reads or writes, in the order of ``wi``.
_ORDER = ("leg1_theta", "leg1_elbow", "leg1_platform", "leg1_theta", "leg1_elbow", "leg2_theta", "leg2_elbow",
          "leg3_theta", "leg3_elbow", "platform_ux", "platform_uy", "cor_x", "cor_y", "self_rotation", "slide",
          "translation")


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


def _determinant(kf: Vector, b: Vector, beta1: float, phi: float, f: Vector) -> float:
    _legs23(kf, b, beta1, phi, f)
    return f[2] * f[5] - f[3] * f[4]


def _wrap(x: float, center: float) -> float:
    return center - ((center - x + math.pi) % _TWO_PI - math.pi)


def warm_step(kf: Vector, ki: IntVector, home: Vector, lo: Vector, hi: Vector, qa: Vector, q_guess: Vector,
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


def warm_views(wf: Vector) -> tuple[Vector, Vector, Vector, Vector]:
    """``kf (17), home (4), lo_q (nq), hi_q (nq)`` from the packed floats of the warm step."""
    nq = (wf.size - 21) // 2
    return wf[:17], wf[17:21], wf[21:21 + nq], wf[21 + nq:21 + 2 * nq]


def warm_entry(wi: IntVector, wf: Vector, qa: Vector, q_guess: Vector, max_step: float, q: Vector
                ) -> tuple[int, float]:
    """:func:`warm_step` from the packed constants: ``(status code, determinant)``, the configuration in ``q``."""
    kf, home, lo_q, hi_q = warm_views(wf)
    return warm_step(kf, wi, home, lo_q, hi_q, qa, q_guess, max_step, q)


# Compiled here, not by decorators: mutmut mutates undecorated functions only, and under
# NUMBA_DISABLE_JIT=1 (how mutation testing runs them) _jit returns each function as it is.
_legs23 = _jit(_legs23)
_determinant = _jit(_determinant)
_wrap = _jit(_wrap)
warm_step = _jit(warm_step)
warm_views = _jit(warm_views)
warm_entry = _jit(warm_entry)


class CompiledWarm:
    """The compiled warm step of a :class:`~nhh_pin.kinematics.ForwardKinematics` (module docstring).

    Parameters
    ----------
    geometry : Geometry
        The kinematic geometry.
    q_index : mapping of str to int
        Configuration index of every tree joint (:attr:`ForwardKinematics.q_index`).
    lower, upper : numpy.ndarray
        The joint limits (nq,) [rad or m].

    Attributes
    ----------
    wi, wf : numpy.ndarray
        The packed constants (read-only): the first arguments of :func:`warm_entry`.
    """

    def __init__(self, geometry: Geometry, q_index: Mapping[str, int], lower: Vector, upper: Vector) -> None:
        self.wi = np.array([q_index[n] for n in _ORDER], dtype=np.int64)
        rc = rrr_constants(geometry)
        kf = np.array([*rc.A[0], *rc.A[1], *rc.A[2], *rc.v[0], *rc.v[1], *rc.alpha, rc.L1, rc.L2, rc.L3, geometry.H])
        home = home_wrap_centers(geometry)
        home_v = np.array([home["leg1_elbow"], home["leg2_elbow"], home["leg3_elbow"], home["leg1_platform"]])
        self.wf = np.concatenate([kf, home_v, np.asarray(lower) - 1e-9, np.asarray(upper) + 1e-9]).astype(float)
        self.wi.flags.writeable = False
        self.wf.flags.writeable = False
        self.nq = int(np.asarray(lower).size)
        q0 = np.zeros(self.nq)
        for guess in (q0, _read_only(q0)):  # compile (or load the cache) now, for both writabilities
            warm_entry(self.wi, self.wf, np.zeros(4), guess, 0.3, np.empty(self.nq))

    def warm(self, qa: Vector, q_guess: Vector, max_step: float = 0.3) -> tuple[Vector | None, int, float]:
        """``(q or None, status code, determinant)`` of the warm step (float64 arrays, not checked).

        :meth:`~nhh_pin.kinematics.ForwardKinematics.warm_checked` with the verdict as an index
        of :data:`STATUS`.
        """
        q = np.empty(self.nq)
        code, det = warm_entry(self.wi, self.wf, qa, q_guess, float(max_step), q)
        return (q if code == 0 else None), int(code), float(det)

    def checked(self, qa: Vector, q_guess: Vector, max_step: float = 0.3) -> WarmResult:
        """:meth:`~nhh_pin.kinematics.ForwardKinematics.warm_checked`, compiled (float64 arrays, not checked)."""
        q = np.empty(self.nq)
        code, det = warm_entry(self.wi, self.wf, qa, q_guess, max_step, q)
        return WarmResult(q if code == 0 else None, STATUS[code], det)


def _read_only(a: Vector) -> Vector:
    b = np.array(a, dtype=float)
    b.flags.writeable = False
    return b
