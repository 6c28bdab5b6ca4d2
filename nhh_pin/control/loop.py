"""The haptic loop: encoder readings (and an IMU) in, motor torques out, every cycle, safely.

Each :meth:`HapticLoop.step` takes the four actuated readings ``(theta1, theta2, theta3, T)``
[rad, rad, rad, m] (revolute readings in any 2 pi branch: they are unwrapped into the joint-limit
branch, home +- pi), a time stamp [s] and, optionally, a measurement of the shaft orientation
(an IMU on the serial part: rotation matrix, unit quaternion ``(w, x, y, z)`` or unit axis, base
frame). It

1. checks the readings and the clock (the time stamp is taken on every readable sample);
2. tracks the pose (:class:`~nhh_pin.control.tracking.PoseTracker`): warm-started forward
   kinematics in reduced coordinates, refused on a mode change; IMU consistency; re-establishing
   the assembly mode from the IMU after a near-singular stretch;
3. runs **one** Pinocchio kinematics pass on the loop's :class:`~nhh_pin.closed_chain.ChainState`
   and reads the handle's :class:`~nhh_pin.model.HandleTerms` from it (Jacobian, task map,
   gravity compensation blended near singularities, placement, singularity index, fade);
4. estimates the rates: ``qa_dot`` from encoder differences and the handle twist from differences
   of the handle placement (``dp / dt``, ``log3(R R_prev^T) / dt``), both through a first-order
   low-pass (:class:`~nhh_pin.control.filters.LowPassFilter`). Differencing the placement rather
   than mapping ``qa_dot`` through ``J_h`` keeps the estimate right near parallel singularities,
   where ``J_h`` grows without bound and the product of a lagging ``qa_dot`` with it would not;
5. asks the environment for the wrench, scales it by the singularity fade and applies the safety
   layer (:mod:`~nhh_pin.control.safety`), then renders it with the persistent wrench renderer;
6. clips the command to the motor limits, limits its change per cycle, and returns it [N m].

Statuses (:attr:`HapticLoop.status`): ``"unhomed"`` (no pose: zero torque, nothing rendered),
``"uncertain"`` (near a parallel singularity: gravity compensation only), ``"fault"`` (the
watchdog's fallback), ``"recovering"`` (a fault clearing: gravity compensation only), or the
renderer's status (``"exact"``, ``"qp"``, ``"fallback"``, ``"gravity_clipped"``: normal operation).

Frozen encoders. Four bit-identical readings for ``frozen_cycles`` cycles while the commanded
force exceeds ``frozen_force`` (the handle must then move, unless a hand holds it perfectly
still to the encoders' resolution, the false alarm this rule accepts: a hand's tremor moves the
encoders by several counts every few milliseconds) or after the handle was moving faster than
``frozen_speed`` (an exact stop from that speed is not physical) is a "frozen_encoder" fault. The
encoders then no longer tell the pose: the loop loses it (zero torque, unhomed until started
again or established by the IMU).

Encoder jumps. A reading the warm step cannot follow (farther than ``TrackingSettings.max_step``
from the tracked pose) is either a real change of mode or a glitch. With an IMU that still sees
the tracked pose and no assembly mode of the reading, it is a glitch: an "encoder_jump" fault
that keeps the pose (gravity compensation at it) until the readings agree again. Otherwise the
pose is lost ("pose_lost").
"""

from __future__ import annotations

import math
import time
from collections import deque

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ..closed_chain import ChainState
from ..errors import InputError, NhhError, SingularConfigurationError
from ..kinematics import ShaftOrientation, parse_shaft_orientation
from ..model import Device, HandleTerms, handle_terms
from .environments import Environment, HandleState
from .filters import LowPassFilter
from .kernel import CycleKernel, ExactBoxQP, limit_wrench_into, output_into, render_exact, render_saturated, update_rates
from .qp import BoxLeastSquares
from .safety import Event, FaultKind, SafetySettings, Watchdog, limit_wrench, slew_limit
from .tracking import PoseTracker, TrackingSettings
from .wrench import WrenchRenderer

__all__ = ["NORMAL_STATUSES", "STAGES", "HapticLoop"]

Vector = NDArray[np.float64]
#: Stages timed with ``profile=True``.
STAGES = ("fk", "terms", "environment", "render", "total")
#: Statuses of normal operation (the renderer's): the loop renders the environment.
NORMAL_STATUSES = frozenset({"exact", "qp", "fallback", "gravity_clipped"})
_TWO_PI = 2.0 * math.pi


class HapticLoop:
    """The per-cycle controller: build once, :meth:`start` from a known pose, call :meth:`step` every cycle.

    Parameters
    ----------
    device : Device
        The device model.
    environment : Environment
        What the hand touches: ``environment.wrench(state)`` every cycle.
    safety : SafetySettings, optional
        Limits of the safety layer.
    limit : {"nominal", "peak"} or array_like
        Motor limits of the renderer (see :class:`~nhh_pin.control.wrench.WrenchRenderer`).
    profile : bool
        Record per-stage times in :attr:`stage_times` [s].
    renderer : WrenchRenderer, optional
        The wrench renderer (default: a new one with ``limit``); anything with its ``command``
        and ``limits`` (fault injection, another solver).
    tracking : TrackingSettings, optional
        Thresholds of the pose tracking.
    compiled : bool
        Run the warm fk and the handle terms in the compiled kernel
        (:class:`~nhh_pin.control.kernel.CycleKernel`: the same results, ~10 x faster); False, or
        a model the kernel does not support, keeps the Python path (one Pinocchio pass per cycle).

    Attributes
    ----------
    q : numpy.ndarray or None
        The tracked configuration (None while unhomed).
    state : HandleState or None
        The handle at the last cycle with a pose.
    wanted : numpy.ndarray
        The wrench after the safety layer at the last cycle [N, N m].
    status : str
        See the module docstring.
    watchdog : Watchdog
        Active fault, counts per kind, ring buffer of events.
    """

    def __init__(self, device: Device, environment: Environment, safety: SafetySettings | None = None,
                 limit: str | ArrayLike = "nominal", profile: bool = False, renderer: WrenchRenderer | None = None,
                 tracking: TrackingSettings | None = None, compiled: bool = True) -> None:
        if not isinstance(environment, Environment):
            raise InputError(f"environment: expected an object with a wrench(state) method, got {environment!r}")
        self.device = device
        self.environment = environment
        self.safety = safety or SafetySettings()
        self.renderer = renderer if renderer is not None else WrenchRenderer(device, limit=limit)
        self.limits = np.asarray(self.renderer.limits, dtype=float).copy()
        self._ratios = np.asarray(self.renderer.ratios, dtype=float).copy()
        act = device.actuated_idx
        self._lo, self._hi = device.lower[act], device.upper[act]
        self._centers = device.q_home[act[:3]].copy()
        self._chain_state = ChainState(device.chain)
        self._filter = LowPassFilter(self.safety.velocity_cutoff, 4)
        self._twist_filter = LowPassFilter(self.safety.velocity_cutoff, 6)
        # --- compiled kernel (issue 15): same results as the Python path, see control/kernel.py
        self.kernel: CycleKernel | None = None
        if compiled:
            try:
                self.kernel = CycleKernel(device, self.safety.blend)
            except InputError:  # a model the kernel does not support: the Python path
                self.kernel = None
        warm = self.kernel.warm if self.kernel is not None else None
        self.tracker = PoseTracker(device.kinematics, tracking or TrackingSettings(), warm)
        if self.kernel is not None:
            s, ts = self.safety, self.tracker.settings
            self.kernel.configure(self._centers, self._lo, self._hi, s.range_margin, s.min_dt, s.stale_timeout,
                                  ts.max_step, ts.uncertain_below, self._ratios, self.limits)
            self._wrench_limits = np.array([s.speed_limit, s.overspeed_damping, s.max_force, s.max_torque])
        self.watchdog = Watchdog(self.safety.recovery_cycles, self.safety.event_log_size)
        self.profile = profile
        self.stage_times: dict[str, deque[float]] = {k: deque(maxlen=1_000_000) for k in STAGES}
        self._command = np.zeros(4)
        self.reset()

    # ------------------------------------------------------------------ lifecycle
    def reset(self) -> None:
        """Unhomed: forget the pose, the velocity estimate and the ramp (the watchdog's record is kept)."""
        self.tracker.lose()
        self._qa_prev: Vector | None = None
        self._t_prev: float | None = None
        self._t_ramp: float | None = None
        self._filter.reset()
        self._twist_filter.reset()
        self._placement_prev: tuple[Vector, Vector] | None = None
        self._unchanged = 0
        self._speed_at_change = 0.0
        self._gravity_fallback = np.zeros(4)
        self._last_index = 1.0
        self.state: HandleState | None = None
        self.terms: HandleTerms | None = None
        self.wanted = np.zeros(6)
        self.fade = 0.0
        self.status = "unhomed"

    def start(self, q0: ArrayLike | None = None) -> None:
        """Seed the pose with the known configuration ``q0`` (default: the design's mechanical home).

        The homing procedure (:mod:`nhh_pin.hardware.homing`): hold the device at its mechanical
        home (:meth:`~nhh_pin.Device.home`), calibrate the encoder offsets there
        (:func:`~nhh_pin.hardware.calibrate_at_home`), then ``start()``;
        :meth:`nhh_pin.hardware.DeployedLoop.home` does both.

        Raises
        ------
        ClosureViolation, InputError
            ``q0`` is not an assembled configuration of this device.
        """
        q = self.device.home() if q0 is None else self.device.check_q(q0)
        self.tracker.start(q)
        self._t_ramp = None
        self.status = "tracking"

    @property
    def q(self) -> Vector | None:
        """The tracked configuration (nq,), or None while unhomed."""
        return self.tracker.q

    @property
    def fault(self) -> Event | None:
        """The active watchdog event (None when clear)."""
        return self.watchdog.fault

    @property
    def events(self) -> deque[Event]:
        """The ring buffer of watchdog events (fault onsets and changes of kind)."""
        return self.watchdog.events

    @property
    def qa_dot(self) -> Vector:
        """The filtered actuated rates (4,) [rad/s, m/s] (a copy)."""
        return self._filter.value.copy()

    # ------------------------------------------------------------------ outputs
    def _output(self, tau: Vector) -> Vector:
        """The final command: clipped to the limits, then slew-limited from the previous one."""
        tau = np.minimum(np.maximum(tau, -self.limits), self.limits)
        tau = slew_limit(tau, self._command, self.safety.max_torque_step)
        self._command = np.minimum(np.maximum(tau, -self.limits), self.limits)
        return self._command.copy()

    def _fault(self, t: float, kind: FaultKind, message: str) -> Vector:
        self.watchdog.trip(t, kind, message)
        self.status = "fault"
        self._t_ramp = None
        self.wanted = np.zeros(6)
        if self.safety.fault_mode == "zero" or self.tracker.status == "unhomed":
            return self._output(np.zeros(4))
        return self._output(self._gravity_fallback)

    def _lose_pose(self, t: float, message: str) -> Vector:
        self.tracker.lose()
        self._gravity_fallback = np.zeros(4)
        return self._fault(t, "pose_lost", message)

    # ------------------------------------------------------------------ cycle
    def step(self, encoders: ArrayLike, t: float, imu: object = None) -> Vector:
        """Motor torques (4,) [N m] for the readings ``(theta1, theta2, theta3, T)`` at time ``t`` [s].

        ``imu`` is an optional shaft-orientation measurement (module docstring). Never raises:
        every failure is a watchdog fault.
        """
        if self.kernel is not None:  # a normal cycle through the compiled kernel (issue 15), the same results
            fast = self._step_compiled(encoders, t, imu)
            if fast is not None:
                return fast
        prof = self.profile
        s = self.safety
        t0 = time.perf_counter() if prof else 0.0
        try:
            qa = np.array(encoders, dtype=float).reshape(4)  # a copy: drivers may refill one buffer
            t = float(t)
        except (TypeError, ValueError):
            return self._fault(self._t_prev or 0.0, "non_finite_encoder", f"unreadable sample {encoders!r} at {t!r}")
        if not math.isfinite(t):
            return self._fault(self._t_prev or 0.0, "clock", f"non-finite time stamp {t}")
        # the clock: the stamp is taken on every readable sample, so one late sample is one fault
        t_prev, self._t_prev = self._t_prev, t
        dt = None if t_prev is None else t - t_prev
        if not np.isfinite(qa).all():
            self._qa_prev = None
            return self._fault(t, "non_finite_encoder", f"non-finite reading {qa.tolist()} at t = {t}")
        c = self._centers
        qa[:3] = c - ((c - qa[:3] + math.pi) % _TWO_PI - math.pi)  # unwrap into the limit branch, home +- pi
        if not ((qa >= self._lo - s.range_margin).all() and (qa <= self._hi + s.range_margin).all()):
            self._qa_prev = None
            return self._fault(t, "encoder_out_of_range", f"reading {qa.tolist()} outside the joint range")
        measured: ShaftOrientation | None = None
        if imu is not None:
            try:
                measured = parse_shaft_orientation(imu, tolerance=1e-3)
            except InputError as exc:
                return self._fault(t, "imu", str(exc))
        if dt is not None and not (s.min_dt <= dt <= s.stale_timeout):
            self._qa_prev = None  # the velocity estimates restart from rest
            self._placement_prev = None
            self._filter.reset()
            self._twist_filter.reset()
            return self._fault(t, "clock", f"time stamp {t:.6g} s, {dt:.3g} s after the previous one (expected "
                                           f"[{s.min_dt:.0e}, {s.stale_timeout:.0e}] s)")
        # ------------------------------------------------------------ the pose
        tracker = self.tracker
        jumped = False
        if tracker.status == "unhomed":
            if measured is None or not tracker.may_attempt(t):
                return self._unhomed(qa, t)
            sel, why = tracker.establish(qa, measured, t)
            if sel is None:
                return self._unhomed(qa, t)
            tracker.start(sel.q)
            self._t_ramp = None
            q = sel.q
            jumped = True
        else:
            q_warm, why = tracker.warm(qa)
            if q_warm is None:
                if measured is not None:
                    if tracker.status == "uncertain" and not tracker.may_attempt(t):
                        q_warm = tracker.q  # hold the provisional pose until the next attempt is due
                    else:
                        sel, why_imu = tracker.establish(qa, measured, t)
                        if sel is not None:
                            q_warm = sel.q
                            tracker.start(q_warm)
                            self._t_ramp = None
                            jumped = True
                        elif tracker.provisional is not None:  # the modes still meet: hold, render nothing
                            q_warm = tracker.provisional
                            tracker.status = "uncertain"
                            jumped = True
                        elif self._last_index < tracker.settings.certain_above:
                            # at a double root the enumeration itself may miss the meeting modes:
                            # hold the last pose, render nothing, try again
                            q_warm = tracker.q
                            tracker.status = "uncertain"
                        elif (tracker.status == "tracking" and tracker.q is not None
                              and tracker.imu_error(measured, self.device.kinematics.shaft_rotation(tracker.q))
                              <= tracker.settings.imu_tolerance):
                            # the IMU still sees the tracked pose and no mode of the reading: the
                            # encoders jumped, not the handle. Keep the pose; a fault until they agree
                            self._qa_prev = None
                            return self._fault(t, "encoder_jump", f"reading {qa.tolist()} fits no pose the IMU "
                                                                  f"allows ({why}); the pose is kept")
                        else:
                            why = f"{why}; the IMU cannot re-establish it ({why_imu})"
                if q_warm is None:
                    return self._lose_pose(t, why)
            q = q_warm
        t1 = time.perf_counter() if prof else 0.0
        try:
            terms = self._handle_terms(q)
        except SingularConfigurationError:
            terms = None
        if terms is None or not (np.isfinite(terms.J_h).all() and np.isfinite(terms.tau_g).all()):
            # exactly on a singular root: keep the last compensation, render nothing, stay on the pose
            tracker.q = q
            tracker.status = "uncertain"
            self.status = "uncertain"
            self.wanted = np.zeros(6)
            return self._output(self._gravity_fallback)
        # ------------------------------------------------------------ near singularities, the IMU
        ts = tracker.settings
        index = self._last_index = terms.singularity_index
        if tracker.status == "tracking" and index < ts.uncertain_below:
            tracker.status = "uncertain"
        elif tracker.status == "uncertain" and index > ts.certain_above:
            if measured is None:
                return self._lose_pose(t, f"left a near-singular zone (index {index:.1e}) with no IMU to confirm the "
                                          "assembly mode")
            if tracker.may_attempt(t):
                sel, why = tracker.establish(qa, measured, t)
                if sel is None and not why.startswith("ambiguous"):
                    return self._lose_pose(t, f"after a near-singular zone: {why}")
                if sel is not None:
                    tracker.start(sel.q)
                    self._t_ramp = None
                    if np.abs(sel.q - q).max() > 1e-9:
                        q = sel.q
                        jumped = True
                        terms = self._handle_terms(q)
        if tracker.status == "tracking" and measured is not None:
            err = tracker.imu_error(measured, terms.placement.rotation)
            if err > ts.imu_tolerance:
                sel, why = tracker.establish(qa, measured, t)
                if sel is None:
                    return self._lose_pose(t, f"the IMU disagrees with the tracked pose by {math.degrees(err):.2f} deg "
                                              f"and cannot re-establish it ({why})")
                tracker.start(sel.q)
                self._t_ramp = None
                q = sel.q
                jumped = True
                terms = self._handle_terms(q)
        tracker.q = q
        self.terms = terms
        self._gravity_fallback = np.minimum(np.maximum(terms.tau_g / self._ratios, -self.limits), self.limits)
        # ------------------------------------------------------------ velocity and the handle state
        moved = self._qa_prev is None or not np.array_equal(qa, self._qa_prev)
        M = terms.placement
        p, R = M.translation.copy(), M.rotation.copy()
        if self._qa_prev is not None and dt is not None:
            self._filter.update((qa - self._qa_prev) / dt, dt)
            if self._placement_prev is not None and not jumped:
                p0, R0 = self._placement_prev
                self._twist_filter.update(np.concatenate([(p - p0) / dt, pin.log3(R @ R0.T) / dt]), dt)
        if jumped:  # the pose was re-established on another configuration: no rate across the jump
            self._twist_filter.reset()
        self._qa_prev = qa
        self._placement_prev = (p, R)
        qa_dot = self._filter.value.copy()
        twist = self._twist_filter.value.copy()
        v = twist[:3]
        speed = math.sqrt(float(v @ v))
        if not math.isfinite(speed):
            self._filter.reset()
            self._twist_filter.reset()
            return self._fault(t, "clock", "non-finite velocity estimate")
        self.state = HandleState(t, q, qa, qa_dot, p, R, v, twist[3:])
        if moved:
            self._unchanged = 0
            self._speed_at_change = speed
        else:
            self._unchanged += 1
        t2 = time.perf_counter() if prof else 0.0
        if speed > s.max_speed:
            return self._fault(t, "overspeed", f"handle speed {speed:.3f} m/s > {s.max_speed} m/s")
        # ------------------------------------------------------------ the wrench
        rendering = tracker.status == "tracking"
        if rendering:
            try:
                F = np.asarray(self.environment.wrench(self.state), dtype=float).reshape(6)
            except Exception as exc:  # noqa: BLE001 - any environment failure is a fault, by design
                return self._fault(t, "environment", f"{type(exc).__name__}: {exc}")
            if not np.isfinite(F).all():
                return self._fault(t, "environment", f"non-finite wrench {F.tolist()}")
        else:
            F = np.zeros(6)
        self.fade = terms.fade if rendering else 0.0
        if self._t_ramp is None and rendering:
            self._t_ramp = t
        ramp = (t - self._t_ramp) / s.ramp_time if self._t_ramp is not None else 0.0
        F = limit_wrench(F * self.fade, ramp, v, speed, s)
        if self._unchanged >= s.frozen_cycles and (math.hypot(*F[:3]) > s.frozen_force
                                                   or self._speed_at_change > s.frozen_speed):
            # the encoders no longer tell where the handle is: the pose is lost (zero torque, unhomed)
            self.tracker.lose()
            self._gravity_fallback = np.zeros(4)
            return self._fault(t, "frozen_encoder", f"readings unchanged for {self._unchanged} cycles while the handle "
                                                    f"must move (force {math.hypot(*F[:3]):.2f} N, speed before "
                                                    f"{self._speed_at_change:.3f} m/s): pose lost")
        if not self.watchdog.good():  # a fault is clearing: gravity compensation only, the ramp waits
            self.status = "recovering"
            self.wanted = np.zeros(6)
            self._t_ramp = None
            return self._output(self._gravity_fallback)
        self.wanted = F
        t3 = time.perf_counter() if prof else 0.0
        try:
            tau, status = self.renderer.command(terms, F)
            tau = np.asarray(tau, dtype=float)
        except Exception as exc:  # noqa: BLE001 - the command must stay safe whatever fails
            return self._fault(t, "solver", f"{type(exc).__name__}: {exc}")
        if tau.shape != (4,) or not np.isfinite(tau).all():
            return self._fault(t, "solver", f"the renderer returned {tau!r}: expected 4 finite torques")
        self.status = status if rendering else tracker.status
        out = self._output(tau)
        if prof:
            t4 = time.perf_counter()
            for k, dt_stage in zip(STAGES, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t4 - t0), strict=True):
                self.stage_times[k].append(dt_stage)
        return out

    # ------------------------------------------------------------------ compiled cycle (issue 15)
    def _step_compiled(self, encoders: ArrayLike, t: float, imu: object) -> Vector | None:
        """A normal cycle through the compiled kernel, or None, having changed nothing, for :meth:`step` to run.

        The same operations as :meth:`step` for a cycle that is tracking, with a valid sample and
        clock, a warm step taken, terms away from parallel singularities and the IMU (if any)
        agreeing with the pose; every other cycle goes through :meth:`step`'s general path (the
        tests compare both paths on recorded gestures, faults included).
        """
        kernel, tracker, t_prev = self.kernel, self.tracker, self._t_prev
        if kernel is None or tracker.status != "tracking" or t_prev is None or tracker.q is None:
            return None
        prof = self.profile
        t0 = time.perf_counter() if prof else 0.0
        try:
            if type(encoders) is np.ndarray and encoders.dtype == np.float64 and encoders.shape == (4,):
                qa = encoders.copy()
            else:
                qa = np.array(encoders, dtype=float).reshape(4)
            t = float(t)
        except (TypeError, ValueError):
            return None
        measured: ShaftOrientation | None = None
        if imu is not None:
            try:
                measured = parse_shaft_orientation(imu, tolerance=1e-3)
            except InputError:
                return None
        code, q = kernel.pre_pose(qa, t, t_prev, tracker.q)
        if code:
            return None
        t1 = time.perf_counter() if prof else 0.0
        code, out, terms, R, p, gravity_fallback = kernel.pre_terms(q)
        if terms is None:
            return None
        if measured is not None and tracker.imu_error(measured, terms.placement.rotation) > tracker.settings.imu_tolerance:
            return None
        # ---- from here on, the general path's normal cycle
        s = self.safety
        dt = t - t_prev
        self._t_prev = t
        self._last_index = terms.singularity_index
        tracker.q = q
        self.terms = terms
        self._gravity_fallback = gravity_fallback
        qa_prev, placement_prev = self._qa_prev, self._placement_prev
        moved = qa_prev is None or bool((qa != qa_prev).any())
        if qa_prev is not None and placement_prev is not None:
            p0, R0 = placement_prev
            w = pin.log3(R @ R0.T)
        else:
            p0, w = p, p
        speed = update_rates(qa, qa if qa_prev is None else qa_prev, qa_prev is not None, dt, self._filter.cutoff,
                             self._filter.value, p, p0, w, placement_prev is not None, self._twist_filter.value)
        self._qa_prev = qa
        self._placement_prev = (p, R)
        qa_dot = self._filter.value.copy()
        twist = self._twist_filter.value.copy()
        v = twist[:3]
        if not math.isfinite(speed):
            self._filter.reset()
            self._twist_filter.reset()
            return self._fault(t, "clock", "non-finite velocity estimate")
        self.state = HandleState(t, q, qa, qa_dot, p, R, v, twist[3:])
        if moved:
            self._unchanged = 0
            self._speed_at_change = speed
        else:
            self._unchanged += 1
        t2 = time.perf_counter() if prof else 0.0
        if speed > s.max_speed:
            return self._fault(t, "overspeed", f"handle speed {speed:.3f} m/s > {s.max_speed} m/s")
        try:
            F_env = np.asarray(self.environment.wrench(self.state), dtype=float).reshape(6)
        except Exception as exc:  # noqa: BLE001 - any environment failure is a fault, by design
            return self._fault(t, "environment", f"{type(exc).__name__}: {exc}")
        t_ramp = t if self._t_ramp is None else self._t_ramp
        F = np.empty(6)
        if not limit_wrench_into(F_env, terms.fade, (t - t_ramp) / s.ramp_time, v, speed, self._wrench_limits, F):
            return self._fault(t, "environment", f"non-finite wrench {F_env.tolist()}")
        self.fade = terms.fade
        self._t_ramp = t_ramp
        if self._unchanged >= s.frozen_cycles and (math.hypot(*F[:3]) > s.frozen_force
                                                   or self._speed_at_change > s.frozen_speed):
            self.tracker.lose()
            self._gravity_fallback = np.zeros(4)
            return self._fault(t, "frozen_encoder", f"readings unchanged for {self._unchanged} cycles while the handle "
                                                    f"must move (force {math.hypot(*F[:3]):.2f} N, speed before "
                                                    f"{self._speed_at_change:.3f} m/s): pose lost")
        if not self.watchdog.good():
            self.status = "recovering"
            self.wanted = np.zeros(6)
            self._t_ramp = None
            return self._output(self._gravity_fallback)
        self.wanted = F
        t3 = time.perf_counter() if prof else 0.0
        renderer = self.renderer
        tau = np.empty(4)
        plain = type(renderer) is WrenchRenderer
        rcode = render_exact(out, F, renderer.ratios, renderer.limits, tau) if plain else 3
        if rcode < 2:
            status: str = "exact" if rcode == 0 else "gravity_clipped"
        else:
            try:
                if rcode == 2 and type(renderer.qp) in (BoxLeastSquares, ExactBoxQP):
                    tau, status = render_saturated(renderer, out, F, terms)
                else:
                    tau, status = renderer.command(terms, F)
                tau = np.asarray(tau, dtype=float)
            except Exception as exc:  # noqa: BLE001 - the command must stay safe whatever fails
                return self._fault(t, "solver", f"{type(exc).__name__}: {exc}")
            if tau.shape != (4,) or not np.isfinite(tau).all():
                return self._fault(t, "solver", f"the renderer returned {tau!r}: expected 4 finite torques")
        self.status = status
        output_into(tau, self._command, self.limits, s.max_torque_step)
        result = self._command.copy()
        if prof:
            t4 = time.perf_counter()
            for k, dt_stage in zip(STAGES, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t4 - t0), strict=True):
                self.stage_times[k].append(dt_stage)
        return result

    def _handle_terms(self, q: Vector) -> HandleTerms:
        """The handle terms at ``q``: the compiled kernel's, or one Pinocchio pass (the same results)."""
        if self.kernel is not None:
            return self.kernel.terms(q)
        return handle_terms(self._chain_state.update(q), self.device.handle_frame, True, self.safety.blend)

    def _unhomed(self, qa: Vector, t: float) -> Vector:
        self._qa_prev = qa
        self.status = "unhomed"
        self.wanted = np.zeros(6)
        self.fade = 0.0
        return self._output(np.zeros(4))

    def applied_force(self, tau_motor: ArrayLike) -> Vector:
        """The pure handle force (3,) [N] (base frame) that ``tau_motor`` applies on the hand.

        At the last cycle's pose, gravity compensation removed (for logs and checks).

        Raises
        ------
        NhhError
            No pose yet.
        """
        terms = self.terms
        if terms is None:
            raise NhhError("no pose yet: the loop has not run a cycle with a pose")
        F_task = np.linalg.solve(terms.Jt.T, np.asarray(tau_motor, dtype=float) * self._ratios - terms.tau_g)
        return terms.placement.rotation @ F_task[:3]
