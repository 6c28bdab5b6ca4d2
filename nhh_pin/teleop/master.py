"""The master side: the nHH's haptic loop rendering the slave's contact force, and the simulated
surgeon's hand. Every construction of the master's :class:`nhh_pin.HapticLoop` goes through
:func:`start_master_loop`."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .. import HandleState, HapticLoop, SafetySettings
from ..environments import Environment
from .mapping import TeleopMapping
from .passivity import PassivityController


def start_master_loop(device, environment: Environment, q0, safety: SafetySettings | None = None) -> HapticLoop:
    """Build the master's haptic loop for ``environment`` and start it at the tree configuration
    ``q0`` (the loop's ``start(q0=...)`` where it has one: a loop without an established pose
    renders nothing)."""
    loop = HapticLoop(device, environment, safety)
    if hasattr(loop, "start"):
        loop.start(q0=q0)
    return loop


class TeleopFeedback(Environment):
    """The wrench [N, N m] (LOCAL_WORLD_ALIGNED at the handle, on the hand) that the master renders:
    the slave's tip force (:attr:`tip_force` (3,) [N], slave world, as received over the delayed
    channel) through :meth:`TeleopMapping.master_wrench`, then the passivity controller. Nothing
    while :attr:`active` is False (clutch pressed). :attr:`requested` keeps the mapped wrench
    before the passivity controller."""

    def __init__(self, mapping: TeleopMapping, passivity: PassivityController):
        self.mapping, self.passivity = mapping, passivity
        self.tip_force = np.zeros(3)
        self.active = True
        self.requested = np.zeros(6)
        self.target = None  # the mapping's slave target at this cycle's master pose (None if not computed)
        self._twist = np.zeros(6)

    def wrench(self, state: HandleState) -> np.ndarray:
        s = state.shaft_axis
        if self.active and self.mapping.engaged:
            R, T = state.rotation, float(state.position @ s)
            self.target = self.mapping.target(R, T)
            F = self.mapping.master_wrench(self.tip_force, R, T, target=self.target)
        else:
            self.target = None
            F = np.zeros(6)
        self.requested = F
        tw = self._twist
        tw[:3], tw[3:] = state.linear_velocity, state.angular_velocity
        return self.passivity.filter(F, tw)


@dataclass(frozen=True)
class HandModel:
    """The simulated surgeon's hand on the handle: a spring-damper to a target handle position
    (``stiffness`` [N/m], ``damping`` [N s/m]) and a torsional one about the shaft to the target
    self-rotation (``torsion_stiffness`` [N m/rad], ``torsion_damping`` [N m s/rad])."""

    stiffness: float = 200.0
    damping: float = 10.0
    torsion_stiffness: float = 0.5
    torsion_damping: float = 0.01

    def wrench(self, position, rotation, velocity, angular_velocity, target_position, target_rotation) -> np.ndarray:
        """Wrench (6,) [N, N m] of the hand on the handle (base frame, at the handle)."""
        s = rotation[:, 2]
        f = self.stiffness * (target_position - position) - self.damping * velocity
        tw = float(s @ pin.log3(target_rotation @ rotation.T))
        m = (self.torsion_stiffness * tw - self.torsion_damping * float(angular_velocity @ s)) * s
        return np.r_[f, m]


def tilt_torsion_rotation(psi: float, theta: float, phi: float) -> np.ndarray:
    """The handle rotation ``Rz(psi) Rx(theta) Rz(phi - psi)`` of the task pose (README conventions)."""
    def rz(a):
        c, s = math.cos(a), math.sin(a)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    c, s = math.cos(theta), math.sin(theta)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    return rz(psi) @ rx @ rz(phi - psi)
