"""A simulated nHH behind the driver protocol: constrained dynamics, a hand, encoders, an IMU.

:class:`SimulatedDevice` integrates the device's closed-chain dynamics one cycle per
:meth:`~SimulatedDevice.write` (the currents are held over the cycle, as a drive does), with the
motor torques through the transmission and the hand's force on the handle. :meth:`read` returns
what the hardware would: quantised encoder counts, an IMU measurement of the shaft and the clock.
Faults can be injected: frozen encoders, a hand letting go. A homing fixture can hold the
device still for the first cycles (``held_until``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..closed_chain import Integrator, check_initial_state
from ..errors import InputError
from ..model import Device
from .driver import Reading
from .drives import MotorDrive
from .encoders import Encoders
from .imu import SimulatedIMU

__all__ = ["Hand", "SimulatedDevice"]

Array = NDArray[np.float64]


@dataclass
class Hand:
    """A surgeon's hand as a spring-damper on the handle, pulled towards a moving target.

    The target carries a physiological tremor (assumed: ``tremor`` [m] amplitude at 9 Hz along
    (1, 1, 1)/sqrt(3), default 0.1 mm): a real hand is never still to an encoder count.

    Parameters
    ----------
    target : callable
        ``target(t) -> (3,)`` the hand's aim [m] (base frame) at time ``t`` [s].
    stiffness : float
        [N/m].
    damping : float
        [N s/m].
    release_time : float
        From this time on [s] the hand has let go (no force).
    tremor : float
        Amplitude [m] of the tremor.
    """

    target: Callable[[float], Array]
    stiffness: float = 200.0
    damping: float = 10.0
    release_time: float = float("inf")
    tremor: float = 1e-4

    def force(self, t: float, position: Array, velocity: Array) -> Array:
        """The force (3,) [N] of the hand on the handle."""
        if t >= self.release_time:
            return np.zeros(3)
        aim = np.asarray(self.target(t)) + self.tremor * math.sin(2 * math.pi * 9.0 * t) / math.sqrt(3.0)
        return self.stiffness * (aim - position) - self.damping * velocity


class SimulatedDevice:
    """The nHH in simulation, as a :class:`~nhh_pin.hardware.Driver`.

    Parameters
    ----------
    device : Device
        The model.
    q0 : numpy.ndarray
        Initial configuration (assembled), at rest.
    dt : float
        The cycle [s]: each :meth:`write` advances the simulation by ``dt``.
    encoders : Encoders, optional
        Default: 4096 counts per motor revolution, calibrated at ``q0``.
    drive : MotorDrive, optional
        Default :class:`MotorDrive`.
    imu : SimulatedIMU, optional
        The IMU (None: no IMU).
    hand : Hand, optional
        The hand (None: nobody holds the handle).
    held_until : float
        Until this time [s] a fixture holds the device at ``q0`` (homing): :meth:`write` advances
        the clock but not the motion.
    """

    def __init__(self, device: Device, q0: ArrayLike, dt: float = 1e-3, encoders: Encoders | None = None,
                 drive: MotorDrive | None = None, imu: SimulatedIMU | None = None, hand: Hand | None = None,
                 held_until: float = 0.0) -> None:
        self.device = device
        self.q, self.v = check_initial_state(device.chain, np.asarray(q0, dtype=float), np.zeros(device.model.nv))
        self.dt = float(dt)
        self.t = 0.0
        self.encoders = encoders or Encoders.for_device(device).calibrated(np.zeros(4), device.actuated(self.q))
        self.drive = drive or MotorDrive()
        self.imu = imu
        self.hand = hand
        self._integrator = Integrator(device.dynamics)
        self._frozen: NDArray[np.int64] | None = None
        self.freeze_time = float("inf")
        self._frozen_joints = np.arange(4)
        self.held_until = float(held_until)
        self.log: list[tuple[float, Array, Array]] = []  # (t, q, motor torques) per cycle

    def freeze_encoders(self, at: float, joints: tuple[int, ...] = (0, 1, 2, 3)) -> None:
        """From time ``at`` [s] on, the encoders of ``joints`` (0-3) report the counts they read then (a fault)."""
        if not joints or any(isinstance(j, bool) or j not in (0, 1, 2, 3) for j in joints):
            raise InputError(f"joints: expected indices among 0, 1, 2, 3, got {joints!r}")
        self.freeze_time = float(at)
        self._frozen_joints = np.array(sorted(set(joints)))

    def read(self) -> Reading:
        """Quantised counts, the IMU's measurement of the shaft (or None) and the time stamp."""
        counts = self.encoders.to_counts(self.device.actuated(self.q))
        if self.t >= self.freeze_time:
            if self._frozen is None:
                self._frozen = counts.copy()
            counts[self._frozen_joints] = self._frozen[self._frozen_joints]
        imu = None
        if self.imu is not None:
            imu = self.imu.measure(self.device.kinematics.shaft_rotation(self.q))
        return Reading(counts.copy(), imu, self.t)

    def write(self, currents: ArrayLike) -> None:
        """Apply ``currents`` [A] over one cycle and advance the simulation by ``dt``."""
        dev = self.device
        tau_m = self.drive.torques(currents)
        efforts = dev.transmission.ratios * tau_m
        if self.hand is not None:
            terms = dev.terms(self.q, check_closure=False, gravity=False)
            twist = terms.J_h @ self.v[dev.actuated_idx]
            f = self.hand.force(self.t, terms.placement.translation, twist[:3])
            efforts = efforts + terms.J_h[:3].T @ f
        self.log.append((self.t, self.q.copy(), tau_m))
        if self.t < self.held_until:  # in the fixture: at rest whatever the efforts
            self.v = np.zeros_like(self.v)
        else:
            self.q, self.v = self._integrator.step(self.q, self.v, efforts, self.dt)
        self.t += self.dt

    def handle_position(self) -> Array:
        """The true handle position (3,) [m]."""
        return self.device.pose(self.q, check_closure=False).placement.translation
