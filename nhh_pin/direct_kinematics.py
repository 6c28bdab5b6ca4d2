"""Direct kinematics of the 3-RRR: every assembly mode for given actuated angles.

Used for cold starts of :meth:`nhh_pin.Device.fk` and as a second formulation to check it.
Lengths in m, angles in rad, in the 3-RRR plane (base frame x, y).
"""

from __future__ import annotations

import math

import numpy as np

from .design import Design
from .kinematics import base_points, wrap_angle


def _rrr_branch_residual(design: Design, B: np.ndarray, beta1: np.ndarray, clip: bool = False):
    """For distal angles ``beta1`` of leg 1 (shape (N,)), the two platform angles that close
    leg 2 and the leg-3 closure residual of each, shapes (2, N). Where leg 2 cannot close the
    values are NaN, or with ``clip=True`` those of the nearest closing angle (both branches
    meet there)."""
    c = design.L3 * np.stack([np.cos(design.platform_angles), np.sin(design.platform_angles)], axis=-1)
    v2, v3 = c[1] - c[0], c[2] - c[0]
    C1 = B[0] + design.L2 * np.stack([np.cos(beta1), np.sin(beta1)], axis=-1)
    g = C1 - B[1]
    a = g @ v2
    b = g[:, 1] * v2[0] - g[:, 0] * v2[1]
    k = 0.5 * (design.L2**2 - np.sum(g * g, axis=1) - v2 @ v2)
    rho = np.hypot(a, b)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = k / rho
        half = np.arccos(np.clip(ratio, -1.0, 1.0) if clip else np.where(np.abs(ratio) <= 1.0, ratio, np.nan))
    phis = np.stack([np.arctan2(b, a) + half, np.arctan2(b, a) - half])  # (2, N)
    cph, sph = np.cos(phis), np.sin(phis)
    C3 = C1[None] + np.stack([cph * v3[0] - sph * v3[1], sph * v3[0] + cph * v3[1]], axis=-1)
    f = np.sum((C3 - B[2]) ** 2, axis=-1) - design.L2**2
    return phis, f, C1


def _bisect(fun, lo, hi, flo, iters):
    """Vectorised bisection of ``fun`` on brackets [lo, hi] with ``fun(lo) = flo``."""
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        fm = fun(mid)
        left = (np.sign(fm) == np.sign(flo)) & np.isfinite(fm)
        lo, flo = np.where(left, mid, lo), np.where(left, fm, flo)
        hi = np.where(left, hi, mid)
    return 0.5 * (lo + hi)


def rrr_forward(design: Design, theta, n_samples: int = 720, iters: int = 45):
    """All assembly modes of the 3-RRR for actuated angles ``theta`` (3,) [rad].

    A one-dimensional search: for each distal angle of leg 1 the platform angle that closes
    leg 2 is analytic (two branches that meet where leg 2 is tangent to its reach); the roots
    of leg 3's closure residual along the closed curve so formed (sampled on ``n_samples``
    points, refined by bisection) are the assembly modes. Returns a list of ``(P, phi_p)``:
    platform centre [m] (2,) and platform angle [rad].
    """
    theta = np.asarray(theta, dtype=float)
    A = base_points(design)
    B = A + design.L1 * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    grid = np.linspace(-math.pi, math.pi, n_samples + 1)
    _, f, _ = _rrr_branch_residual(design, B, grid)
    valid = np.isfinite(f[0])
    found: list = []
    for branch in (0, 1):
        fb = f[branch]

        def fun(x, branch=branch):
            return _rrr_branch_residual(design, B, x, clip=True)[1][branch]

        lo, hi = grid[:-1], grid[1:]
        ok = valid[:-1] & valid[1:] & (np.sign(fb[:-1]) != np.sign(fb[1:]))
        los, his, flos = [lo[ok]], [hi[ok]], [fb[:-1][ok]]
        # intervals where leg 2 stops closing: bracket the end point, then look for a root before it
        edge = valid[:-1] != valid[1:]
        if np.any(edge):
            vin = np.where(valid[:-1][edge], lo[edge], hi[edge])
            vout = np.where(valid[:-1][edge], hi[edge], lo[edge])
            for _ in range(iters):
                mid = 0.5 * (vin + vout)
                inside = np.isfinite(_rrr_branch_residual(design, B, mid)[1][branch])
                vin, vout = np.where(inside, mid, vin), np.where(inside, vout, mid)
            f_in = fun(np.where(valid[:-1][edge], lo[edge], hi[edge]))
            f_end = fun(vin)
            sc = np.sign(f_in) != np.sign(f_end)
            los.append(np.where(valid[:-1][edge], lo[edge], hi[edge])[sc])
            his.append(vin[sc])
            flos.append(f_in[sc])
        lo_all, hi_all, flo_all = (np.concatenate(x) for x in (los, his, flos))
        roots = _bisect(fun, lo_all, hi_all, flo_all, iters)
        # two roots closer than the sampling (near a parallel singularity) show no sign change:
        # seed Newton at the local minima of |f| as well
        af = np.abs(fb)
        inner = valid[1:-1] & valid[:-2] & valid[2:]
        minima = np.flatnonzero(inner & (af[1:-1] <= af[:-2]) & (af[1:-1] <= af[2:])
                                & (af[1:-1] < 0.05 * design.L2**2)) + 1
        h = grid[1] - grid[0]
        seeds = np.concatenate([roots, grid[minima], grid[minima] - 0.3 * h, grid[minima] + 0.3 * h])
        if seeds.size == 0:
            continue
        phis = _rrr_branch_residual(design, B, seeds, clip=True)[0][branch]
        beta, phi, ok = _rrr_newton(design, B, seeds, phis)
        for b_r, p_r in zip(beta[ok], phi[ok]):
            p_r = float(wrap_angle(p_r))
            if any(abs(wrap_angle(p_r - o[1])) < 1e-7 and abs(wrap_angle(b_r - o[2])) < 1e-7 for o in found):
                continue
            found.append((b_r, p_r, float(wrap_angle(b_r))))
    out = []
    for b_r, p_r, _ in found:
        C1 = B[0] + design.L2 * np.array([math.cos(b_r), math.sin(b_r)])
        ang = p_r + design.platform_angles[0]
        out.append((C1 - design.L3 * np.array([math.cos(ang), math.sin(ang)]), p_r))
    return out


def _rrr_newton(design: Design, B: np.ndarray, beta1: np.ndarray, phi: np.ndarray, iters: int = 30):
    """Newton on the closures of legs 2 and 3 in the unknowns (leg-1 distal angle, platform
    angle), vectorised over seeds. Returns (beta1, phi, converged)."""
    c = design.L3 * np.stack([np.cos(design.platform_angles), np.sin(design.platform_angles)], axis=-1)
    v = c[1:] - c[0]  # (2, 2): C_k - C_1 in the platform frame, k = 2, 3
    beta1, phi = beta1.astype(float).copy(), phi.astype(float).copy()
    L2 = design.L2
    F = np.full((beta1.size, 2), np.inf)
    for _ in range(iters):
        cb, sb, cp, sp = np.cos(beta1), np.sin(beta1), np.cos(phi), np.sin(phi)
        C1 = B[0] + L2 * np.stack([cb, sb], axis=-1)  # (N, 2)
        Rv = np.stack([cp[:, None] * v[:, 0] - sp[:, None] * v[:, 1],
                       sp[:, None] * v[:, 0] + cp[:, None] * v[:, 1]], axis=-1)  # (N, 2, 2)
        W = C1[:, None, :] + Rv - B[1:][None]  # C_k - B_k
        F = np.sum(W * W, axis=-1) - L2 * L2  # (N, 2)
        dC_db = L2 * np.stack([-sb, cb], axis=-1)  # (N, 2)
        dC_dp = np.stack([-Rv[..., 1], Rv[..., 0]], axis=-1)  # (N, 2, 2)
        Jac = np.empty((beta1.size, 2, 2))
        Jac[:, :, 0] = 2 * np.sum(W * dC_db[:, None, :], axis=-1)
        Jac[:, :, 1] = 2 * np.sum(W * dC_dp, axis=-1)
        det = Jac[:, 0, 0] * Jac[:, 1, 1] - Jac[:, 0, 1] * Jac[:, 1, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            db = (Jac[:, 1, 1] * F[:, 0] - Jac[:, 0, 1] * F[:, 1]) / det
            dp = (-Jac[:, 1, 0] * F[:, 0] + Jac[:, 0, 0] * F[:, 1]) / det
        step = np.isfinite(db) & np.isfinite(dp)
        beta1 = np.where(step, beta1 - np.clip(db, -0.2, 0.2), beta1)
        phi = np.where(step, phi - np.clip(dp, -0.2, 0.2), phi)
    ok = np.all(np.abs(F) < 1e-14 * L2 * L2, axis=-1)
    return beta1, phi, ok
