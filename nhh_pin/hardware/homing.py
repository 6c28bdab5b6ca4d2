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
from .driver import Driver, drive_status
from .encoders import Encoders

__all__ = ["calibrate_at_home"]


def calibrate_at_home(driver: Driver, encoders: Encoders, device: Device, samples: int = 100, max_spread: int = 2,
                      imu_tolerance: float = math.radians(5.0)) -> Encoders:
    """The ``encoders`` calibrated at the mechanical home from ``samples`` readings (module docstring).

    The motors must already be at zero torque (:meth:`DeployedLoop.home
    <nhh_pin.hardware.DeployedLoop.home>` ramps them down first): zero currents are written after
    every reading.

    Parameters
    ----------
    driver : Driver
        Read ``samples`` times; zero currents [A] are written after each read.
    encoders : Encoders
        Counts-per-revolution, ratios and directions of the device (offsets not yet known).
    device : Device
        The model; its :meth:`~nhh_pin.Device.home` gives the joint values at the home.
    samples : int
        Readings (>= 2) whose median counts give the offsets.
    max_spread : int
        Largest allowed change of a count over the readings [counts]: the device must be still.
    imu_tolerance : float
        Largest angle [rad] between the IMU's measurement and the home: the whole rotation when
        the IMU gives one (a device rolled about the shaft is refused), the shaft axis otherwise.

    Returns
    -------
    Encoders
        Calibrated: ``to_joint`` of the home counts gives the home's actuated values.

    Raises
    ------
    HomingError
        A reading is not 4 integer counts, its time stamp does not advance (a stale sample), it came
        with a drive or bus fault (:attr:`Reading.drive`), the device moved, or the IMU says it is not at home.
    InputError
        A bad argument (``driver`` not a :class:`Driver`, ``samples``, ``max_spread`` or
        ``imu_tolerance`` out of range).
    """
    if not isinstance(driver, Driver):
        raise InputError(f"driver: expected a Driver (read() and write(currents)), got {type(driver).__name__}")
    if not isinstance(encoders, Encoders):
        raise InputError(f"encoders: expected Encoders, got {type(encoders).__name__}")
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 2:
        raise InputError(f"samples: expected an integer >= 2, got {samples!r}")
    if isinstance(max_spread, bool) or not isinstance(max_spread, int) or max_spread < 0:
        raise InputError(f"max_spread: expected an integer >= 0 [counts], got {max_spread!r}")
    if not (isinstance(imu_tolerance, (int, float)) and not isinstance(imu_tolerance, bool)
            and math.isfinite(imu_tolerance) and 0 < imu_tolerance < math.pi):
        raise InputError(f"imu_tolerance: expected an angle in (0, pi) [rad], got {imu_tolerance!r}")
    q_home = device.home()
    R_home = device.kinematics.shaft_rotation(q_home)
    counts: list[NDArray[np.float64]] = []
    t_last = -math.inf
    for k in range(samples):
        reading = driver.read()
        driver.write(np.zeros(4))
        drive = drive_status(reading)
        if drive is not None:  # counts that came with a drive or bus fault may be stale: never calibrated on
            raise HomingError(f"reading {k}: the driver reports {getattr(drive, 'kind', drive)} "
                              f"({getattr(drive, 'message', '')}): no homing on these counts")
        try:
            raw = np.asarray(reading.counts)
            c = raw.astype(float).reshape(-1)
            t = float(reading.t)
        except Exception as exc:  # noqa: BLE001 - whatever the driver returns, a HomingError
            raise HomingError(f"reading {k}: expected 4 integer counts and a time stamp ({type(exc).__name__}: "
                              f"{exc})") from None
        if (raw.dtype.kind not in "iuf" or c.shape != (4,) or not np.all(np.isfinite(c))
                or not np.array_equal(c, np.round(c))):
            raise HomingError(f"reading {k}: expected 4 integer encoder counts, got {reading.counts!r}")
        if not (math.isfinite(t) and t > t_last):
            raise HomingError(f"reading {k}: time stamp {t!r} does not advance from {t_last!r}: a stale sample")
        t_last = t
        counts.append(c)
        if reading.imu is not None:
            try:
                measured = parse_shaft_orientation(reading.imu, tolerance=1e-3)
            except InputError as exc:
                raise HomingError(f"reading {k}: the IMU's measurement is unusable ({exc})") from None
            angle = measured.angle_to(R_home)
            what = "the shaft" if measured.rotation is None else "the shaft's orientation (with its roll)"
            if not angle <= imu_tolerance:
                raise HomingError(f"the IMU says {what} is {math.degrees(angle):.1f} deg from the home "
                                  f"(tolerance {math.degrees(imu_tolerance):.1f} deg): is the device at its home?")
    C = np.array(counts)
    spread = C.max(axis=0) - C.min(axis=0)
    if np.any(spread > max_spread):
        raise HomingError(f"the device moved during homing: counts changed by {spread.astype(int).tolist()} "
                          f"(at most {max_spread} allowed); hold it still at the home and try again")
    return encoders.calibrated(np.median(C, axis=0), device.actuated(q_home))
