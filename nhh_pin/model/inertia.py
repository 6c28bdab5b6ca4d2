"""Solid primitives (box, cylinder, tube) with their mass properties, on Pinocchio's ``Inertia``.

The same primitives are the URDF's visual and collision geometry and the source of the link
inertias, so the mass model and the pictures agree by construction. Lengths in m, masses in kg,
inertias in kg m^2, placements in the link frame (URDF ``xyz`` / fixed-axis ``rpy``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..errors import InputError

__all__ = ["Shape", "Solid", "combine", "volume"]

Shape = Literal["box", "cylinder", "tube"]
_SIZES = {"box": 3, "cylinder": 2, "tube": 3}


def volume(shape: Shape, size: tuple[float, ...]) -> float:
    """Volume [m^3] of a box ``(x, y, z)``, a cylinder ``(radius, length)`` or a tube ``(outer, inner, length)``."""
    if shape == "box":
        return float(np.prod(size))
    if shape == "cylinder":
        r, h = size
        return math.pi * r * r * h
    if shape == "tube":
        ro, ri, h = size
        return math.pi * (ro * ro - ri * ri) * h
    raise InputError(f"shape: expected one of {sorted(_SIZES)}, got {shape!r}")


@dataclass(frozen=True)
class Solid:
    """A homogeneous primitive in a link frame.

    Parameters
    ----------
    shape : {"box", "cylinder", "tube"}
        ``"box"``: ``size = (x, y, z)`` [m]; ``"cylinder"``: ``size = (radius, length)`` [m], axis
        along its local z; ``"tube"``: a bored cylinder, ``size = (outer radius, inner radius,
        length)`` [m].
    size : tuple of float
        Dimensions [m] (see ``shape``).
    xyz, rpy : tuple of float
        Placement of its centre in the link frame [m] and orientation [rad] (URDF convention).
    mass : float
        Mass [kg] (0: a visual only).
    rgba : tuple of float
        Colour.
    """

    shape: Shape
    size: tuple[float, ...]
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mass: float = 0.0
    rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.72, 1.0)

    def __post_init__(self) -> None:
        if self.shape not in _SIZES:
            raise InputError(f"Solid.shape: expected one of {sorted(_SIZES)}, got {self.shape!r}")
        if len(self.size) != _SIZES[self.shape] or not all(math.isfinite(x) and x > 0 for x in self.size):
            raise InputError(f"Solid.size of a {self.shape}: expected {_SIZES[self.shape]} positive lengths [m], "
                             f"got {self.size!r}")
        if self.shape == "tube" and not self.size[1] < self.size[0]:
            raise InputError(f"Solid.size of a tube: the inner radius must be below the outer one, got {self.size!r}")
        if not (math.isfinite(self.mass) and self.mass >= 0):
            raise InputError(f"Solid.mass: expected a finite value >= 0 [kg], got {self.mass!r}")

    @classmethod
    def of_density(cls, shape: Shape, size: tuple[float, ...], density: float, **kw: object) -> Solid:
        """A solid whose mass is ``density`` [kg/m^3] times its volume."""
        return cls(shape, tuple(size), mass=density * volume(shape, tuple(size)), **kw)  # type: ignore[arg-type]

    @property
    def placement(self) -> pin.SE3:
        """Placement of the solid's centre in the link frame."""
        return pin.SE3(pin.rpy.rpyToMatrix(*self.rpy), np.asarray(self.xyz, dtype=float))

    def inertia_at_center(self) -> pin.Inertia:
        """Mass properties about the solid's centre, in its own axes (``pinocchio.Inertia``)."""
        m = self.mass
        if self.shape == "box":
            return pin.Inertia.FromBox(m, *self.size)
        if self.shape == "cylinder":
            r, h = self.size
            return pin.Inertia.FromCylinder(m, r, h)
        ro, ri, h = self.size  # a bored cylinder: I_zz = m (ro^2 + ri^2) / 2
        rr = ro * ro + ri * ri
        return pin.Inertia(m, np.zeros(3), np.diag([m * (3 * rr + h * h) / 12, m * (3 * rr + h * h) / 12, m * rr / 2]))

    def inertia(self) -> pin.Inertia:
        """Mass properties in the link frame (``SE3.act`` of :meth:`inertia_at_center`)."""
        return self.placement.act(self.inertia_at_center())


def combine(solids: Iterable[Solid]) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]:
    """Total mass [kg], centre of mass [m] and inertia about it [kg m^2] in the link frame.

    Raises
    ------
    InputError
        No solid with a positive mass.
    """
    massive = [s for s in solids if s.mass > 0]
    if not massive:
        raise InputError("a body needs at least one solid with positive mass")
    total = pin.Inertia.Zero()
    for s in massive:
        total = total + s.inertia()
    I = total.inertia
    return float(total.mass), np.array(total.lever), 0.5 * (I + I.T)
