"""The parameters the kinematics reads: the 3-RRR and serial geometry, and the task workspace.

Plain data (SI units), no validation beyond types: the full, validated design is
:class:`nhh_pin.Design`, which provides both through ``design.geometry`` and
``design.workspace``. A synthesis explores geometries that a device could not have, so the
kinematics never depends on the design's checks.

Conventions: base frame at the pivot O, ``z`` along the cone axis, the 3-RRR plane is
``z = H``; base joint ``A_i`` at angle ``base_angles[i]`` on a circle of radius
:attr:`Geometry.base_radius`; platform joint ``C_i`` at angle ``phi_p + platform_angles[i]`` on
a circle of radius ``L3`` about the platform centre ``P``; ``elbow_signs[i] = +1`` puts elbow
``B_i`` on the left of the line ``A_i -> C_i`` (counter-clockwise seen from +z).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

__all__ = ["BASE_CONVENTIONS", "BaseConvention", "Geometry", "TaskWorkspace"]

BaseConvention = Literal["side", "circumradius"]
#: Readings of the paper's undefined base dimension ``a``.
BASE_CONVENTIONS: tuple[str, ...] = ("side", "circumradius")
_DEG = math.pi / 180.0


@dataclass(frozen=True)
class Geometry:
    """Kinematic geometry of an nHH [m, rad].

    Parameters
    ----------
    L1, L2 : float
        Proximal and distal link lengths [m].
    L3 : float
        Platform circumradius (centre to platform joint) [m].
    a : float
        Base dimension [m], read per ``base_convention``.
    H : float
        Distance from the pivot O to the 3-RRR plane [m].
    base_convention : {"side", "circumradius"}
        ``"side"``: ``a`` is the side of the equilateral triangle of base joints (circumradius
        ``a / sqrt(3)``); ``"circumradius"``: ``a`` is the circumradius itself.
    base_angles, platform_angles : tuple of float
        Angles [rad] of the base joints about O and of the platform joints about P.
    elbow_signs : tuple of int
        Working mode of the legs (+1 or -1 each).
    """

    L1: float = 0.080
    L2: float = 0.080
    L3: float = 0.070
    a: float = 0.215
    H: float = 0.125
    base_convention: BaseConvention = "side"
    base_angles: tuple[float, float, float] = (90 * _DEG, 210 * _DEG, 330 * _DEG)
    platform_angles: tuple[float, float, float] = (90 * _DEG, 210 * _DEG, 330 * _DEG)
    elbow_signs: tuple[int, int, int] = (1, 1, 1)

    @property
    def base_radius(self) -> float:
        """Circumradius of the base joints ``A_i`` [m] (depends on ``base_convention``)."""
        return self.a / math.sqrt(3.0) if self.base_convention == "side" else self.a

    @property
    def design_vector(self) -> NDArray[np.float64]:
        """``[L1, L2, L3, a, H]`` [m]."""
        return np.array([self.L1, self.L2, self.L3, self.a, self.H])

    def base_points(self) -> NDArray[np.float64]:
        """Base joint centres ``A_i`` in the 3-RRR plane [m], shape (3, 2)."""
        g = np.asarray(self.base_angles)
        return self.base_radius * np.stack([np.cos(g), np.sin(g)], axis=-1)

    def with_lengths(self, L1: float, L2: float, L3: float, a: float, H: float) -> Geometry:
        """A copy with the design vector ``[L1, L2, L3, a, H]`` [m] replaced."""
        return dataclasses.replace(self, L1=float(L1), L2=float(L2), L3=float(L3), a=float(a), H=float(H))


@dataclass(frozen=True)
class TaskWorkspace:
    """The task workspace [rad, m]: the surgical cone, the stroke, the self-rotation range.

    Parameters
    ----------
    cone_half_angle : float
        Half-angle of the cone about ``z`` with its apex at O [rad].
    stroke : float
        Length of the translation ``T`` range [m].
    stroke_offset : float
        Smallest ``T`` (distance from O to the handle centre along the shaft) [m].
    self_rotation_max : float
        The task covers ``|phi| <= self_rotation_max`` [rad].
    """

    cone_half_angle: float = 26 * _DEG
    stroke: float = 0.112
    stroke_offset: float = 0.220
    self_rotation_max: float = 50 * _DEG

    @property
    def stroke_range(self) -> tuple[float, float]:
        """``(T_min, T_max)`` [m]."""
        return (self.stroke_offset, self.stroke_offset + self.stroke)

    @property
    def mid_stroke(self) -> float:
        """The middle of the stroke [m]."""
        return self.stroke_offset + 0.5 * self.stroke

    def section_radius(self, H: float) -> float:
        """Radius [m] of the cone's section by the plane at distance ``H`` [m] from O: ``H tan(alpha)`` (Eq. 1)."""
        return H * math.tan(self.cone_half_angle)
