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
  ``frozen_joint_rate`` (revolute) or ``frozen_speed`` (translation) when it last changed: the slope there of
  a quadratic fitted to the readings before, weighted over ``frozen_rate_time`` (3 ms revolute, 2 ms
  translation; :func:`~nhh_pin.control.laws.stillness_into`). A physical stop decelerates, and the fit
  follows it down (the realistic twin's friction stops read 0.54 of the thresholds at most); a dead encoder
  stops at once and reads the rate it had. A knock that stops the handle within a count from above the
  thresholds reads as a dead encoder too. The
  encoders no longer tell the pose: it is lost (zero torque, unhomed; the IMU re-establishes it
  only once the readings change);
* pushed but still: the translation reading (6.8 um per count with the default encoders), or all
  four readings, unchanged for T while the environment pushes more than
  ``frozen_force`` along that joint's motion (``|J_h[:, k] . F| / |J_h[:3, k]|``) beyond what the joint's
  static friction holds (``frozen_friction[k] / |J_h[:3, k]|``; default 0, measured by the static
  experiment: :func:`~nhh_pin.identification.frozen_friction_from`). Unless a hand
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
from collections import Counter, deque
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..closed_chain import ChainState
from ..errors import InputError, NhhError
from ..kinematics import ShaftOrientation, parse_shaft_orientation
from ..model import Device, HandleTerms, handle_terms
from ..model.compiled_terms import (
    O_FADE,
    O_INDEX,
    O_JH,
    O_JT,
    O_P,
    O_R,
    O_SIZE,
    O_TG,
    CompiledTerms,
    kernel_array,
    pack_terms,
)
from .environments import Environment, HandleState
from .exact_qp import ExactBoxQP
from .filters import LowPassFilter
from .fused import SENSE_CODES, render_normal, sense_constants, sense_normal
from .laws import COMPILED, N_MOMENTS, PYTHON, LawSet, stillness_reset
from .osqp_embedded import EmbeddedBoxQP
from .safety import Event, FaultKind, SafetySettings, Watchdog, check_motor_limits, drive_fault_of, fault_stamp
from .stiffness import StiffnessCap, WallImpedance, declared_impedance
from .tracking import PoseTracker, TrackingSettings
from .wrench import WrenchRenderer
from .wrench_laws import Q_SIZE, TARGET_CAP, TIE_BREAK

__all__ = ["CYCLE_REASONS", "NORMAL_STATUSES", "STAGES", "HapticLoop"]

Vector = NDArray[np.float64]
#: Stages timed with ``profile=True``. On a fused cycle (:mod:`~nhh_pin.control.fused`) the pose, the terms and
#: the rates are one compiled call: its time (with the state's bookkeeping) is under "fk", and "terms" is 0.
STAGES = ("fk", "terms", "environment", "render", "total")
#: Statuses of normal operation (the renderer's): the loop renders the environment.
NORMAL_STATUSES = frozenset({"exact", "qp", "fallback", "gravity_clipped"})
#: Why a cycle was not a normal one (:attr:`HapticLoop.cycles` counts each): a watchdog fault kind, or
#: "unhomed", "uncertain" (near a parallel singularity, nothing rendered), "held" (a provisional pose
#: held until the IMU can tell), "singular" (exactly on a singular root), "recovering" (a fault clearing).
#: A normal cycle is counted as "normal".
CYCLE_REASONS = ("normal", "unhomed", "uncertain", "held", "singular", "recovering", "non_finite_encoder",
                 "encoder_out_of_range", "encoder_jump", "frozen_encoder", "clock", "imu", "pose_lost", "environment",
                 "overspeed", "solver")
#: Twist updates after which the velocity estimate has settled (95 % of a step at 1 kHz, 100 Hz cutoff).
_SETTLED_UPDATES = 5
#: Slack [s] when a duration between time stamps is compared with a threshold (stamps are sums of
#: float periods: 33 ms - 3 ms is not exactly 30 ms).
_CLOCK_SLACK = 1e-9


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


class _Cycle:
    """What one cycle of :meth:`HapticLoop.step` has found so far (passed from stage to stage)."""

    __slots__ = ("F", "F_env", "J_h", "R", "held", "imu", "jumped", "measured", "p", "packed", "q", "qa", "raw",
                 "speed", "still", "t", "times", "twist", "v")

    def __init__(self, encoders: ArrayLike, t: float, imu: object, profile: bool) -> None:
        self.raw: ArrayLike = encoders
        self.t: float = t
        self.imu = imu
        self.measured: ShaftOrientation | None = None
        self.qa: Vector = _EMPTY
        self.q: Vector = _EMPTY
        self.jumped = self.held = False
        self.packed: Vector = _EMPTY  # the handle terms, packed (layout of nhh_pin.model.compiled_terms)
        self.J_h: Vector = _EMPTY
        self.p: Vector = _EMPTY
        self.R: Vector = _EMPTY
        self.v: Vector = _EMPTY
        self.twist: Vector = _EMPTY
        self.speed = 0.0
        self.still = 0.0
        self.F_env: Vector = _EMPTY
        self.F: Vector = _EMPTY
        self.times: list[float] | None = [time.perf_counter()] if profile else None

    def mark(self) -> None:
        """The end of a profiled stage."""
        if self.times is not None:
            self.times.append(time.perf_counter())


_EMPTY = np.zeros(0)
_EYE3 = np.eye(3)
#: The fused call's buffer beyond the configuration: the gravity fallback (4), the handle position (3), the
#: rates (4) and the twist (6).
_FUSED_EXTRA = 17
#: The status of each code of :func:`~nhh_pin.control.fused.render_normal` that rendered.
_RENDERED = ("exact", "gravity_clipped", "qp")


def _check_cap(cap: StiffnessCap, device: Device, cutoff: float) -> None:
    """:class:`InputError` unless ``cap`` is made for ``device``'s design and a velocity filter at ``cutoff`` [Hz]."""
    if (cap.device.design != device.design or cap.device.model.nv != device.model.nv or cap.velocity_cutoff is None
            or not math.isclose(cap.velocity_cutoff, cutoff, rel_tol=1e-12)):   # as SafetySettings checks it
        raise InputError(f"safety.stiffness_cap: {cap!r} is not made for this loop: {device!r}, its velocity filter "
                         f"at {cutoff:g} Hz")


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
        Motor limits of the renderer (see :class:`~nhh_pin.control.wrench.WrenchRenderer`), no larger than the
        motors' peak torques (:class:`~nhh_pin.errors.InputError` otherwise, also for a given ``renderer``'s).
    profile : bool
        Record per-stage times in :attr:`stage_times` [s].
    renderer : WrenchRenderer, optional
        The wrench renderer (default: a new one with ``limit``); anything with its ``command``
        and ``limits`` (fault injection, another solver).
    tracking : TrackingSettings, optional
        Thresholds of the pose tracking.
    compiled : bool
        Run the laws of the cycle compiled (:data:`nhh_pin.control.laws.COMPILED`), with the compiled
        handle terms (:class:`~nhh_pin.model.compiled_terms.CompiledTerms`) and warm step
        (:meth:`~nhh_pin.kinematics.ForwardKinematics.warm_fast`); False, or a model the compiled
        code does not support, runs the same laws uncompiled with one Pinocchio pass per cycle and
        :meth:`~nhh_pin.kinematics.ForwardKinematics.warm_checked`: the reference the tests compare
        with. On the compiled path a normal cycle runs fused (:mod:`~nhh_pin.control.fused`: the same
        laws in two compiled calls, the rest of the cycles through the stages; :attr:`fused` counts them).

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
    notices : list of Event
        What the loop says once per kind and is not a fault: ``"stiffness_cap"``, the first cycle whose environment
        asked more stiffness than the safety layer's cap at the pose (``capped_cycles`` counts them all);
        ``"stiffness_cap_unavailable"``, the first whose cap could not be computed (its wrench withheld);
        ``"stiffness_cap_inactive"``, an environment that declares no stiffness (not capped).
    laws : LawSet
        The laws the cycle runs (compiled or not).
    cycles : collections.Counter
        Cycles per outcome since construction: "normal", or why a cycle was not one
        (:data:`CYCLE_REASONS`: a fault kind, "unhomed", "uncertain", ...).
    fused : collections.Counter
        On the compiled path, cycles tried in one compiled call (:mod:`~nhh_pin.control.fused`): "run",
        or the check that sent one through the stages (:data:`~nhh_pin.control.fused.SENSE_CODES`), or
        "stages" for a cycle that could not be tried (unhomed, uncertain, an IMU sample, a fault
        clearing an offset, ...); "render" counts the fused cycles rendered in compiled code too.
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
        self.safety = s = safety or SafetySettings()
        if s.stiffness_cap is not None:
            _check_cap(s.stiffness_cap, device, s.velocity_cutoff)
        #: the compiled handle terms, or None on the Python path (one Pinocchio pass per cycle)
        self.compiled_terms: CompiledTerms | None = None
        if compiled:
            try:
                self.compiled_terms = CompiledTerms(device.chain, device.handle_frame, s.blend)
            except InputError:  # a model the compiled code does not support: the Python path
                self.compiled_terms = None
        self.laws: LawSet = COMPILED if self.compiled_terms is not None else PYTHON
        self.renderer = (renderer if renderer is not None
                         else WrenchRenderer(device, limit=limit, compiled=self.laws.compiled))
        self.limits = check_motor_limits(getattr(self.renderer, "limits", None), device.transmission.peak,
                                         "renderer.limits")
        self._ratios = _positive_vector(getattr(self.renderer, "ratios", None), "renderer.ratios")
        act = device.actuated_idx
        self._lo, self._hi = device.lower[act].copy(), device.upper[act].copy()
        self._centers = device.q_home[act[:3]].copy()
        self._chain_state = ChainState(device.chain)
        self._filter = LowPassFilter(s.velocity_cutoff, 4)
        self._twist_filter = LowPassFilter(s.velocity_cutoff, 6)
        kin = device.kinematics
        warm = kin.compiled_warm().checked if self.laws.compiled else kin.warm_checked
        self.tracker = PoseTracker(kin, tracking or TrackingSettings(), warm)
        self._wrench_limits = np.array([s.speed_limit, s.overspeed_damping, s.max_force, s.max_torque])
        self.watchdog = Watchdog(s.recovery_cycles, s.event_log_size)
        #: what the loop said once (an environment limited to the stiffness cap): events that are not faults
        self.notices: list[Event] = []
        #: the session recorder each cycle, and each call that changes the loop between cycles (:meth:`reset`,
        #: :meth:`start`, :meth:`motors_stopped`, :meth:`ramp_down`), goes to
        #: (:meth:`~nhh_pin.hardware.recording.SessionRecorder.attach`), or None
        self.recorder: Any = None
        #: cycles whose environment wrench the stiffness cap scaled down, and its damping matrix's computations
        self.capped_cycles = 0
        self.cap_refreshes = 0
        self._cap_memo: tuple[StiffnessCap, Vector, Vector, float, Vector] | None = None
        self.profile = profile
        self.stage_times: dict[str, deque[float]] = {k: deque(maxlen=1_000_000) for k in STAGES}
        self.cycles: Counter[str] = Counter()
        self._command = np.zeros(4)
        self._samples = 0  # samples given to step(); the last one observed by the stillness bookkeeping
        self._observed_sample = -1
        self._reason = "normal"
        self._freeze_rates = np.array([s.frozen_joint_rate] * 3 + [s.frozen_speed])
        self._frozen_friction = np.array(s.frozen_friction, dtype=float)
        self._resolution = np.array(s.encoder_resolution)
        self._rate_times = np.array(s.frozen_rate_time, dtype=float)
        self._tau_filter = 1.0 / (2.0 * math.pi * s.velocity_cutoff)
        self.fused: Counter[str] = Counter()
        self._fused = self.laws.compiled and self.compiled_terms is not None  # the fused cycle (nhh_pin.control.fused)
        self._fused_key: tuple[int, int, float, float] = (0, 0, 0.0, 0.0)
        self._fused_consts = np.zeros(0)
        if self._fused:
            self._fused_warm = kin.compiled_warm()
        self._qbuf = np.zeros(Q_SIZE)  # the fused cycle's box QP, and the buffers of a solver it does not call
        self._qp_info = np.zeros(2, dtype=np.int64)
        self._qp_scratch = (np.zeros(14), np.zeros(4), np.zeros(1, dtype=np.int32))
        self.reset()
        if self.laws.compiled:  # compile (or load the cache) the laws and the warm step now, not in a cycle
            self._warm_up()

    def _warm_up(self) -> None:
        """One call of every compiled law with the argument types of a cycle (writable and read-only arrays)."""
        laws, z4, z6 = self.laws, np.zeros(4), np.zeros(6)
        q = self.device.home()
        r4, r3 = _frozen_view(z4.copy()), _frozen_view(np.zeros(3))  # the loop keeps the previous cycle's arrays read-only
        r33 = _frozen_view(np.eye(3))
        # the previous reading and placement read-only (a tracked cycle after a tracked one) or writable (after a
        # reset, or a held or re-established pose, whose placement is differenced with itself), in every mix
        for a4 in (z4, r4):
            for a3, a33 in ((z4[:3], np.eye(3)), (r3, r33)):
                for R in (np.eye(3), np.zeros(9)[::1].reshape(3, 3)):  # a fresh array and a view of the packed terms
                    laws.update_rates(z4, a4, True, 1e-3, 100.0, np.zeros(4), z4[:3], a3, R, a33, True, 1e-3, 100.0,
                                      np.zeros(6))
        for a4, a3 in ((z4, z4[:3]), (r4, r3)):
            laws.jump_bounds(z4, a4, z4, 1e-3, z4[:3], a3, True, np.zeros(6), 1.0, 1.0, 1.0, np.zeros((6, 4)), z4,
                             np.zeros(4))
            laws.limit_wrench_into(z6, 1.0, 1.0, a3, 0.0, self._wrench_limits, np.zeros(6))
        laws.check_reading(self.device.actuated(q), self._centers, self._lo, self._hi, 0.0)
        laws.clock_ok(1e-3, 1e-5, 5e-3)
        for a4 in (z4, r4):
            for b4 in (z4, r4):
                fit = np.zeros((4, N_MOMENTS))
                stillness_reset(fit)
                laws.stillness_into(a4, b4, 1.0, 0.999, self._rate_times, 0.02, np.zeros(4), np.zeros(4), fit)
        for qa in (z4, _frozen_view(np.zeros(4))):  # the stages pass the cycle's (read-only) readings
            laws.frozen_rule(1.0, qa, np.zeros(4), np.zeros(4), self._freeze_rates, self._lo, self._hi, 0.03,
                             np.zeros((6, 4)), z6, 1.0, np.zeros(4))
        laws.gravity_fallback_into(z4, self._ratios, self.limits, np.zeros(4))
        laws.output_into(z4, np.zeros(4), self.limits, 1.0)
        kin = self.device.kinematics
        kin.warm_fast(self.device.actuated(q), q)
        kin.warm_fast(self.device.actuated(q), _frozen_view(q.copy()))

    # ------------------------------------------------------------------ lifecycle
    def reset(self) -> None:
        """Unhomed: forget the pose, the velocity estimate and the ramp (the watchdog's record is kept).

        The motor command is not reset: the next commands move from it at the slew limit.
        """
        if self.recorder is not None:
            self.recorder.call("reset")
        self.tracker.lose()
        self._cap_memo = None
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
        self._packed: Vector | None = None  # the last accepted pose's terms, packed
        self._terms: HandleTerms | None = None  # ... as HandleTerms (built when asked for)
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
        self._t_seen = 0.0  # [s] its stamp
        self._stop_fit = np.zeros((4, N_MOMENTS))  # the stop-rate fits' moments (laws.stillness_into)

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
        if self.recorder is not None:
            self.recorder.call("start", q)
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

    @property
    def stop_rates(self) -> Vector:
        """Per joint, the rate (4,) [rad/s, m/s] its reading had when it last changed (a copy).

        As the frozen-encoder rule judges it (the module docstring).
        """
        return self._rate_at_change.copy()

    @property
    def still_since(self) -> Vector:
        """Per joint, the time stamp (4,) [s] of the first sample that showed its current reading (a copy)."""
        return self._still_since.copy()

    @property
    def compiled_cycles(self) -> int:
        """Normal cycles run with the compiled laws (0 on the Python path); the others in :attr:`cycles`."""
        return self.cycles["normal"] if self.laws.compiled else 0

    def motors_stopped(self) -> None:
        """The motors were commanded to zero outside the loop (a runner stopping on an error, an e-stop).

        The loop's last command becomes zero, so that the next commands start from what the motors
        really have, at the slew limit; nothing is rendered until the next :meth:`step`.
        """
        if self.recorder is not None:
            self.recorder.call("motors_stopped")
        self._command = np.zeros(4)
        self.wanted = np.zeros(6)

    def ramp_down(self) -> Vector:
        """The next command (4,) [N m] towards zero at the slew limit (to stop, or before homing)."""
        if self.recorder is not None:
            self.recorder.call("ramp_down")
        self.wanted = np.zeros(6)
        return self._output(np.zeros(4))

    # ------------------------------------------------------------------ outputs
    def _output(self, tau: Vector) -> Vector:
        """The final command (:func:`~nhh_pin.control.laws.output_into`): a copy of it."""
        self.laws.output_into(kernel_array(np.asarray(tau, dtype=np.float64)), self._command, self.limits,
                              self.safety.max_torque_step)
        return self._command.copy()

    def _fault(self, t: float, kind: FaultKind, message: str) -> Vector:
        self.watchdog.trip(t, kind, message)
        self._reason = kind
        self.status = "fault"
        self._t_ramp = None
        self.wanted = np.zeros(6)
        if self.safety.fault_mode == "zero" or self.tracker.status == "unhomed":
            return self._output(np.zeros(4))
        return self._output(self._gravity_fallback)

    def _drive_fault(self, t: object, drive: object) -> Vector:
        """A fault the driver reported: zero torque at once (no slew limit), the sample not used (a break in it)."""
        fault = drive_fault_of(drive)
        stamp = fault_stamp(t, math.nan)
        if math.isfinite(stamp):
            self._t_prev = stamp  # the driver's clock went on: the next sample is not a clock fault
        else:
            stamp = self._t_prev or 0.0
        self.watchdog.trip(stamp, fault.kind, fault.message)
        self._reason = fault.kind
        self.status = "fault"
        self._t_ramp = None
        self.wanted = np.zeros(6)
        self._command = np.zeros(4)  # the motors are off: the next commands start from zero, at the slew limit
        self.cycles[self._reason] += 1
        return np.zeros(4)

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

    def _terms_at(self, q: Vector) -> Vector | None:
        """The handle terms at ``q``, packed, or None exactly at a singular root (or if not finite).

        Layout of :mod:`nhh_pin.model.compiled_terms`. From the compiled terms, or from one Pinocchio pass
        on the loop's chain state (the Python path).
        """
        ct = self.compiled_terms
        try:
            if ct is not None:
                code, packed = ct.evaluate(q)
                return None if code else packed  # code: a singular root, or terms not finite
            terms = handle_terms(self._chain_state.update(q), self.device.handle_frame, True, self.safety.blend)
        except (NhhError, np.linalg.LinAlgError, FloatingPointError, ValueError):
            return None
        if not (np.isfinite(terms.J_h).all() and np.isfinite(terms.tau_g).all()):
            return None
        return pack_terms(terms)

    @property
    def terms(self) -> HandleTerms | None:
        """The handle's :class:`~nhh_pin.model.HandleTerms` at the last accepted pose (None before one)."""
        if self._terms is None and self._packed is not None:
            self._terms = CompiledTerms.unpack(self._packed)
        return self._terms

    def _hold_singular(self, q: Vector) -> Vector:
        """Exactly on a singular root: stay on the pose, keep the last compensation, render nothing."""
        self.tracker.q = q
        self.tracker.status = "uncertain"
        self.status = "uncertain"
        self._reason = "singular"
        self.wanted = np.zeros(6)
        self.fade = 0.0
        self._placement_prev = None
        self._p_accepted = None
        self._twist_filter.reset()
        self._twist_updates = 0
        return self._output(self._gravity_fallback)

    def _observe_stillness(self, qa: Vector, t: float) -> float:
        """Per joint, since when its reading has not changed, the rate it had when it changed; the longest still time [s].

        :func:`~nhh_pin.control.laws.stillness_into` from the last observed sample. Across a break in the samples
        (:meth:`_previous_reading`) the fit carries on from the last observed reading (its weights decay with the
        time between), but the still times count again from this sample; after a reset, or a stamp not after the
        last observed one, the fit restarts from this reading.
        """
        seen = self._previous_reading()
        if self._qa_seen is None or not t > self._t_seen:
            self._still_since[:] = t
            stillness_reset(self._stop_fit)  # this reading alone
            longest = 0.0
        else:
            longest = self.laws.stillness_into(qa, self._qa_seen, t, self._t_seen, self._rate_times,
                                               self.safety.frozen_rate_window, self._still_since,
                                               self._rate_at_change, self._stop_fit)
            if seen is None:  # a break: nothing was seen still across it
                self._still_since[:] = t
                longest = 0.0
        self._qa_seen, self._t_seen = qa.copy(), t
        self._observed_sample = self._samples
        return float(longest)

    def _frozen(self, t: float, qa: Vector, J_h: Vector, F_env: Vector) -> Vector | None:
        """The frozen-encoder rules (module docstring, :func:`~nhh_pin.control.laws.frozen_rule`): a fault, or None."""
        s = self.safety
        code, k, still_for, value, held = self.laws.frozen_rule(t, qa, self._still_since, self._rate_at_change,
                                                          self._freeze_rates, self._lo, self._hi, s.frozen_time,
                                                          J_h, F_env, s.frozen_force, self._frozen_friction)
        if code == 1:  # an exact stop right after moving: the encoders no longer tell the pose
            unit = "m/s" if k == 3 else "rad/s"
            self._frozen_reading = qa.copy()
            self.tracker.lose()
            self._gravity_fallback = np.zeros(4)
            self._reset_rates()
            self._reset_stillness()
            return self._fault(t, "frozen_encoder", f"joint {k + 1} reading unchanged for {1e3 * still_for:.1f} ms "
                                                    f"right after moving at {value:.3g} {unit}: pose lost")
        if code == 2:  # pushed but still: the translation (a fine reading), or all four readings
            which = "the translation reading" if k == 3 else "all four readings"
            return self._fault(t, "frozen_encoder", f"{which} unchanged for {1e3 * still_for:.1f} ms while the "
                                                    f"environment pushes {value:.2f} N along joint {k + 1}'s motion "
                                                    f"(beyond its threshold {held:.2f} N: frozen_force + the joint's "
                                                    "frozen_friction): no wrench until it moves (the pose is kept)")
        return None

    # ------------------------------------------------------------------ cycle
    def step(self, encoders: ArrayLike, t: float, imu: object = None, drive: object = None) -> Vector:
        """Motor torques (4,) [N m] for the readings ``(theta1, theta2, theta3, T)`` at time ``t`` [s].

        ``imu`` is an optional shaft-orientation measurement (module docstring), None on a cycle
        without a fresh sample. ``drive`` is what the driver reports with the sample: None when the drives
        and the bus are fine, else a :class:`~nhh_pin.control.safety.DriveFault`, which commands zero torque
        at once (the readings of that sample are not used). Never raises: every failure is a watchdog fault.
        With a :attr:`recorder` (:class:`~nhh_pin.hardware.recording.SessionRecorder`) the cycle is queued for
        it. The stages, in order: the sample (readings, clock, IMU sample), the pose (tracking), the terms at it (and
        the near-singular zone, the IMU's agreement), the accepted step (impossible motion), the
        motion (rates, handle state, overspeed), the wrench (environment, safety layer, frozen
        encoders, a fault clearing), the rendering and the output.
        """
        out = self._step(encoders, t, imu, drive)
        if self.recorder is not None:
            self.recorder.cycle(self, encoders, t, imu, drive, out)
        return out

    def _step(self, encoders: ArrayLike, t: float, imu: object, drive: object) -> Vector:
        """:meth:`step` without the recording."""
        self._samples += 1
        self._reason = "normal"
        if drive is not None:
            return self._drive_fault(t, drive)
        if self._fused:
            if imu is None:
                out = self._fused_step(encoders, t)
                if out is not None:
                    self.cycles[self._reason] += 1
                    return out
            else:
                self.fused["stages"] += 1
        c = _Cycle(encoders, t, imu, self.profile)
        out = self._sample(c)
        if out is None:
            out = self._pose(c)
        if out is None:
            c.mark()
            out = self._sense(c)
        if out is None:
            out = self._accept(c)
        if out is None:
            out = self._move(c)
        if out is None:
            c.mark()
            out = self._wrench(c)
        if out is None:
            c.mark()
            out = self._render(c)
        self.cycles[self._reason] += 1
        return out

    def _fused_step(self, encoders: ArrayLike, t: float) -> Vector | None:
        """A normal cycle in one compiled call (:func:`~nhh_pin.control.fused.sense_normal`), or None.

        Tried when the loop tracks its pose with the rate estimates and the jump test running, and
        the sample is four float64 readings with a float stamp. The call commits nothing unless every
        check passes; None (the loop's state untouched, the reason counted in :attr:`fused`) sends the
        cycle through the stages. Then the environment and :func:`~nhh_pin.control.fused.render_normal`,
        or the stages' tail (frozen readings, a fault clearing, another renderer) or the renderer's own path.
        """
        tracker, s = self.tracker, self.safety
        q_guess, placement, p_acc, qa_prev = tracker.q, self._placement_prev, self._p_accepted, self._qa_prev
        seen = self._qa_seen if self._observed_sample == self._samples - 1 else None  # (_previous_reading)
        renderer = self.renderer
        if (tracker.status != "tracking" or q_guess is None or placement is None or p_acc is None or qa_prev is None
                or seen is None or self._t_prev is None or self._jump_offset is not None
                or self._frozen_reading is not None or type(encoders) is not np.ndarray
                or encoders.dtype != np.float64 or encoders.shape != (4,) or not isinstance(t, float)
                or (isinstance(renderer, WrenchRenderer) and renderer.device_changed() is not None)):
            self.fused["stages"] += 1
            return None
        times = [time.perf_counter()] if self.profile else None
        t = float(t)
        qa = encoders.copy()  # a copy: drivers may refill one buffer
        consts = self._fused_constants()
        nq = q_guess.size
        buf, packed = np.empty(nq + _FUSED_EXTRA), np.empty(O_SIZE)
        ct, warm = cast(CompiledTerms, self.compiled_terms), self._fused_warm
        p0, R0, tp = placement
        code, speed, still = sense_normal(qa, t, self._t_prev, consts, warm.wi, warm.wf,
                                          q_guess, ct.ci, ct.cf, ct.gravity, seen, self._t_seen,
                                          qa_prev, self._t_qa_prev, p0, R0, tp, p_acc, self._t_accepted,
                                          self._qa_accepted, self._twist_updates >= _SETTLED_UPDATES, self._ratios,
                                          self.limits, self._still_since, self._rate_at_change, self._stop_fit,
                                          self._filter.value, self._twist_filter.value, buf, packed)
        self.fused[SENSE_CODES[code]] += 1
        if code:
            return None
        # what the stages commit on a normal cycle, in their order
        self._t_prev = t
        self._qa_seen, self._t_seen, self._observed_sample = qa.copy(), t, self._samples
        buf.flags.writeable = False  # what the environment gets is read-only (as the stages' arrays)
        qa.flags.writeable = False
        q, twist = buf[:nq], buf[nq + 11:nq + 17]
        self._last_index = float(packed[O_INDEX])
        tracker.q = q
        self._packed, self._terms = packed, None
        self._jump_since = None
        self._gravity_fallback = buf[nq:nq + 4]
        p, R = buf[nq + 4:nq + 7], packed[O_R:O_P].reshape(3, 3)
        R.flags.writeable = False  # (a view: the packed terms stay writable, as the stages' are)
        qa_dot, v, w = buf[nq + 7:nq + 11], twist[:3], twist[3:]
        self._twist_updates += 1
        self._qa_prev, self._t_qa_prev = qa, t
        self._placement_prev = (p, R, t)
        self._p_accepted, self._t_accepted, self._qa_accepted = p, t, qa
        self.state = state = HandleState(t, q, qa, qa_dot, p, R, v, w)
        if times is not None:
            times += [time.perf_counter()] * 2  # (the fused call does the pose and the terms: its time is under "fk")
        if not (still < s.frozen_time - _CLOCK_SLACK and self.watchdog.fault is None
                and type(renderer) is WrenchRenderer):  # the stages' tail (frozen readings, a fault clearing, ...)
            c = self._fused_cycle(t, qa, q, packed, p, R, v, speed, twist, still, times)
            out = self._wrench(c)
            if out is not None:
                return out
            c.mark()
            return self._render(c)
        F_env, failed = self._ask_environment(state, t, packed)
        if F_env is None:
            return failed
        if times is not None:
            times.append(time.perf_counter())
        fade = float(packed[O_FADE])
        t_ramp = t if self._t_ramp is None else self._t_ramp
        F = np.empty(6)
        qp = renderer.qp
        qp_type = type(qp)
        if qp_type is EmbeddedBoxQP and cast(EmbeddedBoxQP, qp).n == 4:  # (the laws form 4-variable problems)
            solver = cast(EmbeddedBoxQP, qp)
            mode, fns, bufs, polish = 2, (solver.solve_address, solver.cold_address), solver.buffers, solver.polish
        else:
            mode, fns, bufs, polish = (1 if qp_type is ExactBoxQP else 0), (0, 0), self._qp_scratch, False
        try:
            rc = render_normal(packed, F_env, fade, (t - t_ramp) / s.ramp_time, v, speed, self._wrench_limits,
                               renderer.ratios, renderer.limits, renderer.weights, TIE_BREAK, TARGET_CAP, mode, fns[0],
                               fns[1], bufs[0], bufs[1], bufs[2], polish, self._qp_info, self._qbuf, self.limits,
                               s.max_torque_step, self._command, F)
        except Exception:  # noqa: BLE001 - arrays of the renderer it cannot take (replaced by a user): its own path
            rc = -4
        if rc == -4:  # the safety layer as the stages run it, then the renderer's own path
            if not self.laws.limit_wrench_into(F_env * fade, fade, (t - t_ramp) / s.ramp_time, v, speed,
                                               self._wrench_limits, F):
                rc = -1
            else:
                rc = -2
        if rc == -1:
            return self._non_finite_wrench(t, F_env)
        self.fade, self._t_ramp, self.wanted = fade, t_ramp, F
        if rc >= 0:
            if rc == 2 and mode == 2:  # solved (and finite: qp_finish checked it)
                cast(EmbeddedBoxQP, qp).polished += int(self._qp_info[1])
            self.fused["render"] += 1
            self.status = _RENDERED[rc]
            if times is not None:
                self._record_times(times)
            return self._command.copy()
        c = self._fused_cycle(t, qa, q, packed, p, R, v, speed, twist, still, times)
        c.F = F
        if rc == -3:  # the generated solver did not solve it: its outcome (and counters), the renderer's fallback
            try:
                res = cast(EmbeddedBoxQP, qp).outcome(int(self._qp_info[0]), bool(self._qp_info[1]))
                tau, status = renderer.saturated_outcome(res, self._qbuf, cast(HandleTerms, self.terms), F)
            except Exception as exc:  # noqa: BLE001 - the command must stay safe whatever fails
                return self._fault(t, "solver", f"{type(exc).__name__}: {exc}")
            return self._finish(c, tau, status)
        return self._render(c)  # the renderer's own path

    def _fused_constants(self) -> Vector:
        """The settings of :func:`~nhh_pin.control.fused.sense_normal`, packed (again when a setting was replaced)."""
        s, ts, fq, ft = self.safety, self.tracker.settings, self._filter.cutoff, self._twist_filter.cutoff
        if self._fused_key != (id(s), id(ts), fq, ft):  # (the settings are frozen: replaced, never changed)
            self._fused_consts = sense_constants(self._centers, self._lo, self._hi, s.range_margin, s.min_dt,
                                                 s.stale_timeout, self._rate_times, s.frozen_rate_window, ts.max_step,
                                                 fq, ft, ts.uncertain_below, s.jump_speed, s.max_acceleration,
                                                 self._tau_filter, self._resolution, s.max_speed)
            self._fused_key = (id(s), id(ts), fq, ft)
        return self._fused_consts

    def _ask_environment(self, state: HandleState, t: float, packed: Vector) -> tuple[Vector | None, Vector]:
        """The environment's wrench (6,) [N, N m] at ``state``, or None and the command of its "environment" fault.

        Scaled down to the safety layer's stiffness cap (if any) at the handle's pose (``packed``: the cycle's terms).
        """
        try:
            F = np.ascontiguousarray(self.environment.wrench(state), dtype=np.float64).reshape(6)
        except Exception as exc:  # noqa: BLE001 - any environment failure is a fault, by design
            return None, self._fault(t, "environment", f"{type(exc).__name__}: {exc}")
        if self.safety.stiffness_cap is not None:
            try:
                impedance = declared_impedance(self.environment)
                factor = self._cap_factor(state, t, packed, impedance)
            except Exception as exc:  # noqa: BLE001 - a bad declaration is the environment's fault, by design
                return None, self._fault(t, "environment", f"stiffness cap: {type(exc).__name__}: {exc}")
            if impedance.stiffness is None and impedance.rotational_stiffness is None:
                self._notice(t, "stiffness_cap_inactive", "the environment declares no stiffness: the stiffness cap "
                             "does not apply to it (said once)")
            elif factor < 1.0 and bool(np.any(F)):
                F = F * factor
                self.capped_cycles += 1
                if factor == 0.0:
                    self._notice(t, "stiffness_cap_unavailable", "the stiffness cap cannot be computed here (a "
                                 "singular handle Jacobian, or a direction without friction): the environment's "
                                 "wrench is withheld (said once)")
                else:
                    self._notice(t, "stiffness_cap", f"the environment asks more than the stiffness cap here: its "
                                 f"wrench is scaled by {factor:.3f} (said once)")
        return F, _EMPTY

    def _notice(self, t: float, kind: str, message: str) -> None:
        """Append a notice of ``kind`` unless one was said already (:attr:`notices`)."""
        if all(e.kind != kind for e in self.notices):
            self.notices.append(Event(float(t), kind, message))

    def _cap_factor(self, state: HandleState, t: float, packed: Vector, impedance: WallImpedance) -> float:
        """The stiffness cap's factor (:class:`~nhh_pin.control.stiffness.StiffnessCap`) at the handle's pose.

        Its damping matrix is refreshed after the handle moved or time passed; 0 where it cannot be computed (a
        singular Jacobian).
        """
        cap = cast(StiffnessCap, self.safety.stiffness_cap)
        p, R = state.position, state.rotation
        memo = self._cap_memo
        if memo is None or memo[0] is not cap:   # a cap the loop has not used yet (settings replaced since)
            _check_cap(cap, self.device, self._twist_filter.cutoff)
        if memo is not None and memo[0] is cap:
            _, p0, R0, t0, D = memo
            turned = math.acos(max(-1.0, min(1.0, 0.5 * (float(np.sum(R0 * R)) - 1.0))))
            stale = (not 0.0 <= t - t0 <= cap.refresh_time or float(np.linalg.norm(p - p0)) > cap.refresh_distance
                     or turned > cap.refresh_angle)
        else:
            stale = True
        if stale:
            try:
                D = cap.damping(state.q, packed[O_JT:O_TG].reshape(4, 4))
            except NhhError:
                self._cap_memo = None
                return 0.0
            self._cap_memo = (cap, p.copy(), R.copy(), t, D)
            self.cap_refreshes += 1
        return cap.factor(impedance, D, R)

    def _non_finite_wrench(self, t: float, F_env: Vector) -> Vector:
        """The "environment" fault of a wrench that is not finite: its command."""
        return self._fault(t, "environment", f"non-finite wrench {F_env.tolist()}")

    @staticmethod
    def _fused_cycle(t: float, qa: Vector, q: Vector, packed: Vector, p: Vector, R: Vector, v: Vector, speed: float,
                     twist: Vector, still: float, times: list[float] | None) -> _Cycle:
        """The :class:`_Cycle` of a fused cycle (for the stages' tail)."""
        c = _Cycle(qa, t, None, False)
        c.qa, c.q, c.packed, c.J_h, c.p, c.R = qa, q, packed, packed[O_JH:O_JT].reshape(6, 4), p, R
        c.v, c.speed, c.twist, c.still, c.times = v, speed, twist, still, times
        return c

    def _sample(self, c: _Cycle) -> Vector | None:
        """The readings (finite, unwrapped, in range, clamped), the clock, the IMU sample, the stillness bookkeeping."""
        s, laws = self.safety, self.laws
        try:
            encoders = c.raw
            if type(encoders) is np.ndarray and encoders.dtype == np.float64 and encoders.shape == (4,):
                qa = encoders.copy()  # a copy: drivers may refill one buffer
            else:
                qa = np.array(encoders, dtype=float).reshape(4)
            t = float(c.t)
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
        code = laws.check_reading(qa, self._centers, self._lo, self._hi, s.range_margin)
        if code == 1:
            return self._fault(t, "non_finite_encoder", f"non-finite reading {qa.tolist()} at t = {t}")
        if code:
            return self._fault(t, "encoder_out_of_range", f"reading {qa.tolist()} outside the joint range")
        if c.imu is not None:
            try:
                c.measured = parse_shaft_orientation(c.imu, tolerance=1e-3)
            except Exception as exc:  # noqa: BLE001 - any unusable IMU sample is a fault, never a raise
                return self._fault(t, "imu", f"{type(exc).__name__}: {exc}")
            self._t_imu = t
        if t_prev is not None and not laws.clock_ok(t - t_prev, s.min_dt, s.stale_timeout):
            self._reset_rates()  # the velocity estimates restart from rest
            return self._fault(t, "clock", f"time stamp {t:.6g} s, {t - t_prev:.3g} s after the previous one (expected "
                                           f"[{s.min_dt:.0e}, {s.stale_timeout:.0e}] s)")
        c.still = self._observe_stillness(qa, t)
        if self._frozen_reading is not None and not np.array_equal(qa, self._frozen_reading):
            self._frozen_reading = None  # the encoders move again: the pose may be re-established
        c.qa, c.t = qa, t
        return None

    def _pose(self, c: _Cycle) -> Vector | None:
        """The configuration: the warm step from the tracked pose, else what the IMU can establish."""
        tracker, qa, t, measured = self.tracker, c.qa, c.t, c.measured
        ts = tracker.settings
        if tracker.status == "unhomed":
            if (measured is None or self._frozen_reading is not None or self._needs_start
                    or not tracker.may_attempt(t)):
                return self._unhomed(qa, t)
            sel, why = tracker.establish(qa, measured, t)
            if sel is None:
                return self._unhomed(qa, t)
            tracker.start(sel.q)
            self._t_ramp = None
            c.q, c.jumped = sel.q, True
            return None
        q_warm, why = tracker.warm(qa)
        if q_warm is not None:
            c.q = q_warm
            return None
        if measured is None:
            return self._lose_pose(t, why)
        due = tracker.may_attempt(t)
        sees_tracked = (tracker.status == "tracking" and tracker.q is not None
                        and tracker.imu_error(measured, self.device.kinematics.shaft_rotation(tracker.q))
                        <= ts.imu_tolerance)
        held_q = tracker.q
        if tracker.status == "uncertain" and not due and held_q is not None:
            c.q, c.held = held_q, True  # hold the provisional pose until the next attempt is due
        elif not due:
            if sees_tracked:  # the IMU still sees the tracked pose: the encoders jumped, not the handle
                return self._encoder_jump(t, qa, why)
            return self._lose_pose(t, f"{why}; the IMU does not see the tracked pose")
        else:
            sel, why_imu = tracker.establish(qa, measured, t)
            if sel is not None:
                tracker.start(sel.q)
                self._t_ramp = None
                c.q, c.jumped = sel.q, True
            elif tracker.provisional is not None:  # the modes still meet: hold, render nothing
                tracker.status = "uncertain"
                c.q, c.jumped = tracker.provisional, True
            elif self._last_index < ts.certain_above and held_q is not None:
                # at a double root the enumeration itself may miss the meeting modes: hold the last pose,
                # render nothing, try again
                tracker.status = "uncertain"
                c.q, c.held = held_q, True
            elif sees_tracked:  # no mode of the reading fits the IMU, which sees the tracked pose
                return self._encoder_jump(t, qa, f"{why}; {why_imu}")
            else:
                return self._lose_pose(t, f"{why}; the IMU cannot re-establish it ({why_imu})")
        if not c.q.size:  # every branch above sets the pose or returns; kept for safety
            return self._lose_pose(t, why)
        return None

    def _sense(self, c: _Cycle) -> Vector | None:
        """The terms at the pose; the near-singular zone (uncertain, and the IMU after it); the IMU's agreement."""
        tracker, qa, t, measured = self.tracker, c.qa, c.t, c.measured
        ts = tracker.settings
        packed = self._terms_at(c.q)
        if packed is None:
            return self._hold_singular(c.q)
        index = self._last_index = float(packed[O_INDEX])
        if tracker.status == "tracking" and index < ts.uncertain_below:
            tracker.status = "uncertain"
        elif tracker.status == "uncertain" and index > ts.certain_above:
            if measured is None:
                if t - self._t_imu > ts.imu_max_age:
                    return self._lose_pose(t, f"left a near-singular zone (index {index:.1e}) with no IMU to confirm "
                                              "the assembly mode")
                c.held = True  # an IMU slower than the loop: stay uncertain until its next sample
            elif tracker.may_attempt(t):
                sel, why = tracker.establish(qa, measured, t)
                if sel is None and not why.startswith("ambiguous"):
                    return self._lose_pose(t, f"after a near-singular zone: {why}")
                if sel is not None:
                    tracker.start(sel.q)
                    self._t_ramp = None
                    if np.abs(sel.q - c.q).max() > 1e-9:
                        c.q, c.jumped = sel.q, True
                        packed = self._terms_at(c.q)
                        if packed is None:
                            return self._hold_singular(c.q)
        if tracker.status == "tracking" and measured is not None:
            err = tracker.imu_error(measured, packed[O_R:O_P].reshape(3, 3))
            if not err <= ts.imu_tolerance:
                if not tracker.may_attempt(t):
                    return self._lose_pose(t, f"the IMU disagrees with the tracked pose by {math.degrees(err):.2f} deg")
                sel, why = tracker.establish(qa, measured, t)
                if sel is None:
                    return self._lose_pose(t, f"the IMU disagrees with the tracked pose by {math.degrees(err):.2f} deg "
                                              f"and cannot re-establish it ({why})")
                tracker.start(sel.q)
                self._t_ramp = None
                c.q, c.jumped = sel.q, True
                packed = self._terms_at(c.q)
                if packed is None:
                    return self._hold_singular(c.q)
        c.packed, c.J_h = packed, packed[O_JH:O_JT].reshape(6, 4)
        c.p, c.R = packed[O_P:O_INDEX].copy(), packed[O_R:O_P].reshape(3, 3)  # the handle placement [m]
        return None

    def _accept(self, c: _Cycle) -> Vector | None:
        """A physically impossible step is not followed (:func:`~nhh_pin.control.laws.jump_bounds`); else accepted."""
        tracker, s, qa, t = self.tracker, self.safety, c.qa, c.t
        if not (c.jumped or c.held) and tracker.status == "tracking" and self._p_accepted is not None:
            elapsed = t - self._t_accepted
            offset = np.empty(4)
            d, bound = self.laws.jump_bounds(qa, self._qa_accepted, self._filter.value, elapsed, c.p, self._p_accepted,
                                             self._twist_updates >= _SETTLED_UPDATES, self._twist_filter.value,
                                             s.jump_speed, s.max_acceleration, self._tau_filter, c.J_h,
                                             self._resolution, offset)
            if self._jump_offset is not None:
                o = self._jump_offset
                if np.abs(offset - o).max() < 0.5 * np.abs(o).max():  # the offset of the jump is still there
                    return self._encoder_jump(t, qa, f"the readings keep the offset {np.round(o, 6).tolist()} they "
                                                     "jumped by (a slipped encoder?)")
            if d > bound:
                if self._jump_offset is None:
                    self._jump_offset = offset
                return self._encoder_jump(t, qa, f"the handle would move {d * 1000:.2f} mm in {elapsed * 1000:.1f} ms "
                                                 f"(at most {bound * 1000:.2f} mm)")
        tracker.q = c.q
        self._packed, self._terms = c.packed, None
        self._jump_since = None
        self._jump_offset = None
        fallback = np.empty(4)
        self.laws.gravity_fallback_into(c.packed[O_TG:O_R], self._ratios, self.limits, fallback)
        self._gravity_fallback = fallback
        return None

    def _move(self, c: _Cycle) -> Vector | None:
        """The rates (:func:`~nhh_pin.control.laws.update_rates`), the handle state, the overspeed fault."""
        tracker, s, qa, t, p, R = self.tracker, self.safety, c.qa, c.t, c.p, c.R
        qa_prev, placement_prev = self._qa_prev, self._placement_prev
        has_q = qa_prev is not None and t > self._t_qa_prev
        has_p = False
        p0, R0, dtp = p, R, 1.0
        if c.jumped or c.held:  # no rate across a re-established or held pose
            self._twist_filter.reset()
            self._twist_updates = 0
            self._placement_prev = None
        elif placement_prev is not None:
            p0, R0, tp = placement_prev
            if t > tp:
                has_p, dtp = True, t - tp
        speed = self.laws.update_rates(qa, qa if qa_prev is None else qa_prev, has_q, t - self._t_qa_prev,
                                       self._filter.cutoff, self._filter.value, p, p0, R, R0, has_p, dtp,
                                       self._twist_filter.cutoff, self._twist_filter.value)
        if has_p:
            self._twist_updates += 1
        self._qa_prev, self._t_qa_prev = qa, t
        if not c.held:
            self._placement_prev = (p, R, t)
        if tracker.status == "tracking" and not c.held:
            self._p_accepted, self._t_accepted, self._qa_accepted = p, t, qa
        else:
            self._p_accepted = None
        qa_dot = self._filter.value.copy()
        twist = self._twist_filter.value.copy()
        v = twist[:3]
        if not math.isfinite(speed):
            self._reset_rates()
            return self._fault(t, "clock", "non-finite velocity estimate")
        w = twist[3:]
        for a in (c.q, qa, qa_dot, p, R, v, w):  # what the environment gets: read-only
            a.flags.writeable = False
        self.state = HandleState(t, c.q, qa, qa_dot, p, R, v, w)
        if speed > s.max_speed and tracker.status == "tracking":
            # (while uncertain the tracked pose may follow the other branch of a fold: its rate is no speed)
            return self._fault(t, "overspeed", f"handle speed {speed:.3f} m/s > {s.max_speed} m/s")
        c.v, c.speed, c.twist = v, speed, twist
        return None

    def _wrench(self, c: _Cycle) -> Vector | None:
        """The environment's wrench through the safety layer; the frozen-encoder rules; a fault clearing.

        The safety layer is :func:`~nhh_pin.control.laws.limit_wrench_into`; a fault clearing serves
        the gravity compensation only.
        """
        tracker, s, t = self.tracker, self.safety, c.t
        state = cast(HandleState, self.state)  # set by _move
        rendering = tracker.status == "tracking" and not c.held
        if rendering:
            F_env, failed = self._ask_environment(state, t, c.packed)
            if F_env is None:
                return failed
            fade = float(c.packed[O_FADE])
            F_faded = F_env * fade
            t_ramp = t if self._t_ramp is None else self._t_ramp
            F = np.empty(6)
            if not self.laws.limit_wrench_into(F_faded, fade, (t - t_ramp) / s.ramp_time, c.v, c.speed,
                                               self._wrench_limits, F):
                return self._non_finite_wrench(t, F_env)
            self.fade = fade
            self._t_ramp = t_ramp
        else:
            self.fade = 0.0
            F_faded = F = np.zeros(6)
        if c.still >= s.frozen_time - _CLOCK_SLACK:  # _frozen finds nothing below that
            frozen = self._frozen(t, c.qa, c.J_h, F_faded)
            if frozen is not None:
                return frozen
        if not self.watchdog.good():  # a fault is clearing: gravity compensation only, the ramp waits
            self.status = "recovering"
            self._reason = "recovering"
            self.wanted = np.zeros(6)
            self._t_ramp = None
            return self._output(self._gravity_fallback)
        self.wanted = F
        c.F_env, c.F = F_faded, F
        if not rendering:
            self._reason = "held" if c.held else "uncertain"
        return None

    def _render(self, c: _Cycle) -> Vector:
        """The renderer's motor torques for the wrench (its laws from the packed terms), then the output."""
        F, renderer = c.F, self.renderer
        try:
            if type(renderer) is WrenchRenderer:  # its laws on the packed terms: finite torques within the limits
                tau, status = renderer.command_packed(c.packed, F)
            else:  # another renderer (fault injection, another solver): its own command, checked
                tau, status = renderer.command(self.terms, F)
                tau = kernel_array(np.asarray(tau, dtype=float))
                if tau.shape != (4,) or not np.isfinite(tau).all():
                    return self._fault(c.t, "solver", f"the renderer returned {tau!r}: expected 4 finite torques")
        except Exception as exc:  # noqa: BLE001 - the command must stay safe whatever fails
            return self._fault(c.t, "solver", f"{type(exc).__name__}: {exc}")
        return self._finish(c, tau, status)

    def _finish(self, c: _Cycle, tau: Vector, status: str) -> Vector:
        """The cycle's status and the output law on the renderer's torques ``tau`` (4,) [N m]: a copy of the command."""
        tracking = self.tracker.status == "tracking" and not c.held
        self.status = status if tracking else self.tracker.status
        self.laws.output_into(tau, self._command, self.limits, self.safety.max_torque_step)
        out = self._command.copy()
        if c.times is not None:
            self._record_times(c.times)
        return out

    def _record_times(self, tt: list[float]) -> None:
        """With ``profile``: a cycle's stage times (:data:`STAGES`, from its marks ``tt``) into :attr:`stage_times`."""
        tt.append(time.perf_counter())
        for k, dt_stage in zip(STAGES, (tt[1] - tt[0], tt[2] - tt[1], tt[3] - tt[2], tt[4] - tt[3], tt[4] - tt[0]),
                               strict=True):
            self.stage_times[k].append(dt_stage)

    def _unhomed(self, qa: Vector, t: float) -> Vector:
        if self._qa_prev is not None and t > self._t_qa_prev:
            dtq = t - self._t_qa_prev
            self.laws.update_rates(qa, self._qa_prev, True, dtq, self._filter.cutoff, self._filter.value, qa, qa,
                                   _EYE3, _EYE3, False, 1.0, self._twist_filter.cutoff, self._twist_filter.value)
        self._qa_prev, self._t_qa_prev = qa, t
        self._placement_prev = None
        self._p_accepted = None
        self.status = "unhomed"
        self._reason = "unhomed"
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
