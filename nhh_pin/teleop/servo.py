"""The slave's joint servo: each joint follows its position command as a first-order system."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError

__all__ = ["FirstOrderServo"]

Vector = NDArray[np.float64]


class FirstOrderServo:
    """Joint position servo ``q_dot = (q_cmd - q) / tau``, integrated exactly over each cycle.

    With the command held over the cycle ``dt`` (zero-order hold) the exact step is
    ``q += (1 - exp(-dt / tau)) (q_cmd - q)``. The state is a convex combination of past commands,
    so it stays within any box (joint limits) the commands respect.

    Parameters
    ----------
    q0 : array_like
        Initial joint positions [rad] (or [m] for prismatic joints).
    tau : float
        Time constant [s] (default 5 ms: a 32 Hz joint position bandwidth).
    dt : float
        The cycle [s].

    Attributes
    ----------
    q : numpy.ndarray
        Joint positions after the last step.
    v : numpy.ndarray
        Mean joint velocity over the last cycle [rad/s].
    """

    def __init__(self, q0: ArrayLike, tau: float = 0.005, dt: float = 1e-3) -> None:
        for name, v in (("tau", tau), ("dt", dt)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"FirstOrderServo.{name}: expected a positive time [s], got {v!r}")
        self.tau, self.dt = float(tau), float(dt)
        self.alpha = 1.0 - math.exp(-self.dt / self.tau)
        self.q: Vector = np.array(q0, dtype=float)
        self.v: Vector = np.zeros_like(self.q)

    def step(self, q_cmd: ArrayLike) -> Vector:
        """Advance one cycle towards the command ``q_cmd``; return the joint positions."""
        dq = self.alpha * (np.asarray(q_cmd, dtype=float) - self.q)
        self.q = self.q + dq
        self.v = dq / self.dt
        return self.q
