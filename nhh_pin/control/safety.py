"""The safety layer of the haptic loop: settings, the wrench limiter, the slew limiter, the watchdog.

As haptic SDKs provide, and what a surgeon's hand on the handle needs:

* a force **ramp**: the environment's wrench is scaled from 0 to 1 over ``ramp_time`` [s] when
  rendering starts: after :meth:`~nhh_pin.HapticLoop.start`, after a fault has cleared, after the
  pose is re-established;
* **singularity-aware rendering**: near a parallel singularity the wrench fades smoothly to zero
  (:class:`~nhh_pin.model.handle.SingularityBlend`: factor 1 above ``singularity_full``, 0 at
  ``singularity_zero``, on the estimated index) and the gravity compensation blends into its
  damped-least-squares version, continuous across the singular root;
* **velocity-based damping**: above ``speed_limit`` [m/s] the handle gets an extra damping
  ``overspeed_damping`` [N s/m] on the excess speed, ``-b (1 - v_lim / |v|) v``; above
  ``max_speed`` it is a fault;
* **caps** on the rendered force ``max_force`` [N] and torque ``max_torque`` [N m] (vector
  norms), applied to the total after the damping;
* the final **clip** to the motor limits, then a **slew limit**: no motor command changes by more
  than ``max_torque_step`` [N m] from one cycle to the next, whatever happens (faults included:
  the motors release over a few cycles instead of kicking);
* a **stiffness cap** per pose and rate (``stiffness_cap``, :class:`~nhh_pin.control.stiffness.StiffnessCap`: the
  passivity condition the Z-width maps evaluate, at the handle's pose): an environment that declares a stiffness
  and damping beyond it has its wrench scaled down to the cap, and the loop says so once
  (:attr:`~nhh_pin.HapticLoop.notices`);
* a **watchdog** (:class:`Watchdog`, :data:`FAULT_KINDS`): every failure makes the command fall
  back to gravity compensation at the last valid configuration (``fault_mode="zero"``: zero
  torque). A fault stays active until ``recovery_cycles`` consecutive good cycles have passed,
  then clears (``fault`` back to None) and the force ramps in once. Time stamps are taken on
  every readable sample, faulted or not, so one late sample cannot cascade into false "clock"
  faults. Events are counted per kind and kept in a bounded ring buffer (one entry per fault
  onset or change of kind, not per cycle). A fault the driver reports with its sample
  (:class:`DriveFault`, :data:`DRIVE_FAULT_KINDS`: a drive fault, a lost heartbeat, a late or missing PDO, a
  malformed frame, a bus error) commands zero torque at once, without the slew limit: the drives may not be
  executing commands any more.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from ..model.handle import SingularityBlend
from ..validation import as_vector
from .laws import limit_wrench_into, output_into
from .stiffness import VELOCITY_CUTOFF, StiffnessCap

__all__ = ["DRIVE_FAULT_KINDS", "FAULT_KINDS", "DriveFault", "Event", "FaultKind", "FaultMode", "SafetySettings",
           "Watchdog", "check_motor_limits", "drive_fault_of", "fault_stamp", "limit_wrench", "slew_limit"]

Vector = NDArray[np.float64]
FaultKind = Literal["non_finite_encoder", "encoder_out_of_range", "encoder_jump", "frozen_encoder", "clock", "imu",
                    "pose_lost", "environment", "overspeed", "solver", "drive_fault", "heartbeat_lost", "pdo_missing",
                    "malformed_frame", "bus_error"]
FaultMode = Literal["gravity", "zero"]
#: The faults a driver reports with its sample (:attr:`~nhh_pin.hardware.Reading.drive`): a drive in its fault state,
#: a drive's heartbeat not heard, a SYNC or PDO late or missing, a frame of the wrong length or layout, the bus in
#: error (bus-off, a send that failed). Each stops the motors in the cycle it arrives (zero torque at once).
DRIVE_FAULT_KINDS: tuple[str, ...] = ("drive_fault", "heartbeat_lost", "pdo_missing", "malformed_frame", "bus_error")
#: Every kind of watchdog fault.
FAULT_KINDS: tuple[str, ...] = ("non_finite_encoder", "encoder_out_of_range", "encoder_jump", "frozen_encoder",
                                "clock", "imu", "pose_lost", "environment", "overspeed", "solver") + DRIVE_FAULT_KINDS


class DriveFault(NamedTuple):
    """A fault a driver reports with its sample: ``kind`` (one of :data:`DRIVE_FAULT_KINDS`) and what happened."""

    kind: str
    message: str


def drive_fault_of(drive: object) -> DriveFault:
    """A driver's report ``drive`` (a loop's ``drive`` argument, not None) as a :class:`DriveFault`.

    Anything that is not a well-formed DriveFault is itself a fault ("malformed_frame"): a driver's report is never
    silently ignored.
    """
    if isinstance(drive, DriveFault) and drive.kind in DRIVE_FAULT_KINDS and isinstance(drive.message, str):
        return drive
    return DriveFault("malformed_frame", f"unreadable drive status {drive!r}")


def fault_stamp(t: object, fallback: float) -> float:
    """``t`` as a time stamp [s] for a fault's event, or ``fallback`` when it is not a finite number."""
    try:
        stamp = float(t)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return fallback
    return stamp if math.isfinite(stamp) else fallback


def _positive(name: str, v: object) -> None:
    if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0):
        raise InputError(f"SafetySettings.{name}: expected a positive finite value, got {v!r}")


def _non_negative(name: str, v: object) -> None:
    if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0):
        raise InputError(f"SafetySettings.{name}: expected a finite value >= 0, got {v!r}")


@dataclass(frozen=True)
class SafetySettings:
    """Limits of the safety layer (SI units; see the module docstring).

    Parameters
    ----------
    ramp_time : float
        Force ramp when rendering starts [s].
    max_force, max_torque : float
        Caps on the rendered force [N] and torque [N m].
    speed_limit : float
        Handle speed above which the overspeed damping acts [m/s].
    overspeed_damping : float
        Damping on the excess speed [N s/m].
    max_speed : float
        Handle speed that is a fault [m/s].
    stale_timeout : float
        Largest time between two readings [s]; longer is a "clock" fault (must be below ``frozen_time``).
    min_dt : float
        Smallest time between two readings [s]; shorter (or going backwards) is a "clock" fault.
    velocity_cutoff : float
        Cutoff of the velocity filter [Hz].
    singularity_zero, singularity_full : float
        Estimated parallel-singularity index at which the rendered wrench has faded to 0, and
        above which it is rendered in full.
    singularity_damping : float
        Relative damping of the gravity compensation's damped least squares near singularities.
    max_torque_step : float
        Largest change of a motor command from one cycle to the next [N m].
    recovery_cycles : int
        Consecutive good cycles after which a fault clears.
    frozen_time : float
        A joint's reading bit-identical for this long [s] (measured on the samples' time stamps,
        so independent of the loop rate), while the handle must be moving, is a "frozen_encoder"
        fault (see :class:`~nhh_pin.HapticLoop`).
    frozen_force : float
        Force [N] the environment asks along a joint's motion, beyond what the joint's friction holds
        (``frozen_friction``), above which a still reading of that joint means the handle must be moving
        (unless a hand holds it still).
    frozen_friction : 4 floats
        The static friction of each joint as efforts at the joints [N m x 3, N] (motor, capstan and the
        passive joints' share together; default 0: unknown): a push within it leaves the device still. The
        static experiment measures it (:func:`~nhh_pin.identification.frozen_friction_from`); on the realistic
        twin the translation's is 2-7 N, and with the default 0 the "pushed but still" rule takes a handle held by
        it for a dead encoder.
    frozen_speed : float
        Rate of the translation reading [m/s] when it last changed (``frozen_rate_time``), above which
        an exact stop is not physical.
    frozen_joint_rate : float
        The same for the revolute readings [rad/s].
    frozen_rate_time : 4 floats
        Per joint, the time constant [s] of the weights of the fit that gives a reading's rate when it
        last changed (:func:`~nhh_pin.control.laws.stillness_into`: a quadratic, least squares, the
        readings before weighted ``exp(-age / time)``; default 3 ms for the revolute readings, 2 ms for the
        finer translation one). Shorter follows a stop more closely and reads the encoders' counts as
        noise; the default reads a dead encoder at 1.3 x ``frozen_joint_rate`` as >= 1.21 x (1.04 x of 1.1 x
        ``frozen_speed``) and the realistic twin's friction stops at <= 0.54 x (0.36 x); meant for samples
        at least every ~``time`` (1 kHz and up); 1e-4 s to ``frozen_time``.
    frozen_rate_window : float
        The long time [s]: a rate at a change counts up to twice the reading's mean speed over it
        (exponential weights, :func:`~nhh_pin.control.laws.stillness_into`), so that a knock moving a reading
        from rest for a few milliseconds is not taken for a motion a dead encoder stopped: with the default
        20 ms, a knock from rest of less than ~6 mrad (16 counts) or ~0.6 mm then stopping is not one; a reading
        stepping from rest to 1.3 x its threshold and dying within 12 ms is missed (7 ms at 2 x, 4 ms at 4 x).
    jump_speed : float
        Largest handle speed [m/s] a reading may imply from the last accepted pose (default
        3 m/s, 1.5 x ``max_speed``; must not be below it).
    max_acceleration : float
        Largest handle acceleration [m/s^2] a reading may imply: a cycle whose handle displacement
        from the last accepted pose exceeds ``min(jump_speed dt, |v| dt + a (tau + dt / 2) dt)``
        (``dt`` since that pose, ``v`` the velocity estimate, ``tau`` its filter's time
        constant) plus one count of every encoder through the Jacobian is an "encoder_jump": the
        reading is not followed.
    encoder_resolution : tuple of float
        One count of each encoder [rad x 3, m] (default: 4096 counts per motor revolution through
        the default capstans), the quantisation the jump test allows.
    range_margin : float
        A translation reading up to this far [m] beyond its limits is accepted and clamped to
        them (a device resting on a mechanical stop reads an encoder count or two beyond it; the
        default 1 mm is ~150 counts of the default encoders); farther is an
        "encoder_out_of_range" fault. Revolute readings are unwrapped into the joint-limit branch
        (home +- pi), which always lies inside the limits.
    event_log_size : int
        Length of the ring buffer of events.
    fault_mode : {"gravity", "zero"}
        The command while faulted.
    stiffness_cap : StiffnessCap, optional
        The largest wall impedance per pose at the loop's rate (:mod:`~nhh_pin.control.stiffness`); None (the
        default): no cap. Make it for the rate the loop runs at (the cap does not measure it: a 1 kHz cap on a
        loop at 500 Hz is twice too high), with the friction of the device it runs on; the loop checks that it was
        made for its design, and these settings that it was made for their ``velocity_cutoff`` (a wall's damping acts
        through that filter). Settings holding one compare equal only with the same cap object.
    """

    ramp_time: float = 0.5
    max_force: float = 10.0
    max_torque: float = 0.2
    speed_limit: float = 0.5
    overspeed_damping: float = 5.0
    max_speed: float = 2.0
    stale_timeout: float = 0.005
    min_dt: float = 1e-5
    velocity_cutoff: float = VELOCITY_CUTOFF
    singularity_zero: float = 2e-4
    singularity_full: float = 2e-3
    singularity_damping: float = 2e-3
    max_torque_step: float = 0.08
    recovery_cycles: int = 10
    frozen_time: float = 0.03
    frozen_force: float = 0.5
    frozen_friction: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    frozen_speed: float = 0.05
    frozen_joint_rate: float = 0.5
    frozen_rate_time: tuple[float, float, float, float] = (0.003, 0.003, 0.003, 0.002)
    frozen_rate_window: float = 0.02
    jump_speed: float = 3.0
    max_acceleration: float = 200.0
    encoder_resolution: tuple[float, float, float, float] = (3.741e-4, 3.741e-4, 3.741e-4, 6.768e-6)
    range_margin: float = 1e-3
    event_log_size: int = 256
    fault_mode: FaultMode = "gravity"
    stiffness_cap: StiffnessCap | None = None
    blend: SingularityBlend = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("ramp_time", "max_force", "max_torque", "speed_limit", "max_speed", "stale_timeout", "min_dt",
                     "velocity_cutoff", "singularity_full", "singularity_damping", "max_torque_step", "frozen_force",
                     "frozen_speed", "frozen_joint_rate", "frozen_time", "frozen_rate_window", "jump_speed",
                     "max_acceleration"):
            _positive(name, getattr(self, name))
        for name in ("overspeed_damping", "singularity_zero", "range_margin"):
            _non_negative(name, getattr(self, name))
        for name in ("recovery_cycles", "event_log_size"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise InputError(f"SafetySettings.{name}: expected an integer >= 1, got {v!r}")
        if self.speed_limit > self.max_speed:
            raise InputError(f"SafetySettings: speed_limit {self.speed_limit} must not exceed max_speed {self.max_speed}")
        given = as_vector(self.frozen_friction, 4, "SafetySettings.frozen_friction [N m x 3, N]")
        if (given < 0).any():
            raise InputError(f"SafetySettings.frozen_friction: expected values >= 0 [N m x 3, N], got {given.tolist()}")
        ff = (float(given[0]), float(given[1]), float(given[2]), float(given[3]))  # (a tuple of floats, hashable)
        object.__setattr__(self, "frozen_friction", ff)
        # the rendered force is capped at max_force: beyond it the rule would be off along the shaft, silently (the
        # switch that lifts the rule on purpose is a large frozen_force, as a fixture needs)
        if ff[3] > 0 and self.frozen_force + ff[3] >= self.max_force:
            raise InputError(f"SafetySettings.frozen_friction: the translation's {ff[3]:g} N plus frozen_force "
                             f"{self.frozen_force:g} N reaches max_force {self.max_force:g} N, beyond any push the loop "
                             "renders: the pushed-but-still rule would never trip along the shaft")
        times = as_vector(self.frozen_rate_time, 4, "SafetySettings.frozen_rate_time [s]")
        if not ((times >= 1e-4) & (times <= self.frozen_time)).all():  # shorter weighs no earlier reading: no rate
            raise InputError(f"SafetySettings.frozen_rate_time: expected 4 values in [1e-4, frozen_time = "
                             f"{self.frozen_time:g}] [s], got {times.tolist()}")
        object.__setattr__(self, "frozen_rate_window", float(self.frozen_rate_window))
        object.__setattr__(self, "frozen_rate_time", (float(times[0]), float(times[1]), float(times[2]),
                                                      float(times[3])))
        res = self.encoder_resolution
        if not (isinstance(res, tuple) and len(res) == 4
                and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x > 0
                        for x in res)):
            raise InputError(f"SafetySettings.encoder_resolution: expected 4 positive values [rad x 3, m], got {res!r}")
        if self.jump_speed < self.max_speed:
            raise InputError(f"SafetySettings: jump_speed {self.jump_speed} must not be below max_speed {self.max_speed}")
        if self.min_dt >= self.stale_timeout:
            raise InputError(f"SafetySettings: min_dt {self.min_dt} must be below stale_timeout {self.stale_timeout}")
        if self.stale_timeout >= self.frozen_time:
            # a gap shorter than frozen_time must be a clock fault, or two readings across it count as still
            raise InputError(f"SafetySettings: stale_timeout {self.stale_timeout} must be below frozen_time "
                             f"{self.frozen_time} [s]")
        if self.singularity_zero >= self.singularity_full:
            raise InputError(f"SafetySettings: singularity_zero {self.singularity_zero} must be below "
                             f"singularity_full {self.singularity_full}")
        if self.stiffness_cap is not None and not isinstance(self.stiffness_cap, StiffnessCap):
            raise InputError(f"SafetySettings.stiffness_cap: expected a StiffnessCap or None, got {self.stiffness_cap!r}")
        if self.stiffness_cap is not None and (self.stiffness_cap.velocity_cutoff is None or not math.isclose(
                self.stiffness_cap.velocity_cutoff, self.velocity_cutoff, rel_tol=1e-12)):
            # a wall's damping acts through the loop's velocity filter: a cap made for another overstates it
            raise InputError(f"SafetySettings.stiffness_cap: made for a velocity filter at "
                             f"{self.stiffness_cap.velocity_cutoff} Hz, the loop's is {self.velocity_cutoff:g} Hz "
                             f"(StiffnessCap(..., velocity_cutoff={self.velocity_cutoff:g}))")
        if self.fault_mode not in ("gravity", "zero"):
            raise InputError(f"SafetySettings.fault_mode: expected 'gravity' or 'zero', got {self.fault_mode!r}")
        object.__setattr__(self, "blend", SingularityBlend(self.singularity_zero, self.singularity_full,
                                                           self.singularity_damping))


@dataclass(frozen=True)
class Event:
    """A watchdog event: time stamp ``t`` [s], ``kind`` (one of the watchdog's kinds) and a message.

    The kinds are :data:`FAULT_KINDS` for the haptic loop, :data:`~nhh_pin.control.position.POSITION_FAULT_KINDS`
    for position control.
    """

    t: float
    kind: str
    message: str


class Watchdog:
    """Fault state of the loop: the active fault, its recovery, counts per kind, a ring buffer.

    Parameters
    ----------
    recovery_cycles : int
        Consecutive good cycles after which an active fault clears.
    log_size : int
        Length of the ring buffer :attr:`events`.
    kinds : tuple of str
        The kinds of fault counted (default :data:`FAULT_KINDS`, the haptic loop's;
        :data:`~nhh_pin.control.position.POSITION_FAULT_KINDS` for position control).
    """

    def __init__(self, recovery_cycles: int, log_size: int, kinds: tuple[str, ...] = FAULT_KINDS) -> None:
        self.recovery_cycles = recovery_cycles
        #: the active fault (None when clear)
        self.fault: Event | None = None
        #: the last fault, kept after it cleared
        self.last_fault: Event | None = None
        #: faulted cycles per kind since construction
        self.counts: dict[str, int] = dict.fromkeys(kinds, 0)
        #: the last ``log_size`` events (fault onsets and changes of kind)
        self.events: deque[Event] = deque(maxlen=log_size)
        self.good_cycles = 0

    def trip(self, t: float, kind: str, message: str) -> None:
        """Record a faulted cycle (an event only at onset or when the kind changes)."""
        self.counts[kind] += 1
        self.good_cycles = 0
        if self.fault is None or self.fault.kind != kind:
            event = Event(float(t), kind, message)
            self.events.append(event)
            self.fault = self.last_fault = event

    def acknowledge(self) -> None:
        """End the active fault now (a latched stop the user reset); it stays :attr:`last_fault` and in the events."""
        self.fault = None
        self.good_cycles = 0

    def good(self) -> bool:
        """Record a good cycle; True when the loop may render (no fault, or it just cleared)."""
        if self.fault is None:
            return True
        self.good_cycles += 1
        if self.good_cycles >= self.recovery_cycles:
            self.fault = None
            return True
        return False

    @property
    def total(self) -> int:
        """Faulted cycles of every kind."""
        return sum(self.counts.values())


def limit_wrench(F: Vector, ramp: float, v: Vector, speed: float, settings: SafetySettings,
                 fade: float = 1.0) -> Vector:
    """The environment's wrench ``F`` (6,) [N, N m] after the ramp, the overspeed damping and the caps.

    :func:`~nhh_pin.control.laws.limit_wrench_into`, the law the haptic loop runs.

    Parameters
    ----------
    F : numpy.ndarray
        Wanted wrench on the hand.
    ramp : float
        Ramp factor (used as given below 1, 1 above).
    v : numpy.ndarray
        Handle velocity (3,) [m/s].
    speed : float
        ``|v|`` [m/s].
    settings : SafetySettings
        The limits.
    fade : float
        Singularity fade in [0, 1] applied to the overspeed damping too (``F`` comes faded).

    Returns
    -------
    numpy.ndarray
        A new wrench (6,).

    Raises
    ------
    InputError
        ``F`` not finite.
    """
    s = settings
    out = np.empty(6)
    limits = np.array([s.speed_limit, s.overspeed_damping, s.max_force, s.max_torque])
    if not limit_wrench_into(np.ascontiguousarray(F, dtype=np.float64), float(fade), float(ramp),
                             np.ascontiguousarray(v, dtype=np.float64), float(speed), limits, out):
        raise InputError(f"F: expected finite values, got {np.asarray(F).tolist()}")
    return out


def check_motor_limits(limits: object, peak: Vector, name: str) -> Vector:
    """``limits`` (4,) [N m] as finite positive motor torques no larger than the motors' ``peak`` (4,) [N m].

    A loop's command is clipped to its limits: a limit above the motors' peak torque (the design's transmission,
    :attr:`~nhh_pin.Design.transmission`) would let it command what the motors must not deliver.

    Raises
    ------
    InputError
        Not 4 finite positive values, or one above its motor's peak (the message names the motor).
    """
    arr = as_vector(limits, 4, f"{name} [N m]").copy()  # 4 finite real numbers (no strings, no 2 x 2)
    if not (arr > 0).all():
        raise InputError(f"{name}: expected 4 finite positive motor torques [N m], got {arr.tolist()}")
    over = np.flatnonzero(arr > peak * (1.0 + 1e-12))
    if over.size:
        j = int(over[0])
        raise InputError(f"{name}: motor {j + 1}'s limit {arr[j]:.6g} N m is above its peak torque {peak[j]:.6g} N m "
                         "(the design's transmission): a loop must not command more than the motors take")
    return arr


def slew_limit(command: Vector, previous: Vector, step: float) -> Vector:
    """``command`` moved at most ``step`` [N m] from ``previous`` in each component (non-finite entries: 0).

    :func:`~nhh_pin.control.laws.output_into` without limits, the law the haptic loop runs.
    """
    out = np.array(previous, dtype=np.float64)
    output_into(np.ascontiguousarray(command, dtype=np.float64), out, np.full(out.size, np.inf), float(step))
    return out
