"""The planar 3-RRR of the nHH: leg inverse kinematics, Jacobians, and its one closure kernel.

Geometry (lengths in m, angles in rad, in the 3-RRR plane with the base frame's x, y axes):
leg ``i`` has its actuated joint at ``A_i``, its elbow at ``B_i = A_i + L1 e(theta_i)`` and
reaches the platform joint ``C_i = P + L3 e(phi_p + alpha_i)``; it closes when
``|C_i - B_i| = L2`` (``e(x) = (cos x, sin x)``).

The closure kernel (:func:`legs23_closure`). Once the three actuated angles are given, the
chain has two independent closure equations: with the leg-1 distal angle ``beta1`` and the
platform angle ``phi_p`` as unknowns, ``C_1 = B_1 + L2 e(beta1)`` closes leg 1 by construction
and ``f_k = |C_k - B_k|^2 - L2^2 = 0`` (``k = 2, 3``, ``C_k = C_1 + R(phi_p) (c_k - c_1)``)
remain. Every forward-kinematics path evaluates these equations with this one function: the
warm-started Newton of the haptic loop (on floats, with ``math``), the enumeration of assembly
modes and its vectorised Newton polish (on arrays, with ``numpy``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .conventions import wrap_angle
from .geometry import Geometry

__all__ = [
    "LegSolution", "RRRConstants", "legs23_closure", "leg_ik", "parallel_jacobian", "platform_points",
    "reduced_determinant", "rrr_assembly_modes", "rrr_constants", "rrr_jacobians", "solve_reduced",
]

Array = NDArray[np.float64]


# ---------------------------------------------------------------------------- geometry
def platform_points(geometry: Geometry, P: Any, phi_p: Any) -> Array:
    """Platform joint centres ``C_i = P + L3 e(phi_p + alpha_i)`` [m], shape (..., 3, 2)."""
    ang = np.asarray(phi_p)[..., None] + np.asarray(geometry.platform_angles)
    return np.asarray(P)[..., None, :] + geometry.L3 * np.stack([np.cos(ang), np.sin(ang)], axis=-1)


@dataclass(frozen=True)
class LegSolution:
    """3-RRR inverse kinematics of the three legs (arrays of shape (..., 3)).

    Attributes
    ----------
    theta : numpy.ndarray
        Actuated angle of the proximal link from the base x axis [rad] (NaN where unreachable).
    beta : numpy.ndarray
        Absolute angle of the distal link [rad].
    distance : numpy.ndarray
        ``|C_i - A_i|`` [m].
    reachable : numpy.ndarray
        The leg can close (``|L1 - L2| <= distance <= L1 + L2``).
    cos_margin : numpy.ndarray
        How far the elbow cosine is from +-1 (0 at a stretched or folded leg).
    """

    theta: Array
    beta: Array
    distance: Array
    reachable: NDArray[np.bool_]
    cos_margin: Array


def leg_ik(geometry: Geometry, P: Any, phi_p: Any) -> LegSolution:
    """Analytic inverse kinematics of the 3-RRR (the paper's Eq. 14) for platform poses.

    Parameters
    ----------
    geometry : Geometry
        The geometry; the working mode is ``geometry.elbow_signs``.
    P : array_like
        Platform centres [m], shape (..., 2).
    phi_p : array_like
        Platform angles [rad], shape (...).
    """
    A = geometry.base_points()
    C = platform_points(geometry, P, phi_p)
    D = C - A
    d = np.linalg.norm(D, axis=-1)
    L1, L2 = geometry.L1, geometry.L2
    with np.errstate(divide="ignore", invalid="ignore"):
        c = (L1 * L1 + d * d - L2 * L2) / (2.0 * L1 * d)
    reachable = np.isfinite(c) & (np.abs(c) <= 1.0)
    signs = np.asarray(geometry.elbow_signs, dtype=float)
    cc = np.where(reachable, c, np.nan)
    theta = np.arctan2(D[..., 1], D[..., 0]) + signs * np.arccos(cc)
    B = A + L1 * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    W = C - B
    beta = np.arctan2(W[..., 1], W[..., 0])
    margin = np.where(reachable, 1.0 - np.abs(cc), 0.0)
    return LegSolution(theta=theta, beta=beta, distance=d, reachable=reachable, cos_margin=margin)


def _cross2(a: Array, b: Array) -> Array:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def rrr_jacobians(geometry: Geometry, P: Any, phi_p: Any, legs: LegSolution | None = None
                  ) -> tuple[Array, Array, LegSolution]:
    """``(Jx, Jtheta, legs)`` of the 3-RRR at platform poses ``(P, phi_p)``.

    Differentiating ``|C_i - B_i|^2 = L2^2`` with ``w_i = C_i - B_i``:
    ``w_i . dP + ((C_i - P) x w_i) dphi_p = ((B_i - A_i) x w_i) dtheta_i`` (``x`` the planar
    cross product), i.e. ``Jtheta theta_dot = Jx x_dot`` with ``x = (Px, Py, phi_p)``. The
    paper's Eq. 23-26 are these up to a factor 2 and typos.

    Returns
    -------
    Jx : numpy.ndarray
        (..., 3, 3), rows ``[w_ix, w_iy, (C_i - P) x w_i]`` [m, m, m^2].
    Jtheta : numpy.ndarray
        (..., 3), the diagonal ``(B_i - A_i) x w_i`` [m^2].
    legs : LegSolution
        The leg solution used (NaN rows where a leg cannot close: check ``legs.reachable``).
    """
    if legs is None:
        legs = leg_ik(geometry, P, phi_p)
    A = geometry.base_points()
    C = platform_points(geometry, P, phi_p)
    th = legs.theta
    B = A + geometry.L1 * np.stack([np.cos(th), np.sin(th)], axis=-1)
    W = C - B
    Jx = np.empty(W.shape[:-1] + (3,))
    Jx[..., 0] = W[..., 0]
    Jx[..., 1] = W[..., 1]
    Jx[..., 2] = _cross2(C - np.asarray(P)[..., None, :], W)
    Jtheta = _cross2(B - A, W)
    return Jx, Jtheta, legs


def parallel_jacobian(geometry: Geometry, P: Any, phi_p: Any, legs: LegSolution | None = None) -> Array:
    """``J_P = Jtheta^-1 Jx`` (..., 3, 3): ``theta_dot = J_P (Px_dot, Py_dot, phi_p_dot)``.

    Units [rad/m, rad/m, rad/rad]. Infinite rows where a leg is stretched or folded
    (``Jtheta_ii = 0``).
    """
    Jx, Jt, _ = rrr_jacobians(geometry, P, phi_p, legs)
    with np.errstate(divide="ignore", invalid="ignore"):
        return Jx / Jt[..., None]


# ---------------------------------------------------------------------------- the closure kernel
@dataclass(frozen=True)
class RRRConstants:
    """Per-geometry constants of the closure kernel (floats, for the per-cycle code).

    Attributes
    ----------
    A : tuple of (float, float)
        Base joint centres [m].
    v : tuple of (float, float)
        ``c_k - c_1`` for ``k = 2, 3`` in the platform frame [m].
    alpha : tuple of float
        Platform joint angles [rad].
    L1, L2, L3 : float
        Link lengths and platform circumradius [m].
    """

    A: tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
    v: tuple[tuple[float, float], tuple[float, float]]
    alpha: tuple[float, float, float]
    L1: float
    L2: float
    L3: float

    def elbows(self, theta: Any, lib: ModuleType = math) -> list[tuple[Any, Any]]:
        """Elbow points ``B_i = A_i + L1 e(theta_i)`` [m] for the actuated angles ``theta`` (3,) [rad]."""
        return [(ax + self.L1 * lib.cos(t), ay + self.L1 * lib.sin(t)) for (ax, ay), t in zip(self.A, theta)]


@lru_cache(maxsize=128)
def rrr_constants(geometry: Geometry) -> RRRConstants:
    """The :class:`RRRConstants` of ``geometry`` (computed once per geometry: geometries are frozen)."""
    A = geometry.base_points()
    al = geometry.platform_angles
    c = [(geometry.L3 * math.cos(a), geometry.L3 * math.sin(a)) for a in al]
    v = tuple((c[k][0] - c[0][0], c[k][1] - c[0][1]) for k in (1, 2))
    return RRRConstants(A=tuple((float(x), float(y)) for x, y in A),  # type: ignore[arg-type]
                        v=v, alpha=(float(al[0]), float(al[1]), float(al[2])),  # type: ignore[arg-type]
                        L1=float(geometry.L1), L2=float(geometry.L2), L3=float(geometry.L3))


def legs23_closure(k: RRRConstants, B: list[tuple[Any, Any]], beta1: Any, phi: Any, lib: ModuleType = math
                   ) -> tuple[Any, Any, Any, Any, Any, Any]:
    """The closure equations of legs 2 and 3 and their Jacobian in ``(beta1, phi_p)``.

    Parameters
    ----------
    k : RRRConstants
        Constants of the geometry.
    B : list of (x, y)
        Elbow points of the three legs [m] (:meth:`RRRConstants.elbows`).
    beta1, phi : float or numpy.ndarray
        Leg-1 distal angle and platform angle [rad] (arrays evaluate many candidates at once).
    lib : module
        ``math`` for floats, ``numpy`` for arrays.

    Returns
    -------
    tuple
        ``(f2, f3, df2/dbeta1, df2/dphi, df3/dbeta1, df3/dphi)``: residuals
        ``|C_k - B_k|^2 - L2^2`` [m^2] and their derivatives [m^2/rad].
    """
    L2 = k.L2
    cb, sb = lib.cos(beta1), lib.sin(beta1)
    c1x, c1y = B[0][0] + L2 * cb, B[0][1] + L2 * sb
    cp, sp = lib.cos(phi), lib.sin(phi)
    out = []
    for (vx0, vy0), (bx, by) in zip(k.v, B[1:]):
        vx, vy = cp * vx0 - sp * vy0, sp * vx0 + cp * vy0  # R(phi) (c_k - c_1)
        wx, wy = c1x + vx - bx, c1y + vy - by  # C_k - B_k
        out.append((wx * wx + wy * wy - L2 * L2, 2.0 * L2 * (wy * cb - wx * sb), 2.0 * (wy * vx - wx * vy)))
    (f2, j2b, j2p), (f3, j3b, j3p) = out
    return f2, f3, j2b, j2p, j3b, j3p


def reduced_determinant(k: RRRConstants, theta: Any, beta1: float, phi: float) -> float:
    """Determinant [m^4/rad^2] of the closure kernel's 2 x 2 Jacobian at ``(beta1, phi_p)``.

    Its sign tells the assembly mode's side of the parallel singularities (where it vanishes):
    it cannot change along a continuous motion that stays clear of them.
    """
    _, _, j2b, j2p, j3b, j3p = legs23_closure(k, k.elbows(theta), beta1, phi)
    return float(j2b * j3p - j2p * j3b)


def solve_reduced(k: RRRConstants, theta: Any, beta1: float, phi: float, tol: float = 1e-14, max_iter: int = 20,
                  max_step: float = 0.3) -> tuple[float, float] | None:
    """Newton on :func:`legs23_closure` from ``(beta1, phi)`` for the actuated angles ``theta`` (floats).

    Returns ``(beta1, phi_p)`` [rad] once both Newton steps are below ``tol`` [rad], or once,
    after at least one step, both closure residuals are at round-off (below ``tol L2^2`` [m^2]:
    near a parallel singularity the 2 x 2 Jacobian is ill-conditioned and the steps stay at
    round-off divided by its determinant, ~1e-14 rad, although the loops close); or ``None``:
    no convergence within ``max_iter``, a singular 2 x 2 Jacobian, or a total step larger than
    ``max_step`` [rad] (which would mean leaving the start's assembly mode).
    """
    B = k.elbows(theta)
    b0, p0 = beta1, phi
    f_tol = tol * k.L2 * k.L2
    for i in range(max_iter):
        f2, f3, j2b, j2p, j3b, j3p = legs23_closure(k, B, beta1, phi)
        if i > 0 and abs(f2) < f_tol and abs(f3) < f_tol:
            return beta1, phi
        det = j2b * j3p - j2p * j3b
        if det == 0.0 or not math.isfinite(det):
            return None
        db = (j3p * f2 - j2p * f3) / det
        dp = (j2b * f3 - j3b * f2) / det
        beta1, phi = beta1 - db, phi - dp
        if abs(beta1 - b0) > max_step or abs(phi - p0) > max_step:
            return None
        if abs(db) < tol and abs(dp) < tol:
            return beta1, phi
    return None


def _newton_vectorised(k: RRRConstants, B: list[tuple[Any, Any]], beta1: Array, phi: Array, iters: int = 30,
                       clip: float = 0.2) -> tuple[Array, Array, NDArray[np.bool_]]:
    """Newton on :func:`legs23_closure` over arrays of seeds (steps clipped to ``clip`` rad)."""
    beta1, phi = beta1.astype(float).copy(), phi.astype(float).copy()
    tol = 1e-14 * k.L2 * k.L2
    for _ in range(iters):
        f2, f3, j2b, j2p, j3b, j3p = legs23_closure(k, B, beta1, phi, np)
        if np.all((np.abs(f2) < tol) & (np.abs(f3) < tol)):
            break
        det = j2b * j3p - j2p * j3b
        with np.errstate(divide="ignore", invalid="ignore"):
            db = (j3p * f2 - j2p * f3) / det
            dp = (j2b * f3 - j3b * f2) / det
        step = np.isfinite(db) & np.isfinite(dp)
        beta1 = np.where(step, beta1 - np.clip(db, -clip, clip), beta1)
        phi = np.where(step, phi - np.clip(dp, -clip, clip), phi)
    f2, f3, *_ = legs23_closure(k, B, beta1, phi, np)
    return beta1, phi, (np.abs(f2) < tol) & (np.abs(f3) < tol)


def _leg2_branches(k: RRRConstants, B: list[tuple[Any, Any]], beta1: Array, clip: bool = False
                   ) -> tuple[Array, Array]:
    """The two platform angles that close leg 2 for leg-1 distal angles ``beta1`` (N,), and ``f3`` there.

    Returns the angles and the leg-3 residual of each, shapes (2, N).

    ``f2 = 0`` reads ``a cos(phi) + b sin(phi) = kappa`` with ``g = C_1 - B_2``, ``a = g . v2``,
    ``b = g x v2`` (as ``gy v2x - gx v2y``) and ``kappa = (L2^2 - |g|^2 - |v2|^2) / 2``. Where
    leg 2 cannot close the values are NaN, or with ``clip=True`` those of the nearest closing
    angle (both branches meet there).
    """
    L2 = k.L2
    c1x, c1y = B[0][0] + L2 * np.cos(beta1), B[0][1] + L2 * np.sin(beta1)
    (v2x, v2y) = k.v[0]
    gx, gy = c1x - B[1][0], c1y - B[1][1]
    a = gx * v2x + gy * v2y
    b = gy * v2x - gx * v2y
    kappa = 0.5 * (L2 * L2 - gx * gx - gy * gy - (v2x * v2x + v2y * v2y))
    rho = np.hypot(a, b)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = kappa / rho
        half = np.arccos(np.clip(ratio, -1.0, 1.0) if clip else np.where(np.abs(ratio) <= 1.0, ratio, np.nan))
    base = np.arctan2(b, a)
    phis = np.stack([base + half, base - half])
    f3 = legs23_closure(k, B, beta1[None, :], phis, np)[1]
    return phis, f3


#: Kernel determinant [m^4/rad^2] below which a mode may have a twin across a nearby fold (the
#: determinant is ~0.012 x the singularity index; twins were seen up to index 9e-4, det 1.1e-5).
_TWIN_DET = 5e-5


def _bisect(fun: Any, lo: Array, hi: Array, flo: Array, iters: int) -> Array:
    """Vectorised bisection of ``fun`` on brackets ``[lo, hi]`` with ``fun(lo) = flo``."""
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        fm = fun(mid)
        left = (np.sign(fm) == np.sign(flo)) & np.isfinite(fm)
        lo, flo = np.where(left, mid, lo), np.where(left, fm, flo)
        hi = np.where(left, hi, mid)
    return 0.5 * (lo + hi)


def rrr_assembly_modes(geometry: Geometry, theta: Any, n_samples: int = 720, iters: int = 16,
                       starts: tuple[Array, Array] | None = None) -> list[tuple[Array, float, float]]:
    """Every assembly mode of the 3-RRR for the actuated angles ``theta`` (3,) [rad].

    A one-dimensional search on the closure kernel: for each leg-1 distal angle the platform
    angle that closes leg 2 is analytic (two branches that meet where leg 2 is tangent to its
    reach); the roots of leg 3's residual along the closed curve so formed (sampled on
    ``n_samples`` points, refined by bisection) are the assembly modes, polished by a
    vectorised Newton on both equations (also seeded at local minima of ``|f3|``, where two
    roots closer than the sampling show no sign change, at the ends of leg 2's reach, where
    a root shows no sign change on either branch, and on a small grid around every mode found,
    which reaches a twin mode across a nearby fold). ``iters`` bisection steps bracket each
    root to ``2 pi / n_samples / 2^iters`` before the Newton polish closes both equations to
    round-off. ``starts`` (leg-1 distal angles and platform angles [rad], two arrays) add Newton
    starts of the caller's (near a parallel singularity two roots can be closer than any
    sampling: a start near the wanted one, from another sensor, still finds it).

    Returns
    -------
    list of (numpy.ndarray, float, float)
        ``(P, phi_p, beta1)``: platform centre [m] (2,), platform angle [rad] and leg-1 distal
        angle [rad] of each mode.
    """
    k = rrr_constants(geometry)
    B = k.elbows(np.asarray(theta, dtype=float))
    grid = np.linspace(-math.pi, math.pi, n_samples + 1)
    _, f = _leg2_branches(k, B, grid)
    valid = np.isfinite(f[0])
    found: list[tuple[float, float]] = []
    for branch in (0, 1):
        fb = f[branch]

        def fun(x: Array, branch: int = branch) -> Array:
            return _leg2_branches(k, B, x, clip=True)[1][branch]

        lo, hi = grid[:-1], grid[1:]
        ok = valid[:-1] & valid[1:] & (np.sign(fb[:-1]) != np.sign(fb[1:]))
        los, his, flos = [lo[ok]], [hi[ok]], [fb[:-1][ok]]
        # intervals where leg 2 stops closing: bracket the end point, then look for a root before it
        edge = valid[:-1] != valid[1:]
        ends = np.empty(0)
        if np.any(edge):
            inside0 = np.where(valid[:-1][edge], lo[edge], hi[edge])
            vin, vout = inside0.copy(), np.where(valid[:-1][edge], hi[edge], lo[edge])
            for _ in range(2 * iters):
                mid = 0.5 * (vin + vout)
                inside = np.isfinite(_leg2_branches(k, B, mid)[1][branch])
                vin, vout = np.where(inside, mid, vin), np.where(inside, vout, mid)
            f_in, f_end = fun(inside0), fun(vin)
            ends = vin
            sc = np.sign(f_in) != np.sign(f_end)
            los.append(inside0[sc])
            his.append(vin[sc])
            flos.append(f_in[sc])
        lo_all, hi_all, flo_all = (np.concatenate(x) for x in (los, his, flos))
        roots = _bisect(fun, lo_all, hi_all, flo_all, iters)
        af = np.abs(fb)
        inner = valid[1:-1] & valid[:-2] & valid[2:]
        minima = np.flatnonzero(inner & (af[1:-1] <= af[:-2]) & (af[1:-1] <= af[2:])
                                & (af[1:-1] < 0.05 * k.L2 ** 2)) + 1
        h = grid[1] - grid[0]
        # the end points too: a mode where leg 2 is at the end of its reach (the branches meet there)
        # shows no sign change on either branch, and near a parallel singularity two modes meet there
        seeds = np.concatenate([roots, grid[minima], grid[minima] - 0.3 * h, grid[minima] + 0.3 * h, ends])
        if seeds.size == 0:
            continue
        phis = _leg2_branches(k, B, seeds, clip=True)[0][branch]
        beta, phi, conv = _newton_vectorised(k, B, seeds, phis)
        for b_r, p_r in zip(beta[conv], phi[conv]):
            p_w = float(wrap_angle(p_r))
            b_w = float(wrap_angle(b_r))
            if any(abs(wrap_angle(p_w - o[1])) < 1e-7 and abs(wrap_angle(b_w - o[0])) < 1e-7 for o in found):
                continue
            found.append((b_w, p_w))
    if found and any(abs(reduced_determinant(k, theta, o[0], o[1])) < _TWIN_DET for o in found):
        # near a fold two modes can lie closer than any sampling (1e-3 rad apart, one of them a
        # near-double root with no sign change): Newton from a small grid around every mode found
        # reaches its twin on the other side of the fold
        # (only near a fold: a kernel determinant below _TWIN_DET, i.e. a singularity index below ~4e-3)
        near = [o for o in found if abs(reduced_determinant(k, theta, o[0], o[1])) < _TWIN_DET]
        d = np.array([-6e-2, -2e-2, -6e-3, -2e-3, -6e-4, 0.0, 6e-4, 2e-3, 6e-3, 2e-2, 6e-2])
        db, dp = (x.ravel() for x in np.meshgrid(d, d))
        fb_arr = np.array([o[0] for o in near])
        fp_arr = np.array([o[1] for o in near])
        beta, phi, conv = _newton_vectorised(k, B, (fb_arr[:, None] + db[None, :]).ravel(),
                                             (fp_arr[:, None] + dp[None, :]).ravel(), clip=0.01)
        for b_r, p_r in zip(beta[conv], phi[conv]):
            p_w, b_w = float(wrap_angle(p_r)), float(wrap_angle(b_r))
            if not any(abs(wrap_angle(p_w - o[1])) < 1e-7 and abs(wrap_angle(b_w - o[0])) < 1e-7 for o in found):
                found.append((b_w, p_w))
    if starts is not None and len(starts[0]):
        beta, phi, conv = _newton_vectorised(k, B, np.asarray(starts[0], dtype=float), np.asarray(starts[1], dtype=float))
        for b_r, p_r in zip(beta[conv], phi[conv]):
            p_w, b_w = float(wrap_angle(p_r)), float(wrap_angle(b_r))
            if not any(abs(wrap_angle(p_w - o[1])) < 1e-7 and abs(wrap_angle(b_w - o[0])) < 1e-7 for o in found):
                found.append((b_w, p_w))
    out = []
    for b_r, p_r in found:
        c1 = np.array([B[0][0] + k.L2 * math.cos(b_r), B[0][1] + k.L2 * math.sin(b_r)])
        ang = p_r + k.alpha[0]
        out.append((c1 - k.L3 * np.array([math.cos(ang), math.sin(ang)]), p_r, b_r))
    return out
