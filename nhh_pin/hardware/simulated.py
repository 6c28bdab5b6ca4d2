"""A simulated nHH behind the driver protocol: constrained dynamics, a hand, encoders, an IMU.

:class:`SimulatedDevice` integrates the device's closed-chain dynamics one cycle per
:meth:`~SimulatedDevice.write` (the currents are held over the cycle, as a drive does), with the
motor torques through the transmission and the hand's force on the handle. :meth:`read` returns
what the hardware would: quantised encoder counts, an IMU measurement of the shaft and the clock.
Faults can be injected: frozen encoders, a hand letting go, jammed joints. A homing fixture can
hold the device still for the first cycles (``held_until``). The translation has **end stops** at the ends of
its stroke (``end_stops=True``, the default): inelastic, the joint locked on its stop while the efforts push it
outwards (:mod:`nhh_pin.closed_chain.friction`, step 5). The revolute joints have none: their ranges in the model
are the branch of a full turn the encoders unwrap into, not mechanical limits.

Two plants:

* ``errors=None`` (the exact twin): the plant *is* the controller's model, one RK4 step per cycle
  (:class:`~nhh_pin.closed_chain.Integrator`), the hand's force held over the cycle;
* ``errors=TwinErrors(...)`` (the **realistic twin**): a plant drawn from the stated errors
  (:mod:`nhh_pin.hardware.twin_errors`: inertias, torque constants, friction, encoder offsets,
  current noise and quantum, actuation delay) from ``seed``, integrated in ``substeps`` sub-steps with
  implicit friction (:mod:`nhh_pin.closed_chain.friction`), the hand's force re-evaluated at each.
  Per cycle, :meth:`write` quantises the command to the DAC's quantum, delays it by
  ``delay_cycles``, adds the current loop's error, and applies it through the plant's torque constants.

Either plant can carry a known :class:`~nhh_pin.hardware.payload.Payload` on the handle (``payload=``): a
point mass added to the plant's body that holds the handle frame (the controller's model does not know it).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ..closed_chain import ClosedChain, ClosedChainDynamics, Integrator, check_initial_state
from ..closed_chain.friction import FrictionIntegrator, JointFriction
from ..errors import InputError
from ..model import NHH_CLOSURES, Device
from ..model.urdf import ACTUATED_JOINTS
from ..validation import as_positive, as_vector
from .driver import Reading
from .drives import MotorDrive
from .encoders import Encoders
from .imu import SimulatedIMU
from .payload import Payload
from .twin_errors import TwinDraw, TwinErrors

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
    target_rotation : numpy.ndarray or callable, optional
        An orientation (3, 3) whose self-rotation the hand (or a fixture) holds the handle at, or a function
        ``target_rotation(t) -> (3, 3)`` of the time [s] (a hand that turns the handle); None: it lets the
        handle turn about its shaft.
    rotational_stiffness, rotational_damping : float
        [N m/rad], [N m s/rad] about the shaft axis, towards ``target_rotation``: a torque about the
        shaft only (the shaft's direction follows from the handle's position through the remote centre,
        so holding the position and the self-rotation holds the device's four degrees of freedom).
    """

    target: Callable[[float], Array]
    stiffness: float = 200.0
    damping: float = 10.0
    release_time: float = float("inf")
    tremor: float = 1e-4
    target_rotation: Array | Callable[[float], Array] | None = None
    rotational_stiffness: float = 0.0
    rotational_damping: float = 0.0

    def __post_init__(self) -> None:
        if not callable(self.target):
            raise InputError(f"Hand.target: expected a function of time returning (3,) [m], got {self.target!r}")
        for name in ("stiffness", "damping", "tremor", "rotational_stiffness", "rotational_damping"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0):
                raise InputError(f"Hand.{name}: expected a finite value >= 0, got {v!r}")
        rt = self.release_time
        if not (isinstance(rt, (int, float)) and not isinstance(rt, bool) and not math.isnan(rt)):
            raise InputError(f"Hand.release_time: expected a time [s], got {rt!r}")
        if self.target_rotation is not None and not callable(self.target_rotation):
            self.target_rotation = _rotation(self.target_rotation)
        elif self.target_rotation is not None:
            _rotation(self.target_rotation(0.0))   # a function of time: its value is checked at t = 0 and each call

    def rotation_at(self, t: float) -> Array | None:
        """The orientation (3, 3) the hand holds the handle's self-rotation at, at ``t`` [s] (None: it does not).

        Raises
        ------
        InputError
            A ``target_rotation`` function that returns no rotation matrix.
        """
        R = self.target_rotation
        return _rotation(R(t)) if callable(R) else R

    def torque(self, t: float, rotation: Array, angular_velocity: Array) -> Array:
        """The torque (3,) [N m] of the hand on the handle (base frame), about the shaft (the rotation's z axis).

        Zero without a ``target_rotation``.
        """
        target = None if t >= self.release_time else self.rotation_at(t)
        if target is None:
            return np.zeros(3)
        R = np.asarray(rotation)
        s = R[:, 2]
        err = pin.log3(target @ R.T)  # base-frame rotation error
        w = float(np.asarray(angular_velocity) @ s)
        return s * float(self.rotational_stiffness * (err @ s) - self.rotational_damping * w)

    def force(self, t: float, position: Array, velocity: Array) -> Array:
        """The force (3,) [N] of the hand on the handle."""
        if t >= self.release_time:
            return np.zeros(3)
        aim = np.asarray(self.target(t)) + self.tremor * math.sin(2 * math.pi * 9.0 * t) / math.sqrt(3.0)
        return self.stiffness * (aim - position) - self.damping * velocity


def _rotation(value: object) -> Array:
    """``value`` as a rotation matrix (3, 3), or :class:`InputError`."""
    try:
        R = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        R = np.full(0, np.nan)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)) or np.abs(R.T @ R - np.eye(3)).max() > 1e-9 \
            or np.linalg.det(R) < 0:
        raise InputError(f"Hand.target_rotation: expected a rotation matrix (3, 3), got {value!r}")
    return R


def _check_joints(joints: object) -> None:
    """Raise :class:`InputError` unless ``joints`` is a non-empty tuple or list of actuated indices 0-3."""
    if not (isinstance(joints, (tuple, list)) and joints
            and all(isinstance(j, (int, np.integer)) and not isinstance(j, bool) and 0 <= j <= 3 for j in joints)):
        raise InputError(f"joints: expected a tuple of indices among 0, 1, 2, 3, got {joints!r}")


class SimulatedDevice:
    """The nHH in simulation, as a :class:`~nhh_pin.hardware.Driver` (module docstring).

    Parameters
    ----------
    device : Device
        The controller's model (and, with ``errors=None``, the plant).
    q0 : numpy.ndarray
        Initial configuration (assembled), at rest.
    dt : float
        The cycle [s]: each :meth:`write` advances the simulation by ``dt``.
    encoders : Encoders, optional
        Default: 4096 counts per motor revolution, calibrated at ``q0``.
    drive : MotorDrive, optional
        The drives as the controller knows them (default :class:`MotorDrive`); the twin's motors
        have its torque constants scaled by the drawn errors.
    imu : SimulatedIMU or bool, optional
        The IMU; True: one with the twin's stated bias, noise and mounting error (those of
        ``TwinErrors()`` without ``errors``), seeded from ``seed`` (its own stream: the current noise does
        not change with it);
        a SimulatedIMU is used as given (its own bias and noise); None or False: no IMU.
    hand : Hand, optional
        The hand (None: nobody holds the handle).
    held_until : float
        Until this time [s] a fixture holds the device at ``q0`` (homing): :meth:`write` advances
        the clock but not the motion.
    errors : TwinErrors, optional
        The realistic twin's stated errors (None: the exact twin).
    seed : int, optional
        Seed of the twin's draw and noises.
    substeps : int
        Sub-steps per cycle of the realistic twin's integration (default 4: 0.25 ms at 1 kHz).
    payload : Payload, optional
        A known mass on the handle, carried by the plant (module docstring; None: none).
    end_stops : bool
        The translation's end stops at its stroke's ends (module docstring; False: none, the handle may leave
        the stroke).

    Attributes
    ----------
    twin : TwinDraw or None
        The drawn errors (None for the exact twin).
    plant : ClosedChainDynamics
        The plant's dynamics (the model's own for the exact twin).
    plant_drive : MotorDrive
        The motors as they are.
    hand_force, hand_torque : numpy.ndarray
        The hand's (or fixture's) force (3,) [N] and torque (3,) [N m] on the handle, base frame, at the
        last sub-step.
    """

    def __init__(self, device: Device, q0: ArrayLike, dt: float = 1e-3, encoders: Encoders | None = None,
                 drive: MotorDrive | None = None, imu: SimulatedIMU | bool | None = None, hand: Hand | None = None,
                 held_until: float = 0.0, errors: TwinErrors | None = None, seed: int | None = None,
                 substeps: int = 4, payload: Payload | None = None, end_stops: bool = True) -> None:
        if not isinstance(device, Device):
            raise InputError(f"device: expected an nhh_pin.Device, got {type(device).__name__}")
        if errors is not None and not isinstance(errors, TwinErrors):
            raise InputError(f"errors: expected TwinErrors or None, got {type(errors).__name__}")
        dt = as_positive(dt, "dt", "s")
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0):
            raise InputError(f"seed: expected an integer >= 0 or None, got {seed!r}")
        if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
            raise InputError(f"substeps: expected an integer >= 1, got {substeps!r}")
        if not (isinstance(held_until, (int, float)) and not isinstance(held_until, bool) and not math.isnan(held_until)):
            raise InputError(f"held_until: expected a time [s], got {held_until!r}")
        if hand is not None and not isinstance(hand, Hand):
            raise InputError(f"hand: expected a Hand or None, got {type(hand).__name__}")
        if payload is not None and not isinstance(payload, Payload):
            raise InputError(f"payload: expected a Payload or None, got {type(payload).__name__}")
        if not isinstance(end_stops, bool):
            raise InputError(f"end_stops: expected True or False, got {end_stops!r}")
        self.payload = payload
        self.device = device
        act = device.actuated_idx
        #: the end stops (lower, upper) (4,) of the actuated joints [rad, m] (infinite: none), or None
        self.end_stops: tuple[Array, Array] | None = None
        if end_stops:
            self.end_stops = (np.r_[-np.inf, -np.inf, -np.inf, device.lower[act[3]]],
                              np.r_[np.inf, np.inf, np.inf, device.upper[act[3]]])
        self.q, self.v = check_initial_state(device.chain, np.asarray(q0, dtype=float), np.zeros(device.model.nv))
        self.dt = float(dt)
        self.t = 0.0
        self.encoders = encoders or Encoders.for_device(device).calibrated(np.zeros(4), device.actuated(self.q))
        self.drive = drive or MotorDrive()
        self.hand = hand
        self.hand_force = np.zeros(3)
        self.hand_torque = np.zeros(3)
        self._hand_work = 0.0  # the hand's work up to its last efforts' start [J]
        self._hand_last: tuple[Array, Array] | None = None  # those efforts (4,) and the actuated coordinates then
        self.twin: TwinDraw | None = None if errors is None else errors.draw(device, seed)
        self._offset = np.zeros(4)  # what the encoders read above the true joint values [rad, m]
        if self.twin is None:
            self.plant = device.dynamics if payload is None else \
                ClosedChainDynamics(ClosedChain(payload.added_to(device.model), NHH_CLOSURES, ACTUATED_JOINTS))
            self.plant_drive = self.drive
            self._integrator: Integrator | FrictionIntegrator = Integrator(self.plant)
            noise_seed: int | None = seed
        else:
            tw = self.twin
            plant_model = tw.plant_model(device)
            if payload is not None:
                plant_model = payload.added_to(plant_model)
            self.plant = ClosedChainDynamics(ClosedChain(plant_model, NHH_CLOSURES, ACTUATED_JOINTS))
            self._integrator = FrictionIntegrator(self.plant, JointFriction(tw.coulomb, tw.viscous,
                                                                            tw.stiction_velocity), substeps,
                                                  self.end_stops)
            k = np.asarray(self.drive.torque_constant) * tw.torque_constant_factor
            self.plant_drive = MotorDrive(tuple(float(x) for x in k), self.drive.current_limit,  # type: ignore[arg-type]
                                          self.drive.direction)
            self._offset = tw.encoder_offset * self.encoders.resolution
            noise_seed = tw.seed
        current_stream, imu_stream = np.random.SeedSequence(noise_seed).spawn(2)  # independent of each other
        self._rng = np.random.default_rng(current_stream)
        delay = 0 if errors is None else errors.delay_cycles
        self._pending: deque[Array] = deque([np.zeros(4)] * delay)
        if imu is True:
            e = errors or TwinErrors()
            imu = SimulatedIMU(noise_rms=e.imu_noise, bias=e.imu_bias, alignment=e.imu_alignment,
                               seed=int(np.random.default_rng(imu_stream).integers(2**31)))
        elif imu is not None and imu is not False and not isinstance(imu, SimulatedIMU):
            raise InputError(f"imu: expected a SimulatedIMU, True, False or None, got {imu!r}")
        self.imu: SimulatedIMU | None = imu or None
        self._frozen: NDArray[np.int64] | None = None
        self.freeze_time = float("inf")
        self._frozen_joints = np.arange(4)
        self.jam_time = float("inf")
        self._jammed: tuple[int, ...] = ()
        self._jam_integrator: FrictionIntegrator | None = None
        self.held_until = float(held_until)
        self.log: list[tuple[float, Array, Array]] = []  # (t, q, applied motor torques) per cycle

    def freeze_encoders(self, at: float, joints: tuple[int, ...] = (0, 1, 2, 3)) -> None:
        """From time ``at`` [s] on, the encoders of ``joints`` (0-3) report the counts they read then (a fault)."""
        _check_joints(joints)
        self.freeze_time = float(at)
        self._frozen_joints = np.array(sorted(set(joints)))

    def jam(self, at: float, joints: tuple[int, ...]) -> None:
        """From time ``at`` [s] on, the actuated joints ``joints`` (0-3) are blocked (the plant jammed; a fault)."""
        _check_joints(joints)
        if not (isinstance(at, (int, float)) and not isinstance(at, bool) and not math.isnan(at)):
            raise InputError(f"at: expected a time [s], got {at!r}")
        self.jam_time = float(at)
        self._jammed = tuple(sorted(set(joints)))

    def read(self) -> Reading:
        """Quantised counts, the IMU's measurement of the shaft (or None) and the time stamp."""
        counts = self.encoders.to_counts(self.device.actuated(self.q) + self._offset)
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
        if self.hand is None and self._hand_last is not None:  # the hand let go: its last efforts end here
            self._hand_work = self.hand_work
            self._hand_last = None
        lim = np.asarray(self.drive.current_limit)
        i = np.minimum(np.maximum(as_vector(currents, 4, "currents"), -lim), lim)
        if self.twin is not None:  # the DAC's quantum, the delay, the current loop's error
            e = self.twin.errors
            if e.dac_resolution > 0:
                i = np.round(i / e.dac_resolution) * e.dac_resolution
            self._pending.append(i)
            i = self._pending.popleft() + self._rng.normal(0.0, e.current_noise, 4)
        tau_m = self.plant_drive.torques(i)
        efforts = dev.transmission.ratios * tau_m
        self.log.append((self.t, self.q.copy(), tau_m))
        jammed = self._jammed if self.t >= self.jam_time else ()
        if self.t < self.held_until:  # in the fixture: at rest whatever the efforts
            self.v = np.zeros_like(self.v)
        elif isinstance(self._integrator, FrictionIntegrator):
            external = None if self.hand is None else self._hand_efforts
            self.q, self.v = self._integrator.step(self.q, self.v, efforts, self.dt, external, jammed)
        else:
            if self.hand is not None:
                efforts = efforts + self._hand_efforts(0.0, self.q, self.v)
            if not jammed:
                q, v = self._integrator.step(self.q, self.v, efforts, self.dt)
            if jammed or self._past_a_stop(q):  # jammed, or at an end stop: the exact twin's plant sub-stepped
                if self._jam_integrator is None:  # with the locks and no friction
                    self._jam_integrator = FrictionIntegrator(self.plant, JointFriction.none(dev.model.nv),
                                                              stops=self.end_stops)
                q, v = self._jam_integrator.step(self.q, self.v, efforts, self.dt, None, jammed)
            self.q, self.v = q, v
        self.t += self.dt

    def _past_a_stop(self, q: Array) -> bool:
        """Whether the configuration ``q`` has an actuated joint on or past an end stop."""
        if self.end_stops is None:
            return False
        qa = self.device.actuated(q)
        return bool(((qa <= self.end_stops[0]) | (qa >= self.end_stops[1])).any())

    def _hand_efforts(self, s: float, q: Array, v: Array) -> Array:
        """The actuated efforts (4,) of the hand on the handle at ``(q, v)``, ``s`` [s] into the cycle."""
        assert self.hand is not None
        dev, t = self.device, self.t + s
        terms = dev.terms(q, check_closure=False, gravity=False)
        twist = terms.J_h @ v[dev.actuated_idx]
        self.hand_force = f = self.hand.force(t, terms.placement.translation, twist[:3])
        if self.hand.target_rotation is None:
            efforts = terms.J_h[:3].T @ f
        else:
            self.hand_torque = m = self.hand.torque(t, terms.placement.rotation, twist[3:])
            efforts = terms.J_h.T @ np.r_[f, m]
        qa = dev.actuated(q)  # the sub-step's start (self.q is the cycle's until the integrator returns)
        if self._hand_last is not None:
            self._hand_work += float(self._hand_last[0] @ (qa - self._hand_last[1]))
        self._hand_last = (efforts, qa)
        return efforts

    @property
    def hand_work(self) -> float:
        """The work [J] the hand has done on the device since the start (negative: the device pushed it back).

        Each of the hand's efforts (actuated, ``J_h^T (f, m)``) is held over its (sub-)step, as the integrator
        holds it, so the work is their dot product with the actuated coordinates' motion over that step: the
        discrete energy that crossed the port, the hand's side of a passivity check (a joint put on its end stop
        counts its correction, at most ``h |u|``, as motion). A hand taken away (``hand = None``) does no more
        work from the next cycle on.
        """
        if self._hand_last is None:
            return self._hand_work
        efforts, qa = self._hand_last
        return self._hand_work + float(efforts @ (self.device.actuated(self.q) - qa))

    def handle_position(self) -> Array:
        """The true handle position (3,) [m]."""
        return self.device.pose(self.q, check_closure=False).placement.translation
