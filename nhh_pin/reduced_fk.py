"""Warm-started forward kinematics of the nHH in reduced coordinates (scalar, for the haptic loop).

The closed chain has two independent closure equations once the three base angles are given:
legs 2 and 3 must close, ``|C_k - B_k|^2 = L2^2``, with the leg-1 distal angle ``beta1`` and the
platform angle ``phi_p`` as unknowns (leg 1 closes by construction). Newton on these two
residuals from the guess's values, then every other joint follows analytically: the platform
centre, the shaft through it and O, the universal joints and the slide. The result closes the
Pinocchio tree's loops to round-off (tests check it against :class:`~nhh_pin.closures.ClosedChain`).
Plain ``math`` on scalars: about a third of the cost of Newton on the Pinocchio closure residual,
where each evaluation is dominated by Python binding calls.
"""

from __future__ import annotations

import math

import numpy as np

from .kinematics import TREE_JOINTS, base_points

_TWO_PI = 2.0 * math.pi


def _wrap(x: float, center: float) -> float:
    """``x`` wrapped into ``(center - pi, center + pi]`` (scalar :func:`~nhh_pin.kinematics.wrap_angle`)."""
    return center - ((center - x + math.pi) % _TWO_PI - math.pi)


class ReducedFK:
    """Constants of one design and the map to its tree configuration."""

    def __init__(self, design, q_index: dict, home: np.ndarray):
        self.d = design
        self.A = [tuple(a) for a in base_points(design)]
        self.alpha = tuple(design.platform_angles)
        self.idx = {n: q_index[n] for n in TREE_JOINTS}
        self.home = {n: float(home[i]) for n, i in self.idx.items()}
        self.nq = len(TREE_JOINTS)

    def reduced(self, q: np.ndarray) -> tuple[float, float]:
        """``(beta1, phi_p)`` [rad] of a tree configuration."""
        i = self.idx
        beta1 = q[i["leg1_theta"]] + q[i["leg1_elbow"]]
        phi_p = q[i["leg1_platform"]] + beta1 - self.alpha[0] - math.pi
        return float(beta1), float(phi_p)

    def solve(self, qa, beta1: float, phi: float, tol: float = 1e-14, max_iter: int = 8, max_step: float = 0.3):
        """Newton on the closures of legs 2 and 3; returns ``(beta1, phi_p)`` or ``None`` (no
        convergence, a singular 2 x 2 Jacobian or a step larger than ``max_step`` [rad], which
        would mean leaving the guess's assembly mode)."""
        d = self.d
        L1, L2, L3 = d.L1, d.L2, d.L3
        a1, a2, a3 = self.alpha
        B = [(ax + L1 * math.cos(t), ay + L1 * math.sin(t)) for (ax, ay), t in zip(self.A, qa[:3])]
        b0, phi0 = beta1, phi
        for _ in range(max_iter):
            cb, sb = math.cos(beta1), math.sin(beta1)
            c1x, c1y = B[0][0] + L2 * cb, B[0][1] + L2 * sb
            e1c, e1s = math.cos(phi + a1), math.sin(phi + a1)
            f, J = [], []
            for (bx, by), ak in ((B[1], a2), (B[2], a3)):
                ekc, eks = math.cos(phi + ak), math.sin(phi + ak)
                vx, vy = L3 * (ekc - e1c), L3 * (eks - e1s)  # C_k - C_1
                wx, wy = c1x + vx - bx, c1y + vy - by  # C_k - B_k
                f.append(wx * wx + wy * wy - L2 * L2)
                J.append((2 * (wx * -L2 * sb + wy * L2 * cb), 2 * (wx * -vy + wy * vx)))
            det = J[0][0] * J[1][1] - J[0][1] * J[1][0]
            if det == 0.0 or not math.isfinite(det):
                return None
            db = (J[1][1] * f[0] - J[0][1] * f[1]) / det
            dp = (-J[1][0] * f[0] + J[0][0] * f[1]) / det
            beta1, phi = beta1 - db, phi - dp
            if abs(beta1 - b0) > max_step or abs(phi - phi0) > max_step:
                return None
            if abs(db) < tol and abs(dp) < tol:
                return beta1, phi
        return None

    def tree(self, qa, beta1: float, phi: float) -> np.ndarray:
        """The tree configuration for actuated ``qa`` and the reduced solution ``(beta1, phi_p)``."""
        d = self.d
        L1, L2, L3, H = d.L1, d.L2, d.L3, d.H
        a1 = self.alpha[0]
        c1x = self.A[0][0] + L1 * math.cos(qa[0]) + L2 * math.cos(beta1)
        c1y = self.A[0][1] + L1 * math.sin(qa[0]) + L2 * math.sin(beta1)
        px, py = c1x - L3 * math.cos(phi + a1), c1y - L3 * math.sin(phi + a1)
        n = math.sqrt(px * px + py * py + H * H)
        sx, sy, sz = px / n, py / n, H / n
        cp, sp = math.cos(phi), math.sin(phi)
        mx, my = cp * sx + sp * sy, -sp * sx + cp * sy  # Rz(-phi) s
        u2 = math.asin(max(-1.0, min(1.0, mx)))
        u1 = math.atan2(-my, sz)
        c1, s1, c2, s2 = math.cos(u1), math.sin(u1), math.cos(u2), math.sin(u2)
        r00, r01 = cp * c2 - sp * s1 * s2, -sp * c1  # first row of Rz(phi) Rx(u1) Ry(u2)
        q = np.empty(self.nq)
        i, home = self.idx, self.home
        for k in range(3):
            ax, ay = self.A[k]
            bx, by = ax + L1 * math.cos(qa[k]), ay + L1 * math.sin(qa[k])
            ang = phi + self.alpha[k]
            cx, cy = px + L3 * math.cos(ang), py + L3 * math.sin(ang)
            beta = math.atan2(cy - by, cx - bx)
            q[i[f"leg{k + 1}_theta"]] = qa[k]
            q[i[f"leg{k + 1}_elbow"]] = _wrap(beta - qa[k], home[f"leg{k + 1}_elbow"])
            if k == 0:
                q[i["leg1_platform"]] = _wrap(phi + a1 + math.pi - beta, home["leg1_platform"])
        q[i["platform_ux"]], q[i["platform_uy"]] = u1, u2
        q[i["cor_x"]] = math.atan2(-sy, sz)
        q[i["cor_y"]] = math.asin(max(-1.0, min(1.0, sx)))
        q[i["self_rotation"]] = math.atan2(-r01, r00)
        q[i["slide"]] = H / sz
        q[i["translation"]] = qa[3]
        return q
