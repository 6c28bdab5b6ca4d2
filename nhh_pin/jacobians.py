"""The paper's analytic Jacobians, vectorised: 3-RRR ``Jx``, ``Jtheta``, ``J_P`` and serial ``Js``.

3-RRR (Eq. 21-27, re-derived): leg ``i`` closes when ``|C_i - B_i| = L2``. Differentiating,
with ``w_i = C_i - B_i``::

    w_i . dP + ((C_i - P) x w_i) dphi_p = ((B_i - A_i) x w_i) dtheta_i

(``x`` the planar cross product), i.e. ``Jtheta theta_dot = Jx x_dot`` with
``x = (Px, Py, phi_p)``, ``Jx`` rows ``[w_ix, w_iy, (C_i - P) x w_i]`` [m, m, m^2] and
``Jtheta = diag((B_i - A_i) x w_i)`` [m^2]; ``J_P = Jtheta^-1 Jx`` maps ``x_dot`` to
``theta_dot`` (the paper's Eq. 27). The printed Eq. 23-26 are these up to the paper's factor 2
and its typos (DESIGN.md §2).

Serial chain (Eq. 12): ``Js = [X, Y1, Z_E]`` maps the universal-joint and self-rotation rates
``(beta1, beta2, beta3)`` to the shaft's angular velocity [rad/s, base frame].
"""

from __future__ import annotations

import numpy as np

from .design import Design
from .kinematics import LegSolution, base_points, platform_points, rrr_ik


def _cross2(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def rrr_jacobians(design: Design, P, phi_p, legs: LegSolution | None = None):
    """``(Jx, Jtheta, legs)`` of the 3-RRR at platform poses ``(P, phi_p)``.

    ``P`` [m] shape (..., 2), ``phi_p`` [rad] shape (...). ``Jx`` has shape (..., 3, 3) with
    columns ``(Px, Py, phi_p)``; ``Jtheta`` (..., 3) is the diagonal. Unreachable legs give NaN
    rows (check ``legs.reachable``).
    """
    if legs is None:
        legs = rrr_ik(design, P, phi_p)
    A = base_points(design)
    C = platform_points(design, P, phi_p)
    th = legs.theta
    B = A + design.L1 * np.stack([np.cos(th), np.sin(th)], axis=-1)
    W = C - B
    Jx = np.empty(W.shape[:-1] + (3,))
    Jx[..., 0] = W[..., 0]
    Jx[..., 1] = W[..., 1]
    Jx[..., 2] = _cross2(C - np.asarray(P)[..., None, :], W)
    Jtheta = _cross2(B - A, W)
    return Jx, Jtheta, legs


def parallel_jacobian(design: Design, P, phi_p, legs: LegSolution | None = None) -> np.ndarray:
    """``J_P = Jtheta^-1 Jx`` (..., 3, 3): ``theta_dot = J_P (Px_dot, Py_dot, phi_p_dot)``
    [rad/m, rad/m, rad/rad]. Infinite rows where a leg is stretched or folded (Jtheta_ii = 0)."""
    Jx, Jt, _ = rrr_jacobians(design, P, phi_p, legs)
    with np.errstate(divide="ignore", invalid="ignore"):
        return Jx / Jt[..., None]


def serial_jacobian(psi, theta) -> np.ndarray:
    """``Js`` of Eq. 12 (..., 3, 3) for the tilt azimuth ``psi`` and tilt ``theta`` [rad].

    Columns: ``X``, ``Y1 = Rx(beta1) Y`` with ``beta1 = atan(cos(psi) tan(theta))`` (Eq. 11),
    and the shaft axis ``Z_E``. It depends on the shaft direction only, not on the design.
    """
    psi, theta = np.broadcast_arrays(np.asarray(psi, dtype=float), np.asarray(theta, dtype=float))
    b1 = np.arctan2(np.cos(psi) * np.sin(theta), np.cos(theta))
    Js = np.zeros(psi.shape + (3, 3))
    Js[..., 0, 0] = 1.0
    Js[..., 1, 1] = np.cos(b1)
    Js[..., 2, 1] = np.sin(b1)
    Js[..., 0, 2] = np.sin(psi) * np.sin(theta)
    Js[..., 1, 2] = -np.cos(psi) * np.sin(theta)
    Js[..., 2, 2] = np.cos(theta)
    return Js
