"""Homing: calibrate the encoder offsets with the device held at its mechanical home.

The procedure (the README's "Start-up and sensing"):

1. hold the handle at the design's mechanical home (:attr:`nhh_pin.Design.home_pose`: upright on
   the cone axis, no self-rotation, the translation at the lower end of its stroke), in the homing
   fixture or against the mechanical stops, motors off;
2. :func:`calibrate_at_home` reads ``samples`` cycles through the driver (writing zero currents),
   checks that no count moved by more than ``max_spread`` and, when the driver has an IMU, that the
   shaft is within ``imu_tolerance`` of the home axis; the offsets are the median counts;
3. start the loop there (:meth:`nhh_pin.HapticLoop.start` at :meth:`nhh_pin.Device.home`); from
   then on the pose tracker follows the device (and the IMU re-establishes the assembly mode after
   singular stretches).

:meth:`DeployedLoop.home <nhh_pin.hardware.DeployedLoop.home>` does steps 2 and 3.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ..errors import HomingError, InputError
from ..kinematics import parse_shaft_orientation
from ..model import Device
from .driver import Driver
from .encoders import Encoders

__all__ = ["calibrate_at_home"]


def calibrate_at_home(driver: Driver, encoders: Encoders, device: Device, samples: int = 100, max_spread: int = 2,
                      imu_tolerance: float = math.radians(5.0)) -> Encoders:
    """The ``encoders`` calibrated at the mechanical home from ``samples`` readings (module docstring).

    Parameters
    ----------
    driver : Driver
        Read ``samples`` times; zero currents [A] are written after each read.
    encoders : Encoders
        Counts-per-revolution, ratios and directions of the device (offsets not yet known).
    device : Device
        The model; its :meth:`~nhh_pin.Device.home` gives the joint values at the home.
    samples : int
        Readings averaged (median) (>= 1).
    max_spread : int
        Largest allowed change of a count over the readings [counts]: the device must be still.
    imu_tolerance : float
        Largest angle [rad] between the IMU's shaft axis and the home axis (when there is an IMU).

    Returns
    -------
    Encoders
        Calibrated: ``to_joint`` of the home counts gives the home's actuated values.

    Raises
    ------
    HomingError
        A reading is not 4 finite counts, the device moved, or the IMU says it is not at home.
    InputError
        ``samples`` or ``max_spread`` out of range.
    """
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise InputError(f"samples: expected an integer >= 1, got {samples!r}")
    if isinstance(max_spread, bool) or not isinstance(max_spread, int) or max_spread < 0:
        raise InputError(f"max_spread: expected an integer >= 0 [counts], got {max_spread!r}")
    q_home = device.home()
    home_axis = device.kinematics.shaft_rotation(q_home)[:, 2]
    counts: list[NDArray[np.float64]] = []
    for k in range(samples):
        reading = driver.read()
        driver.write(np.zeros(4))
        c = np.asarray(reading.counts, dtype=float).reshape(-1)
        if c.shape != (4,) or not np.all(np.isfinite(c)):
            raise HomingError(f"reading {k}: expected 4 finite encoder counts, got {reading.counts!r}")
        counts.append(c)
        if reading.imu is not None:
            try:
                axis = parse_shaft_orientation(reading.imu, tolerance=1e-3).axis
            except InputError as exc:
                raise HomingError(f"reading {k}: the IMU's measurement is unusable ({exc})") from None
            angle = math.acos(float(np.clip(axis @ home_axis, -1.0, 1.0)))
            if angle > imu_tolerance:
                raise HomingError(f"the IMU says the shaft is {math.degrees(angle):.1f} deg from the home axis "
                                  f"(tolerance {math.degrees(imu_tolerance):.1f} deg): is the device at its home?")
    C = np.array(counts)
    spread = C.max(axis=0) - C.min(axis=0)
    if np.any(spread > max_spread):
        raise HomingError(f"the device moved during homing: counts changed by {spread.astype(int).tolist()} "
                          f"(at most {max_spread} allowed); hold it still at the home and try again")
    return encoders.calibrated(np.median(C, axis=0), device.actuated(q_home))
