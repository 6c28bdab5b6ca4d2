"""Time-domain passivity observer and controller (Hannaford and Ryu 2002) at the master port.

The master sees the delayed slave side (communication, slave, tissue) as a one-port that takes
the handle's velocity and returns a wrench. Its observed energy, with the wrench ``F`` the device
applies on the hand and the handle twist ``V`` (both base-frame axes at the handle,
LOCAL_WORLD_ALIGNED),

    E(n) = - sum_{k <= n} F_k . V_k dt        [J]

is what the one-port has absorbed; a passive environment keeps ``E >= 0``. The controller
(**PC**) adds, before the wrench is rendered, a variable damper ``-alpha v`` on the handle's linear
velocity with ``alpha = -E_pred / (|v|^2 dt)`` where ``E_pred = E - F . V dt < 0`` is the energy the
step would leave, so that the step dissipates exactly the energy the delay created (``alpha`` is
capped at ``max_damping`` [N s/m]; the wrench caps of the haptic loop still apply). Disabled, it
only observes.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError

__all__ = ["PassivityController"]

Vector = NDArray[np.float64]


class PassivityController:
    """One-port passivity observer (always) and controller (if ``enabled``).

    Parameters
    ----------
    dt : float
        The cycle [s].
    enabled : bool
        Whether the controller acts (otherwise it only observes).
    max_damping : float
        Cap of the added damping [N s/m].
    min_speed : float
        Below this handle speed [m/s] no damping is added (it would need an unbounded gain).

    Attributes
    ----------
    energy : float
        The observed energy [J] (module docstring).
    damping : float
        The damping added at the last :meth:`filter` [N s/m].
    """

    def __init__(self, dt: float, enabled: bool = True, max_damping: float = 200.0, min_speed: float = 1e-4) -> None:
        for name, v in (("dt", dt), ("max_damping", max_damping), ("min_speed", min_speed)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"PassivityController.{name}: expected a positive finite value, got {v!r}")
        self.dt, self.enabled = float(dt), bool(enabled)
        self.max_damping, self.min_speed = float(max_damping), float(min_speed)
        self.energy = 0.0
        self.damping = 0.0

    def filter(self, wrench: Vector, twist: Vector) -> Vector:
        """The wrench (6,) [N, N m] to request this cycle.

        ``wrench`` plus the controller's damping on the handle's linear velocity ``twist[:3]``
        [m/s] if this step would make the observed energy negative (``twist`` (6,): linear
        [m/s] and angular [rad/s] velocity of the handle, base-frame axes).
        """
        self.damping = 0.0
        if not self.enabled:
            return wrench
        predicted = self.energy - float(wrench @ twist) * self.dt
        v = twist[:3]
        v2 = float(v @ v)
        if predicted >= 0.0 or v2 < self.min_speed**2:
            return wrench
        self.damping = min(-predicted / (v2 * self.dt), self.max_damping)
        out = wrench.copy()
        out[:3] -= self.damping * v
        return out

    def observe(self, applied: Vector, twist: Vector) -> float:
        """Book the energy of the wrench (6,) [N, N m] actually requested this cycle at the handle twist (6,).

        Returns the observed energy [J].
        """
        self.energy -= float(np.asarray(applied) @ np.asarray(twist)) * self.dt
        return self.energy
