"""The haptic loop: encoder readings in, motor torques out, every cycle, with a safety layer.

Each :meth:`HapticLoop.step` takes the four encoder readings ``(theta1, theta2, theta3, T)``
[rad, rad, rad, m] and a time stamp [s], runs the warm-started closed-chain ``fk``, computes the
handle pose and twist (``J_h qa_dot``, ``qa_dot`` from filtered differences), asks the
environment for the wrench, applies the safety layer, and returns the motor torques [N m]
(gravity compensation + wrench, through the persistent QP of :mod:`nhh_pin.wrench`).

Safety layer (:class:`SafetySettings`), as haptic SDKs provide:

* a force **ramp**: the environment's wrench is scaled from 0 to 1 over ``ramp_time`` after the
  start and after every fault;
* a **maximum rendered** force ``max_force`` [N] and torque ``max_torque`` [N m] (vector norms);
* **velocity-based damping**: above ``speed_limit`` [m/s] the handle gets an extra damping
  ``overspeed_damping`` [N s/m] on the excess speed; above ``max_speed`` it is a fault;
* a **watchdog**: non-finite or out-of-range encoder readings (rejected, never extrapolated), a
  stale time stamp (not increasing, or older than ``stale_timeout``), an assembly failure, a pose
  near a parallel singularity (estimated index below ``min_singularity_index``), an exception or
  a non-finite wrench from the environment, overspeed, and a failure of the torque solver all
  make the command fall back to gravity compensation only (at the last valid configuration;
  ``fault_mode="zero"`` gives zero torque) and are recorded in :attr:`HapticLoop.events`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .environments import Environment, HandleState
from .errors import InputError, NhhError
from .wrench import WrenchRenderer

FAULT_KINDS = ("non_finite_encoder", "encoder_out_of_range", "stale", "assembly", "singular", "environment",
               "overspeed", "solver")
STAGES = ("fk", "gravity_jacobian", "environment", "qp", "total")


@dataclass(frozen=True)
class SafetySettings:
    """Limits of the safety layer (SI units); see the module docstring."""

    ramp_time: float = 0.5
    max_force: float = 10.0
    max_torque: float = 0.2
    speed_limit: float = 0.5
    overspeed_damping: float = 5.0
    max_speed: float = 2.0
    stale_timeout: float = 0.005
    velocity_cutoff: float = 100.0
    min_singularity_index: float = 1e-3
    fault_mode: str = "gravity"

    def __post_init__(self):
        for name in ("ramp_time", "max_force", "max_torque", "speed_limit", "max_speed", "stale_timeout",
                     "velocity_cutoff"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"SafetySettings.{name}: expected a positive finite value, got {v!r}")
        for name in ("overspeed_damping", "min_singularity_index"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise InputError(f"SafetySettings.{name}: expected a finite value >= 0, got {v!r}")
        if self.speed_limit > self.max_speed:
            raise InputError(f"SafetySettings: speed_limit {self.speed_limit} must not exceed max_speed {self.max_speed}")
        if self.fault_mode not in ("gravity", "zero"):
            raise InputError(f"SafetySettings.fault_mode: expected 'gravity' or 'zero', got {self.fault_mode!r}")


@dataclass(frozen=True)
class Event:
    """A watchdog event: time stamp [s], ``kind`` (one of :data:`FAULT_KINDS`) and a message."""

    t: float
    kind: str
    message: str


class HapticLoop:
    """The per-cycle controller. Build once (it holds the device, its warm-start state and the
    persistent QP), then call :meth:`step` every cycle."""

    def __init__(self, device, environment: Environment, safety: SafetySettings | None = None,
                 limit="nominal", profile: bool = False):
        self.device = device
        self.environment = environment
        self.safety = safety or SafetySettings()
        self.renderer = WrenchRenderer(device, limit=limit)
        self.renderer.track_singularity = True
        self.limits = self.renderer.limits
        self._lo = device.lower[device.actuated_idx]
        self._hi = device.upper[device.actuated_idx]
        self._frame = device.handle_frame
        self.events: list[Event] = []
        self.profile = profile
        self.stage_times = {k: [] for k in STAGES}
        self.reset()

    def reset(self) -> None:
        """Forget the warm start, the velocity estimate and the ramp (events are kept)."""
        self.q = self.device.q_home.copy()
        self._qa_prev = None
        self._t_prev = None
        self._t_ramp = None
        self._qa_dot = np.zeros(4)
        self._gravity_fallback = np.zeros(4)
        self.state: HandleState | None = None
        self.wanted = np.zeros(6)
        self.status = "idle"
        self.fault: Event | None = None

    # ------------------------------------------------------------------ faults
    def _fault(self, t: float, kind: str, message: str) -> np.ndarray:
        self.fault = Event(float(t), kind, message)
        self.events.append(self.fault)
        self.status = "fault"
        self._t_ramp = None  # the force ramps up again after the fault
        self.wanted = np.zeros(6)
        if self.safety.fault_mode == "zero":
            return np.zeros(4)
        return self._gravity_fallback.copy()

    # ------------------------------------------------------------------ cycle
    def step(self, encoders, t: float) -> np.ndarray:
        """Motor torques [N m] for the encoder readings ``(theta1, theta2, theta3, T)`` at time ``t`` [s]."""
        prof = self.profile
        t0 = time.perf_counter() if prof else 0.0
        try:
            qa = np.array(encoders, dtype=float).reshape(4)  # a copy: drivers may refill one buffer
            t = float(t)
        except (TypeError, ValueError):
            return self._fault(float("nan"), "non_finite_encoder", f"unreadable encoders {encoders!r}")
        if not (np.isfinite(qa).all() and math.isfinite(t)):
            return self._fault(t, "non_finite_encoder", f"non-finite reading {qa.tolist()} at t = {t}")
        if not ((qa >= self._lo).all() and (qa <= self._hi).all()):
            return self._fault(t, "encoder_out_of_range", f"reading {qa.tolist()} outside the joint range")
        if self._t_prev is not None and (t <= self._t_prev or t - self._t_prev > self.safety.stale_timeout):
            msg = f"time stamp {t:.6f} s after {self._t_prev:.6f} s"
            # resynchronise on this stamp; the velocity estimate restarts from rest
            self._t_prev, self._qa_prev = t, None
            self._qa_dot[:] = 0.0
            return self._fault(t, "stale", msg)
        try:
            q = self.device.fk(qa, self.q)
        except NhhError as exc:
            return self._fault(t, "assembly", str(exc))
        t1 = time.perf_counter() if prof else 0.0
        terms = self.renderer.prepare(q)
        if terms is None:
            return self._fault(t, "singular", "singular handle Jacobian")
        if self.renderer.singularity_index < self.safety.min_singularity_index:
            self.q = q
            return self._fault(t, "singular", f"near a parallel singularity (index ~{self.renderer.singularity_index:.1e}"
                                              f" < {self.safety.min_singularity_index:.0e})")
        Jh, _, tau_g = terms
        self.q = q
        self._gravity_fallback = np.minimum(np.maximum(tau_g / self.renderer.ratios, -self.limits), self.limits)
        # velocity: first-order low-pass on the encoder differences
        if self._qa_prev is not None and self._t_prev is not None:
            dt = t - self._t_prev
            a = 1.0 - math.exp(-2 * math.pi * self.safety.velocity_cutoff * dt)
            self._qa_dot += a * ((qa - self._qa_prev) / dt - self._qa_dot)
        self._qa_prev, self._t_prev = qa, t
        twist = Jh @ self._qa_dot
        M = self.renderer._chain.data.oMf[self._frame]
        self.state = HandleState(t, q, qa, self._qa_dot.copy(), M.translation.copy(), M.rotation.copy(),
                                 twist[:3], twist[3:])
        t2 = time.perf_counter() if prof else 0.0
        try:
            F = np.asarray(self.environment.wrench(self.state), dtype=float).reshape(6)
        except Exception as exc:  # noqa: BLE001 - any environment failure is a fault, by design
            return self._fault(t, "environment", f"{type(exc).__name__}: {exc}")
        if not np.isfinite(F).all():
            return self._fault(t, "environment", f"non-finite wrench {F.tolist()}")
        v = twist[:3]
        speed = math.sqrt(float(v @ v))
        if speed > self.safety.max_speed:
            return self._fault(t, "overspeed", f"handle speed {speed:.3f} m/s > {self.safety.max_speed} m/s")
        F = self._limit(F, t, v, speed)
        self.wanted = F
        t3 = time.perf_counter() if prof else 0.0
        try:
            tau, status, _ = self.renderer.torques_from_terms(terms, F)
        except Exception as exc:  # noqa: BLE001 - the command must stay safe whatever fails
            return self._fault(t, "solver", f"{type(exc).__name__}: {exc}")
        if not np.isfinite(tau).all():
            return self._fault(t, "solver", f"non-finite torques {tau.tolist()}")
        tau = np.minimum(np.maximum(tau, -self.limits), self.limits)
        self.status = status
        if prof:
            t4 = time.perf_counter()
            for k, v in zip(STAGES, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t4 - t0), strict=True):
                self.stage_times[k].append(v)
        return tau

    def _limit(self, F: np.ndarray, t: float, v: np.ndarray, speed: float) -> np.ndarray:
        s = self.safety
        if self._t_ramp is None:
            self._t_ramp = t
        ramp = (t - self._t_ramp) / s.ramp_time
        out = F * ramp if ramp < 1.0 else F.copy()
        f, m = out[:3], out[3:]  # views into out
        if speed > s.speed_limit:  # safety braking first, then the caps apply to the total
            f -= s.overspeed_damping * (1.0 - s.speed_limit / speed) * v
        nf, nm = math.hypot(*f), math.hypot(*m)  # hypot does not overflow for huge requests
        if nf > s.max_force:
            f *= s.max_force / nf
        if nm > s.max_torque:
            m *= s.max_torque / nm
        return out

    def applied_force(self, tau_motor: np.ndarray) -> np.ndarray:
        """The pure handle force [N] (base frame) that ``tau_motor`` applies on the hand at the
        last cycle's pose, gravity compensation removed (for logs and checks)."""
        Jh, Jt, tau_g = self.renderer.prepare(self.q)
        F_task = np.linalg.solve(Jt.T, np.asarray(tau_motor) * self.renderer.ratios - tau_g)
        R = self.renderer._chain.data.oMf[self._frame].rotation
        return R @ F_task[:3]


def kernel_floor(device, q: np.ndarray, repeats: int = 2000) -> dict:
    """Median time [s] of the compiled Pinocchio kernels one cycle calls (FK + frames, joint
    Jacobians, generalized gravity), without the Python around them."""
    m, d = device.model, device.model.createData()
    out = {}
    for name, fn in (("fk_kernel", lambda: (pin.forwardKinematics(m, d, q), pin.updateFramePlacements(m, d))),
                     ("jacobian_kernel", lambda: pin.computeJointJacobians(m, d, q)),
                     ("gravity_kernel", lambda: pin.computeGeneralizedGravity(m, d, q))):
        ts = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t0)
        out[name] = float(np.median(ts))
    return out
