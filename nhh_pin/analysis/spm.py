"""A 3-RRR spherical parallel manipulator (SPM) with a remote centre of rotation at O.

Notation (Gosselin; Bai, "Optimum design of spherical parallel manipulators for a prescribed
workspace", Mech. Mach. Theory 45, 2010): leg ``i`` has the base axis ``u_i``, the intermediate
axis ``w_i`` and the platform axis ``v_i``, all unit vectors through O. ``alpha1`` is the angle
between ``u_i`` and ``w_i`` (proximal link), ``alpha2`` between ``w_i`` and ``v_i`` (distal link);
the base axes lie on a cone of half-angle ``gamma`` about ``-z`` and the platform axes on a cone
of half-angle ``beta`` about ``+z``, at azimuths ``eta_i = 0, 120, 240 deg``::

    u_i = (-sin eta_i sin gamma, cos eta_i sin gamma, -cos gamma)
    v_i = R (-sin eta_i sin beta, cos eta_i sin beta, cos beta)

The tool axis is the platform's ``z``. The actuated angle ``theta_i`` turns ``w_i`` about
``u_i`` from its reference ``w_i0`` (``u_i`` turned by ``alpha1`` towards ``+z`` in the plane of
``u_i`` and ``z``). Kinematics: ``A omega = B theta_dot`` with ``A`` rows ``(v_i x w_i)^T`` and
``B = diag((u_i x v_i) . w_i)``, so ``J = A^-1 B`` maps actuated rates to the platform's angular
velocity [rad/s, base frame]; dexterity ``1 / cond(J)``.

Default design. The SPM haptic device of the paper's reference [23] (Saafi et al.) is not
described with its angles in any material we could consult, so the default is chosen, not
published: orthogonal links ``alpha1 = alpha2 = 90 deg`` (as in Gosselin and Hamel's Agile Eye,
"The agile eye: a high-performance three-degree-of-freedom camera-orienting device", ICRA 1994)
and base and platform cones of ``arccos(1/sqrt(3)) = 54.74 deg``, the Agile Eye's. With this
parametrisation its dexterity at the centre (identity orientation) is 0.5, against "about 0.4"
quoted from [23], and it reaches the whole 26 deg cone for self-rotations -10, 0 and 50 deg.
Pass another :class:`SPMDesign` to compare a different SPM.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InvalidDesignError
from .dexterity import inverse_condition

__all__ = ["SPM", "SPMDesign"]

Array = NDArray[np.float64]
_DEG = math.pi / 180


@dataclass(frozen=True)
class SPMDesign:
    """Angles of a symmetric 3-RRR SPM [rad] and its working mode (signs of the three legs)."""

    alpha1: float = 90 * _DEG
    alpha2: float = 90 * _DEG
    beta: float = math.acos(1 / math.sqrt(3))
    gamma: float = math.acos(1 / math.sqrt(3))
    working_mode: tuple[int, int, int] = (1, 1, 1)

    def __post_init__(self) -> None:
        for name in ("alpha1", "alpha2", "beta", "gamma"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 < v < math.pi):
                raise InvalidDesignError(f"SPMDesign.{name}: expected an angle in (0, 180 deg) [rad], got {v!r}")
        if len(self.working_mode) != 3 or any(s not in (1, -1) for s in self.working_mode):
            raise InvalidDesignError(f"SPMDesign.working_mode: expected three of +1/-1, got {self.working_mode!r}")


class SPM:
    """Kinematics of a 3-RRR SPM: inverse kinematics, Jacobian, dexterity (vectorised over poses)."""

    def __init__(self, design: SPMDesign | None = None) -> None:
        self.design = design or SPMDesign()
        d = self.design
        eta = np.arange(3) * 2 * math.pi / 3
        self.u = np.stack([-np.sin(eta) * math.sin(d.gamma), np.cos(eta) * math.sin(d.gamma),
                           -np.full(3, math.cos(d.gamma))], axis=1)
        self.v_star = np.stack([-np.sin(eta) * math.sin(d.beta), np.cos(eta) * math.sin(d.beta),
                                np.full(3, math.cos(d.beta))], axis=1)
        # reference intermediate axes: u_i turned by alpha1 towards +z in the plane (u_i, z)
        z = np.array([0.0, 0.0, 1.0])
        a, b, c = [], [], []
        for u in self.u:
            n = np.cross(u, z)
            n /= np.linalg.norm(n)
            w0 = math.cos(d.alpha1) * u + math.sin(d.alpha1) * np.cross(n, u)
            ci = (u @ w0) * u
            a.append(w0 - ci)
            b.append(np.cross(u, w0))
            c.append(ci)
        self._a, self._b, self._c = np.array(a), np.array(b), np.array(c)

    def platform_axes(self, R: Any) -> Array:
        """``v_i = R v_i*`` (..., 3, 3): leg index then xyz."""
        return np.einsum("...jk,ik->...ij", np.asarray(R, dtype=float), self.v_star)

    def intermediate_axes(self, theta: Any) -> Array:
        """``w_i(theta_i)`` (..., 3, 3) for actuated angles ``theta`` (..., 3) [rad]."""
        th = np.asarray(theta, dtype=float)[..., None]
        return np.cos(th) * self._a + np.sin(th) * self._b + self._c

    def ik(self, R: Any) -> tuple[Array, NDArray[np.bool_]]:
        """Inverse kinematics: actuated angles for platform orientations ``R`` (..., 3, 3).

        Returns ``theta`` (..., 3) [rad] in the design's working mode and ``reachable`` (..., 3);
        ``theta`` is NaN where a leg cannot close.
        """
        v = self.platform_axes(R)
        A = np.einsum("ik,...ik->...i", self._a, v)
        B = np.einsum("ik,...ik->...i", self._b, v)
        C = np.einsum("ik,...ik->...i", self._c, v) - math.cos(self.design.alpha2)
        rho = np.hypot(A, B)
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = -C / rho
        reachable = np.isfinite(ratio) & (np.abs(ratio) <= 1.0)
        signs = np.asarray(self.design.working_mode, dtype=float)
        theta = np.arctan2(B, A) + signs * np.arccos(np.where(reachable, ratio, np.nan))
        return theta, reachable

    def jacobian(self, R: Any, theta: Any = None) -> tuple[Array, Array]:
        """``(A, B)`` of ``A omega = B theta_dot`` at ``R`` (..., 3, 3) -> (..., 3, 3), (..., 3)."""
        if theta is None:
            theta, _ = self.ik(R)
        v = self.platform_axes(R)
        w = self.intermediate_axes(theta)
        A = np.cross(v, w)
        Bd = np.einsum("...ik,...ik->...i", np.cross(self.u, v), w)
        return A, Bd

    def dexterity(self, R: Any) -> tuple[Array, NDArray[np.bool_]]:
        """``(mu, reachable)``.

        ``1 / cond(A^-1 B)`` at orientations ``R``; 0 (never NaN) where a leg cannot reach, with
        ``reachable`` False there.
        """
        theta, reach = self.ik(R)
        reachable = np.all(reach, axis=-1)
        A, Bd = self.jacobian(R, np.where(reach, theta, 0.0))
        with np.errstate(invalid="ignore", divide="ignore"):
            J_inv = A / Bd[..., None]  # cond(J) = cond(J^-1 = B^-1 A); infinite rows at serial singularities
        mu = np.where(reachable, inverse_condition(J_inv), 0.0)
        return mu, reachable
