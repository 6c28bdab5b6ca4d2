"""One cycle of the haptic loop as deployed: counts and IMU in through the driver, currents out."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..control import HapticLoop
from ..errors import InputError
from .driver import Driver
from .drives import MotorDrive
from .encoders import Encoders
from .homing import calibrate_at_home

__all__ = ["DeployedLoop"]


class DeployedLoop:
    """A :class:`~nhh_pin.HapticLoop` between a :class:`Driver`, its encoders and its drives.

    Parameters
    ----------
    loop : HapticLoop
        The controller (started, or homed through the IMU).
    encoders : Encoders
        Counts -> joint values (calibrated).
    drive : MotorDrive
        Torques -> currents.
    """

    def __init__(self, loop: HapticLoop, encoders: Encoders, drive: MotorDrive) -> None:
        self.loop = loop
        self.encoders = encoders
        self.drive = drive

    def home(self, driver: Driver, samples: int = 100, max_spread: int = 2) -> Encoders:
        """Homing (:mod:`nhh_pin.hardware.homing`): calibrate the encoders at the mechanical home, start the loop there.

        The device must be held still at :attr:`nhh_pin.Design.home_pose` for ``samples`` cycles.
        Returns the calibrated encoders (also kept in :attr:`encoders`).

        Raises
        ------
        HomingError
            The device moved, was not at its home (IMU), or a reading was unusable.
        """
        self.encoders = calibrate_at_home(driver, self.encoders, self.loop.device, samples, max_spread)
        self.loop.start(self.loop.device.home())
        return self.encoders

    def cycle(self, driver: Driver) -> NDArray[np.float64]:
        """Read, step the loop, write the currents; returns the motor torques [N m].

        Never raises for bad readings: they are the loop's faults.
        """
        reading = driver.read()
        try:
            qa = self.encoders.to_joint(reading.counts)
        except InputError:
            qa = np.full(4, np.nan)
        tau = self.loop.step(qa, reading.t, reading.imu)
        driver.write(self.drive.currents(tau))
        return tau
