"""The task workspace.

The surgical cone, its section by the 3-RRR plane, and the paper's workspace-existence constraint (Eq. 1,
33-35). Lengths in m, angles in rad, base frame at O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from ..kinematics import Geometry, TaskWorkspace

__all__ = ["DEFAULT_SAFETY_MARGIN", "ReachCheck", "boundary_points", "cone_grid", "reach_constraint", "section_radius"]

Array = NDArray[np.float64]

#: Safety margin of Eq. 34 [m] used unless another is given (a designer's choice; the paper gives none).
DEFAULT_SAFETY_MARGIN = 0.010


def section_radius(H: float, cone_half_angle: float) -> float:
    """Radius [m] of the cone's section by a plane at distance ``H`` from O: ``H tan(alpha)`` (Eq. 1)."""
    return H * math.tan(cone_half_angle)


def boundary_points(geometry: Geometry, workspace: TaskWorkspace, n: int = 24) -> Array:
    """Points ``E_i`` (n, 2) [m] of the section circle, ``rho = 0 : 2 pi / n : 2 pi`` (Eq. 35).

    The paper's pi/12 step is ``n = 24``.
    """
    if n < 3:
        raise InputError(f"n: expected at least 3 boundary points, got {n}")
    rho = np.arange(n) * (2 * math.pi / n)
    r = workspace.section_radius(geometry.H)
    return r * np.stack([np.cos(rho), np.sin(rho)], axis=-1)


@dataclass(frozen=True)
class ReachCheck:
    """The workspace-existence constraint of Eq. 33-34.

    ``P[j, i] = |E_i - A_j|^2 - (L1 + L2 + L3 - delta)^2`` [m^2] for base joint ``j`` and boundary
    point ``i``; ``W_E = sum(P)`` (the paper's constraint, ``W_E <= 0``). ``all_inside`` is the
    stricter reading: every boundary point within every leg's reach.
    """

    P: Array
    W_E: float
    delta: float

    @property
    def satisfied(self) -> bool:
        """The paper's constraint ``W_E <= 0``."""
        return self.W_E <= 0.0

    @property
    def all_inside(self) -> bool:
        """Every ``P[j, i] <= 0``."""
        return bool(np.all(self.P <= 0.0))


def reach_constraint(geometry: Geometry, workspace: TaskWorkspace, delta: float = DEFAULT_SAFETY_MARGIN,
                     n: int = 24) -> ReachCheck:
    """Evaluate the workspace-existence constraint of Eq. 33-34 with safety margin ``delta`` [m].

    With the erratum ``L1 + L2 + L3 - delta`` (``docs/paper-errata.md``).
    """
    if not (math.isfinite(delta) and delta >= 0):
        raise InputError(f"delta: expected a finite margin >= 0 [m], got {delta!r}")
    E = boundary_points(geometry, workspace, n)
    A = geometry.base_points()
    d2 = np.sum((E[None, :, :] - A[:, None, :]) ** 2, axis=-1)
    P = d2 - (geometry.L1 + geometry.L2 + geometry.L3 - delta) ** 2
    return ReachCheck(P=P, W_E=float(P.sum()), delta=float(delta))


def cone_grid(workspace: TaskWorkspace, n_psi: int, n_theta: int) -> tuple[Array, Array]:
    """``(psi, theta)`` [rad] meshgrids (n_theta, n_psi) over the cone.

    ``psi`` in [0, 2 pi), ``theta`` in [0, cone half-angle] (both ends included).
    """
    if n_psi < 1 or n_theta < 2:
        raise InputError(f"grid: expected n_psi >= 1 and n_theta >= 2, got {n_psi}, {n_theta}")
    psi = np.linspace(0.0, 2 * math.pi, n_psi, endpoint=False)
    theta = np.linspace(0.0, workspace.cone_half_angle, n_theta)
    TH, PSI = np.meshgrid(theta, psi, indexing="ij")
    return PSI, TH
