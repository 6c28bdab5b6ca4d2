"""Conventions of the nHH model: task-pose angles, joint names, angle wrapping.

Task poses use the tilt-and-torsion angles (Bonev) ``R = Rz(psi) Rx(theta) Rz(phi - psi)``:
``psi`` is the azimuth of the tilt, ``theta`` the tilt of the shaft from the cone axis ``z``,
``phi`` the torsion (self-rotation). The shaft axis is
``s = R e_z = (sin psi sin theta, -cos psi sin theta, cos theta)``. Compared with the paper's
ZXZ angles ``(psi, theta, phi_zxz)`` the first two are the same and ``phi_zxz = phi - psi``, so
that a fixed ``phi`` stays well defined over the whole cone (at ``theta = 0`` only ``psi`` is
undefined). Angles in rad, base frame at the pivot O with ``z`` along the cone axis.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "ACTUATED_JOINTS", "TREE_JOINTS", "rotation_tilt_torsion", "rotation_zxz", "tilt_torsion_from_rotation",
    "wrap_angle", "wrap_scalar",
]

#: Joints of the URDF tree, in the order the generator writes them (not Pinocchio's ``q`` order:
#: use ``Device.joint_names`` or ``Device.q_from`` for that).
TREE_JOINTS = (
    "leg1_theta", "leg1_elbow", "leg1_platform", "platform_ux", "platform_uy",
    "leg2_theta", "leg2_elbow", "leg3_theta", "leg3_elbow",
    "cor_x", "cor_y", "self_rotation", "slide", "translation",
)
#: Actuated joints, in the order of ``qa = (theta1, theta2, theta3, T)``.
ACTUATED_JOINTS = ("leg1_theta", "leg2_theta", "leg3_theta", "translation")

_TWO_PI = 2.0 * math.pi


def wrap_angle(x: Any, center: Any = 0.0) -> Any:
    """Angle(s) ``x`` [rad] wrapped into ``(center - pi, center + pi]`` (numpy broadcasting)."""
    return center - (np.remainder(center - np.asarray(x) + math.pi, _TWO_PI) - math.pi)


def wrap_scalar(x: float, center: float) -> float:
    """Scalar :func:`wrap_angle` (plain ``math``, for the per-cycle code)."""
    return center - ((center - x + math.pi) % _TWO_PI - math.pi)


def rotation_tilt_torsion(psi: Any, theta: Any, phi: Any) -> NDArray[np.float64]:
    """Rotation matrices ``Rz(psi) Rx(theta) Rz(phi - psi)``, shape ``(..., 3, 3)``.

    Parameters
    ----------
    psi, theta, phi : array_like
        Tilt azimuth, tilt and torsion [rad], broadcast together.
    """
    psi, theta, phi = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (psi, theta, phi)))
    cp, sp = np.cos(psi), np.sin(psi)
    ct, st = np.cos(theta), np.sin(theta)
    chi = phi - psi
    cc, sc = np.cos(chi), np.sin(chi)
    R = np.empty(psi.shape + (3, 3))
    R[..., 0, 0] = cp * cc - sp * ct * sc
    R[..., 0, 1] = -cp * sc - sp * ct * cc
    R[..., 0, 2] = sp * st
    R[..., 1, 0] = sp * cc + cp * ct * sc
    R[..., 1, 1] = -sp * sc + cp * ct * cc
    R[..., 1, 2] = -cp * st
    R[..., 2, 0] = st * sc
    R[..., 2, 1] = st * cc
    R[..., 2, 2] = ct
    return R


def tilt_torsion_from_rotation(R: Any, tilt_eps: float = 1e-12) -> tuple[Any, Any, Any]:
    """Inverse of :func:`rotation_tilt_torsion`: ``(psi, theta, phi)`` [rad].

    ``theta`` is in ``[0, pi]``, ``psi`` and ``phi`` in ``(-pi, pi]``. Where the tilt is below
    ``tilt_eps`` the azimuth is undefined and returned as 0 (``phi`` stays exact).
    """
    R = np.asarray(R, dtype=float)
    s = R[..., :, 2]
    lateral = np.hypot(s[..., 0], s[..., 1])
    theta = np.arctan2(lateral, s[..., 2])  # not arccos(s_z): that loses half the digits near the vertical
    tilted = lateral > tilt_eps
    psi = np.where(tilted, np.arctan2(s[..., 0], -s[..., 1]), 0.0)
    cp, sp = np.cos(psi), np.sin(psi)
    ct, st = np.cos(theta), np.sin(theta)
    # first column of Rx(theta)^T Rz(psi)^T R is (cos(phi - psi), sin(phi - psi), 0)
    x0 = cp * R[..., 0, 0] + sp * R[..., 1, 0]
    y0 = ct * (-sp * R[..., 0, 0] + cp * R[..., 1, 0]) + st * R[..., 2, 0]
    phi = wrap_angle(psi + np.arctan2(y0, x0))
    return psi, theta, phi


def rotation_zxz(psi: Any, theta: Any, phi: Any) -> NDArray[np.float64]:
    """ZXZ Euler rotation ``Rz(psi) Rx(theta) Rz(phi)`` (the paper's convention) [rad] -> ``(..., 3, 3)``."""
    return rotation_tilt_torsion(psi, theta, np.asarray(phi) + np.asarray(psi))
