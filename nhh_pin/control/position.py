"""Position control ("robotic mode"): the device holds a pose, moves to one, follows a trajectory.

:class:`PositionLoop` is the per-cycle controller of the device used as a robot, with the per-cycle contract
of :meth:`~nhh_pin.HapticLoop.step`: the four actuated readings ``(theta1, theta2, theta3, T)`` [rad, rad,
rad, m] and a time stamp [s] in, the motor torques [N m] out, never raising on bad readings (they are
watchdog faults). Its reference is a :class:`~nhh_pin.control.trajectory.JointTrajectory` started at the
first cycle after it is given: :meth:`PositionLoop.hold` (a pose), :meth:`PositionLoop.move_to` (a planned,
jerk-limited move in handle or joint space), :meth:`PositionLoop.follow` (a given trajectory, checked).

Each cycle (the laws of :mod:`nhh_pin.control.position_laws` and :mod:`nhh_pin.control.laws`, compiled or not):

1. the readings checked (finite, unwrapped into the joint-limit branch, within the range, clamped:
   :func:`~nhh_pin.control.laws.check_reading`) and the clock (:func:`~nhh_pin.control.laws.clock_ok`);
   a failure is a watchdog fault ("non_finite_encoder", "encoder_out_of_range", "clock");
2. the joint rates by a first-order low-pass of the readings' differences (``velocity_cutoff``);
3. the reference at the time stamp (:func:`~nhh_pin.control.position_laws.reference_into`);
4. the **tracking stop**: a joint whose error ``|q_des - q|`` exceeds ``tracking_bound``, or whose rate
   error (``qd_des`` minus the readings' difference, low-passed at ``rate_cutoff``) exceeds ``rate_bound``,
   latches the stop (:attr:`PositionLoop.stop`, an :class:`~nhh_pin.control.safety.Event` of kind "tracking_error", also in
   the watchdog's ring buffer): the motors go to zero torque at the slew limit and stay there until
   :meth:`PositionLoop.reset`;
5. joint-space PID: stiffness ``kp`` (its modes on the device's inertia at the reference capped at
   ``max_frequency``), a damping matrix that damps every mode alike (``damping_ratio``), the integral clamped
   (``max_integral``; ``ki = 0`` makes it a PD), the effort capped per joint (``max_effort``); + gravity
   compensation (and ``M qdd``) at the reference
   + the velocity-product efforts ``C(q, qd) qd`` at the reference (``velocity_feedforward``)
   + friction feed-forward at the reference rates (Coulomb, smoothed near zero speed, + viscous, per motor);
6. the output law of the safety layer (:func:`~nhh_pin.control.laws.output_into`): clip to the motor limits,
   slew limit (``SafetySettings.max_torque_step``), clip.

While a watchdog fault is active (and for ``recovery_cycles`` good cycles after it) the command is the
gravity compensation at the reference (``SafetySettings.fault_mode="zero"``: zero torque); the reference
keeps its time, so a long fault ends in a tracking stop rather than a jump.

Statuses (:attr:`PositionLoop.status`): "idle" (no reference: zero torque), "moving" (along a trajectory),
"holding" (at a trajectory's last sample), "fault", "recovering", "stopped" (the tracking stop).
Units: SI throughout; joints in the order ``(theta1, theta2, theta3, T)``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError, JointLimitError, NhhError, SingularConfigurationError, UnreachablePose
from ..model import Device
from ..validation import as_scalar
from .position_laws import COMPILED, PYTHON, R_D, R_FF, R_K, R_Q, R_QD, R_SIZE, PositionLawSet
from .safety import DRIVE_FAULT_KINDS, Event, SafetySettings, Watchdog, check_motor_limits, drive_fault_of, fault_stamp
from .trajectory import JOINT_UNITS, JointTrajectory, handle_move, joint_move, sample_terms, task_poses

__all__ = ["POSITION_FAULT_KINDS", "POSITION_STATUSES", "PositionLoop", "PositionSettings"]

Vector = NDArray[np.float64]
#: The watchdog's kinds of fault of position control ("tracking_error": the tracking stop, latched).
POSITION_FAULT_KINDS: tuple[str, ...] = ("non_finite_encoder", "encoder_out_of_range", "clock", "tracking_error"
                                         ) + DRIVE_FAULT_KINDS
#: Every value of :attr:`PositionLoop.status`.
POSITION_STATUSES = ("idle", "moving", "holding", "fault", "recovering", "stopped")
_Four = tuple[float, float, float, float]


def _four(name: str, value: object, positive: bool) -> _Four:
    try:
        arr = np.array(value, dtype=float).reshape(4)
    except (TypeError, ValueError) as exc:
        raise InputError(f"PositionSettings.{name}: expected 4 values (theta1, theta2, theta3, T), got {value!r}") \
            from exc
    ok = np.isfinite(arr) & ((arr > 0) if positive else (arr >= 0))
    if not ok.all():
        j = int(np.flatnonzero(~ok)[0])
        raise InputError(f"PositionSettings.{name}: expected {'positive' if positive else 'non-negative'} finite "
                         f"values, got {arr[j]!r} for joint {JOINT_UNITS[j][0]} (all: {arr.tolist()})")
    return (float(arr[0]), float(arr[1]), float(arr[2]), float(arr[3]))


def _scalar(name: str, value: object) -> float:
    if not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > 0):
        raise InputError(f"PositionSettings.{name}: expected a positive finite value, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class PositionSettings:
    """Gains and limits of position control (SI units; joints ``(theta1, theta2, theta3, T)``).

    Parameters
    ----------
    kp : 4 floats
        Joint-space stiffness [N m/rad x 3, N/m], as long as no mode of it on the device's inertia is faster
        than ``max_frequency``.
    max_frequency : float
        The fastest mode of the stiffness on the device's inertia [Hz]: ``K = M^1/2 min(M^-1/2 diag(kp) M^-1/2,
        (2 pi f)^2) M^1/2`` (the eigenvalues capped), ``M`` the actuated inertia at the reference. The loop's
        delays (the rate filter, the zero-order hold, a drive's cycle) bound it; the light torsion mode of the
        platform (4.9e-4 kg m^2 on the paper design) would be at 56 Hz with ``kp = 60`` and oscillates.
    damping_ratio : float
        Damping ratio of every mode of the stiffness on the device's inertia: the damping matrix
        ``D = 2 zeta M^1/2 sqrtm(M^-1/2 K M^-1/2) M^1/2`` (``K`` the stiffness above, ``M`` the actuated inertia
        at the reference, :attr:`~nhh_pin.control.trajectory.JointTrajectory.inertia`) [N m s/rad x 3, N s/m]. The
        inertia of the three revolute joints spreads over more than a decade (the platform's torsion is light,
        the tilts heavy): one diagonal damping over-damps the light mode into instability, with the loop's
        delays, before it damps the heavy ones.
    inertia_feedforward : bool
        Add ``M qdd_des`` (the reference's inertia times its acceleration) to the feed-forward.
    velocity_feedforward : bool
        Add the velocity-product efforts ``C(q_des, qd_des) qd_des`` (Coriolis and centrifugal, the closures' drift
        included: :meth:`~nhh_pin.closed_chain.ClosedChainDynamics.inverse` at zero actuated acceleration, less
        gravity) to the feed-forward. They grow with the square of the rates and with the inertia's gradient, fast
        near a parallel singularity: on the paper design, a joint move at 3 rad/s passing at an index of 0.006 needs
        0.38 N m on theta3 from them; without them the integral had to learn them as a disturbance, lagged, hit its
        clamp and overran (the false stops of the census at 3 rad/s, ``docs/position_control.md``).
    ki : 4 floats
        Joint-space integral gain [N m/(rad s) x 3, N/(m s)] (0: PD only): it learns what the model does not
        know (friction, mass errors) while the error lasts.
    max_integral : 4 floats
        Clamp of each joint's integral effort [N m x 3, N] (the anti-windup).
    max_effort : 4 floats
        Cap on each joint's feedback effort [N m x 3, N] (the feed-forward is added after it; the motor
        limits and the slew limit apply to the sum).
    tracking_bound : 4 floats
        Largest tracking error ``|q_des - q|`` [rad x 3, m]; beyond it, the tracking stop.
    rate_bound : 4 floats
        Largest rate tracking error [rad/s x 3, m/s], low-passed at ``rate_cutoff``; beyond it, the tracking stop
        (a jammed joint trips it within a few ms once its reference moves faster than the bound).
    rate_cutoff : float
        Cutoff of the low-pass of the rate tracking error [Hz] (the readings' differences are noisy: one
        encoder count per cycle is 0.37 rad/s at 1 kHz).
    max_velocity, max_acceleration, max_jerk : 4 floats
        Joint limits of planned moves and followed trajectories [rad/s x 3, m/s; rad/s^2, m/s^2; rad/s^3, m/s^3]
        (the jerk only for planned moves; a followed trajectory's is checked against ``stop_jerk``). A planned move
        starts from rest, where static friction holds a joint until the command frees it: a reference that
        accelerates away faster would lag the joint by most of its rate, the jam's signature (the false-stop
        census, ``docs/position_control.md``), hence the soft default jerk.
    stop_jerk : 4 floats
        Joint jerk limits [rad/s^3 x 3, m/s^3] of the stop :meth:`PositionLoop.hold` makes in mid-move (from moving
        joints, no static friction to free: sharper than a planned start, a shorter stopping distance); the
        sharpest jerk the loop plans, and so the largest a trajectory given to :meth:`PositionLoop.follow` may have.
    handle_speed, handle_acceleration, handle_jerk : float
        Limits of the handle along a planned handle-space move [m/s, m/s^2, m/s^3].
    torsion_speed, torsion_acceleration, torsion_jerk : float
        Limits of the self-rotation along a planned handle-space move [rad/s, rad/s^2, rad/s^3].
    coulomb : 4 floats
        Coulomb friction of each motor [N m] in the feed-forward (default 0: unknown until identified).
    viscous : 4 floats
        Viscous friction of each motor [N m s/rad] (motor speed) in the feed-forward.
    friction_smoothing : float
        Motor speed [rad/s] over which the Coulomb term changes sign (``tanh(w / friction_smoothing)``).
    velocity_cutoff : float
        Cutoff of the rate filter of the readings [Hz].
    dt : float
        Sample period of planned trajectories [s].
    min_singularity_index : float
        The smallest parallel-singularity index (:meth:`~nhh_pin.Device.parallel_singularity_index`) a
        reference may come to (default 5e-3; the haptic loop fades its force from 2e-3 to 2e-4): closer, the
        actuated inertia and the joint rates a handle motion needs grow without bound, and a plan is refused.
        Measured on the paper design with the default gains: moves to the cone's rim whose path comes to
        3.3e-4 and 4.9e-6 tripped the rate tracking stop on the exact model (at 7.6e-4), one that comes to
        1.9e-3 tracks without a stop there; on the realistic twin a joint move whose path came to 2.2e-3 tripped a
        false stop (census seed 69), and with 5e-3 rather than 1e-3 the census of held-out twins 60-99 stopped
        on 1 of 40 twins rather than 3, for 7 % more refused plans (``docs/position_control.md``). The
        identification's experiments, whose trajectories are designed for 2e-3, run with 1e-3.
    safety : SafetySettings
        The safety layer's settings used here: ``max_torque_step`` (the slew limit), ``min_dt`` and
        ``stale_timeout`` (the clock), ``range_margin``, ``recovery_cycles``, ``event_log_size``, ``fault_mode``.
    """

    kp: _Four = (60.0, 60.0, 60.0, 40000.0)
    max_frequency: float = 35.0
    damping_ratio: float = 0.6
    inertia_feedforward: bool = True
    velocity_feedforward: bool = True
    ki: _Four = (1000.0, 1000.0, 1000.0, 400000.0)
    max_integral: _Four = (0.5, 0.5, 0.5, 10.0)
    max_effort: _Four = (2.0, 2.0, 2.0, 20.0)
    tracking_bound: _Four = (0.01, 0.01, 0.01, 0.001)
    rate_bound: _Four = (0.3, 0.3, 0.3, 0.03)
    rate_cutoff: float = 20.0
    max_velocity: _Four = (2.0, 2.0, 2.0, 0.3)
    max_acceleration: _Four = (30.0, 30.0, 30.0, 3.0)
    max_jerk: _Four = (150.0, 150.0, 150.0, 15.0)
    stop_jerk: _Four = (600.0, 600.0, 600.0, 60.0)
    handle_speed: float = 0.15
    handle_acceleration: float = 1.0
    handle_jerk: float = 5.0
    torsion_speed: float = 1.0
    torsion_acceleration: float = 5.0
    torsion_jerk: float = 25.0
    coulomb: _Four = (0.0, 0.0, 0.0, 0.0)
    viscous: _Four = (0.0, 0.0, 0.0, 0.0)
    friction_smoothing: float = 2.0
    velocity_cutoff: float = 300.0
    dt: float = 1e-3
    min_singularity_index: float = 5e-3
    safety: SafetySettings = field(default_factory=SafetySettings)

    def __post_init__(self) -> None:
        for name in ("kp", "max_effort", "max_integral", "tracking_bound", "rate_bound", "max_velocity",
                     "max_acceleration", "max_jerk", "stop_jerk"):
            object.__setattr__(self, name, _four(name, getattr(self, name), positive=True))
        for name in ("ki", "coulomb", "viscous"):
            object.__setattr__(self, name, _four(name, getattr(self, name), positive=False))
        for name in ("inertia_feedforward", "velocity_feedforward"):
            if not isinstance(getattr(self, name), bool):
                raise InputError(f"PositionSettings.{name}: expected True or False, got {getattr(self, name)!r}")
        for name in ("max_frequency", "damping_ratio", "handle_speed", "handle_acceleration", "handle_jerk", "torsion_speed",
                     "torsion_acceleration", "torsion_jerk", "friction_smoothing", "velocity_cutoff", "rate_cutoff", "dt",
                     "min_singularity_index"):
            _scalar(name, getattr(self, name))
        if not isinstance(self.safety, SafetySettings):
            raise InputError(f"PositionSettings.safety: expected SafetySettings, got {type(self.safety).__name__}")
        if self.velocity_cutoff >= 0.5 / self.safety.min_dt:
            raise InputError(f"PositionSettings.velocity_cutoff: {self.velocity_cutoff} Hz is not below the Nyquist "
                             f"frequency of the fastest cycle allowed ({0.5 / self.safety.min_dt:.0f} Hz)")


class PositionLoop:
    """Position control of the device: build once, give it a reference, call :meth:`step` every cycle.

    Parameters
    ----------
    device : Device
        The device model (the reference's configurations and gravity compensation are computed with it).
    settings : PositionSettings, optional
        Gains and limits.
    limit : {"nominal", "peak"} or array_like
        Motor torque limits (4,) [N m] of the output law (the transmission's nominal or peak torques, or values
        no larger than the peak torques).
    compiled : bool
        Run the laws compiled (:data:`nhh_pin.control.position_laws.COMPILED`); False runs the same functions
        uncompiled (the reference path of the tests).

    Attributes
    ----------
    status : str
        One of :data:`POSITION_STATUSES` (module docstring).
    stop : Event or None
        The tracking stop (kind "tracking_error"), latched until :meth:`reset`.
    watchdog : Watchdog
        Faults per kind (:data:`POSITION_FAULT_KINDS`), the active one, the ring buffer of events.
    error : numpy.ndarray
        The last tracking error ``q_des - q`` (4,) [rad x 3, m].
    rate_error : numpy.ndarray
        The low-passed rate tracking error (4,) [rad/s x 3, m/s].
    trajectory : JointTrajectory or None
        What the loop follows (None while idle).
    limits : numpy.ndarray
        Motor torque limits (4,) [N m].
    """

    def __init__(self, device: Device, settings: PositionSettings | None = None, limit: str | ArrayLike = "nominal",
                 compiled: bool = True) -> None:
        if not isinstance(device, Device):
            raise InputError(f"device: expected an nhh_pin.Device, got {type(device).__name__}")
        if settings is not None and not isinstance(settings, PositionSettings):
            raise InputError(f"settings: expected PositionSettings, got {type(settings).__name__}")
        self.device = device
        self.settings = s = settings or PositionSettings()
        tr = device.transmission
        if isinstance(limit, str):
            if limit not in ("nominal", "peak"):
                raise InputError(f"limit: expected 'nominal', 'peak' or 4 motor torques [N m], got {limit!r}")
            limits = (tr.nominal if limit == "nominal" else tr.peak).copy()
        else:
            limits = check_motor_limits(limit, tr.peak, "limit")
        self.limits = limits
        self.laws: PositionLawSet = COMPILED if compiled else PYTHON
        self._ratios = tr.ratios.copy()
        act = device.actuated_idx
        self._lo, self._hi = device.lower[act].copy(), device.upper[act].copy()
        self._centers = device.q_home[act[:3]].copy()
        self._kp, self._ki = np.array(s.kp), np.array(s.ki)
        self._max_integral = np.array(s.max_integral)
        self._integral = np.zeros(4)
        self._max_effort, self._bound = np.array(s.max_effort), np.array(s.tracking_bound)
        self._rate_bound = np.array(s.rate_bound)
        self.rate_error = np.zeros(4)
        self._coulomb, self._viscous = np.array(s.coulomb), np.array(s.viscous)
        self.watchdog = Watchdog(s.safety.recovery_cycles, s.safety.event_log_size, POSITION_FAULT_KINDS)
        self._command = np.zeros(4)
        self._rates = np.zeros(4)
        self._q_guess: Vector | None = None
        self._twist = np.zeros(6)  # (the rate law's handle twist: unused here)
        self._eye3 = np.eye(3)
        self._ref = np.zeros(R_SIZE)  # the reference row (position_laws.R_Q ...)
        self._table = np.zeros((1, R_SIZE))
        self._friction, self._tau = np.zeros(4), np.zeros(4)
        self.error = np.zeros(4)
        self.reset()
        if self.laws.compiled:
            self._warm_up()

    def _warm_up(self) -> None:
        """One call of every compiled law with a cycle's argument types (compiled or loaded now, not in a cycle)."""
        laws, z4 = self.laws, np.zeros(4)
        laws.check_reading(self.device.actuated(self.device.home()), self._centers, self._lo, self._hi, 0.0)
        laws.clock_ok(1e-3, 1e-5, 5e-3)
        for prev in (z4, _readonly(np.zeros(4))):
            laws.update_rates(z4, prev, True, 1e-3, 50.0, np.zeros(4), z4[:3], z4[:3], self._eye3, self._eye3, False,
                              1.0, 50.0, np.zeros(6))
        ref = np.zeros(R_SIZE)
        laws.reference_into(0.0, 0.0, 1e-3, _readonly(np.zeros((2, R_SIZE))), ref)
        laws.tracking_check(ref[R_Q:R_QD], z4, self._bound, np.zeros(4))
        for prev in (np.zeros(4), _readonly(np.zeros(4))):  # step()'s arrays are writable; a caller's may not be
            laws.rate_check(ref[R_QD:R_FF], z4, prev, 1e-3, 0.5, np.zeros(4), self._rate_bound)
            laws.position_command_into(prev, z4, ref, z4, self._ki, self._max_effort, self._max_integral,
                                       self._ratios, 1e-3, np.zeros(4), np.zeros(4))
        laws.filter_gain(50.0, 1e-3)
        laws.friction_into(ref[R_QD:R_FF], self._ratios, z4, z4, 1.0, np.zeros(4))
        laws.output_into(z4, np.zeros(4), self.limits, 1.0)

    # ------------------------------------------------------------------ lifecycle
    def reset(self) -> None:
        """Idle: forget the reference, the tracking stop and the rate estimate (the watchdog's record is kept).

        A latched stop's event stops being the active :attr:`fault` (the reset acknowledges it; it stays in
        :attr:`events` and ``watchdog.last_fault``); another active fault clears over good readings, as always.
        The motor command is not reset: the next commands move from it at the slew limit.
        """
        stop = getattr(self, "stop", None)
        if stop is not None and self.watchdog.fault is stop:
            self.watchdog.acknowledge()
        self.trajectory: JointTrajectory | None = None
        self._t0: float | None = None
        self.stop: Event | None = None
        self._t_prev: float | None = None
        self._qa_prev: Vector | None = None
        self._rates[:] = 0.0
        self._integral[:] = 0.0
        self.rate_error[:] = 0.0
        self._done = False
        self.qa: Vector | None = None  # the last accepted reading
        self.status = "idle"

    def start(self, q0: ArrayLike | None = None) -> None:
        """Hold the assembled configuration ``q0`` (default: the design's mechanical home), as after homing."""
        q = self.device.home() if q0 is None else self.device.check_q(q0)
        self._begin(JointTrajectory.from_configurations(self.device, q[None], self.settings.dt))

    @property
    def command(self) -> Vector:
        """The last motor command (4,) [N m] (a copy)."""
        return self._command.copy()

    @property
    def qa_dot(self) -> Vector:
        """The filtered joint rates (4,) [rad/s x 3, m/s] (a copy)."""
        return self._rates.copy()

    @property
    def reference(self) -> Vector:
        """The last reference ``q_des`` (4,) [rad x 3, m] (a copy)."""
        return self._ref[R_Q:R_QD].copy()

    @property
    def rate_reference(self) -> Vector:
        """The last reference rates ``qd_des`` (4,) [rad/s x 3, m/s] (a copy)."""
        return self._ref[R_QD:R_FF].copy()

    @property
    def feedforward(self) -> Vector:
        """The last reference's feed-forward motor torques (4,) [N m]: gravity, inertia and velocity terms, no friction."""
        return self._ref[R_FF:R_D].copy()

    @property
    def damping(self) -> Vector:
        """The last reference's damping matrix (4, 4) [N m s/rad x 3, N s/m] (:class:`PositionSettings`)."""
        return self._ref[R_D:R_K].reshape(4, 4).copy()

    @property
    def fault(self) -> Event | None:
        """The active watchdog event (None when clear)."""
        return self.watchdog.fault

    @property
    def events(self) -> deque[Event]:
        """The ring buffer of events (faults and the tracking stop)."""
        return self.watchdog.events

    def motors_stopped(self) -> None:
        """The motors were commanded to zero outside the loop: the next commands start from zero at the slew limit."""
        self._command = np.zeros(4)

    def ramp_down(self) -> Vector:
        """The next command (4,) [N m] towards zero at the slew limit."""
        return self._output_zero()

    # ------------------------------------------------------------------ references
    def _refuse_if_stopped(self) -> None:
        """The first check of a new reference: a latched stop is released by :meth:`reset` only."""
        if self.stop is not None:
            raise NhhError(f"the tracking stop is latched ({self.stop.message}): reset() first")

    def _begin(self, traj: JointTrajectory) -> None:
        self._refuse_if_stopped()
        self._table = self.reference_table(traj)
        self.trajectory, self._t0, self._done = traj, None, False
        self._q_guess = traj.configurations[-1]  # the assembly mode to find the handle in after a reset

    def reference_table(self, traj: JointTrajectory) -> Vector:
        """The rows (n, 44) the cycle interpolates for ``traj`` (layout :data:`~nhh_pin.control.position_laws.R_Q`).

        The joints and rates; the feed-forward motor torques: gravity, plus ``M qdd / ratios`` with
        ``inertia_feedforward``, plus ``C(q, qd) qd / ratios`` with ``velocity_feedforward``; the damping and
        stiffness matrices of each sample's inertia ``M`` (:class:`PositionSettings`: ``kp`` with its modes capped at
        ``max_frequency``, every mode damped by ``damping_ratio``).

        Raises
        ------
        SingularConfigurationError
            A sample closer to a parallel singularity than ``min_singularity_index``.
        UnreachablePose
            A sample whose feed-forward (gravity, inertia, velocity terms) exceeds a motor's limit: near a parallel
            singularity both grow without bound, and a clipped feed-forward cannot follow the plan.
        """
        s, n = self.settings, traj.samples
        index = np.array([self.device.parallel_singularity_index(q, check_closure=False) for q in traj.configurations])
        near = np.flatnonzero(~(index >= s.min_singularity_index))
        if near.size:
            k = int(near[0])
            raise SingularConfigurationError(f"trajectory: sample {k} (t = {k * traj.dt:.4f} s) comes to a parallel "
                                             f"singularity index of {index[k]:.3g}, below min_singularity_index "
                                             f"{s.min_singularity_index:.3g}: plan around it")
        ff = np.array(traj.gravity)
        if s.inertia_feedforward:
            ff += np.einsum("nij,nj->ni", traj.inertia, traj.qdd) / self._ratios
        if s.velocity_feedforward:
            ff += self.velocity_efforts(traj) / self._ratios
        over = ~(np.abs(ff) <= self.limits)
        if over.any():  # beyond the motors (near a singularity the inertia and gravity grow without bound)
            k, j = (int(x) for x in np.argwhere(over)[0])
            raise UnreachablePose(f"trajectory: sample {k} (t = {k * traj.dt:.4f} s) needs a feed-forward of "
                                  f"{ff[k, j]:.4g} N m on motor {j + 1}, beyond its limit {self.limits[j]:.4g} N m "
                                  f"(gravity {traj.gravity[k, j]:.4g} N m): too close to a singularity, or too fast")
        M = 0.5 * (traj.inertia + traj.inertia.transpose(0, 2, 1))
        lam, U = np.linalg.eigh(M)
        if not (lam > 0).all():
            raise InputError("trajectory: the actuated inertia is not positive definite at a sample")
        root = np.einsum("nij,nj,nkj->nik", U, np.sqrt(lam), U)  # M^1/2
        inv_root = np.einsum("nij,nj,nkj->nik", U, 1.0 / np.sqrt(lam), U)  # M^-1/2
        A = inv_root * self._kp[None, None, :] @ inv_root  # M^-1/2 diag(kp) M^-1/2
        w2, V = np.linalg.eigh(0.5 * (A + A.transpose(0, 2, 1)))
        w2 = np.minimum(np.maximum(w2, 0.0), (2.0 * math.pi * s.max_frequency) ** 2)
        K = root @ np.einsum("nij,nj,nkj->nik", V, w2, V) @ root
        D = 2.0 * s.damping_ratio * root @ np.einsum("nij,nj,nkj->nik", V, np.sqrt(w2), V) @ root
        table = np.hstack([traj.q, traj.qd, ff, D.reshape(n, 16), K.reshape(n, 16)])
        return _readonly(np.ascontiguousarray(table))

    def velocity_efforts(self, traj: JointTrajectory) -> Vector:
        """The model's velocity-product efforts ``C(q, qd) qd`` (n, 4) [N m x 3, N] along ``traj`` (zero at rest).

        The actuated efforts of the closed chain's inverse dynamics at each sample's configuration and rates with
        zero actuated acceleration, less gravity: Coriolis and centrifugal terms, and the closures' drift.
        """
        dyn, out = self.device.dynamics, np.zeros((traj.samples, 4))
        for k in np.flatnonzero(np.abs(traj.qd).max(axis=1) > 0):
            out[k] = dyn.velocity_efforts(traj.configurations[k], traj.qd[k])
        return out

    @property
    def stiffness(self) -> Vector:
        """The last reference's stiffness matrix (4, 4) [N m/rad x 3, N/m] (:class:`PositionSettings`)."""
        return self._ref[R_K:R_SIZE].reshape(4, 4).copy()

    def _configuration(self) -> tuple[Vector, Vector]:
        """The configuration (nq,) and rates (4,) the next reference starts from: the reference's, else the reading's."""
        dev = self.device
        traj = self.trajectory
        if traj is not None:
            k = self._sample_index(traj)
            if self._t0 is None or self._done or k == traj.samples - 1:
                return traj.configurations[-1 if self._done else k].copy(), np.zeros(4)
            return dev.fk(self.reference, q_guess=traj.configurations[k]), self.rate_reference
        if self.qa is None:
            raise NhhError("no reference and no reading yet: start(q0), or run a cycle first")
        return dev.fk(self.qa, q_guess=dev.home() if self._q_guess is None else self._q_guess), np.zeros(4)

    def _sample_index(self, traj: JointTrajectory) -> int:
        """The sample of ``traj`` the last cycle stepped on (0 before the first cycle of it)."""
        if self._t0 is None or self._t_prev is None:
            return 0
        return int(min(traj.samples - 1, max(0, round((self._t_prev - self._t0) / traj.dt))))

    def _reference_acceleration(self) -> Vector:
        """The reference's acceleration (4,) [rad/s^2 x 3, m/s^2] at the last cycle's sample, within the limits.

        A stop planned from the rates alone would start from zero acceleration: called while the reference
        decelerates towards a goal at the stroke's end, it would first re-accelerate and plan past the goal.
        """
        traj = self.trajectory
        if traj is None or self._t0 is None or self._t_prev is None or self._done:
            return np.zeros(4)
        limit = np.array(self.settings.max_acceleration)
        return np.clip(traj.qdd[self._sample_index(traj)], -limit, limit)

    def hold(self, pose: tuple[float, float, float, float] | None = None) -> None:
        """Hold the task pose ``(psi, theta, phi, T)`` [rad, rad, rad, m] (default: where the reference, or the handle, is).

        The pose must lie within the tracking bound of the current reference (far poses: :meth:`move_to`). In
        mid-move, the reference stops along a jerk-limited joint move (``stop_jerk``) from its current rates and
        accelerations (ruckig) and
        returns to where it was when called (or goes to ``pose``): a reference that stopped at once would
        trip the rate tracking stop.

        Raises
        ------
        InputError, UnreachablePose
            A pose that is not finite, outside the task workspace or the reach, or too far from the reference.
        NhhError
            The tracking stop is latched, or there is no reading yet.
        """
        self._refuse_if_stopped()
        q_now, rate = self._configuration()
        s = self.settings
        if np.abs(rate).max() > 0:  # in mid-move: a jerk-limited stop from the reference's state, back to where it was
            q_goal = q_now if pose is None else self._pose_configuration(pose)
            traj = joint_move(self.device, q_now, q_goal, s.max_velocity, s.max_acceleration, s.stop_jerk, s.dt, rate,
                              self._reference_acceleration())
            traj.check(s.max_velocity, s.max_acceleration)
            self._begin(traj)
            return
        if pose is None:
            q = q_now
        else:
            q = self._pose_configuration(pose)
            far = np.abs(self.device.actuated(q) - self.device.actuated(q_now)) > self._bound
            if far.any():
                j = int(np.flatnonzero(far)[0])
                raise InputError(f"hold: the pose is {abs(self.device.actuated(q)[j] - self.device.actuated(q_now)[j]):.4g}"
                                 f" {JOINT_UNITS[j][1]} from the reference on joint {JOINT_UNITS[j][0]}, beyond the "
                                 f"tracking bound {self._bound[j]:.4g}: move_to() it")
        self._begin(JointTrajectory.from_configurations(self.device, q[None], self.settings.dt))

    def _pose_configuration(self, pose: object) -> Vector:
        if not (isinstance(pose, (tuple, list, np.ndarray)) and len(pose) == 4):
            raise InputError(f"pose: expected (psi, theta, phi, T) [rad, rad, rad, m], got {pose!r}")
        psi, theta, phi, T = (as_scalar(x, n) for x, n in zip(pose, ("psi", "theta", "phi", "T"), strict=True))
        axis = np.array([math.sin(psi) * math.sin(theta), -math.cos(psi) * math.sin(theta), math.cos(theta)])
        task_poses(self.device, (T * axis)[None], [phi])  # in the task workspace (the message says what is out)
        return self.device.ik(psi, theta, phi, T)

    @staticmethod
    def _goal(pose: object) -> tuple[float, float, float, float]:
        p = [float(x) for x in pose]  # type: ignore[attr-defined]  # (checked by _pose_configuration)
        return (p[0], p[1], p[2], p[3])

    def move_to(self, pose: tuple[float, float, float, float], space: str = "handle") -> JointTrajectory:
        """Plan and start a move to the task pose ``(psi, theta, phi, T)`` [rad, rad, rad, m]; returns the plan.

        ``space="handle"``: along the handle's natural path (:func:`~nhh_pin.control.trajectory.handle_move`)
        under the handle and torsion limits, from a reference at rest, slowed down where a joint would exceed its
        rate or acceleration limit; ``"joint"``: jerk-limited in joint
        space (:func:`~nhh_pin.control.trajectory.joint_move`) under the joint limits, from the reference's
        current rates. Both are checked against the joint rate and acceleration limits.

        Raises
        ------
        InputError, UnreachablePose
            A bad pose or ``space``, a pose outside the task workspace or the reach, a plan beyond the limits.
        JointLimitError
            A goal whose joints come within ``tracking_bound`` of their range (the stroke's ends): an overshoot
            there would read outside the encoders' range, a fault of its own rather than a tracking stop.
        NhhError
            The tracking stop is latched, or there is no reading yet.
        """
        self._refuse_if_stopped()
        s = self.settings
        if space not in ("handle", "joint"):
            raise InputError(f"space: expected 'handle' or 'joint', got {space!r}")
        q_goal = self._pose_configuration(pose)
        qa_goal = self.device.actuated(q_goal)
        near = np.flatnonzero(~((qa_goal >= self._lo + self._bound) & (qa_goal <= self._hi - self._bound)))
        if near.size:  # an overshoot within the tracking bound would leave the encoders' range: a fault, no stop
            j = int(near[0])
            name, unit = JOINT_UNITS[j]
            raise JointLimitError(f"move_to: the goal's {name} = {qa_goal[j]:.6g} {unit} is within the tracking bound "
                                  f"{self._bound[j]:.4g} {unit} of its range [{self._lo[j]:.6g}, {self._hi[j]:.6g}] "
                                  f"{unit}: keep goals that far inside")
        q0, rate = self._configuration()
        if space == "handle":
            if np.abs(rate).max() > 0:
                raise InputError(f"move_to(space='handle') starts from rest; the reference moves at {rate.tolist()}: "
                                 "wait for the end of the move, or move in joint space")
            traj = handle_move(self.device, q0, self._goal(pose),
                               s.handle_speed, s.handle_acceleration, s.handle_jerk, s.torsion_speed,
                               s.torsion_acceleration, s.torsion_jerk, s.dt, s.max_velocity, s.max_acceleration)
        else:
            traj = joint_move(self.device, q0, q_goal, s.max_velocity, s.max_acceleration, s.max_jerk, s.dt, rate)
        traj.check(s.max_velocity, s.max_acceleration)
        self._begin(traj)
        return traj

    def follow(self, trajectory: JointTrajectory) -> None:
        """Follow ``trajectory`` from the next cycle on (its time 0 at that cycle's stamp).

        It must be built for this loop's device (its configurations close this device's loops, with this device's
        gravity and inertia), start within the tracking bound and the rate bound of the current reference (or of
        the handle, while idle) and within ``stop_jerk`` of its acceleration, and respect the joint rate and
        acceleration limits and ``stop_jerk``, the sharpest jerk the loop plans itself.

        Raises
        ------
        InputError
            Not a :class:`~nhh_pin.control.trajectory.JointTrajectory`, another device's, beyond the limits,
            starting too far.
        ClosureViolation
            Configurations that do not close this device's loops (another design's).
        JointLimitError
            A sample outside the joint limits.
        UnreachablePose
            A sample whose feed-forward is beyond the motors.
        NhhError
            The tracking stop is latched, or there is no reading yet.
        """
        if not isinstance(trajectory, JointTrajectory):
            raise InputError(f"trajectory: expected a JointTrajectory, got {type(trajectory).__name__}")
        self._refuse_if_stopped()
        s = self.settings
        trajectory.check(s.max_velocity, s.max_acceleration, s.stop_jerk)
        act = self.device.actuated_idx
        out = ~((trajectory.q >= self.device.lower[act] - 1e-9) & (trajectory.q <= self.device.upper[act] + 1e-9))
        if out.any():
            k, j = (int(x) for x in np.argwhere(out)[0])
            raise JointLimitError(f"follow: sample {k} (t = {k * trajectory.dt:.4f} s): joint {JOINT_UNITS[j][0]} = "
                                  f"{trajectory.q[k, j]:.6g} {JOINT_UNITS[j][1]} outside its limits "
                                  f"[{self.device.lower[act][j]:.6g}, {self.device.upper[act][j]:.6g}]")
        self._check_built_here(trajectory)
        q_now, rate = self._configuration()
        rate_gap = np.abs(trajectory.qd[0] - rate)
        if (rate_gap > self._rate_bound).any():
            j = int(np.argmax(rate_gap / self._rate_bound))
            raise InputError(f"follow: the trajectory starts at a rate {rate_gap[j]:.4g} {JOINT_UNITS[j][1]}/s from the "
                             f"reference's on joint {JOINT_UNITS[j][0]}, beyond the rate bound {self._rate_bound[j]:.4g}: "
                             "start it from the reference's rates")
        jerk = np.abs(trajectory.qdd[0] - self._reference_acceleration()) / s.dt  # (a step in one cycle, whatever
        if (jerk > np.array(s.stop_jerk) * (1 + 1e-6)).any():  # the trajectory's own sample period)
            j = int(np.argmax(jerk / np.array(s.stop_jerk)))
            raise InputError(f"follow: the trajectory starts at an acceleration {trajectory.qdd[0, j]:.4g} "
                             f"{JOINT_UNITS[j][1]}/s^2 on joint {JOINT_UNITS[j][0]}, a jerk of {jerk[j]:.4g} "
                             f"{JOINT_UNITS[j][1]}/s^3 from the reference's, beyond stop_jerk {s.stop_jerk[j]:.4g}: start "
                             "it from the reference's acceleration")
        gap = np.abs(trajectory.q[0] - self.device.actuated(q_now))
        if (gap > self._bound).any():
            j = int(np.argmax(gap / self._bound))
            raise InputError(f"follow: the trajectory starts {gap[j]:.4g} {JOINT_UNITS[j][1]} from the reference on "
                             f"joint {JOINT_UNITS[j][0]}, beyond the tracking bound {self._bound[j]:.4g}: move_to() "
                             "its start first")
        self._begin(trajectory)

    def _check_built_here(self, traj: JointTrajectory) -> None:
        """Refuse a trajectory built for another device (its configurations, gravity and inertia are the loop's).

        Its joints must be its configurations' actuated joints; its first, middle and last configurations must
        close this device's loops, with this device's gravity compensation and actuated inertia (a trajectory
        of another design, or of another mass model, would feed the wrong torques forward).
        """
        dev = self.device
        if traj.configurations.shape[1] != dev.model.nq:
            raise InputError(f"trajectory: configurations of {traj.configurations.shape[1]} coordinates, this device "
                             f"has {dev.model.nq}: built for another device")
        if not np.allclose(traj.configurations[:, dev.actuated_idx], traj.q, rtol=0.0, atol=1e-9):
            raise InputError("trajectory: its joints q are not its configurations' actuated joints")
        for k in sorted({0, traj.samples // 2, traj.samples - 1}):
            ours = sample_terms(dev, dev.check_q(traj.configurations[k]))  # ClosureViolation: another design's
            for name, mine, theirs in zip(("gravity", "inertia"), ours, (traj.gravity[k], traj.inertia[k]), strict=True):
                if not np.allclose(theirs, mine, rtol=1e-9, atol=1e-12):
                    raise InputError(f"trajectory: sample {k}'s {name} differs from this device's by up to "
                                     f"{np.abs(np.asarray(theirs) - mine).max():.3g}: built for another device or "
                                     "mass model (build it with this loop's device)")

    # ------------------------------------------------------------------ cycle
    def _output_zero(self) -> Vector:
        self.laws.output_into(np.zeros(4), self._command, self.limits, self.settings.safety.max_torque_step)
        return self._command.copy()

    def _fault(self, t: float, kind: str, message: str) -> Vector:
        self.watchdog.trip(t, kind, message)
        self.status = "stopped" if self.stop is not None else "fault"  # a latched stop stays one until reset()
        if self.stop is not None or self.trajectory is None or self.settings.safety.fault_mode == "zero":
            return self._output_zero()
        self.laws.output_into(self._gravity_at(t), self._command, self.limits, self.settings.safety.max_torque_step)
        return self._command.copy()

    def _gravity_at(self, t: float) -> Vector:
        """The reference's gravity compensation (4,) [N m] at its sample nearest ``t`` [s] (faults, recovery).

        Gravity only: the inertia feed-forward of a moving reference would push a handle the loop cannot see.
        """
        traj = self.trajectory
        assert traj is not None
        k = 0 if self._t0 is None else int(min(traj.samples - 1, max(0, round((t - self._t0) / traj.dt))))
        return np.asarray(traj.gravity[k])

    def step(self, encoders: ArrayLike, t: float, imu: object = None, drive: object = None) -> Vector:
        """Motor torques (4,) [N m] for the readings ``(theta1, theta2, theta3, T)`` [rad, rad, rad, m] at ``t`` [s].

        ``imu`` is accepted for the driver loop's contract and not used. ``drive``: what the driver reports
        with the sample (None, or a :class:`~nhh_pin.control.safety.DriveFault`): a drive fault latches the
        stop (zero torque at once, until :meth:`reset`). Never raises: a bad reading or clock is a watchdog
        fault (module docstring).
        """
        laws, s = self.laws, self.settings
        if drive is not None:
            fault = drive_fault_of(drive)
            self.watchdog.trip(fault_stamp(t, self._t_prev or 0.0), fault.kind, f"{fault.message}: motors off until "
                                                                                  "reset()")
            self.stop = self.watchdog.fault
            self.status = "stopped"
            self._command = np.zeros(4)
            return np.zeros(4)
        try:
            qa = np.array(encoders, dtype=np.float64).reshape(4)
            t = float(t)
        except (TypeError, ValueError):
            return self._fault(self._t_prev or 0.0, "non_finite_encoder", f"unreadable sample {encoders!r} at {t!r}")
        if not math.isfinite(t):
            return self._fault(self._t_prev or 0.0, "clock", f"time stamp {t!r} is not finite")
        code = laws.check_reading(qa, self._centers, self._lo, self._hi, s.safety.range_margin)
        if code == 1:
            return self._fault(t, "non_finite_encoder", f"non-finite reading {qa.tolist()}")
        if code == 2:
            return self._fault(t, "encoder_out_of_range", f"reading {np.round(qa, 6).tolist()} outside the joint "
                                                          f"range [{self._lo.tolist()}, {self._hi.tolist()}]")
        t_prev = self._t_prev
        self._t_prev = t
        if t_prev is not None and not laws.clock_ok(t - t_prev, s.safety.min_dt, s.safety.stale_timeout):
            self._qa_prev = None  # no rate across a bad step
            if self._t0 is not None and t < t_prev:  # a clock that jumps back moves the plan's time base with it
                self._t0 += t - t_prev  # (else the reference would replay its plan from the start, far from the
                # handle); a gap forwards is real time that passed, with the device moving: the reference goes on
            return self._fault(t, "clock", f"time step {(t - t_prev) * 1000:.3f} ms outside "
                                           f"[{s.safety.min_dt * 1000:.3f}, {s.safety.stale_timeout * 1000:.3f}] ms")
        prev = self._qa_prev
        laws.update_rates(qa, qa if prev is None else prev, prev is not None, 1.0 if t_prev is None else t - t_prev,
                          s.velocity_cutoff, self._rates, qa[:3], qa[:3], self._eye3, self._eye3, False, 1.0,
                          s.velocity_cutoff, self._twist)
        self._qa_prev = self.qa = qa
        traj = self.trajectory
        if self.stop is not None:
            self.status = "stopped"
            return self._output_zero()
        if traj is None:
            self.watchdog.good()  # (a fault clears over good readings while idle too)
            self.status = "idle"
            return self._output_zero()
        if self._t0 is None:
            self._t0 = t
        ref = self._ref
        self._done = laws.reference_into(t, self._t0, traj.dt, self._table, ref)
        j = laws.tracking_check(ref[R_Q:R_QD], qa, self._bound, self.error)
        jr = -1 if prev is None or t_prev is None else laws.rate_check(
            ref[R_QD:R_FF], qa, prev, t - t_prev, laws.filter_gain(s.rate_cutoff, t - t_prev), self.rate_error,
            self._rate_bound)
        if j >= 0 or jr >= 0:
            if j >= 0:
                name, unit = JOINT_UNITS[j]
                msg = (f"tracking error of {name} {self.error[j]:.4g} {unit} beyond the bound {self._bound[j]:.4g} "
                       f"{unit} (reference {ref[R_Q + j]:.6g}, reading {qa[j]:.6g}): motors off until reset()")
            else:
                name, unit = JOINT_UNITS[jr]
                msg = (f"rate tracking error of {name} {self.rate_error[jr]:.4g} {unit}/s beyond the bound "
                       f"{self._rate_bound[jr]:.4g} {unit}/s (reference rate {ref[R_QD + jr]:.4g} {unit}/s): motors off "
                       "until reset()")
            self.watchdog.trip(t, "tracking_error", msg)
            self.stop = self.watchdog.fault
            self.status = "stopped"
            return self._output_zero()
        if not self.watchdog.good():  # a fault clearing: the gravity compensation at the reference only
            self.status = "recovering"
            if s.safety.fault_mode == "zero":
                return self._output_zero()
            laws.output_into(self._gravity_at(t), self._command, self.limits, s.safety.max_torque_step)
            return self._command.copy()
        laws.friction_into(ref[R_QD:R_FF], self._ratios, self._coulomb, self._viscous, s.friction_smoothing,
                           self._friction)
        laws.position_command_into(qa, self._rates, ref, self._friction, self._ki, self._max_effort,
                                   self._max_integral, self._ratios, 0.0 if t_prev is None else t - t_prev,
                                   self._integral, self._tau)
        laws.output_into(self._tau, self._command, self.limits, s.safety.max_torque_step)
        self.status = "holding" if self._done else "moving"
        return self._command.copy()


def _readonly(a: Vector) -> Vector:
    a.flags.writeable = False
    return a

