"""Virtual environments for the haptic loop.

Each returns the wrench [N, N m] the device must apply on the hand (``LOCAL_WORLD_ALIGNED`` at
the handle, as in :mod:`nhh_pin.control.wrench`) for the current :class:`HandleState`.
Positions in m, velocities in m/s and rad/s, base frame at O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..errors import InputError

__all__ = ["ConstantWrench", "Environment", "HandleState", "Spring", "TorsionWall", "VirtualTrocar", "VirtualWall",
           "ViscousField"]

Vector = NDArray[np.float64]


@dataclass(frozen=True)
class HandleState:
    """The handle at one cycle of the haptic loop.

    Attributes
    ----------
    t : float
        Time stamp [s].
    q : numpy.ndarray
        Tree configuration (14,).
    qa, qa_dot : numpy.ndarray
        Actuated values (4,) [rad, rad, rad, m] and their filtered rates [rad/s, m/s].
    position : numpy.ndarray
        Handle centre (3,) [m], base frame.
    rotation : numpy.ndarray
        Handle frame orientation (3, 3); its ``z`` column is the shaft axis.
    linear_velocity, angular_velocity : numpy.ndarray
        Handle twist (3,) [m/s], (3,) [rad/s], base-frame axes.
    """

    t: float
    q: Vector
    qa: Vector
    qa_dot: Vector
    position: Vector
    rotation: Vector
    linear_velocity: Vector
    angular_velocity: Vector

    @property
    def shaft_axis(self) -> Vector:
        """Unit vector of the shaft, from O towards the handle."""
        return self.rotation[:, 2]


@runtime_checkable
class Environment(Protocol):
    """What the haptic loop asks every cycle: ``wrench(state) -> (6,)`` [N, N m] applied on the hand."""

    def wrench(self, state: HandleState) -> Vector:
        """The wrench ``[f; m]`` [N, N m] on the hand at the handle centre, base-frame axes."""
        ...


def _number(x: object, name: str, unit: str) -> float:
    """``x`` as a finite float >= 0, or :class:`InputError` naming the field."""
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or x < 0:
        raise InputError(f"{name}: expected a finite non-negative value [{unit}], got {x!r}")
    return float(x)


def _vec3(x: object, name: str) -> Vector:
    """``x`` as 3 finite floats [m], or :class:`InputError` naming the field."""
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        arr = np.full(0, np.nan)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise InputError(f"{name}: expected 3 finite numbers [m], got {x!r}")
    return arr


@dataclass
class VirtualWall:
    """A half-space wall.

    ``point`` on its surface, ``normal`` pointing into free space, ``stiffness`` [N/m] and ``damping`` [N
    s/m] (damping only while penetrating, the wall never pulls).
    """

    point: Vector
    normal: Vector
    stiffness: float = 2000.0
    damping: float = 5.0

    def __post_init__(self) -> None:
        self.stiffness = _number(self.stiffness, "VirtualWall.stiffness", "N/m")
        self.damping = _number(self.damping, "VirtualWall.damping", "N s/m")
        self.point = _vec3(self.point, "VirtualWall.point")
        try:
            n = np.asarray(self.normal, dtype=float)
        except (TypeError, ValueError):
            n = np.full(0, np.nan)
        norm = float(np.linalg.norm(n)) if n.size else 0.0
        if n.shape != (3,) or not (np.isfinite(n).all() and norm > 0):
            raise InputError(f"VirtualWall.normal: expected a finite non-zero vector of 3, got {self.normal!r}")
        self.normal = n / norm

    def penetration(self, position: Vector) -> float:
        """Depth [m] of ``position`` inside the wall (0 outside)."""
        px, py, pz = np.asarray(position, dtype=float).tolist()
        (cx, cy, cz), (nx, ny, nz) = self.point.tolist(), self.normal.tolist()
        return max(0.0, -((px - cx) * nx + (py - cy) * ny + (pz - cz) * nz))

    def wrench(self, state: HandleState) -> Vector:
        """Push along the normal while inside: ``max(k depth - b v_n, 0)`` [N].

        In plain floats (a haptic cycle calls it: numpy's per-call overhead would be most of its cost).
        """
        depth = self.penetration(state.position)
        out = np.zeros(6)
        if depth > 0.0:
            nx, ny, nz = self.normal.tolist()
            vx, vy, vz = state.linear_velocity.tolist()
            push = max(self.stiffness * depth - self.damping * (vx * nx + vy * ny + vz * nz), 0.0)
            out[:3] = (push * nx, push * ny, push * nz)
        return out


@dataclass
class TorsionWall:
    """A stop about the shaft: the angular analogue of :class:`VirtualWall`.

    The handle's angle about its shaft is ``theta``, the handle-frame ``z`` component of ``log3(R_ref^T R)``
    [rad] (``R_ref`` = ``reference_rotation``, the handle's rotation (3, 3) at ``theta = 0``; ``theta`` in (-pi,
    pi): put the reference within the handle's range of turn, +-1 rad on the nHH, so that it never wraps). Free
    space is ``side (theta - angle) > 0`` (``side`` +1 or -1); inside, ``depth = side (angle - theta)`` [rad] and
    the wall's torque on the hand is ``side max(k depth - c side theta_dot, 0) g`` [N m], base-frame axes, with
    ``g`` the gradient of ``theta`` (``d theta = g . delta`` for a rotation ``exp(delta) R``, from
    ``Jlog3``) and ``theta_dot = g . omega``. With the shaft upright relative to the reference ``g`` is the shaft
    axis; as the shaft tilts it leans off it, so that the spring's torque is ``-grad U`` of ``U = k depth^2 / 2``
    and the wall stores, never makes, energy over any closed path (a torque about the shaft itself would do work
    over a loop of tilts and turns). The damping acts only inside, and the wall never pulls. It declares a
    ``rotational_stiffness`` [N m/rad] and ``rotational_damping`` [N m s/rad], which the safety layer's stiffness
    cap limits with the friction about the shaft.
    """

    reference_rotation: Vector
    angle: float = 0.0
    rotational_stiffness: float = 1.0
    rotational_damping: float = 0.0
    side: int = 1

    def __post_init__(self) -> None:
        self.rotational_stiffness = _number(self.rotational_stiffness, "TorsionWall.rotational_stiffness", "N m/rad")
        self.rotational_damping = _number(self.rotational_damping, "TorsionWall.rotational_damping", "N m s/rad")
        a = self.angle
        if isinstance(a, bool) or not isinstance(a, (int, float)) or not (math.isfinite(a) and abs(a) < math.pi):
            raise InputError(f"TorsionWall.angle: expected a finite angle in (-pi, pi) [rad], got {a!r}")
        self.angle = float(a)
        side = self.side
        if isinstance(side, bool) or not isinstance(side, (int, np.integer)) or int(side) not in (1, -1):
            raise InputError(f"TorsionWall.side: expected the integer +1 or -1 (the side of free space), got {side!r}")
        self.side = int(side)
        try:
            R = np.array(self.reference_rotation, dtype=float)   # a copy: the caller's array may change
        except (TypeError, ValueError):
            R = np.full(0, np.nan)
        if R.shape != (3, 3) or not np.all(np.isfinite(R)) or np.abs(R.T @ R - np.eye(3)).max() > 1e-6 \
                or np.linalg.det(R) < 0:
            raise InputError(f"TorsionWall.reference_rotation: expected a rotation matrix (3, 3), got "
                             f"{self.reference_rotation!r}")
        self.reference_rotation = R

    def _relative(self, rotation: Vector) -> Vector:
        R = np.asarray(rotation, dtype=float)
        if R.shape != (3, 3) or not np.all(np.isfinite(R)):
            raise InputError(f"TorsionWall: expected the handle's rotation as 3 x 3 finite numbers, got {rotation!r}")
        return self.reference_rotation.T @ R

    def shaft_angle(self, rotation: Vector) -> float:
        """``theta`` [rad] of the handle's ``rotation`` (3, 3) (class docstring)."""
        return float(pin.log3(self._relative(rotation))[2])

    def angle_gradient(self, rotation: Vector) -> Vector:
        """``g`` (3,), base frame: ``d theta = g . delta`` for the rotation ``exp(delta) R`` (class docstring)."""
        R = np.asarray(rotation, dtype=float)
        return R @ pin.Jlog3(self._relative(R))[2]

    def penetration(self, rotation: Vector) -> float:
        """Depth [rad] of the handle's ``rotation`` (3, 3) inside the wall (0 outside)."""
        return max(0.0, self.side * (self.angle - self.shaft_angle(rotation)))

    def wrench(self, state: HandleState) -> Vector:
        """The torque while inside (class docstring), base-frame axes; no force.

        Raises
        ------
        InputError
            A rotation or angular velocity that is not finite (the loop makes it an "environment" fault).
        """
        depth = self.penetration(state.rotation)
        out = np.zeros(6)
        if depth > 0.0:
            g = self.angle_gradient(state.rotation)
            rate = float(np.asarray(state.angular_velocity, dtype=float) @ g)
            if not math.isfinite(rate):
                raise InputError(f"TorsionWall: expected a finite angular velocity, got {state.angular_velocity!r}")
            push = max(self.rotational_stiffness * depth - self.rotational_damping * self.side * rate, 0.0)
            out[3:] = (self.side * push) * g
        return out


@dataclass
class Spring:
    """A spring-damper to a target handle position [m] and, optionally, orientation."""

    target_position: Vector
    stiffness: float = 200.0
    damping: float = 2.0
    target_rotation: Vector | None = None
    rotational_stiffness: float = 0.5
    rotational_damping: float = 0.005

    def __post_init__(self) -> None:
        self.target_position = _vec3(self.target_position, "Spring.target_position")
        for name, unit in (("stiffness", "N/m"), ("damping", "N s/m"), ("rotational_stiffness", "N m/rad"),
                           ("rotational_damping", "N m s/rad")):
            setattr(self, name, _number(getattr(self, name), f"Spring.{name}", unit))
        if self.target_rotation is not None:
            R = np.asarray(self.target_rotation, dtype=float)
            if R.shape != (3, 3) or not np.all(np.isfinite(R)) or np.abs(R.T @ R - np.eye(3)).max() > 1e-6:
                raise InputError(f"Spring.target_rotation: expected a rotation matrix (3, 3), got {self.target_rotation!r}")
            self.target_rotation = R

    def wrench(self, state: HandleState) -> Vector:
        """Spring-damper force to the target, and torque to the target orientation if any."""
        out = np.zeros(6)
        out[:3] = self.stiffness * (self.target_position - state.position) - self.damping * state.linear_velocity
        if self.target_rotation is not None:
            err = pin.log3(np.asarray(self.target_rotation) @ state.rotation.T)  # world-frame rotation error
            out[3:] = self.rotational_stiffness * err - self.rotational_damping * state.angular_velocity
        return out


@dataclass
class ConstantWrench:
    """The same wrench ``[f; m]`` (6,) [N, N m] everywhere (a force request; a fixture test)."""

    wrench_value: Vector

    def __post_init__(self) -> None:
        try:
            w = np.array(self.wrench_value, dtype=float)
        except (TypeError, ValueError):
            w = np.full(0, np.nan)
        if w.shape != (6,) or not np.all(np.isfinite(w)):
            raise InputError(f"ConstantWrench.wrench_value: expected 6 finite numbers [N, N m], got {self.wrench_value!r}")
        self.wrench_value = w

    def wrench(self, state: HandleState) -> Vector:
        """A copy of the constant wrench."""
        return self.wrench_value.copy()


@dataclass
class ViscousField:
    """Viscous drag ``-b v`` [N s/m] and ``-b_rot w`` [N m s/rad] everywhere."""

    damping: float = 5.0
    rotational_damping: float = 0.01

    def __post_init__(self) -> None:
        self.damping = _number(self.damping, "ViscousField.damping", "N s/m")
        self.rotational_damping = _number(self.rotational_damping, "ViscousField.rotational_damping", "N m s/rad")

    def wrench(self, state: HandleState) -> Vector:
        """``[-b v; -b_rot w]``."""
        return np.r_[-self.damping * state.linear_velocity, -self.rotational_damping * state.angular_velocity]


@dataclass
class VirtualTrocar:
    """A virtual remote centre.

    The shaft line is pulled through ``point`` by a spring-damper acting at the closest point of the shaft
    (the wrench is transported to the handle).
    """

    point: Vector
    stiffness: float = 500.0
    damping: float = 2.0

    def __post_init__(self) -> None:
        self.point = _vec3(self.point, "VirtualTrocar.point")
        self.stiffness = _number(self.stiffness, "VirtualTrocar.stiffness", "N/m")
        self.damping = _number(self.damping, "VirtualTrocar.damping", "N s/m")

    def wrench(self, state: HandleState) -> Vector:
        """Spring-damper at the shaft's closest point to the trocar, transported to the handle."""
        s = state.shaft_axis
        p = state.position
        r = p + s * float((self.point - p) @ s)  # closest point of the shaft line
        err = self.point - r
        v_r = state.linear_velocity + np.cross(state.angular_velocity, r - p)
        v_perp = v_r - s * float(v_r @ s)
        f = self.stiffness * err - self.damping * v_perp
        return np.r_[f, np.cross(r - p, f)]
