"""One cycle of the haptic loop (or of position control) as deployed: counts and IMU in through the driver, currents out."""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..control import Watchdog
from ..errors import HomingError, InputError
from ..model import Device
from .driver import Driver, drive_status
from .drives import MotorDrive
from .encoders import Encoders
from .homing import calibrate_at_home

__all__ = ["CycleLoop", "DeployedLoop"]

#: Cycles allowed to ramp the motors down before homing (the largest command / the slew limit is ~10).
_RAMP_DOWN_CYCLES = 1000


class CycleLoop(Protocol):
    """What :class:`DeployedLoop` runs: :class:`~nhh_pin.HapticLoop` or :class:`~nhh_pin.control.PositionLoop`."""

    device: Device
    status: str
    watchdog: Watchdog

    @property
    def command(self) -> NDArray[np.float64]:
        """The last motor command (4,) [N m]."""
        ...

    def step(self, encoders: ArrayLike, t: float, imu: object = None, drive: object = None) -> NDArray[np.float64]:
        """Motor torques (4,) [N m] for the readings (4,) [rad x 3, m] at ``t`` [s]; never raises.

        ``drive``: a fault the driver reported (:class:`~nhh_pin.control.DriveFault`), or None.
        """
        ...

    def ramp_down(self) -> NDArray[np.float64]:
        """The next command (4,) [N m] towards zero at the slew limit."""
        ...

    def reset(self) -> None:
        """Forget the pose (or the reference)."""
        ...

    def start(self, q0: ArrayLike | None = None) -> None:
        """Start at the assembled configuration ``q0`` (default: the mechanical home)."""
        ...

    def motors_stopped(self) -> None:
        """The motors were commanded to zero outside the loop."""
        ...


class DeployedLoop:
    """A loop between a :class:`Driver`, its encoders and its drives (:class:`~nhh_pin.HapticLoop`, or position control).

    Parameters
    ----------
    loop : CycleLoop
        The controller (started, or homed through the IMU).
    encoders : Encoders
        Counts -> joint values (calibrated).
    drive : MotorDrive
        Torques -> currents.
    """

    def __init__(self, loop: CycleLoop, encoders: Encoders, drive: MotorDrive) -> None:
        self.loop = loop
        self.encoders = encoders
        self.drive = drive
        #: the session recorder (:class:`~nhh_pin.hardware.recording.SessionRecorder`) given the raw counts and the
        #: currents of each cycle, or None
        self.recorder: Any = None

    def home(self, driver: Driver, samples: int = 100, max_spread: int = 2) -> Encoders:
        """Homing (:mod:`nhh_pin.hardware.homing`): calibrate the encoders at the mechanical home, start the loop there.

        The motor command is first ramped to zero at the loop's slew limit (no torque step), then
        the device must be held still at :attr:`nhh_pin.Design.home_pose` for ``samples`` cycles;
        the loop is reset and started at the home.
        Returns the calibrated encoders (also kept in :attr:`encoders`).

        Homing is an explicit recovery: its reset forgets what the loop latched, a lost pose (the haptic loop),
        a tracking stop or a drive fault (position control; :meth:`~nhh_pin.control.PositionLoop.reset`
        acknowledges it, and it stays in the loop's events). Home once the cause is cleared.

        Raises
        ------
        HomingError
            The device moved, was not at its home (IMU), or a reading was unusable.
        """
        loop = self.loop
        for _ in range(_RAMP_DOWN_CYCLES):  # the motors to zero at the slew limit first: no torque step
            if not np.any(loop.command):
                break
            driver.read()
            driver.write(self.drive.currents(loop.ramp_down()))
        if np.any(loop.command):
            raise HomingError(f"the motor command did not reach zero before homing: {loop.command.tolist()}")
        self.encoders = calibrate_at_home(driver, self.encoders, loop.device, samples, max_spread)
        loop.reset()
        loop.start(loop.device.home())
        return self.encoders

    def motors_stopped(self) -> None:
        """The motors were commanded to zero current outside :meth:`cycle`: the loop's command restarts from zero."""
        self.loop.motors_stopped()

    def cycle(self, driver: Driver) -> NDArray[np.float64]:
        """Read, step the loop, write the currents; returns the motor torques [N m].

        Never raises for bad readings: they are the loop's faults, and so is a fault the driver reports with
        its sample (:attr:`Reading.drive`: zero torque at once).
        """
        reading = driver.read()
        drive = drive_status(reading)
        recorder = self.recorder
        if recorder is not None:
            recorder.deployed_counts(reading.counts)
        if drive is not None:  # the drives or the bus failed: the counts of this sample are not used
            tau = self.loop.step(np.full(4, np.nan), reading.t, None, drive)
        else:
            try:
                qa = self.encoders.to_joint(reading.counts)
            except InputError:
                qa = np.full(4, np.nan)
            tau = self.loop.step(qa, reading.t, reading.imu)
        currents = self.drive.currents(tau)
        driver.write(currents)
        if recorder is not None:
            recorder.deployed_currents(currents)
        return tau
