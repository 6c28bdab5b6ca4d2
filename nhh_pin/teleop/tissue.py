"""Contact models at the instrument tip (slave world frame, SI units). Each returns the force (3,)
[N] the tissue exerts **on the instrument tip** at tip position ``p`` [m] and velocity ``v`` [m/s];
Kelvin-Voigt (spring + damper while penetrating), clipped so that the tissue **never pulls**."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import InputError


def _positive(name: str, v, allow_zero: bool = False) -> float:
    ok = isinstance(v, (int, float)) and math.isfinite(v) and (v >= 0 if allow_zero else v > 0)
    if not ok:
        raise InputError(f"{name}: expected a {'non-negative' if allow_zero else 'positive'} finite value, got {v!r}")
    return float(v)


def _unit(name: str, v) -> np.ndarray:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.isfinite(a).all() or np.linalg.norm(a) < 1e-12:
        raise InputError(f"{name}: expected a finite non-zero vector (3,), got {v!r}")
    return a / np.linalg.norm(a)


@dataclass
class SoftTissue:
    """A soft surface: the plane through ``point`` [m] with unit ``normal`` pointing out of the
    tissue (towards free space), limited to a disc of ``radius`` [m] about ``point`` (an organ's
    patch; ``inf``: the whole plane); ``stiffness`` [N/m] (soft tissue: 100-1000 N/m) and
    ``damping`` [N s/m]. Force ``n max(0, K x - B v.n)`` at a penetration ``x > 0`` within the disc."""

    point: np.ndarray
    normal: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    stiffness: float = 400.0
    damping: float = 2.0
    radius: float = math.inf

    def __post_init__(self):
        self.point = np.asarray(self.point, dtype=float).reshape(3)
        if not np.isfinite(self.point).all():
            raise InputError(f"SoftTissue.point: expected a finite point [m], got {self.point.tolist()}")
        self.normal = _unit("SoftTissue.normal", self.normal)
        self.stiffness = _positive("SoftTissue.stiffness [N/m]", self.stiffness)
        self.damping = _positive("SoftTissue.damping [N s/m]", self.damping, allow_zero=True)
        if not (isinstance(self.radius, (int, float)) and self.radius > 0):
            raise InputError(f"SoftTissue.radius: expected a positive radius [m] (inf for a plane), got {self.radius!r}")

    def penetration(self, p) -> float:
        """Depth [m] of ``p`` below the surface (0 outside, or beside the disc)."""
        r = self.point - np.asarray(p)
        depth = float(r @ self.normal)
        if depth <= 0.0:
            return 0.0
        if self.radius < math.inf:
            lateral = r - depth * self.normal
            if float(lateral @ lateral) > self.radius**2:
                return 0.0
        return depth

    def force(self, p, v) -> np.ndarray:
        """Force (3,) [N] on the tip."""
        x = self.penetration(p)
        if x <= 0.0:
            return np.zeros(3)
        return max(0.0, self.stiffness * x - self.damping * float(np.asarray(v) @ self.normal)) * self.normal


@dataclass
class StiffObstacle:
    """A stiff obstacle (bone, another instrument): a sphere of ``radius`` [m] about ``center``,
    ``stiffness`` [N/m] (default 5000) and ``damping`` [N s/m]."""

    center: np.ndarray
    radius: float = 0.01
    stiffness: float = 5000.0
    damping: float = 5.0

    def __post_init__(self):
        self.center = np.asarray(self.center, dtype=float).reshape(3)
        if not np.isfinite(self.center).all():
            raise InputError(f"StiffObstacle.center: expected a finite point [m], got {self.center.tolist()}")
        self.radius = _positive("StiffObstacle.radius [m]", self.radius)
        self.stiffness = _positive("StiffObstacle.stiffness [N/m]", self.stiffness)
        self.damping = _positive("StiffObstacle.damping [N s/m]", self.damping, allow_zero=True)

    def penetration(self, p) -> float:
        """Depth [m] of ``p`` inside the sphere (0 outside)."""
        return max(0.0, self.radius - float(np.linalg.norm(np.asarray(p) - self.center)))

    def force(self, p, v) -> np.ndarray:
        """Force (3,) [N] on the tip, along the outward normal."""
        r = np.asarray(p) - self.center
        dist = float(np.linalg.norm(r))
        x = self.radius - dist
        if x <= 0.0 or dist < 1e-12:
            return np.zeros(3)
        n = r / dist
        return max(0.0, self.stiffness * x - self.damping * float(np.asarray(v) @ n)) * n


@dataclass
class TissueScene:
    """Several contacts; the tip force is their sum."""

    contacts: list = field(default_factory=list)

    def force(self, p, v) -> np.ndarray:
        """Total force (3,) [N] on the tip at position ``p`` [m] and velocity ``v`` [m/s]."""
        out = np.zeros(3)
        for c in self.contacts:
            out += c.force(p, v)
        return out
