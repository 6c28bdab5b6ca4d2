"""A simulated IMU on the serial part of the nHH: the shaft orientation with white noise and a bias.

The model (assumptions, stated): the IMU's orientation output, expressed in the base frame after
its alignment at homing, is ``R_meas = R_bias Exp(n) R_shaft``, with a constant bias rotation
``R_bias`` of angle ``bias`` about a fixed random axis (a residual alignment and drift error) and a
white-noise rotation vector ``n`` whose total angle has the RMS ``noise_rms`` (``noise_rms / sqrt(3)``
per axis). Defaults 1 deg of bias and 0.5 deg RMS of noise: a consumer-grade 9-axis IMU with
sensor fusion, at rest or in slow motion.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..errors import InputError

__all__ = ["SimulatedIMU"]

Array = NDArray[np.float64]
Output = Literal["rotation", "quaternion", "axis"]


class SimulatedIMU:
    """Noisy, biased measurements of the shaft orientation (module docstring).

    Parameters
    ----------
    noise_rms : float
        RMS of the total noise angle [rad] (default 0.5 deg).
    bias : float
        Angle of the constant bias rotation [rad] (default 1 deg).
    output : {"rotation", "quaternion", "axis"}
        What :meth:`measure` returns: a rotation matrix (3, 3), a unit quaternion ``(w, x, y, z)``
        or the unit shaft axis (3,).
    seed : int, optional
        Seed of the noise and of the bias axis.
    """

    def __init__(self, noise_rms: float = math.radians(0.5), bias: float = math.radians(1.0),
                 output: Output = "rotation", seed: int | None = None) -> None:
        for name, v in (("noise_rms", noise_rms), ("bias", bias)):
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0):
                raise InputError(f"SimulatedIMU.{name}: expected a finite angle >= 0 [rad], got {v!r}")
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))):
            raise InputError(f"SimulatedIMU.seed: expected an integer or None, got {seed!r}")
        if output not in ("rotation", "quaternion", "axis"):
            raise InputError(f"SimulatedIMU.output: expected 'rotation', 'quaternion' or 'axis', got {output!r}")
        self.noise_rms = float(noise_rms)
        self.bias = float(bias)
        self.output = output
        self.rng = np.random.default_rng(seed)
        axis = self.rng.normal(size=3)
        self.bias_rotation = pin.exp3(axis / np.linalg.norm(axis) * self.bias)

    def measure_rotation(self, R_shaft: Array) -> Array:
        """A noisy, biased rotation (3, 3) of the true shaft orientation ``R_shaft``."""
        n = self.rng.normal(0.0, self.noise_rms / math.sqrt(3.0), 3)
        return self.bias_rotation @ pin.exp3(n) @ np.asarray(R_shaft, dtype=float)

    def measure(self, R_shaft: Array) -> Array:
        """A measurement of ``R_shaft`` in the configured ``output`` form."""
        R = self.measure_rotation(R_shaft)
        if self.output == "rotation":
            return R
        if self.output == "axis":
            return R[:, 2].copy()
        q = pin.Quaternion(R)
        return np.array([q.w, q.x, q.y, q.z])
