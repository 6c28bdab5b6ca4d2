"""Signal filters for the per-cycle code (pure: state in, state out, units documented)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from .laws import filter_gain, low_pass_into

__all__ = ["LowPassFilter"]

Vector = NDArray[np.float64]


class LowPassFilter:
    """First-order low-pass filter ``y += a (x - y)`` with ``a = 1 - exp(-2 pi f_c dt)``.

    The discrete form of ``tau dy/dt = x - y`` with ``tau = 1 / (2 pi f_c)``, exact for a
    piecewise-constant input: after a step of the input the output reaches
    ``1 - exp(-2 pi f_c t)`` of it at the sample times, whatever the sampling.

    Parameters
    ----------
    cutoff : float
        Cutoff frequency ``f_c`` [Hz] (> 0).
    size : int
        Length of the filtered vector.
    """

    def __init__(self, cutoff: float, size: int) -> None:
        if not (isinstance(cutoff, (int, float)) and math.isfinite(cutoff) and cutoff > 0):
            raise InputError(f"cutoff: expected a positive frequency [Hz], got {cutoff!r}")
        self.cutoff = float(cutoff)
        self.value: Vector = np.zeros(size)

    def gain(self, dt: float) -> float:
        """The update gain ``a`` for a sample period ``dt`` [s] (:func:`~nhh_pin.control.laws.filter_gain`)."""
        return float(filter_gain(self.cutoff, float(dt)))

    def update(self, x: Vector, dt: float) -> Vector:
        """Feed the sample ``x`` taken ``dt`` [s] after the previous one; returns the filtered value (a view).

        :func:`~nhh_pin.control.laws.low_pass_into`, the law the haptic loop's rate filters run.
        """
        low_pass_into(self.value, np.ascontiguousarray(x, dtype=np.float64), self.gain(dt))
        return self.value

    def reset(self, value: Vector | None = None) -> None:
        """Set the output to ``value`` (default zeros)."""
        self.value[:] = 0.0 if value is None else value
