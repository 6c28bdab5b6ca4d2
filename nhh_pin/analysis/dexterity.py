"""Dexterity (inverse condition number) of the two chains, over task poses and maps (Eq. 13, 28, 29).

``mu_P = 1 / cond(J_P N)`` with ``N = diag(1, 1, 1 / Lc)``: the rotational column of the 3-RRR
Jacobian is divided by a characteristic length ``Lc`` (default ``L3``, the platform radius), so
that every column maps metres and the index does not depend on the unit system.
``mu_S = 1 / cond(Js)`` (all columns are rotations). Both lie in [0, 1]; 0 is a singularity.

Poses that a leg cannot reach are never given a dexterity: results carry a ``reachable`` mask and
``mu`` is 0 there (never NaN), and every summary counts them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..kinematics import (
    Geometry,
    TaskWorkspace,
    leg_ik,
    parallel_jacobian,
    platform_from_rotation,
    rotation_tilt_torsion,
    serial_jacobian,
)
from .workspace import cone_grid

__all__ = [
    "SINGULAR_THRESHOLD", "ConeMap", "Dexterity", "global_index", "inverse_condition", "plane_map",
    "platform_dexterity", "pose_dexterity", "cone_map",
]

Array = NDArray[np.float64]

#: Below this dexterity a pose is reported as singular.
SINGULAR_THRESHOLD = 0.01


def inverse_condition(J: Any) -> Any:
    """``sigma_min / sigma_max`` of each matrix in ``J`` (..., n, n).

    0 where ``J`` has non-finite entries (a stretched or folded leg: an infinite row).
    """
    J = np.asarray(J, dtype=float)
    finite = np.all(np.isfinite(J), axis=(-2, -1))
    sv = np.linalg.svd(np.where(finite[..., None, None], J, 0.0), compute_uv=False)
    with np.errstate(invalid="ignore", divide="ignore"):
        mu = np.where(sv[..., 0] > 0, sv[..., -1] / sv[..., 0], 0.0)
    return np.where(finite, mu, 0.0)


@dataclass(frozen=True)
class Dexterity:
    """Dexterity of task poses.

    ``mu_p`` (3-RRR) and ``mu_s`` (serial chain) in [0, 1], ``reachable`` (all legs close). ``mu_p`` is 0
    where not reachable.
    """

    mu_p: Array
    mu_s: Array
    reachable: NDArray[np.bool_]


def platform_dexterity(geometry: Geometry, P: Any, phi_p: Any, char_length: float | None = None
                       ) -> tuple[Array, NDArray[np.bool_]]:
    """``(mu_p, reachable)`` of the 3-RRR at platform poses ``(P [m], phi_p [rad])``.

    ``char_length`` [m] normalises the rotational column (default ``L3``).
    """
    legs = leg_ik(geometry, P, phi_p)
    reachable = np.all(legs.reachable, axis=-1)
    JP = parallel_jacobian(geometry, P, phi_p, legs)
    Lc = geometry.L3 if char_length is None else char_length
    JP = JP * np.array([1.0, 1.0, 1.0 / Lc])
    mu = np.where(reachable, inverse_condition(JP), 0.0)
    return mu, reachable


def pose_dexterity(geometry: Geometry, psi: Any, theta: Any, phi: Any, char_length: float | None = None) -> Dexterity:
    """Dexterity of both chains at task poses ``(psi, theta, phi)`` [rad] (tilt-and-torsion)."""
    R = rotation_tilt_torsion(psi, theta, phi)
    P, phi_p, _ = platform_from_rotation(geometry.H, R)
    ok = np.all(np.isfinite(P), axis=-1)
    mu_p, reachable = platform_dexterity(geometry, np.where(ok[..., None], P, 0.0), phi_p, char_length)
    reachable = reachable & ok
    mu_s = inverse_condition(serial_jacobian(psi, theta))
    return Dexterity(mu_p=np.where(reachable, mu_p, 0.0), mu_s=mu_s, reachable=reachable)


def global_index(mu: Any, reachable: Any = None) -> float:
    """Eq. 29: the mean of ``mu`` over a discretised workspace.

    Unreachable points count as 0 (a design that cannot reach its workspace is not dexterous there).
    """
    mu = np.asarray(mu, dtype=float)
    if reachable is not None:
        mu = np.where(reachable, mu, 0.0)
    return float(mu.mean())


@dataclass(frozen=True)
class ConeMap:
    """Dexterity over the cone at one self-rotation.

    ``psi``, ``theta`` [rad] grids (n_theta, n_psi), the :class:`Dexterity` there, and ``phi`` [rad].
    """

    psi: Array
    theta: Array
    phi: float
    dexterity: Dexterity

    def summary(self) -> dict[str, float]:
        """Statistics of the map.

        Min / mean / max of ``mu_p`` over the poses the legs reach and of ``mu_s`` over every
        pose (the serial chain does not depend on the legs' reach), the share of unreachable poses
        and of singular ones (``mu_p < SINGULAR_THRESHOLD``).
        """
        d = self.dexterity
        r = d.reachable
        mp = d.mu_p[r] if r.any() else np.zeros(1)
        return {
            "phi_deg": float(np.degrees(self.phi)),
            "mu_p_min": float(mp.min()), "mu_p_mean": float(mp.mean()), "mu_p_max": float(mp.max()),
            "mu_s_min": float(d.mu_s.min()), "mu_s_mean": float(d.mu_s.mean()), "mu_s_max": float(d.mu_s.max()),
            "unreachable_share": float(1.0 - r.mean()),
            "singular_share": float(np.mean(r & (d.mu_p < SINGULAR_THRESHOLD))),
        }


def cone_map(geometry: Geometry, workspace: TaskWorkspace, phi: float, n_psi: int = 200, n_theta: int = 200,
             char_length: float | None = None) -> ConeMap:
    """Dexterity over the task cone at the self-rotation ``phi`` [rad] (Figs. 7, 9-11).

    ``psi`` in [0, 2 pi), ``theta`` in [0, cone half-angle].
    """
    psi, theta = cone_grid(workspace, n_psi, n_theta)
    dex = pose_dexterity(geometry, psi, theta, np.full_like(psi, phi), char_length)
    return ConeMap(psi=psi, theta=theta, phi=float(phi), dexterity=dex)


def plane_map(geometry: Geometry, workspace: TaskWorkspace, phi_p: float = 0.0, half_width: float | None = None,
              n: int = 161, char_length: float | None = None) -> tuple[Array, Array, Array, NDArray[np.bool_]]:
    """``(X, Y, mu_p, reachable)`` of the 3-RRR over a square of the platform plane [m] (Fig. 13).

    At the platform angle ``phi_p`` [rad]; ``half_width`` [m] defaults to 1.6 x the section radius.
    """
    h = 1.6 * workspace.section_radius(geometry.H) if half_width is None else half_width
    x = np.linspace(-h, h, n)
    X, Y = np.meshgrid(x, x, indexing="xy")
    mu, reachable = platform_dexterity(geometry, np.stack([X, Y], axis=-1), np.full_like(X, phi_p), char_length)
    return X, Y, mu, reachable
