"""Contact models at the instrument tip (slave world frame, SI units).

Each contact returns the force (3,) [N] the tissue exerts **on the instrument tip** at the tip
position ``p`` [m] and velocity ``v`` [m/s]: Kelvin-Voigt (spring + damper while penetrating),
clipped so that the tissue **never pulls**.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError

__all__ = ["Contact", "SoftTissue", "StiffObstacle", "TissueScene"]

Vector = NDArray[np.float64]


def _positive(name: str, v: object, allow_zero: bool = False) -> float:
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and (
        v >= 0 if allow_zero else v > 0)
    if not ok:
        raise InputError(f"{name}: expected a {'non-negative' if allow_zero else 'positive'} finite value, got {v!r}")
    return float(v)  # type: ignore[arg-type]


def _point(name: str, v: ArrayLike) -> Vector:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.isfinite(a).all():
        raise InputError(f"{name}: expected a finite point (3,) [m], got {a.tolist()}")
    return a


def _unit(name: str, v: ArrayLike) -> Vector:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.isfinite(a).all() or np.linalg.norm(a) < 1e-12:
        raise InputError(f"{name}: expected a finite non-zero vector (3,), got {a.tolist()}")
    return a / np.linalg.norm(a)


@runtime_checkable
class Contact(Protocol):
    """A contact at the tip: ``force(p, v)`` (3,) [N] on the tip, ``penetration(p)`` [m]."""

    def force(self, p: Vector, v: Vector) -> Vector:
        """Force (3,) [N] on the tip at position ``p`` [m] and velocity ``v`` [m/s] (slave world)."""
        ...

    def penetration(self, p: Vector) -> float:
        """How deep [m] the tip at ``p`` is inside (0 outside)."""
        ...


@dataclass
class SoftTissue:
    """A soft surface: a plane, or a disc patch of it.

    Parameters
    ----------
    point : array_like
        A point of the surface (3,) [m], slave world; the centre of the disc.
    normal : array_like
        Unit normal (3,) pointing out of the tissue (towards free space).
    stiffness : float
        [N/m] (soft tissue: 100-1000 N/m).
    damping : float
        [N s/m].
    radius : float
        Radius [m] of the patch about ``point`` (``inf``: the whole plane).

    Notes
    -----
    Force ``n max(0, K x - B v.n)`` at a penetration ``x > 0`` within the disc.
    """

    point: Vector
    normal: Vector = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    stiffness: float = 400.0
    damping: float = 2.0
    radius: float = math.inf

    def __post_init__(self) -> None:
        self.point = _point("SoftTissue.point", self.point)
        self.normal = _unit("SoftTissue.normal", self.normal)
        self.stiffness = _positive("SoftTissue.stiffness [N/m]", self.stiffness)
        self.damping = _positive("SoftTissue.damping [N s/m]", self.damping, allow_zero=True)
        if not (isinstance(self.radius, (int, float)) and self.radius > 0):
            raise InputError(f"SoftTissue.radius: expected a positive radius [m] (inf for a plane), got {self.radius!r}")

    def penetration(self, p: Vector) -> float:
        """Depth [m] of the point ``p`` (3,) [m] below the surface (0 above it, or beside the disc)."""
        r = self.point - np.asarray(p)
        depth = float(r @ self.normal)
        if depth <= 0.0:
            return 0.0
        if self.radius < math.inf:
            lateral = r - depth * self.normal
            if float(lateral @ lateral) > self.radius**2:
                return 0.0
        return depth

    def force(self, p: Vector, v: Vector) -> Vector:
        """Force (3,) [N] on the tip at ``p`` [m] moving at ``v`` [m/s]."""
        x = self.penetration(p)
        if x <= 0.0:
            return np.zeros(3)
        return max(0.0, self.stiffness * x - self.damping * float(np.asarray(v) @ self.normal)) * self.normal


@dataclass
class StiffObstacle:
    """A stiff obstacle (bone, another instrument): a sphere.

    Parameters
    ----------
    center : array_like
        Centre (3,) [m], slave world.
    radius : float
        [m].
    stiffness : float
        [N/m] (default 5000).
    damping : float
        [N s/m].
    """

    center: Vector
    radius: float = 0.01
    stiffness: float = 5000.0
    damping: float = 5.0

    def __post_init__(self) -> None:
        self.center = _point("StiffObstacle.center", self.center)
        self.radius = _positive("StiffObstacle.radius [m]", self.radius)
        self.stiffness = _positive("StiffObstacle.stiffness [N/m]", self.stiffness)
        self.damping = _positive("StiffObstacle.damping [N s/m]", self.damping, allow_zero=True)

    def penetration(self, p: Vector) -> float:
        """Depth [m] of the point ``p`` (3,) [m] inside the sphere (0 outside)."""
        return max(0.0, self.radius - float(np.linalg.norm(np.asarray(p) - self.center)))

    def force(self, p: Vector, v: Vector) -> Vector:
        """Force (3,) [N] on the tip at ``p`` [m] moving at ``v`` [m/s], along the outward normal."""
        r = np.asarray(p) - self.center
        dist = float(np.linalg.norm(r))
        x = self.radius - dist
        if x <= 0.0 or dist < 1e-12:
            return np.zeros(3)
        n = r / dist
        return max(0.0, self.stiffness * x - self.damping * float(np.asarray(v) @ n)) * n


@dataclass
class TissueScene:
    """Several contacts (:class:`Contact`); the tip force is their sum."""

    contacts: list[Contact] = field(default_factory=list)

    def force(self, p: Vector, v: Vector) -> Vector:
        """Total force (3,) [N] on the tip at position ``p`` [m] and velocity ``v`` [m/s] (slave world)."""
        out = np.zeros(3)
        for c in self.contacts:
            out += c.force(p, v)
        return out
