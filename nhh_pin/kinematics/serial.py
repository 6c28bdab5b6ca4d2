"""The serial part of the nHH: the shaft through the pivot O and the platform's universal joint.

The shaft runs from O through the platform centre ``(P, H)``; a universal joint at O (``cor_x``
then ``cor_y``) and the self-rotation about the shaft give its orientation ``R`` (the paper's
Eq. 2); the platform's universal joint (``platform_ux`` then ``platform_uy``) lets it tilt from
the platform, whose angle ``phi_p`` sets the shaft's roll. Angles in rad, lengths in m, base
frame at O.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "platform_from_rotation", "rotation_from_platform", "serial_angles", "serial_jacobian", "universal_angles_xy",
]

Array = NDArray[np.float64]


def universal_angles_xy(M: Any) -> tuple[Any, Any]:
    """Angles ``(u1, u2)`` [rad] with ``Rx(u1) Ry(u2)`` matching the third column of ``M`` (..., 3, 3)."""
    M = np.asarray(M)
    u2 = np.arcsin(np.clip(M[..., 0, 2], -1.0, 1.0))
    u1 = np.arctan2(-M[..., 1, 2], M[..., 2, 2])
    return u1, u2


def serial_angles(R: Any) -> tuple[Any, Any, Any]:
    """Serial-chain angles ``(beta1, beta2, beta3)`` [rad] with ``R = Rx(b1) Ry(b2) Rz(b3)`` (Eq. 2)."""
    R = np.asarray(R)
    b1, b2 = universal_angles_xy(R)
    b3 = np.arctan2(-R[..., 0, 1], R[..., 0, 0])
    return b1, b2, b3


def platform_from_rotation(H: float, R: Any) -> tuple[Array, Array, Array]:
    """Platform pose and slider position that give the shaft orientation ``R`` (..., 3, 3).

    Parameters
    ----------
    H : float
        Distance from O to the 3-RRR plane [m].
    R : array_like
        Shaft orientations.

    Returns
    -------
    P : numpy.ndarray
        Platform centre [m] (..., 2) where the shaft meets the plane ``z = H`` (the paper's
        Eq. 30-31, here ``P = H tan(theta) (sin psi, -cos psi)``).
    phi_p : numpy.ndarray
        Platform angle [rad] set by the universal joint (``phi_p = phi`` at ``theta = 0``,
        within a few degrees elsewhere).
    slide : numpy.ndarray
        Distance ``H / cos(theta)`` [m] from O to the slider along the shaft.

    Notes
    -----
    A shaft not pointing to the plane gives NaN (callers check).
    """
    R = np.asarray(R, dtype=float)
    s = R[..., :, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        sz = np.where(s[..., 2] > 0, s[..., 2], np.nan)
        P = H * s[..., :2] / sz[..., None]
        slide = H / sz
    # the platform's U-joint first axis is its x axis, in the plane: Rz(-phi_p) R has (0, 1) = 0
    phi_p = np.arctan2(-R[..., 0, 1], R[..., 1, 1])
    return P, phi_p, slide


def rotation_from_platform(H: float, P: Any, phi_p: float) -> Array:
    """Shaft orientation ``R`` (3, 3) for the platform pose ``(P [m], phi_p [rad])``.

    The shaft runs from O through ``(P, H)`` and the platform's universal joint sets its roll.
    """
    s = np.array([P[0], P[1], H], dtype=float)
    s /= np.linalg.norm(s)
    c, sn = math.cos(phi_p), math.sin(phi_p)
    m = np.array([c * s[0] + sn * s[1], -sn * s[0] + c * s[1], s[2]])  # Rz(-phi_p) s
    u2 = math.asin(max(-1.0, min(1.0, m[0])))
    u1 = math.atan2(-m[1], m[2])
    Rz = np.array([[c, -sn, 0], [sn, c, 0], [0, 0, 1]])
    c1, s1, c2, s2 = math.cos(u1), math.sin(u1), math.cos(u2), math.sin(u2)
    Rx = np.array([[1, 0, 0], [0, c1, -s1], [0, s1, c1]])
    Ry = np.array([[c2, 0, s2], [0, 1, 0], [-s2, 0, c2]])
    return Rz @ Rx @ Ry


def serial_jacobian(psi: Any, theta: Any) -> Array:
    """``Js`` of the paper's Eq. 12 (..., 3, 3) for the tilt azimuth ``psi`` and tilt ``theta`` [rad].

    It maps the rates of ``(cor_x, cor_y, self_rotation)`` to the shaft's angular velocity
    [rad/s, base frame]. Columns: ``X``, ``Y1 = Rx(beta1) Y`` with
    ``beta1 = atan(cos(psi) tan(theta))`` (Eq. 11), and the shaft axis ``Z_E``. It depends on the
    shaft direction only, not on the design.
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
