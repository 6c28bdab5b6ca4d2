"""The slave's joint servo: each joint follows its position command as a first-order system."""

from __future__ import annotations

import math

import numpy as np

from .. import InputError


class FirstOrderServo:
    """``q_dot = (q_cmd - q) / tau`` integrated exactly over each cycle ``dt`` [s] with the command
    held (zero-order hold): ``q += (1 - exp(-dt / tau)) (q_cmd - q)``. ``tau`` [s] is the time
    constant (default 5 ms: a 32 Hz joint position bandwidth). The state is a convex combination of
    past commands, so it stays within any box (joint limits) the commands respect."""

    def __init__(self, q0, tau: float = 0.005, dt: float = 1e-3):
        for name, v in (("tau", tau), ("dt", dt)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"FirstOrderServo.{name}: expected a positive time [s], got {v!r}")
        self.tau, self.dt = float(tau), float(dt)
        self.alpha = 1.0 - math.exp(-self.dt / self.tau)
        self.q = np.array(q0, dtype=float)
        self.v = np.zeros_like(self.q)

    def step(self, q_cmd) -> np.ndarray:
        """Advance one cycle towards ``q_cmd``; return the joint positions [rad] (``self.v`` holds the
        mean joint velocity of the cycle [rad/s])."""
        dq = self.alpha * (np.asarray(q_cmd, dtype=float) - self.q)
        self.q = self.q + dq
        self.v = dq / self.dt
        return self.q
