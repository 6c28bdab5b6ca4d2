"""The analytic model of the nHH, vectorised over poses (numpy broadcasting).

Task poses use the tilt-and-torsion angles (Bonev) ``R = Rz(psi) Rx(theta) Rz(phi - psi)``:
``psi`` is the azimuth of the tilt, ``theta`` the tilt of the shaft from the cone axis ``z``,
``phi`` the torsion (self-rotation). The shaft axis is ``s = R e_z =
(sin psi sin theta, -cos psi sin theta, cos theta)``. Compared with the paper's ZXZ angles the
first two are the same; the paper's third angle is ``phi - psi`` here, so that a fixed ``phi``
stays well defined over the whole cone (at ``theta = 0`` only ``psi`` is undefined).

Every function takes and returns SI values (m, rad) in the base frame at the pivot O.
The 3-RRR quantities follow the paper's Eq. 14-20 (re-derived, see DESIGN.md §2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .design import Design

#: Joints of the URDF tree, in the order they are generated (see :mod:`nhh_pin.urdf`).
TREE_JOINTS = (
    "leg1_theta", "leg1_elbow", "leg1_platform", "platform_ux", "platform_uy",
    "leg2_theta", "leg2_elbow", "leg3_theta", "leg3_elbow",
    "cor_x", "cor_y", "self_rotation", "slide", "translation",
)
#: Actuated joints (theta1, theta2, theta3, T).
ACTUATED_JOINTS = ("leg1_theta", "leg2_theta", "leg3_theta", "translation")


def wrap_angle(x, center=0.0):
    """Angle ``x`` [rad] wrapped into ``(center - pi, center + pi]``."""
    return center - (np.remainder(center - np.asarray(x) + math.pi, 2 * math.pi) - math.pi)


def rotation_tilt_torsion(psi, theta, phi) -> np.ndarray:
    """Rotation matrices ``Rz(psi) Rx(theta) Rz(phi - psi)`` [shape (..., 3, 3)]."""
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


def tilt_torsion_from_rotation(R, tilt_eps: float = 1e-12):
    """Inverse of :func:`rotation_tilt_torsion`: ``(psi, theta, phi)`` [rad].

    ``theta`` is in ``[0, pi]``, ``psi`` and ``phi`` in ``(-pi, pi]``. At ``theta < tilt_eps``
    the azimuth is undefined and returned as 0 (``phi`` stays exact).
    """
    R = np.asarray(R, dtype=float)
    s = R[..., :, 2]
    theta = np.arccos(np.clip(s[..., 2], -1.0, 1.0))
    tilted = np.hypot(s[..., 0], s[..., 1]) > tilt_eps
    psi = np.where(tilted, np.arctan2(s[..., 0], -s[..., 1]), 0.0)
    # phi - psi from Rz(phi - psi) = (Rz(psi) Rx(theta))^T R: rows 0/1 of column 0
    cp, sp = np.cos(psi), np.sin(psi)
    ct = np.cos(theta)
    st = np.sin(theta)
    # first column of Rx(theta)^T Rz(psi)^T R
    x0 = cp * R[..., 0, 0] + sp * R[..., 1, 0]
    y0 = ct * (-sp * R[..., 0, 0] + cp * R[..., 1, 0]) + st * R[..., 2, 0]
    phi = wrap_angle(psi + np.arctan2(y0, x0))
    return psi, theta, phi


def base_points(design: Design) -> np.ndarray:
    """Base joint centres ``A_i`` in the 3-RRR plane [m], shape (3, 2)."""
    g = np.asarray(design.base_angles)
    return design.base_radius * np.stack([np.cos(g), np.sin(g)], axis=-1)


def platform_points(design: Design, P, phi_p) -> np.ndarray:
    """Platform joint centres ``C_i = P + L3 e(phi_p + alpha_i)`` [m], shape (..., 3, 2)."""
    ang = np.asarray(phi_p)[..., None] + np.asarray(design.platform_angles)
    return np.asarray(P)[..., None, :] + design.L3 * np.stack([np.cos(ang), np.sin(ang)], axis=-1)


def platform_from_rotation(design: Design, R):
    """Platform pose and slider position that give the shaft orientation ``R``.

    Returns ``(P, phi_p, slide)``: the platform centre ``P`` [m] (shape (..., 2)) where the shaft
    meets the plane ``z = H`` (the paper's Eq. 30-31, here ``P = H tan(theta) (sin psi, -cos psi)``),
    the platform angle ``phi_p`` [rad] set by the universal joint (``phi_p = phi`` at
    ``theta = 0``, within a few degrees elsewhere) and the distance ``slide = H / cos(theta)``
    [m] from O to the slider along the shaft. Poses with the shaft not pointing to the plane
    give NaN (callers check).
    """
    R = np.asarray(R, dtype=float)
    s = R[..., :, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        sz = np.where(s[..., 2] > 0, s[..., 2], np.nan)
        P = design.H * s[..., :2] / sz[..., None]
        slide = design.H / sz
    # the platform's U-joint first axis is its x axis, in the plane: Rz(-phi_p) R has (0,1) = 0
    phi_p = np.arctan2(-R[..., 0, 1], R[..., 1, 1])
    return P, phi_p, slide


def universal_angles_xy(M):
    """Angles ``(u1, u2)`` [rad] with ``Rx(u1) Ry(u2)`` matching the third column of ``M``."""
    M = np.asarray(M)
    u2 = np.arcsin(np.clip(M[..., 0, 2], -1.0, 1.0))
    u1 = np.arctan2(-M[..., 1, 2], M[..., 2, 2])
    return u1, u2


def serial_angles(R):
    """Serial-chain angles ``(beta1, beta2, beta3)`` [rad]: ``R = Rx(b1) Ry(b2) Rz(b3)`` (Eq. 2)."""
    R = np.asarray(R)
    b1, b2 = universal_angles_xy(R)
    b3 = np.arctan2(-R[..., 0, 1], R[..., 0, 0])
    return b1, b2, b3


@dataclass(frozen=True)
class LegSolution:
    """3-RRR inverse kinematics of the three legs (arrays of shape (..., 3)).

    ``theta``: actuated angle of the proximal link from the base x axis [rad];
    ``beta``: absolute angle of the distal link [rad]; ``distance``: |C_i - A_i| [m];
    ``reachable``: the leg can close (|L1 - L2| <= distance <= L1 + L2);
    ``cos_margin``: how far the elbow cosine is from +-1 (0 at a stretched or folded leg).
    Unreachable legs have NaN angles.
    """

    theta: np.ndarray
    beta: np.ndarray
    distance: np.ndarray
    reachable: np.ndarray
    cos_margin: np.ndarray


def rrr_ik(design: Design, P, phi_p) -> LegSolution:
    """Analytic inverse kinematics of the 3-RRR (Eq. 14) for platform poses ``(P, phi_p)``.

    ``P`` [m] shape (..., 2), ``phi_p`` [rad] shape (...). The working mode is
    ``design.elbow_signs``.
    """
    A = base_points(design)
    C = platform_points(design, P, phi_p)
    D = C - A
    d = np.linalg.norm(D, axis=-1)
    L1, L2 = design.L1, design.L2
    with np.errstate(divide="ignore", invalid="ignore"):
        c = (L1 * L1 + d * d - L2 * L2) / (2.0 * L1 * d)
    reachable = np.isfinite(c) & (np.abs(c) <= 1.0)
    signs = np.asarray(design.elbow_signs, dtype=float)
    cc = np.where(reachable, c, np.nan)
    theta = np.arctan2(D[..., 1], D[..., 0]) + signs * np.arccos(cc)
    B = A + L1 * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    W = C - B
    beta = np.arctan2(W[..., 1], W[..., 0])
    margin = np.where(reachable, 1.0 - np.abs(cc), 0.0)
    return LegSolution(theta=theta, beta=beta, distance=d, reachable=reachable, cos_margin=margin)


def _raw_tree_angles(design: Design, psi, theta, phi):
    R = rotation_tilt_torsion(psi, theta, phi)
    P, phi_p, slide = platform_from_rotation(design, R)
    legs = rrr_ik(design, P, phi_p)
    cphi, sphi = np.cos(phi_p), np.sin(phi_p)
    # Rz(-phi_p) R
    M = np.empty_like(R)
    M[..., 0, :] = cphi[..., None] * R[..., 0, :] + sphi[..., None] * R[..., 1, :]
    M[..., 1, :] = -sphi[..., None] * R[..., 0, :] + cphi[..., None] * R[..., 1, :]
    M[..., 2, :] = R[..., 2, :]
    u1, u2 = universal_angles_xy(M)
    b1, b2, b3 = serial_angles(R)
    th, be = legs.theta, legs.beta
    alpha1 = design.platform_angles[0]
    raw = {
        "leg1_theta": th[..., 0], "leg1_elbow": be[..., 0] - th[..., 0],
        "leg1_platform": phi_p + alpha1 + math.pi - be[..., 0],
        "platform_ux": u1, "platform_uy": u2,
        "leg2_theta": th[..., 1], "leg2_elbow": be[..., 1] - th[..., 1],
        "leg3_theta": th[..., 2], "leg3_elbow": be[..., 2] - th[..., 2],
        "cor_x": b1, "cor_y": b2, "self_rotation": b3, "slide": slide,
    }
    return raw, legs, P, phi_p


_REVOLUTE_WRAPPED = {"leg1_theta", "leg2_theta", "leg3_theta", "leg1_elbow", "leg2_elbow", "leg3_elbow",
                     "leg1_platform"}


@lru_cache(maxsize=64)
def _wrap_centers(design: Design) -> dict[str, float]:
    """Home joint values: the tree at psi = theta = phi = 0, in natural angle ranges (computed
    once per design: designs are frozen and hashable; callers only read the mapping)."""
    raw, _, _, _ = _raw_tree_angles(design, 0.0, 0.0, 0.0)
    centers = {}
    for name in _REVOLUTE_WRAPPED:
        c0 = 0.0
        if name.endswith("_elbow"):
            i = int(name[3]) - 1
            c0 = -design.elbow_signs[i] * math.pi / 2  # elbow sign +1 turns clockwise
        centers[name] = float(wrap_angle(raw[name], c0))
    return centers


@dataclass(frozen=True)
class TreeSolution:
    """Analytic tree configuration for task poses: ``joints`` maps every joint of
    :data:`TREE_JOINTS` to an array [rad or m]; ``legs`` the 3-RRR solution; ``P``/``phi_p``
    the platform pose; ``valid`` is True where the pose is reachable by all legs and the shaft
    points to the 3-RRR plane."""

    joints: dict
    legs: LegSolution
    P: np.ndarray
    phi_p: np.ndarray
    valid: np.ndarray


def tree_solution(design: Design, psi, theta, phi, T=None) -> TreeSolution:
    """Tree joint values for task poses (vectorised ik of the whole device).

    Revolute angles of the legs are wrapped continuously around their home values
    (``psi = theta = phi = 0``) so that joint limits and assembly are unambiguous.
    ``T`` [m] defaults to the middle of the stroke.
    """
    raw, legs, P, phi_p = _raw_tree_angles(design, psi, theta, phi)
    centers = _wrap_centers(design)
    joints = {}
    for name, value in raw.items():
        joints[name] = wrap_angle(value, centers[name]) if name in centers else np.asarray(value)
    if T is None:
        T = 0.5 * sum(design.stroke_range)
    joints["translation"] = np.broadcast_to(np.asarray(T, dtype=float), np.shape(joints["slide"])).copy()
    valid = np.all(legs.reachable, axis=-1) & np.isfinite(joints["slide"])
    return TreeSolution(joints=joints, legs=legs, P=P, phi_p=phi_p, valid=valid)


def task_grid(design: Design, n_psi: int = 36, n_theta: int = 6, n_phi: int = 5):
    """A grid ``(psi, theta, phi)`` [rad] over the task workspace (cone x self-rotation range),
    each of shape ``(n_phi, n_theta, n_psi)``; ``theta`` includes 0 and the cone half-angle."""
    psi = np.linspace(0.0, 2 * math.pi, n_psi, endpoint=False)
    theta = np.linspace(0.0, design.cone_half_angle, n_theta)
    phi = np.linspace(-design.self_rotation_max, design.self_rotation_max, n_phi)
    PHI, TH, PSI = np.meshgrid(phi, theta, psi, indexing="ij")
    return PSI, TH, PHI


def workspace_reach_report(design: Design) -> str:
    """Empty string if every sampled task pose is reachable, else a sentence saying where not."""
    psi, theta, phi = task_grid(design, 36, 6, 9)
    sol = tree_solution(design, psi, theta, phi)
    if np.all(sol.valid):
        return ""
    idx = np.argwhere(~sol.valid)[0]
    legs = np.flatnonzero(~sol.legs.reachable[tuple(idx)]) + 1
    d = sol.legs.distance[tuple(idx)] * 1000
    return (f"at psi={math.degrees(psi[tuple(idx)]):.1f} deg, theta={math.degrees(theta[tuple(idx)]):.1f} deg, "
            f"phi={math.degrees(phi[tuple(idx)]):.1f} deg leg(s) {legs.tolist()} cannot close "
            f"(|C-A| = {np.round(d, 1).tolist()} mm, reach [{abs(design.L1 - design.L2) * 1000:.1f}, "
            f"{(design.L1 + design.L2) * 1000:.1f}] mm); {int((~sol.valid).sum())} of {sol.valid.size} "
            "sampled poses fail")


def rotation_from_platform(design: Design, P, phi_p) -> np.ndarray:
    """Shaft orientation ``R`` (3, 3) for the platform pose ``(P, phi_p)``: the shaft runs from O
    through ``(P, H)`` and the platform's universal joint sets its roll."""
    s = np.array([P[0], P[1], design.H])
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
