"""The haptic loop: encoder readings in, motor torques out, every cycle, with a safety layer.

Each :meth:`HapticLoop.step` takes the four encoder readings ``(theta1, theta2, theta3, T)``
[rad, rad, rad, m] and a time stamp [s], and

1. runs the warm-started forward kinematics (:class:`~nhh_pin.kinematics.ForwardKinematics`,
   plain arithmetic on the reduced closure equations);
2. runs **one** Pinocchio kinematics pass on the loop's :class:`~nhh_pin.closed_chain.ChainState`
   and reads the handle's :class:`~nhh_pin.model.HandleTerms` from it (Jacobian, task map,
   gravity compensation, placement, singularity index);
3. estimates the handle twist ``J_h qa_dot`` (``qa_dot`` from encoder differences through a
   first-order low-pass, :class:`~nhh_pin.control.filters.LowPassFilter`);
4. asks the environment for the wrench, applies the safety layer
   (:mod:`~nhh_pin.control.safety`), and renders it with the persistent wrench renderer
   (:class:`~nhh_pin.control.wrench.WrenchRenderer`);
5. clips the command to the motor limits (a backstop) and returns it [N m].

Every failure is a watchdog fault (:data:`~nhh_pin.control.safety.FAULT_KINDS`): the command
falls to gravity compensation at the last valid configuration (or zero torque) and the event is
recorded in :attr:`HapticLoop.events`.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..closed_chain import ChainState
from ..errors import NhhError, SingularConfigurationError
from ..model import Device, HandleTerms, handle_terms
from .environments import Environment, HandleState
from .filters import LowPassFilter
from .safety import Event, FaultKind, SafetySettings, limit_wrench
from .wrench import WrenchRenderer

__all__ = ["STAGES", "HapticLoop"]

Vector = NDArray[np.float64]
#: Stages timed with ``profile=True``.
STAGES = ("fk", "terms", "environment", "render", "total")


class HapticLoop:
    """The per-cycle controller: build once, then call :meth:`step` every cycle.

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

    Attributes
    ----------
    q : numpy.ndarray
        The last assembled configuration (the warm start of the next cycle).
    state : HandleState or None
        The handle at the last valid cycle.
    wanted : numpy.ndarray
        The wrench after the safety layer at the last cycle [N, N m].
    status : str
        ``"idle"``, the renderer's status of the last cycle, or ``"fault"``.
    fault : Event or None
        The last watchdog event.
    events : list of Event
        Every watchdog event.
    """

    def __init__(self, device: Device, environment: Environment, safety: SafetySettings | None = None,
                 limit: str | ArrayLike = "nominal", profile: bool = False, renderer: WrenchRenderer | None = None) -> None:
        self.device = device
        self.environment = environment
        self.safety = safety or SafetySettings()
        self.renderer = renderer if renderer is not None else WrenchRenderer(device, limit=limit)
        self.limits = self.renderer.limits
        self._ratios = self.renderer.ratios
        self._lo = device.lower[device.actuated_idx]
        self._hi = device.upper[device.actuated_idx]
        self._chain_state = ChainState(device.chain)
        self._filter = LowPassFilter(self.safety.velocity_cutoff, 4)
        self.events: list[Event] = []
        self.profile = profile
        self.stage_times: dict[str, list[float]] = {k: [] for k in STAGES}
        self.reset()

    def reset(self) -> None:
        """Forget the warm start, the velocity estimate and the ramp (events are kept)."""
        self.q = self.device.q_home.copy()
        self._qa_prev: Vector | None = None
        self._t_prev: float | None = None
        self._t_ramp: float | None = None
        self._filter.reset()
        self._gravity_fallback = np.zeros(4)
        self.state: HandleState | None = None
        self.terms: HandleTerms | None = None
        self.wanted = np.zeros(6)
        self.status = "idle"
        self.fault: Event | None = None

    @property
    def qa_dot(self) -> Vector:
        """The filtered actuated rates (4,) [rad/s, m/s] (a copy)."""
        return self._filter.value.copy()

    # ------------------------------------------------------------------ faults
    def _fault(self, t: float, kind: FaultKind, message: str) -> Vector:
        self.fault = Event(float(t), kind, message)
        self.events.append(self.fault)
        self.status = "fault"
        self._t_ramp = None  # the force ramps up again after the fault
        self.wanted = np.zeros(6)
        if self.safety.fault_mode == "zero":
            return np.zeros(4)
        return self._gravity_fallback.copy()

    # ------------------------------------------------------------------ cycle
    def step(self, encoders: ArrayLike, t: float) -> Vector:
        """Motor torques (4,) [N m] for the encoder readings ``(theta1, theta2, theta3, T)`` at time ``t`` [s].

        Never raises: every failure is a watchdog fault (see the module docstring).
        """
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
            self._filter.reset()
            return self._fault(t, "stale", msg)
        try:
            q = self.device.kinematics.solve(qa, self.q, self.device.q_home)
        except NhhError as exc:
            return self._fault(t, "assembly", str(exc))
        t1 = time.perf_counter() if prof else 0.0
        try:
            terms = handle_terms(self._chain_state.update(q), self.device.handle_frame)
        except SingularConfigurationError:
            return self._fault(t, "singular", "singular passive closure Jacobian")
        if not (np.isfinite(terms.J_h).all() and np.isfinite(terms.tau_g).all()):
            return self._fault(t, "singular", "singular handle Jacobian")
        if terms.singularity_index < self.safety.min_singularity_index:
            self.q = q
            return self._fault(t, "singular", f"near a parallel singularity (index ~{terms.singularity_index:.1e}"
                                              f" < {self.safety.min_singularity_index:.0e})")
        self.q = q
        self.terms = terms
        self._gravity_fallback = np.minimum(np.maximum(terms.tau_g / self._ratios, -self.limits), self.limits)
        if self._qa_prev is not None and self._t_prev is not None:
            dt = t - self._t_prev
            self._filter.update((qa - self._qa_prev) / dt, dt)
        self._qa_prev, self._t_prev = qa, t
        qa_dot = self._filter.value.copy()
        twist = terms.J_h @ qa_dot
        M = terms.placement
        self.state = HandleState(t, q, qa, qa_dot, M.translation.copy(), M.rotation.copy(), twist[:3], twist[3:])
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
        if self._t_ramp is None:
            self._t_ramp = t
        F = limit_wrench(F, (t - self._t_ramp) / self.safety.ramp_time, v, speed, self.safety)
        self.wanted = F
        t3 = time.perf_counter() if prof else 0.0
        try:
            tau, status = self.renderer.command(terms, F)
        except Exception as exc:  # noqa: BLE001 - the command must stay safe whatever fails
            return self._fault(t, "solver", f"{type(exc).__name__}: {exc}")
        if not np.isfinite(tau).all():
            return self._fault(t, "solver", f"non-finite torques {tau.tolist()}")
        tau = np.minimum(np.maximum(tau, -self.limits), self.limits)
        self.status = status
        if prof:
            t4 = time.perf_counter()
            for k, dt_stage in zip(STAGES, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t4 - t0), strict=True):
                self.stage_times[k].append(dt_stage)
        return tau

    def applied_force(self, tau_motor: ArrayLike) -> Vector:
        """The pure handle force (3,) [N] (base frame) that ``tau_motor`` applies on the hand.

        At the last valid cycle's pose, gravity compensation removed (for logs and checks).
        """
        terms = self.terms if self.terms is not None else self.device.terms(self.q, check_closure=False)
        F_task = np.linalg.solve(terms.Jt.T, np.asarray(tau_motor) * self._ratios - terms.tau_g)
        return terms.placement.rotation @ F_task[:3]
