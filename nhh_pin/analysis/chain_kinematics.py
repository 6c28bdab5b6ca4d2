"""First-order kinematics of the closed chain, analytic and vectorised over task poses.

For task poses ``(psi, theta, phi, T)`` (tilt-and-torsion angles [rad] and translation [m], see
:mod:`nhh_pin.kinematics`) this gives, without building a Pinocchio model:

* ``K`` (3 x 3): the shaft's angular velocity ``omega = K theta_dot`` [rad/s per rad/s] (base frame);
* ``S`` (14 x 4): every tree joint's rate per actuated rate ``qa_dot = (theta_dot, T_dot)``, in
  the order of :data:`nhh_pin.kinematics.TREE_JOINTS` (the closed chain's velocity map);
* ``Jh`` (6 x 4): the handle twist ``[v; omega]`` [m/s, rad/s] at the handle centre, base-frame
  axes (LOCAL_WORLD_ALIGNED), per ``qa_dot``;
* ``Jt`` (4 x 4): the rendered task velocities (handle-frame ``x``, ``y``, axial [m/s] and the
  rotation rate about the shaft [rad/s]) per ``qa_dot``, as in :class:`nhh_pin.model.HandleTerms`.

Derivation. The platform pose ``x = (Px, Py, phi_p)`` is a function of the shaft orientation
``R`` (``P = H s_xy / s_z``, ``phi_p = atan2(-R01, R11)``), so ``x_dot = G omega`` with ``G`` from
``s_dot = omega x s`` and ``R_dot = [omega]x R``. The 3-RRR closes with ``Jtheta theta_dot = Jx x_dot``
(:func:`nhh_pin.kinematics.rrr_jacobians`), hence ``omega = (Jx G)^-1 Jtheta theta_dot``. The leg elbows follow
from ``|C_i - B_i| = L2``, the platform universal joint from ``omega = phi_p_dot z + u1_dot x' +
u2_dot y''``, the pivot's universal joint and self-rotation from ``omega = Js beta_dot`` (Eq. 12),
the slider from ``slide = H / s_z`` and the handle from ``p_h = T s``.

A pose is ``reachable`` when every leg closes, and ``regular`` when, in addition, the velocity
map exists (no leg stretched or folded, ``Jx G`` invertible). The arrays of non-regular poses are
zeros (never NaN); callers must read the masks.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..kinematics import TREE_JOINTS, platform_points, rotation_tilt_torsion, rrr_jacobians, tree_solution
from ..model import Design

__all__ = ["JOINT_INDEX", "REGULARITY_TOL", "ChainKinematics", "chain_kinematics", "platform_rate_map", "skew"]

Array = NDArray[np.float64]

#: Index of each tree joint in ``S`` (the order of :data:`nhh_pin.kinematics.TREE_JOINTS`).
JOINT_INDEX = {name: k for k, name in enumerate(TREE_JOINTS)}
#: A pose is regular when ``|det A| / prod(row norms of A)`` of ``A = Jx G`` exceeds this.
REGULARITY_TOL = 1e-12


@dataclass(frozen=True)
class ChainKinematics:
    """Velocity maps of the closed chain at ``N`` poses (see the module docstring).

    ``R`` (N, 3, 3) handle (= shaft) orientation, ``T`` (N,) [m], ``joints`` the tree joint
    values (TREE_JOINTS order, shape (N, 14), [rad or m], zeros where not reachable),
    ``leg_distance`` (N, 3) the distances ``|C_i - A_i|`` [m] the legs must span, ``JP``
    (N, 3, 3) the parallel Jacobian ``J_P = Jtheta^-1 Jx``, ``K`` (N, 3, 3), ``S`` (N, 14, 4),
    ``Jh`` (N, 6, 4), ``Jt`` (N, 4, 4); masks ``reachable`` and ``regular`` (N,).
    """

    R: Array
    T: Array
    joints: Array
    JP: Array
    K: Array
    S: Array
    Jh: Array
    Jt: Array
    reachable: NDArray[np.bool_]
    regular: NDArray[np.bool_]
    leg_distance: Array


def skew(v: Array) -> Array:
    """``[v]x`` (..., 3, 3) with ``[v]x w = v x w``."""
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def _cross2(a: Array, b: Array) -> Array:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _safe_inv(A: Array, ok: NDArray[np.bool_]) -> Array:
    """Inverse of each ``A`` where ``ok``, zeros elsewhere."""
    eye = np.broadcast_to(np.eye(A.shape[-1]), A.shape)
    inv = np.linalg.inv(np.where(ok[..., None, None], A, eye))
    return np.where(ok[..., None, None], inv, 0.0)


def platform_rate_map(H: float, R: Array) -> Array:
    """``G`` (N, 3, 3) with ``(Px_dot, Py_dot, phi_p_dot) = G omega`` for the shaft orientations ``R`` (N, 3, 3).

    ``P`` [m] is where the shaft meets the plane ``z = H`` [m], ``phi_p`` [rad] the platform angle
    set by its universal joint (:func:`nhh_pin.kinematics.platform_from_rotation`).
    """
    s = R[:, :, 2]
    Rt = np.swapaxes(R, -1, -2)  # Rt[:, j] = column j of R
    G = np.empty(R.shape[:-2] + (3, 3))
    den = R[:, 0, 1] ** 2 + R[:, 1, 1] ** 2
    for k in range(3):
        e = np.zeros(3)
        e[k] = 1.0
        ds = np.cross(e, s)
        dcol1 = np.cross(e, Rt[:, 1])  # d(column 1 of R) for omega = e_k
        G[:, :2, k] = H * (ds[:, :2] * s[:, 2:3] - s[:, :2] * ds[:, 2:3]) / s[:, 2:3] ** 2
        G[:, 2, k] = (R[:, 0, 1] * dcol1[:, 1] - R[:, 1, 1] * dcol1[:, 0]) / den
    return G


def chain_kinematics(design: Design, psi: Any, theta: Any, phi: Any, T: Any) -> ChainKinematics:
    """:class:`ChainKinematics` at the task poses ``(psi, theta, phi)`` [rad] and ``T`` [m].

    The arrays are broadcast to one shape and flattened to ``N`` poses. ``design`` is a
    :class:`~nhh_pin.Design` or a :class:`~nhh_pin.analysis.candidate.Candidate` (unreachable
    poses are flagged, not raised).
    """
    psi, theta, phi, T = (np.ravel(x) for x in np.broadcast_arrays(*(np.asarray(v, dtype=float)
                                                                        for v in (psi, theta, phi, T))))
    n = psi.size
    geometry = design.geometry
    sol = tree_solution(geometry, psi, theta, phi, T)
    legs = sol.legs
    reachable = np.asarray(sol.valid, dtype=bool).reshape(n)
    R = rotation_tilt_torsion(psi, theta, phi).reshape(n, 3, 3)
    s = R[:, :, 2]
    P = np.where(reachable[:, None], sol.P, 0.0)
    phi_p = np.where(reachable, sol.phi_p, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        Jx, Jth, _ = rrr_jacobians(geometry, P, phi_p, legs)
    Jx = np.where(reachable[:, None, None], Jx, 0.0)
    Jth = np.where(reachable[:, None], Jth, 0.0)
    G = platform_rate_map(design.H, R)
    A = Jx @ G
    hadamard = np.abs(np.linalg.det(A)) / np.maximum(np.prod(np.linalg.norm(A, axis=-1), axis=-1), 1e-300)
    leg_ok = np.min(np.abs(Jth), axis=-1) > REGULARITY_TOL * design.L1 * design.L2
    regular = reachable & leg_ok & (hadamard > REGULARITY_TOL)
    K = _safe_inv(A, regular) * Jth[:, None, :]  # omega = K theta_dot
    with np.errstate(invalid="ignore", divide="ignore"):
        JP = np.where(regular[:, None, None], Jx / np.where(regular[:, None], Jth, 1.0)[:, :, None], 0.0)

    # tree joint rates per actuated rate
    S = np.zeros((n, len(TREE_JOINTS), 4))
    for i, name in enumerate(("leg1_theta", "leg2_theta", "leg3_theta")):
        S[:, JOINT_INDEX[name], i] = 1.0
    S[:, JOINT_INDEX["translation"], 3] = 1.0
    Xd = G @ K  # (Px_dot, Py_dot, phi_p_dot) per theta_dot
    C = platform_points(geometry, P, phi_p)
    th = np.where(reachable[:, None], legs.theta, 0.0)
    Aj = geometry.base_points()
    B = Aj + design.L1 * np.stack([np.cos(th), np.sin(th)], axis=-1)
    W = C - B
    beta_dot = np.empty((n, 3, 3))
    for i in range(3):
        w = W[:, i]
        cross_p = _cross2(w[:, None, :], np.swapaxes(Xd[:, :2, :], -1, -2))  # (n, 3 theta)
        rot = Xd[:, 2, :] * np.sum(w * (C[:, i] - P), axis=-1)[:, None]
        beta_dot[:, i] = cross_p + rot
        beta_dot[:, i, i] -= np.sum(w * (B[:, i] - Aj[i]), axis=-1)
    beta_dot /= design.L2 ** 2
    for i in range(3):
        S[:, JOINT_INDEX[f"leg{i + 1}_elbow"], :3] = beta_dot[:, i] - np.eye(3)[i]
    S[:, JOINT_INDEX["leg1_platform"], :3] = Xd[:, 2, :] - beta_dot[:, 0]
    u1 = np.where(reachable, sol.joints["platform_ux"], 0.0)
    cp, sp, cu = np.cos(phi_p), np.sin(phi_p), np.cos(u1)
    U = np.zeros((n, 3, 3))
    U[:, 2, 0] = 1.0
    U[:, 0, 1], U[:, 1, 1] = cp, sp
    U[:, 0, 2], U[:, 1, 2], U[:, 2, 2] = -sp * cu, cp * cu, np.sin(u1)
    Uk = _safe_inv(U, regular) @ K
    S[:, JOINT_INDEX["platform_ux"], :3] = Uk[:, 1]
    S[:, JOINT_INDEX["platform_uy"], :3] = Uk[:, 2]
    b1 = sol.joints["cor_x"]
    Js = np.zeros((n, 3, 3))
    Js[:, 0, 0] = 1.0
    Js[:, 1, 1], Js[:, 2, 1] = np.cos(b1), np.sin(b1)
    Js[:, :, 2] = s
    Bk = _safe_inv(Js, regular) @ K
    for k, name in enumerate(("cor_x", "cor_y", "self_rotation")):
        S[:, JOINT_INDEX[name], :3] = Bk[:, k]
    S[:, JOINT_INDEX["slide"], :3] = -design.H / s[:, 2:3] ** 2 * (s[:, 1:2] * K[:, 0] - s[:, 0:1] * K[:, 1])

    Jh = np.zeros((n, 6, 4))
    Jh[:, :3, :3] = -T[:, None, None] * (skew(s) @ K)
    Jh[:, :3, 3] = s
    Jh[:, 3:, :3] = K
    Jt = np.empty((n, 4, 4))
    Jt[:, :3] = np.swapaxes(R, -1, -2) @ Jh[:, :3]
    Jt[:, 3] = np.einsum("ni,nij->nj", s, Jh[:, 3:])
    S = np.where(regular[:, None, None], S, 0.0)
    Jh = np.where(regular[:, None, None], Jh, 0.0)
    Jt = np.where(regular[:, None, None], Jt, 0.0)
    joints = np.stack([np.asarray(sol.joints[name], dtype=float).reshape(n) for name in TREE_JOINTS], axis=-1)
    joints = np.where(reachable[:, None], joints, 0.0)
    return ChainKinematics(R=R, T=T, joints=joints, JP=JP, K=K, S=S, Jh=Jh, Jt=Jt, reachable=reachable,
                           regular=regular, leg_distance=np.asarray(legs.distance).reshape(n, 3))
