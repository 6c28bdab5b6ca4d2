"""Analytic inverse kinematics of the whole nHH tree, vectorised over task poses.

For a task pose ``(psi, theta, phi, T)`` (tilt-and-torsion angles [rad], translation [m]; see
:mod:`~nhh_pin.kinematics.conventions`) the shaft orientation gives the platform pose where the
shaft meets the 3-RRR plane, the 3-RRR legs follow analytically (:func:`~nhh_pin.kinematics.rrr.leg_ik`),
then the universal joints, the self-rotation and the slide. Revolute angles of the legs are
wrapped continuously around their home values (``psi = theta = phi = 0``), so that joint limits
and assembly modes are unambiguous.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .conventions import rotation_tilt_torsion, wrap_angle
from .geometry import Geometry, TaskWorkspace
from .rrr import LegSolution, leg_ik
from .serial import platform_from_rotation, serial_angles, universal_angles_xy

__all__ = ["TreeSolution", "home_wrap_centers", "task_grid", "tree_solution", "workspace_reach_report"]

Array = NDArray[np.float64]

_REVOLUTE_WRAPPED = ("leg1_theta", "leg2_theta", "leg3_theta", "leg1_elbow", "leg2_elbow", "leg3_elbow",
                     "leg1_platform")


def _raw_tree_angles(geometry: Geometry, psi: Any, theta: Any, phi: Any
                     ) -> tuple[dict[str, Any], LegSolution, Array, Array]:
    R = rotation_tilt_torsion(psi, theta, phi)
    P, phi_p, slide = platform_from_rotation(geometry.H, R)
    legs = leg_ik(geometry, P, phi_p)
    cphi, sphi = np.cos(phi_p), np.sin(phi_p)
    M = np.empty_like(R)  # Rz(-phi_p) R
    M[..., 0, :] = cphi[..., None] * R[..., 0, :] + sphi[..., None] * R[..., 1, :]
    M[..., 1, :] = -sphi[..., None] * R[..., 0, :] + cphi[..., None] * R[..., 1, :]
    M[..., 2, :] = R[..., 2, :]
    u1, u2 = universal_angles_xy(M)
    b1, b2, b3 = serial_angles(R)
    th, be = legs.theta, legs.beta
    alpha1 = geometry.platform_angles[0]
    raw = {
        "leg1_theta": th[..., 0], "leg1_elbow": be[..., 0] - th[..., 0],
        "leg1_platform": phi_p + alpha1 + math.pi - be[..., 0],
        "platform_ux": u1, "platform_uy": u2,
        "leg2_theta": th[..., 1], "leg2_elbow": be[..., 1] - th[..., 1],
        "leg3_theta": th[..., 2], "leg3_elbow": be[..., 2] - th[..., 2],
        "cor_x": b1, "cor_y": b2, "self_rotation": b3, "slide": slide,
    }
    return raw, legs, P, phi_p


@lru_cache(maxsize=64)
def home_wrap_centers(geometry: Geometry) -> dict[str, float]:
    """Home values [rad] of the wrapped revolute joints: the tree at ``psi = theta = phi = 0``.

    Computed once per geometry (geometries are frozen and hashable); callers only read the
    mapping. Elbows are centred on ``-elbow_sign * pi / 2`` (an elbow sign +1 turns clockwise).
    """
    raw, _, _, _ = _raw_tree_angles(geometry, 0.0, 0.0, 0.0)
    centers = {}
    for name in _REVOLUTE_WRAPPED:
        c0 = 0.0
        if name.endswith("_elbow"):
            c0 = -geometry.elbow_signs[int(name[3]) - 1] * math.pi / 2
        centers[name] = float(wrap_angle(raw[name], c0))
    return centers


@dataclass(frozen=True)
class TreeSolution:
    """Analytic tree configuration for task poses.

    Attributes
    ----------
    joints : dict of str to numpy.ndarray
        Every tree joint (``TREE_JOINTS``) [rad or m]
        (``"translation"`` only when ``T`` was given).
    legs : LegSolution
        The 3-RRR solution.
    P, phi_p : numpy.ndarray
        Platform pose [m], [rad].
    valid : numpy.ndarray
        True where every leg closes and the shaft points to the 3-RRR plane.
    """

    joints: dict[str, Array]
    legs: LegSolution
    P: Array
    phi_p: Array
    valid: NDArray[np.bool_]


def tree_solution(geometry: Geometry, psi: Any, theta: Any, phi: Any, T: Any = None) -> TreeSolution:
    """Tree joint values for task poses (the vectorised ik of the whole device).

    Parameters
    ----------
    geometry : Geometry
        The geometry.
    psi, theta, phi : array_like
        Task angles [rad], broadcast together.
    T : array_like, optional
        Translation [m]; without it the ``"translation"`` joint is left out.
    """
    raw, legs, P, phi_p = _raw_tree_angles(geometry, psi, theta, phi)
    centers = home_wrap_centers(geometry)
    joints = {name: (wrap_angle(value, centers[name]) if name in centers else np.asarray(value))
              for name, value in raw.items()}
    if T is not None:
        joints["translation"] = np.broadcast_to(np.asarray(T, dtype=float), np.shape(joints["slide"])).copy()
    valid = np.all(legs.reachable, axis=-1) & np.isfinite(joints["slide"])
    return TreeSolution(joints=joints, legs=legs, P=P, phi_p=phi_p, valid=valid)


def task_grid(workspace: TaskWorkspace, n_psi: int = 36, n_theta: int = 6, n_phi: int = 5
              ) -> tuple[Array, Array, Array]:
    """A grid ``(psi, theta, phi)`` [rad] over the cone x self-rotation range.

    Each array has shape ``(n_phi, n_theta, n_psi)``; ``theta`` includes 0 and the cone
    half-angle, ``phi`` both ends of the range.
    """
    psi = np.linspace(0.0, 2 * math.pi, n_psi, endpoint=False)
    theta = np.linspace(0.0, workspace.cone_half_angle, n_theta)
    phi = np.linspace(-workspace.self_rotation_max, workspace.self_rotation_max, n_phi)
    PHI, TH, PSI = np.meshgrid(phi, theta, psi, indexing="ij")
    return PSI, TH, PHI


def workspace_reach_report(geometry: Geometry, workspace: TaskWorkspace) -> str:
    """Empty string if every sampled task pose is reachable, else a sentence saying where not."""
    psi, theta, phi = task_grid(workspace, 36, 6, 9)
    sol = tree_solution(geometry, psi, theta, phi)
    if np.all(sol.valid):
        return ""
    idx = tuple(np.argwhere(~sol.valid)[0])
    legs = np.flatnonzero(~sol.legs.reachable[idx]) + 1
    d = sol.legs.distance[idx] * 1000
    g = geometry
    return (f"at psi={math.degrees(psi[idx]):.1f} deg, theta={math.degrees(theta[idx]):.1f} deg, "
            f"phi={math.degrees(phi[idx]):.1f} deg leg(s) {legs.tolist()} cannot close "
            f"(|C-A| = {np.round(d, 1).tolist()} mm, reach [{abs(g.L1 - g.L2) * 1000:.1f}, "
            f"{(g.L1 + g.L2) * 1000:.1f}] mm); {int((~sol.valid).sum())} of {sol.valid.size} sampled poses fail")

