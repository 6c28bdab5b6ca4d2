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

Frozen encoders (:attr:`SafetySettings.frozen_time` = T, default 30 ms, measured on the samples'
time stamps, so the same at any loop rate). Two rules, per joint:

* an exact stop: a reading unchanged for T right after it was moving faster than
  ``frozen_joint_rate`` (revolute) or ``frozen_speed`` (translation), averaged over the
  ``frozen_rate_window`` (20 ms) before it stopped (a physical stop decelerates; a dead encoder stops at once). The
  encoders no longer tell the pose: it is lost (zero torque, unhomed; the IMU re-establishes it
  only once the readings change);
* pushed but still: the translation reading (6.8 um per count with the default encoders), or all
  four readings, unchanged for T while the environment pushes more than
  ``frozen_force`` along that joint's motion (``|J_h[:, k] . F| / |J_h[:3, k]|``). Unless a hand
  holds it perfectly still, the handle must then move. The pose is kept (gravity compensation at
  it) and no wrench is rendered until the readings move. A hand that holds the translation still to
  one count for T while pushing is the false alarm this accepts (a hand's tremor moves it by
  several counts); the revolute readings alone (0.37 mrad per count, 40-110 um at the handle) are
  not used, a firm grip can hold them.

Encoder jumps. A reading is not followed ("encoder_jump" fault: the tracked pose is kept,
gravity compensation at it) when the handle displacement it implies from the last accepted pose
exceeds what ``SafetySettings.jump_speed`` and ``max_acceleration`` allow (plus one count of
every encoder), while the readings keep the offset they jumped by (from the extrapolation of the
last accepted ones), or when the warm step cannot follow it and the IMU still sees the tracked pose
and no assembly mode of the reading. Readings that keep jumping for
``TrackingSettings.jump_timeout`` (an encoder that slipped on its capstan, a wrong count) lose
the pose, and only a new :meth:`HapticLoop.start` (homing) re-establishes it: the IMU alone
cannot tell a slipped encoder's pose (a few mm away, within the IMU's tolerance) from the true
one. A reading the warm step cannot follow and the IMU does not confirm loses the pose.
"""

from __future__ import annotations

import math
import time
from collections import deque

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ..closed_chain import ChainState
from ..errors import InputError, NhhError
from ..kinematics import ShaftOrientation, parse_shaft_orientation
from ..model import Device, HandleTerms, handle_terms
from .environments import Environment, HandleState
from .filters import LowPassFilter
from .kernel import (
    CycleKernel,
    jump_bounds,
    limit_wrench_into,
    output_into,
    render_exact,
    stillness_into,
    update_rates,
)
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
#: Twist updates after which the velocity estimate has settled (95 % of a step at 1 kHz, 100 Hz cutoff).
_SETTLED_UPDATES = 5
#: Readings kept for the frozen-encoder rule's rate (a memory bound: the window is trimmed by time).
_WINDOW_MAX = 8192
#: Slack [s] when a duration between time stamps is compared with a threshold (stamps are sums of
#: float periods: 33 ms - 3 ms is not exactly 30 ms).
_CLOCK_SLACK = 1e-9


def _trim_window(window: deque[tuple[float, Vector]], t_old: float) -> None:
    """Drop readings older than needed: ``window[0]`` becomes the newest one at or before ``t_old``."""
    while len(window) >= 2 and window[1][0] <= t_old + _CLOCK_SLACK:
        window.popleft()


def _positive_vector(value: object, name: str) -> Vector:
    """``value`` as 4 finite positive floats, or an InputError naming ``name``."""
    try:
        arr = np.array(value, dtype=float).reshape(4)
    except Exception as exc:  # noqa: BLE001 - anything that is not 4 numbers
        raise InputError(f"{name}: expected 4 finite positive values, got {value!r}") from exc
    if not (np.isfinite(arr).all() and (arr > 0).all()):
        raise InputError(f"{name}: expected 4 finite positive values, got {arr.tolist()}")
    return arr


def _frozen_view(a: Vector) -> Vector:
    """``a`` made read-only (what the environment gets: it must not write into the loop's arrays)."""
    a.flags.writeable = False
    return a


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
        Run the normal cycles through the compiled kernel (:class:`~nhh_pin.control.kernel.CycleKernel`:
        the same results, ~7 x faster); False, or a model the kernel does not support, keeps the
        Python path (one Pinocchio pass per cycle).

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
    compiled_cycles : int
        Cycles run through the compiled kernel (the others took the Python path: every cycle when
        ``compiled=False``; the unusual ones, faults, start-up, singular zones, otherwise).
    """

    def __init__(self, device: Device, environment: Environment, safety: SafetySettings | None = None,
                 limit: str | ArrayLike = "nominal", profile: bool = False, renderer: WrenchRenderer | None = None,
                 tracking: TrackingSettings | None = None, compiled: bool = True) -> None:
        if not isinstance(device, Device):
            raise InputError(f"device: expected an nhh_pin.Device, got {type(device).__name__}")
        if not isinstance(environment, Environment):
            raise InputError(f"environment: expected an object with a wrench(state) method, got {environment!r}")
        if safety is not None and not isinstance(safety, SafetySettings):
            raise InputError(f"safety: expected SafetySettings, got {type(safety).__name__}")
        if tracking is not None and not isinstance(tracking, TrackingSettings):
            raise InputError(f"tracking: expected TrackingSettings, got {type(tracking).__name__}")
        self.device = device
        self.environment = environment
        self.safety = safety or SafetySettings()
        self.renderer = renderer if renderer is not None else WrenchRenderer(device, limit=limit)
        self.limits = _positive_vector(getattr(self.renderer, "limits", None), "renderer.limits [N m]")
        self._ratios = _positive_vector(getattr(self.renderer, "ratios", None), "renderer.ratios")
        act = device.actuated_idx
        self._lo, self._hi = device.lower[act].copy(), device.upper[act].copy()
        self._centers = device.q_home[act[:3]].copy()
        self._chain_state = ChainState(device.chain)
        self._filter = LowPassFilter(self.safety.velocity_cutoff, 4)
        self._twist_filter = LowPassFilter(self.safety.velocity_cutoff, 6)
        # --- compiled kernel (issue 15): the same results as the Python path, see control/kernel.py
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
        self._window: deque[tuple[float, Vector]] = deque(maxlen=_WINDOW_MAX)
        self._samples = 0  # samples given to step(); the last one observed by the stillness bookkeeping
        self.compiled_cycles = 0
        self._observed_sample = -1
        self._freeze_rates = np.array([self.safety.frozen_joint_rate] * 3 + [self.safety.frozen_speed])
        self._resolution = np.array(self.safety.encoder_resolution)
        self._tau_filter = 1.0 / (2.0 * math.pi * self.safety.velocity_cutoff)
        self.reset()

    # ------------------------------------------------------------------ lifecycle
    def reset(self) -> None:
        """Unhomed: forget the pose, the velocity estimate and the ramp (the watchdog's record is kept).

        The motor command is not reset: the next commands move from it at the slew limit.
        """
        self.tracker.lose()
        self._t_prev: float | None = None
        self._t_ramp: float | None = None
        self._reset_rates()
        self._reset_stillness()
        self._frozen_reading: Vector | None = None
        self._needs_start = False
        self._gravity_fallback = np.zeros(4)
        self._last_index = 1.0
        self._t_imu = -math.inf
        self.state: HandleState | None = None
        self.terms: HandleTerms | None = None
        self.wanted = np.zeros(6)
        self.fade = 0.0
        self.status = "unhomed"

    def _reset_rates(self) -> None:
        """Forget the velocity estimates and the pose references they difference against."""
        self._qa_prev: Vector | None = None
        self._t_qa_prev = 0.0
        self._placement_prev: tuple[Vector, Vector, float] | None = None
        self._p_accepted: Vector | None = None
        self._t_accepted = 0.0
        self._qa_accepted = np.zeros(4)
        self._jump_since: float | None = None
        self._jump_offset: Vector | None = None
        self._filter.reset()
        self._twist_filter.reset()
        self._twist_updates = 0

    def _reset_stillness(self) -> None:
        """Forget the frozen-encoder bookkeeping."""
        self._still_since = np.zeros(4)  # [s] stamp of the first sample showing each current reading
        self._rate_at_change = np.zeros(4)
        self._qa_seen: Vector | None = None
        self._window.clear()

    def _previous_reading(self) -> Vector | None:
        """The reading observed on the previous sample, or None after a break in the stream.

        A sample the loop could not use (unreadable, non-finite, out of range, a bad IMU sample, a
        late or early stamp) is never observed: stillness then counts again from the next one, while
        the rates at which the readings last changed are kept (a reading that never changes after the
        break is still an exact stop after moving).
        """
        return self._qa_seen if self._observed_sample == self._samples - 1 else None

    def start(self, q0: ArrayLike | None = None) -> None:
        """Seed the pose with the known configuration ``q0`` (default: the design's mechanical home).

        The homing procedure (:mod:`nhh_pin.hardware.homing`): hold the device at its mechanical
        home (:meth:`~nhh_pin.Device.home`), calibrate the encoder offsets there
        (:func:`~nhh_pin.hardware.calibrate_at_home`), then ``start()``;
        :meth:`nhh_pin.hardware.DeployedLoop.home` does both. The velocity estimates and the
        frozen-encoder bookkeeping restart; the watchdog's record and the motor command are kept.

        Raises
        ------
        ClosureViolation, InputError
            ``q0`` is not an assembled configuration of this device.
        """
        q = self.device.home() if q0 is None else self.device.check_q(q0)
        self.tracker.start(q)
        self._t_ramp = None
        self._reset_rates()
        self._reset_stillness()
        self._frozen_reading = None
        self._needs_start = False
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

    @property
    def command(self) -> Vector:
        """The last motor command (4,) [N m] (a copy)."""
        return self._command.copy()

    def motors_stopped(self) -> None:
        """The motors were commanded to zero outside the loop (a runner stopping on an error, an e-stop).

        The loop's last command becomes zero, so that the next commands start from what the motors
        really have, at the slew limit; nothing is rendered until the next :meth:`step`.
        """
        self._command = np.zeros(4)
        self.wanted = np.zeros(6)

    def ramp_down(self) -> Vector:
        """The next command (4,) [N m] towards zero at the slew limit (to stop, or before homing)."""
        self.wanted = np.zeros(6)
        return self._output(np.zeros(4))

    # ------------------------------------------------------------------ outputs
    def _output(self, tau: Vector) -> Vector:
        """The final command: non-finite entries zeroed, clipped to the limits, slew-limited from the previous one."""
        tau = np.where(np.isfinite(tau), tau, 0.0)
        tau = np.minimum(np.maximum(tau, -self.limits), self.limits)
        # between two commands within the limits, so within the limits too
        self._command = slew_limit(tau, self._command, self.safety.max_torque_step)
        return self._command.copy()

    def _fault(self, t: float, kind: FaultKind, message: str) -> Vector:
        self.watchdog.trip(t, kind, message)
        self.status = "fault"
        self._t_ramp = None
        self.wanted = np.zeros(6)
        if self.safety.fault_mode == "zero" or self.tracker.status == "unhomed":
            return self._output(np.zeros(4))
        return self._output(self._gravity_fallback)

    def _device_changed(self, t: float) -> Vector | None:
        """A "solver" fault towards zero torque if the renderer's device changed (its limits are stale), else None."""
        renderer = self.renderer
        what = renderer.device_changed() if isinstance(renderer, WrenchRenderer) else None
        if what is None:
            return None
        self._gravity_fallback = np.zeros(4)  # computed with the old limits: not served
        return self._fault(t, "solver", f"the device changed since this loop was built: {what}; build a new HapticLoop")

    def _lose_pose(self, t: float, message: str) -> Vector:
        self.tracker.lose()
        self._gravity_fallback = np.zeros(4)
        self._reset_rates()
        self._reset_stillness()
        return self._fault(t, "pose_lost", message)

    def _encoder_jump(self, t: float, qa: Vector, why: str) -> Vector:
        """A reading not followed: the tracked pose is kept, a fault until the readings agree again."""
        if self._jump_since is None:
            self._jump_since = t
        elif t - self._jump_since > self.tracker.settings.jump_timeout:
            self._needs_start = True  # the encoders slipped or are wrong: only a homing can re-establish the pose
            return self._lose_pose(t, f"the readings kept jumping away from the tracked pose for "
                                      f"{(t - self._jump_since) * 1000:.0f} ms ({why}): home the device again")
        return self._fault(t, "encoder_jump", f"reading {np.round(qa, 6).tolist()} not followed: {why}; the pose is kept")

    def _terms_at(self, q: Vector) -> HandleTerms | None:
        """The handle terms at ``q``, or None exactly at a singular root (or if not finite)."""
        try:
            if self.kernel is not None:  # the compiled kernel: the same terms
                terms = self.kernel.terms(q)
            else:
                terms = handle_terms(self._chain_state.update(q), self.device.handle_frame, True, self.safety.blend)
        except (NhhError, np.linalg.LinAlgError, FloatingPointError, ValueError):
            return None
        if not (np.isfinite(terms.J_h).all() and np.isfinite(terms.tau_g).all()):
            return None
        return terms

    def _hold_singular(self, q: Vector) -> Vector:
        """Exactly on a singular root: stay on the pose, keep the last compensation, render nothing."""
        self.tracker.q = q
        self.tracker.status = "uncertain"
        self.status = "uncertain"
        self.wanted = np.zeros(6)
        self.fade = 0.0
        self._placement_prev = None
        self._p_accepted = None
        self._twist_filter.reset()
        self._twist_updates = 0
        return self._output(self._gravity_fallback)

    def _observe_stillness(self, qa: Vector, t: float) -> None:
        """Per joint, since when its reading has not changed; the rate before it stopped."""
        seen = self._previous_reading()
        _trim_window(self._window, t - self.safety.frozen_rate_window)
        if seen is None:
            self._still_since[:] = t
        else:
            same = qa == seen
            if not same.all() and self._window:
                t_old, qa_old = self._window[0]
                if t > t_old:  # over the whole window even when fewer readings are known (start, break)
                    changed = ~same
                    span = max(t - t_old, self.safety.frozen_rate_window)
                    self._rate_at_change[changed] = np.abs(qa - qa_old)[changed] / span
            self._still_since[~same] = t
        seen = qa.copy()
        self._qa_seen = seen
        self._observed_sample = self._samples
        self._window.append((t, seen))

    def _frozen(self, t: float, qa: Vector, terms: HandleTerms, F_env: Vector) -> Vector | None:
        """The frozen-encoder rules (module docstring): a fault command, or None."""
        s = self.safety
        still_for = t - self._still_since
        still = still_for >= s.frozen_time - _CLOCK_SLACK
        if not still.any():
            return None
        # a reading clamped at a mechanical stop is constant because of the stop, not of the encoder
        at_stop = (qa <= self._lo) | (qa >= self._hi)
        stopped = still & (self._rate_at_change > self._freeze_rates) & ~at_stop
        if stopped.any():
            k = int(np.flatnonzero(stopped)[0])
            rate = float(self._rate_at_change[k])
            n = 1e3 * float(still_for[k])
            unit = "m/s" if k == 3 else "rad/s"
            self._frozen_reading = qa.copy()
            self.tracker.lose()
            self._gravity_fallback = np.zeros(4)
            self._reset_rates()
            self._reset_stillness()
            return self._fault(t, "frozen_encoder", f"joint {k + 1} reading unchanged for {n:.1f} ms right after "
                                                    f"moving at {rate:.3g} {unit}: pose lost")
        # pushed but still: the translation (a fine reading), or all four readings
        J = terms.J_h
        push = np.abs(J.T @ F_env) / np.maximum(np.sqrt((J[:3] * J[:3]).sum(axis=0)), 1e-3)
        pushed = still & (push > s.frozen_force)
        if pushed[3] or (still.all() and pushed.any()):
            k = 3 if pushed[3] else int(np.flatnonzero(pushed)[0])
            which = "the translation reading" if k == 3 else "all four readings"
            return self._fault(t, "frozen_encoder", f"{which} unchanged for {1e3 * still_for[k]:.1f} ms while the "
                                                    f"environment pushes {push[k]:.2f} N along joint {k + 1}'s motion: "
                                                    "no wrench until it moves (the pose is kept)")
        return None

    # ------------------------------------------------------------------ cycle
    def step(self, encoders: ArrayLike, t: float, imu: object = None) -> Vector:
        """Motor torques (4,) [N m] for the readings ``(theta1, theta2, theta3, T)`` at time ``t`` [s].

        ``imu`` is an optional shaft-orientation measurement (module docstring), None on a cycle
        without a fresh sample. Never raises: every failure is a watchdog fault.
        """
        self._samples += 1
        if self.kernel is not None:  # a normal cycle through the compiled kernel (issue 15), the same results
            fast = self._step_compiled(encoders, t, imu)
            if fast is not None:
                self.compiled_cycles += 1
                return fast
        prof = self.profile
        s = self.safety
        t0 = time.perf_counter() if prof else 0.0
        try:
            qa = np.array(encoders, dtype=float).reshape(4)  # a copy: drivers may refill one buffer
            t = float(t)
        except Exception as exc:  # noqa: BLE001 - a driver's buffer may fail in any way: a fault, never a raise
            return self._fault(self._t_prev or 0.0, "non_finite_encoder",
                               f"unreadable sample ({type(exc).__name__}: {exc})")
        if not math.isfinite(t):
            return self._fault(self._t_prev or 0.0, "clock", f"non-finite time stamp {t}")
        changed = self._device_changed(t)  # first: nothing is served with stale limits, not even the fallback
        if changed is not None:
            return changed
        # the clock: the stamp is taken on every readable sample, so one late sample is one fault
        t_prev, self._t_prev = self._t_prev, t
        dt = None if t_prev is None else t - t_prev
        if not np.isfinite(qa).all():
            return self._fault(t, "non_finite_encoder", f"non-finite reading {qa.tolist()} at t = {t}")
        c = self._centers
        qa[:3] = c - ((c - qa[:3] + math.pi) % _TWO_PI - math.pi)  # unwrap into the limit branch, home +- pi
        lo, hi = self._lo, self._hi
        if not ((qa >= lo - s.range_margin).all() and (qa <= hi + s.range_margin).all()):
            return self._fault(t, "encoder_out_of_range", f"reading {qa.tolist()} outside the joint range")
        np.minimum(np.maximum(qa, lo), hi, out=qa)  # a count or two past a mechanical stop reads at the stop
        measured: ShaftOrientation | None = None
        if imu is not None:
            try:
                measured = parse_shaft_orientation(imu, tolerance=1e-3)
            except Exception as exc:  # noqa: BLE001 - any unusable IMU sample is a fault, never a raise
                return self._fault(t, "imu", f"{type(exc).__name__}: {exc}")
            self._t_imu = t
        if dt is not None and not (s.min_dt <= dt <= s.stale_timeout):
            self._reset_rates()  # the velocity estimates restart from rest
            return self._fault(t, "clock", f"time stamp {t:.6g} s, {dt:.3g} s after the previous one (expected "
                                           f"[{s.min_dt:.0e}, {s.stale_timeout:.0e}] s)")
        self._observe_stillness(qa, t)
        if self._frozen_reading is not None and not np.array_equal(qa, self._frozen_reading):
            self._frozen_reading = None  # the encoders move again: the pose may be re-established
        # ------------------------------------------------------------ the pose
        tracker = self.tracker
        ts = tracker.settings
        jumped = held = False
        if tracker.status == "unhomed":
            if (measured is None or self._frozen_reading is not None or self._needs_start
                    or not tracker.may_attempt(t)):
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
                if measured is None:
                    return self._lose_pose(t, why)
                due = tracker.may_attempt(t)
                sees_tracked = (tracker.status == "tracking" and tracker.q is not None
                                and tracker.imu_error(measured, self.device.kinematics.shaft_rotation(tracker.q))
                                <= ts.imu_tolerance)
                if tracker.status == "uncertain" and not due:
                    q_warm, held = tracker.q, True  # hold the provisional pose until the next attempt is due
                elif not due:
                    if sees_tracked:  # the IMU still sees the tracked pose: the encoders jumped, not the handle
                        return self._encoder_jump(t, qa, why)
                    return self._lose_pose(t, f"{why}; the IMU does not see the tracked pose")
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
                    elif self._last_index < ts.certain_above:
                        # at a double root the enumeration itself may miss the meeting modes:
                        # hold the last pose, render nothing, try again
                        q_warm, held = tracker.q, True
                        tracker.status = "uncertain"
                    elif sees_tracked:  # no mode of the reading fits the IMU, which sees the tracked pose
                        return self._encoder_jump(t, qa, f"{why}; {why_imu}")
                    else:
                        return self._lose_pose(t, f"{why}; the IMU cannot re-establish it ({why_imu})")
            if q_warm is None:  # every branch above sets it or returns; kept for safety
                return self._lose_pose(t, why)
            q = q_warm
        t1 = time.perf_counter() if prof else 0.0
        terms = self._terms_at(q)
        if terms is None:
            return self._hold_singular(q)
        # ------------------------------------------------------------ near singularities, the IMU
        index = self._last_index = terms.singularity_index
        if tracker.status == "tracking" and index < ts.uncertain_below:
            tracker.status = "uncertain"
        elif tracker.status == "uncertain" and index > ts.certain_above:
            if measured is None:
                if t - self._t_imu > ts.imu_max_age:
                    return self._lose_pose(t, f"left a near-singular zone (index {index:.1e}) with no IMU to confirm "
                                              "the assembly mode")
                held = True  # an IMU slower than the loop: stay uncertain until its next sample
            elif tracker.may_attempt(t):
                sel, why = tracker.establish(qa, measured, t)
                if sel is None and not why.startswith("ambiguous"):
                    return self._lose_pose(t, f"after a near-singular zone: {why}")
                if sel is not None:
                    tracker.start(sel.q)
                    self._t_ramp = None
                    if np.abs(sel.q - q).max() > 1e-9:
                        q = sel.q
                        jumped = True
                        terms = self._terms_at(q)
                        if terms is None:
                            return self._hold_singular(q)
        if tracker.status == "tracking" and measured is not None:
            err = tracker.imu_error(measured, terms.placement.rotation)
            if not err <= ts.imu_tolerance:
                if not tracker.may_attempt(t):
                    return self._lose_pose(t, f"the IMU disagrees with the tracked pose by {math.degrees(err):.2f} deg")
                sel, why = tracker.establish(qa, measured, t)
                if sel is None:
                    return self._lose_pose(t, f"the IMU disagrees with the tracked pose by {math.degrees(err):.2f} deg "
                                              f"and cannot re-establish it ({why})")
                tracker.start(sel.q)
                self._t_ramp = None
                q = sel.q
                jumped = True
                terms = self._terms_at(q)
                if terms is None:
                    return self._hold_singular(q)
        M = terms.placement
        p, R = M.translation.copy(), M.rotation.copy()
        # ------------------------------------------------------------ a physically impossible step
        if not (jumped or held) and tracker.status == "tracking" and self._p_accepted is not None:
            elapsed = t - self._t_accepted
            offset = qa - (self._qa_accepted + self._filter.value * elapsed)  # from the readings' extrapolation
            if self._jump_offset is not None:
                o = self._jump_offset
                if np.abs(offset - o).max() < 0.5 * np.abs(o).max():  # the offset of the jump is still there
                    return self._encoder_jump(t, qa, f"the readings keep the offset {np.round(o, 6).tolist()} they "
                                                     "jumped by (a slipped encoder?)")
            d = float(np.linalg.norm(p - self._p_accepted))
            reach = s.jump_speed * elapsed
            if self._twist_updates >= _SETTLED_UPDATES:  # a settled velocity estimate bounds it closer
                v_prev = self._twist_filter.value[:3]
                reach = min(reach, math.sqrt(float(v_prev @ v_prev)) * elapsed
                            + s.max_acceleration * (self._tau_filter + 0.5 * elapsed) * elapsed)
            J3 = terms.J_h[:3]
            quantum = float(np.sqrt((J3 * J3).sum(axis=0)) @ self._resolution)  # one count of each encoder
            if d > reach + quantum:
                if self._jump_offset is None:
                    self._jump_offset = offset
                return self._encoder_jump(t, qa, f"the handle would move {d * 1000:.2f} mm in {elapsed * 1000:.1f} ms "
                                                 f"(at most {(reach + quantum) * 1000:.2f} mm)")
        tracker.q = q
        self.terms = terms
        self._jump_since = None
        self._jump_offset = None
        self._gravity_fallback = np.minimum(np.maximum(terms.tau_g / self._ratios, -self.limits), self.limits)
        # ------------------------------------------------------------ velocity and the handle state
        if self._qa_prev is not None and t > self._t_qa_prev:
            dtq = t - self._t_qa_prev
            self._filter.update((qa - self._qa_prev) / dtq, dtq)
        self._qa_prev, self._t_qa_prev = qa, t
        if jumped or held:  # no rate across a re-established or held pose
            self._twist_filter.reset()
            self._twist_updates = 0
            self._placement_prev = None
        elif self._placement_prev is not None:
            p0, R0, tp = self._placement_prev
            if t > tp:
                dtp = t - tp
                self._twist_filter.update(np.concatenate([(p - p0) / dtp, pin.log3(R @ R0.T) / dtp]), dtp)
                self._twist_updates += 1
        if not held:
            self._placement_prev = (p, R, t)
        if tracker.status == "tracking" and not held:
            self._p_accepted, self._t_accepted, self._qa_accepted = p, t, qa
        else:
            self._p_accepted = None
        qa_dot = self._filter.value.copy()
        twist = self._twist_filter.value.copy()
        v = twist[:3]
        speed = math.sqrt(float(v @ v))
        if not math.isfinite(speed):
            self._reset_rates()
            return self._fault(t, "clock", "non-finite velocity estimate")
        self.state = HandleState(t, _frozen_view(q), _frozen_view(qa), _frozen_view(qa_dot), _frozen_view(p),
                                 _frozen_view(R), _frozen_view(v), _frozen_view(twist[3:]))
        t2 = time.perf_counter() if prof else 0.0
        if speed > s.max_speed and tracker.status == "tracking":
            # (while uncertain the tracked pose may follow the other branch of a fold: its rate is no speed)
            return self._fault(t, "overspeed", f"handle speed {speed:.3f} m/s > {s.max_speed} m/s")
        # ------------------------------------------------------------ the wrench
        rendering = tracker.status == "tracking" and not held
        if rendering:
            try:
                F_env = np.asarray(self.environment.wrench(self.state), dtype=float).reshape(6)
            except Exception as exc:  # noqa: BLE001 - any environment failure is a fault, by design
                return self._fault(t, "environment", f"{type(exc).__name__}: {exc}")
            if not np.isfinite(F_env).all():
                return self._fault(t, "environment", f"non-finite wrench {F_env.tolist()}")
            self.fade = terms.fade
            F_env = F_env * self.fade
            if self._t_ramp is None:
                self._t_ramp = t
            F = limit_wrench(F_env, (t - self._t_ramp) / s.ramp_time, v, speed, s, self.fade)
        else:
            self.fade = 0.0
            F_env = F = np.zeros(6)
        frozen = self._frozen(t, qa, terms, F_env)
        if frozen is not None:
            return frozen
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

        The same operations, in the same order, as :meth:`step` for a cycle that is tracking, with
        a valid sample and clock, a warm step taken, terms away from parallel singularities and the
        IMU (if any) agreeing with the pose; every other cycle goes through :meth:`step`'s general
        path. The tests compare both paths on recorded gestures, faults included: a change to the
        normal path of :meth:`step` is a change here too.
        """
        kernel, tracker, t_prev = self.kernel, self.tracker, self._t_prev
        if kernel is None or tracker.status != "tracking" or t_prev is None or tracker.q is None:
            return None
        renderer = self.renderer
        if isinstance(renderer, WrenchRenderer) and renderer.device_changed() is not None:
            return None  # the general path faults
        prof = self.profile
        t0 = time.perf_counter() if prof else 0.0
        try:
            if type(encoders) is np.ndarray and encoders.dtype == np.float64 and encoders.shape == (4,):
                qa = encoders.copy()
            else:
                qa = np.array(encoders, dtype=float).reshape(4)
            t = float(t)
        except Exception:  # noqa: BLE001 - the general path reports it
            return None
        measured: ShaftOrientation | None = None
        if imu is not None:
            try:
                measured = parse_shaft_orientation(imu, tolerance=1e-3)
            except Exception:  # noqa: BLE001 - the general path reports it
                return None
        # readings (finite, unwrapped, in range, clamped to the stops), the clock, the warm step
        code, q = kernel.pre_pose(qa, t, t_prev, tracker.q)
        if code:
            return None
        code, packed, terms, R, p, gravity_fallback = kernel.pre_terms(q)
        if terms is None:
            return None
        ts = tracker.settings
        if measured is not None and not tracker.imu_error(measured, terms.placement.rotation) <= ts.imu_tolerance:
            return None
        # ---- from here on, the general path's normal cycle
        s = self.safety
        self._t_prev = t
        if measured is not None:
            self._t_imu = t
        seen = self._previous_reading()  # _observe_stillness, compiled
        window = self._window
        _trim_window(window, t - s.frozen_rate_window)
        if seen is not None:
            t_old, qa_old = window[0] if window else (0.0, qa)
            longest_still = stillness_into(qa, seen, t, bool(window), t_old, qa_old, s.frozen_rate_window,
                                           self._still_since, self._rate_at_change)
        else:
            self._still_since[:] = t
            longest_still = 0.0
        seen = qa.copy()
        self._qa_seen = seen
        self._observed_sample = self._samples
        self._window.append((t, seen))
        if self._frozen_reading is not None and not np.array_equal(qa, self._frozen_reading):
            self._frozen_reading = None
        t1 = time.perf_counter() if prof else 0.0
        self._last_index = terms.singularity_index
        # a physically impossible step (as in step)
        if self._p_accepted is not None:
            elapsed = t - self._t_accepted
            offset = np.empty(4)
            d, bound = jump_bounds(qa, self._qa_accepted, self._filter.value, elapsed, p, self._p_accepted,
                                   self._twist_updates >= _SETTLED_UPDATES, self._twist_filter.value, s.jump_speed,
                                   s.max_acceleration, self._tau_filter, terms.J_h, self._resolution, offset)
            if self._jump_offset is not None:
                o = self._jump_offset
                if np.abs(offset - o).max() < 0.5 * np.abs(o).max():
                    return self._encoder_jump(t, qa, f"the readings keep the offset {np.round(o, 6).tolist()} they "
                                                     "jumped by (a slipped encoder?)")
            if d > bound:
                if self._jump_offset is None:
                    self._jump_offset = offset
                return self._encoder_jump(t, qa, f"the handle would move {d * 1000:.2f} mm in {elapsed * 1000:.1f} ms "
                                                 f"(at most {bound * 1000:.2f} mm)")
        tracker.q = q
        self.terms = terms
        self._jump_since = None
        self._jump_offset = None
        self._gravity_fallback = gravity_fallback
        # velocity and the handle state
        qa_prev, placement_prev = self._qa_prev, self._placement_prev
        has_q = qa_prev is not None and t > self._t_qa_prev
        dtq = t - self._t_qa_prev
        has_p = False
        p0, w, dtp = p, p, 1.0
        if placement_prev is not None:
            p0, R0, tp = placement_prev
            if t > tp:
                has_p, dtp = True, t - tp
                w = pin.log3(R @ R0.T)
        speed = update_rates(qa, qa if qa_prev is None else qa_prev, has_q, dtq, self._filter.cutoff, self._filter.value,
                             p, p0, w, has_p, dtp, self._twist_filter.cutoff, self._twist_filter.value)
        if has_p:
            self._twist_updates += 1
        self._qa_prev, self._t_qa_prev = qa, t
        self._placement_prev = (p, R, t)
        self._p_accepted, self._t_accepted, self._qa_accepted = p, t, qa
        qa_dot = self._filter.value.copy()
        twist = self._twist_filter.value.copy()
        v = twist[:3]
        if not math.isfinite(speed):
            self._reset_rates()
            return self._fault(t, "clock", "non-finite velocity estimate")
        self.state = HandleState(t, _frozen_view(q), _frozen_view(qa), _frozen_view(qa_dot), _frozen_view(p),
                                 _frozen_view(R), _frozen_view(v), _frozen_view(twist[3:]))
        t2 = time.perf_counter() if prof else 0.0
        if speed > s.max_speed:
            return self._fault(t, "overspeed", f"handle speed {speed:.3f} m/s > {s.max_speed} m/s")
        # the wrench
        try:
            F_env = np.asarray(self.environment.wrench(self.state), dtype=float).reshape(6)
        except Exception as exc:  # noqa: BLE001 - any environment failure is a fault, by design
            return self._fault(t, "environment", f"{type(exc).__name__}: {exc}")
        fade = terms.fade
        F_faded = F_env * fade
        t_ramp = t if self._t_ramp is None else self._t_ramp
        F = np.empty(6)
        if not limit_wrench_into(F_faded, fade, (t - t_ramp) / s.ramp_time, v, speed, self._wrench_limits, F):
            return self._fault(t, "environment", f"non-finite wrench {F_env.tolist()}")
        self.fade = fade
        self._t_ramp = t_ramp
        if longest_still >= s.frozen_time - _CLOCK_SLACK:  # _frozen returns None below that
            frozen = self._frozen(t, qa, terms, F_faded)
            if frozen is not None:
                return frozen
        if not self.watchdog.good():
            self.status = "recovering"
            self.wanted = np.zeros(6)
            self._t_ramp = None
            return self._output(self._gravity_fallback)
        self.wanted = F
        t3 = time.perf_counter() if prof else 0.0
        tau = np.empty(4)
        rcode = render_exact(packed, F, renderer.ratios, renderer.limits, tau) if type(renderer) is WrenchRenderer else 3
        if rcode < 2:
            status: str = "exact" if rcode == 0 else "gravity_clipped"
        else:
            try:
                if rcode == 2:
                    tau, status = renderer.render_saturated(packed, F, terms)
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

    def _unhomed(self, qa: Vector, t: float) -> Vector:
        if self._qa_prev is not None and t > self._t_qa_prev:
            dtq = t - self._t_qa_prev
            self._filter.update((qa - self._qa_prev) / dtq, dtq)
        self._qa_prev, self._t_qa_prev = qa, t
        self._placement_prev = None
        self._p_accepted = None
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
