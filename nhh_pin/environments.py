"""Virtual environments for the haptic loop: each returns the wrench [N, N m] the device must
apply on the hand (LOCAL_WORLD_ALIGNED at the handle, as in :mod:`nhh_pin.wrench`) for the
current :class:`HandleState`. Positions in m, velocities in m/s and rad/s, base frame at O."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .errors import InputError


@dataclass
class HandleState:
    """The handle at one cycle: time ``t`` [s], configuration ``q``, actuated ``qa`` and their
    rates ``qa_dot``, ``position`` (3,) [m] and ``rotation`` (3, 3) of the handle frame, its
    ``linear_velocity`` [m/s] and ``angular_velocity`` [rad/s] (base-frame axes)."""

    t: float
    q: np.ndarray
    qa: np.ndarray
    qa_dot: np.ndarray
    position: np.ndarray
    rotation: np.ndarray
    linear_velocity: np.ndarray
    angular_velocity: np.ndarray

    @property
    def shaft_axis(self) -> np.ndarray:
        """Unit vector of the shaft, from O towards the handle."""
        return self.rotation[:, 2]


class Environment:
    """Interface: ``wrench(state) -> (6,)`` [N, N m] applied on the hand."""

    def wrench(self, state: HandleState) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError


def _vec3(x) -> np.ndarray:
    return np.asarray(x, dtype=float).reshape(3)


@dataclass
class VirtualWall(Environment):
    """A half-space wall: ``point`` on its surface, ``normal`` pointing into free space,
    ``stiffness`` [N/m] and ``damping`` [N s/m] (damping only while penetrating, the wall never pulls)."""

    point: np.ndarray
    normal: np.ndarray
    stiffness: float = 2000.0
    damping: float = 5.0

    def __post_init__(self):
        self.point = _vec3(self.point)
        n = _vec3(self.normal)
        norm = float(np.linalg.norm(n))
        if not (np.isfinite(n).all() and norm > 0):
            raise InputError(f"VirtualWall.normal: expected a finite non-zero vector, got {n.tolist()}")
        self.normal = n / norm

    def penetration(self, position) -> float:
        """Depth [m] of ``position`` inside the wall (0 outside)."""
        return max(0.0, float(-(np.asarray(position) - self.point) @ self.normal))

    def wrench(self, state: HandleState) -> np.ndarray:
        depth = self.penetration(state.position)
        out = np.zeros(6)
        if depth > 0.0:
            push = self.stiffness * depth - self.damping * float(state.linear_velocity @ self.normal)
            out[:3] = max(push, 0.0) * self.normal
        return out


@dataclass
class Spring(Environment):
    """A spring-damper to a target handle position [m] and, optionally, orientation."""

    target_position: np.ndarray
    stiffness: float = 200.0
    damping: float = 2.0
    target_rotation: np.ndarray | None = None
    rotational_stiffness: float = 0.5
    rotational_damping: float = 0.005

    def __post_init__(self):
        self.target_position = _vec3(self.target_position)

    def wrench(self, state: HandleState) -> np.ndarray:
        out = np.zeros(6)
        out[:3] = self.stiffness * (self.target_position - state.position) - self.damping * state.linear_velocity
        if self.target_rotation is not None:
            err = pin.log3(np.asarray(self.target_rotation) @ state.rotation.T)  # world-frame rotation error
            out[3:] = self.rotational_stiffness * err - self.rotational_damping * state.angular_velocity
        return out


@dataclass
class ViscousField(Environment):
    """Viscous drag ``-b v`` [N s/m] and ``-b_rot w`` [N m s/rad] everywhere."""

    damping: float = 5.0
    rotational_damping: float = 0.01

    def wrench(self, state: HandleState) -> np.ndarray:
        return np.r_[-self.damping * state.linear_velocity, -self.rotational_damping * state.angular_velocity]


@dataclass
class VirtualTrocar(Environment):
    """A virtual remote centre: the shaft line is pulled through ``point`` by a spring-damper
    acting at the closest point of the shaft (the wrench is transported to the handle)."""

    point: np.ndarray
    stiffness: float = 500.0
    damping: float = 2.0

    def __post_init__(self):
        self.point = _vec3(self.point)

    def wrench(self, state: HandleState) -> np.ndarray:
        s = state.shaft_axis
        p = state.position
        r = p + s * float((self.point - p) @ s)  # closest point of the shaft line
        err = self.point - r
        v_r = state.linear_velocity + np.cross(state.angular_velocity, r - p)
        v_perp = v_r - s * float(v_r @ s)
        f = self.stiffness * err - self.damping * v_perp
        return np.r_[f, np.cross(r - p, f)]
