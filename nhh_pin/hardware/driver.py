"""The driver protocol between the haptic loop and the device, and a scripted mock."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..control.safety import DriveFault
from ..errors import NhhError

__all__ = ["Driver", "MockDriver", "Reading", "ReplayDriver", "drive_status"]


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
    drive : DriveFault or None
        What the driver reports with the sample: None when every drive is operational and every frame
        arrived in time, else the fault (:class:`~nhh_pin.control.safety.DriveFault`: a drive fault, a
        lost heartbeat, a late or missing PDO, a malformed frame, a bus error), which stops the motors.
    """

    counts: NDArray[np.int64]
    imu: object
    t: float
    drive: DriveFault | None = None


def drive_status(reading: tuple[object, ...]) -> object:
    """A sample's :attr:`Reading.drive`, or None for a driver's own three-field sample type."""
    return reading[3] if len(reading) > 3 else None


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


class ReplayDriver:
    """Recorded encoder counts played back one per :meth:`read`, stamped with a clock (a light device for timing).

    What a real driver costs is a bus transfer, not a simulation: this one returns the next
    recorded sample (cycling at the end) with the time stamp ``clock() - t0`` [s] of the read,
    and keeps the commanded currents [A] in a preallocated ring buffer.

    Parameters
    ----------
    counts : array_like
        (n, 4) integer encoder counts, one row per cycle.
    clock : callable
        The time stamp source [s] (default ``time.perf_counter``).
    imu : sequence, optional
        One IMU measurement per row (None: no IMU).
    drive : sequence, optional
        One drive status per row (:attr:`Reading.drive`: None or a fault; None: none reported).
    """

    def __init__(self, counts: ArrayLike, clock: Callable[[], float] = time.perf_counter,
                 imu: list[object] | None = None, drive: list[DriveFault | None] | None = None) -> None:
        c = np.asarray(counts)
        if c.ndim != 2 or c.shape[1] != 4 or c.shape[0] < 1 or not np.issubdtype(c.dtype, np.integer):
            raise NhhError(f"ReplayDriver: expected (n, 4) integer counts, got an array of shape {c.shape} ({c.dtype})")
        if imu is not None and len(imu) != c.shape[0]:
            raise NhhError(f"ReplayDriver: {len(imu)} IMU samples for {c.shape[0]} count rows")
        if drive is not None and len(drive) != c.shape[0]:
            raise NhhError(f"ReplayDriver: {len(drive)} drive statuses for {c.shape[0]} count rows")
        self.drive = drive
        self.counts = c.astype(np.int64)
        self.imu = imu
        self.clock = clock
        self.t0 = clock()
        self.reads = 0
        self.writes = 0
        #: the last ``n`` current commands [A] (row ``k % n`` for the ``k``-th write)
        self.currents = np.zeros((c.shape[0], 4))

    def read(self) -> Reading:
        """The next recorded sample, stamped now."""
        k = self.reads % self.counts.shape[0]
        self.reads += 1
        return Reading(self.counts[k], None if self.imu is None else self.imu[k], self.clock() - self.t0,
                       None if self.drive is None else self.drive[k])

    def write(self, currents: ArrayLike) -> None:
        """Keep a current command [A]."""
        self.currents[self.writes % self.currents.shape[0]] = currents
        self.writes += 1

    @property
    def last(self) -> NDArray[np.float64]:
        """The last current command [A] (zeros before the first)."""
        if not self.writes:
            return np.zeros(4)
        return self.currents[(self.writes - 1) % self.currents.shape[0]].copy()
