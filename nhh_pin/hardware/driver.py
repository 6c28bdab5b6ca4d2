"""The driver protocol between the haptic loop and the device, and a scripted mock."""

from __future__ import annotations

from collections.abc import Iterable
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import NhhError

__all__ = ["Driver", "MockDriver", "Reading"]


class Reading(NamedTuple):
    """One sample of the device.

    Attributes
    ----------
    counts : numpy.ndarray
        Encoder counts (4,) of the motors (integers).
    imu : object or None
        The IMU's shaft orientation (rotation (3, 3), quaternion ``(w, x, y, z)`` or unit axis), base
        frame, or None without an IMU.
    t : float
        Time stamp [s] of the sample (the device's clock).
    """

    counts: NDArray[np.int64]
    imu: object
    t: float


@runtime_checkable
class Driver(Protocol):
    """What a device offers the loop: a sample and a current command, every cycle."""

    def read(self) -> Reading:
        """The latest sample of the encoders, the IMU and the clock."""
        ...

    def write(self, currents: NDArray[np.float64]) -> None:
        """Command the four motor currents [A]."""
        ...


class MockDriver:
    """Scripted readings (one per :meth:`read`) and the recorded current commands.

    Parameters
    ----------
    readings : iterable of Reading
        What :meth:`read` returns, in order.
    """

    def __init__(self, readings: Iterable[Reading]) -> None:
        self._readings = iter(readings)
        self.written: list[NDArray[np.float64]] = []

    def read(self) -> Reading:
        """The next scripted reading.

        Raises
        ------
        NhhError
            The script is exhausted.
        """
        try:
            return next(self._readings)
        except StopIteration:
            raise NhhError("MockDriver: no more scripted readings") from None

    def write(self, currents: ArrayLike) -> None:
        """Record a current command [A]."""
        self.written.append(np.array(currents, dtype=float))
