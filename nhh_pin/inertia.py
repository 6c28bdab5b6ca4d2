"""Solid primitives (box, cylinder) with their mass properties, and their combination.

The same primitives are used as URDF visual/collision geometry and to compute the link
inertias, so the mass model and the pictures agree by construction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def _rpy_matrix(rpy) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx  # URDF convention: fixed-axis roll, pitch, yaw


@dataclass(frozen=True)
class Solid:
    """A homogeneous primitive in a link frame.

    ``shape`` is ``"box"`` (``size = (x, y, z)`` [m]) or ``"cylinder"`` (``size = (radius,
    length)`` [m], axis along its local z). ``xyz`` [m] / ``rpy`` [rad] place its centre in the
    link frame (URDF convention). ``mass`` [kg]; ``rgba`` is its colour.
    """

    shape: str
    size: tuple
    xyz: tuple = (0.0, 0.0, 0.0)
    rpy: tuple = (0.0, 0.0, 0.0)
    mass: float = 0.0
    rgba: tuple = (0.7, 0.7, 0.72, 1.0)

    @classmethod
    def of_density(cls, shape, size, density, **kw) -> "Solid":
        """A solid whose mass is ``density`` [kg/m^3] times its volume."""
        return cls(shape, tuple(size), mass=density * volume(shape, size), **kw)

    def inertia_at_center(self) -> np.ndarray:
        """Inertia about the solid's centre, in its own axes [kg m^2]."""
        m = self.mass
        if self.shape == "box":
            x, y, z = self.size
            return m / 12.0 * np.diag([y * y + z * z, x * x + z * z, x * x + y * y])
        if self.shape == "cylinder":
            r, h = self.size
            i = m * (3 * r * r + h * h) / 12.0
            return np.diag([i, i, 0.5 * m * r * r])
        raise ValueError(f"unknown shape {self.shape!r}")


def volume(shape: str, size) -> float:
    """Volume [m^3] of a box ``(x, y, z)`` or a cylinder ``(radius, length)``."""
    if shape == "box":
        return float(np.prod(size))
    if shape == "cylinder":
        r, h = size
        return math.pi * r * r * h
    raise ValueError(f"unknown shape {shape!r}")


def combine(solids) -> tuple[float, np.ndarray, np.ndarray]:
    """Total mass [kg], centre of mass [m] and inertia about it [kg m^2], in the link frame."""
    solids = [s for s in solids if s.mass > 0]
    mass = sum(s.mass for s in solids)
    if mass <= 0:
        raise ValueError("a body needs at least one solid with positive mass")
    com = sum(s.mass * np.asarray(s.xyz, dtype=float) for s in solids) / mass
    inertia = np.zeros((3, 3))
    for s in solids:
        R = _rpy_matrix(s.rpy)
        d = np.asarray(s.xyz, dtype=float) - com
        inertia += R @ s.inertia_at_center() @ R.T + s.mass * (d @ d * np.eye(3) - np.outer(d, d))
    return mass, com, 0.5 * (inertia + inertia.T)
