"""The compiled per-cycle kernel of the haptic loop: warm forward kinematics, handle terms, rendering.

The haptic cycle's arithmetic is small (a 14-joint tree, ten closure rows, 4 x 4 maps), so in
Python and numpy it is almost all call overhead. :class:`CycleKernel` compiles it with ``numba``
(``nopython``, cached on disk after the first use) and keeps the results of the Python path:

* :meth:`CycleKernel.warm` is :meth:`nhh_pin.kinematics.ForwardKinematics.warm_checked`: the
  same Newton on the reduced closures ``(beta1, phi_p)``, the same mode and limit checks, the
  same analytic completion of the tree (the same operations, in the same order);
* :meth:`CycleKernel.terms` is :func:`nhh_pin.model.handle_terms` of a
  :class:`~nhh_pin.closed_chain.ChainState` update, compiled once for every consumer in
  :class:`~nhh_pin.model.compiled_terms.CompiledTerms` (the tree's kinematics, the closures, the
  velocity map, gravity and its blend near singularities);
* :meth:`CycleKernel.pre_pose` and :meth:`CycleKernel.pre_terms` are the first half of a normal
  cycle of :meth:`~nhh_pin.HapticLoop.step` in two calls (readings checked and unwrapped, the
  clock, the warm step; the terms and the gravity fallback), and the module functions :func:`update_rates`,
  :func:`limit_wrench_into` and :func:`output_into` with the renderer's compiled laws
  (:mod:`nhh_pin.control.wrench_laws`) are the rest of it (the rate filters,
  :func:`~nhh_pin.control.safety.limit_wrench`, the rendering, the clip and the slew limit).

The tests compare all of it with the Python path to 1e-12 over a recorded gesture and at random
configurations. Units: the model's (m, rad, kg, N, N m); frames: Pinocchio's (placements and the
gravity vector in the base frame, the closure rows in the first constraint frame, the handle
Jacobian ``LOCAL_WORLD_ALIGNED``).

Supported models: every joint one-dimensional, revolute or prismatic about a frame axis
(Pinocchio's ``RX``, ``RY``, ``RZ``, ``PX``, ``PY``, ``PZ``), closures as ``LOCAL`` contacts. Any
other model raises :class:`~nhh_pin.errors.InputError` at construction, and the loop then keeps
the Python path (``HapticLoop(compiled=False)`` forces it).
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..errors import InputError
from ..kinematics import WarmResult
from ..kinematics.compiled_warm import STATUS as _WARM_STATUS
from ..kinematics.compiled_warm import warm_entry, warm_step, warm_views
from ..kinematics.conventions import TREE_JOINTS
from ..model import Device, HandleTerms
from ..model.compiled_terms import O_FADE, O_INDEX, O_JH, O_JT, O_P, O_R, O_SIZE, O_TG, CompiledTerms, chain_terms, read_only
from ..model.handle import SingularityBlend
from .exact_qp import ExactBoxQP, box_qp_exact
from .wrench_laws import qp_finish, qp_prepare, render_exact

__all__ = ["PRE_CODES", "CycleKernel", "ExactBoxQP", "box_qp_exact", "jump_bounds", "limit_wrench_into", "output_into",
           "qp_finish", "qp_prepare", "render_exact", "stillness_into", "update_rates"]

Vector = NDArray[np.float64]
IntVector = NDArray[np.int64]
#: Codes of :meth:`CycleKernel.pre_pose` and :meth:`CycleKernel.pre_terms`: 0 a normal cycle, otherwise why the
#: general path must run it.
PRE_CODES = ("ok", "non_finite_encoder", "encoder_out_of_range", "clock", "no_convergence", "mode_change", "limits",
             "singular", "non_finite_terms", "near_singular")
_TWO_PI = 2.0 * math.pi
_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


@_jit
def _pre_pose(wi: IntVector, wf: Vector, ca: Vector, qa: Vector, t: float, t_prev: float, q_guess: Vector,
              q: Vector) -> int:
    """The pose of a normal cycle (:meth:`CycleKernel.pre_pose`): a :data:`PRE_CODES` index.

    ``ca = (centres (3), lower (4), upper (4), range_margin, min_dt, stale_timeout, max_step,
    uncertain_below, ratios (4), limits (4))``.
    """
    for j in range(4):
        if not math.isfinite(qa[j]):
            return 1
    for j in range(3):  # unwrap into the limit branch, home +- pi
        c = ca[j]
        qa[j] = c - ((c - qa[j] + math.pi) % _TWO_PI - math.pi)
    margin = ca[11]
    for j in range(4):
        if not (qa[j] >= ca[3 + j] - margin and qa[j] <= ca[7 + j] + margin):
            return 2
    for j in range(4):  # a count or two past a mechanical stop reads at the stop
        qa[j] = min(max(qa[j], ca[3 + j]), ca[7 + j])
    dt = t - t_prev
    if not (ca[12] <= dt <= ca[13]):
        return 3
    kf, home, lo_q, hi_q = warm_views(wf)
    code, _ = warm_step(kf, wi, home, lo_q, hi_q, qa, q_guess, ca[14], q)
    return 3 + code if code else 0


@_jit
def _pre_terms(ci: IntVector, cf: Vector, grav: Vector, ca: Vector, q: Vector, out: Vector, J_h: Vector, Jt: Vector,
               tau_g: Vector, R: Vector, p: Vector, gfb: Vector) -> int:
    """The terms of a normal cycle (:meth:`CycleKernel.pre_terms`): a :data:`PRE_CODES` index.

    Packed into ``out`` and copied into the arrays ``J_h`` (6, 4), ``Jt`` (4, 4), ``tau_g`` (4,),
    ``R`` (3, 3), ``p`` (3,) and ``gfb`` (4,) (the gravity fallback, clipped to the limits).
    """
    code = chain_terms(ci, cf, grav, q, True, out)
    if code == 1:
        return 7
    if code:  # the gravity vector is not finite
        return 8
    for j in range(O_INDEX):
        if not math.isfinite(out[j]):
            return 8
    if out[O_INDEX] < ca[15]:
        return 9
    for j in range(4):
        lim = ca[20 + j]
        gfb[j] = min(max(out[O_TG + j] / ca[16 + j], -lim), lim)
        tau_g[j] = out[O_TG + j]
        for c in range(4):
            Jt[j, c] = out[O_JT + 4 * j + c]
    for r in range(6):
        for c in range(4):
            J_h[r, c] = out[O_JH + 4 * r + c]
    for r in range(3):
        p[r] = out[O_P + r]
        for c in range(3):
            R[r, c] = out[O_R + 3 * r + c]
    return 0


# ---------------------------------------------------------------------------- the rest of a normal cycle
@_jit
def update_rates(qa: Vector, qa_prev: Vector, has_qa_prev: bool, dtq: float, cutoff_q: float, rates: Vector,
                 p: Vector, p_prev: Vector, w: Vector, has_placement_prev: bool, dtp: float, cutoff_t: float,
                 twist: Vector) -> float:
    """The rate filters of a cycle (:class:`~nhh_pin.control.filters.LowPassFilter`, in place); the handle speed.

    ``rates`` (4,) [rad/s, m/s] follows ``(qa - qa_prev) / dtq`` when ``has_qa_prev``; ``twist``
    (6,) [m/s, rad/s] follows ``((p - p_prev) / dtp, w / dtp)`` (``w = log3(R R_prev^T)`` [rad])
    when ``has_placement_prev``; each with its filter's gain ``1 - exp(-2 pi f_c dt)``. Returns
    ``|twist[:3]|`` [m/s].
    """
    if has_qa_prev:
        a = 1.0 - math.exp(-2.0 * math.pi * cutoff_q * dtq)
        for j in range(4):
            rates[j] += a * ((qa[j] - qa_prev[j]) / dtq - rates[j])
    if has_placement_prev:
        a = 1.0 - math.exp(-2.0 * math.pi * cutoff_t * dtp)
        for j in range(3):
            twist[j] += a * ((p[j] - p_prev[j]) / dtp - twist[j])
            twist[3 + j] += a * (w[j] / dtp - twist[3 + j])
    return math.sqrt(twist[0] * twist[0] + twist[1] * twist[1] + twist[2] * twist[2])


@_jit
def stillness_into(qa: Vector, seen: Vector, t: float, has_old: bool, t_old: float, qa_old: Vector,
                   window_time: float, still_since: Vector, rate_at_change: Vector) -> float:
    """The frozen-encoder bookkeeping of a reading (``HapticLoop._observe_stillness``), in place.

    Per joint: ``still_since`` [s] is the stamp of the first sample showing the current reading
    (``t`` where it differs from ``seen``, the previous one); where a reading changes,
    ``rate_at_change`` becomes its rate [rad/s, m/s] against the oldest reading of the window
    (``qa_old`` at ``t_old``, when ``has_old`` and ``t > t_old``), over at least ``window_time``
    [s]. Returns the longest time [s] a reading has been unchanged.
    """
    changed = False
    for j in range(4):
        if qa[j] != seen[j]:
            changed = True
    if changed and has_old and t > t_old:
        for j in range(4):
            if qa[j] != seen[j]:
                rate_at_change[j] = abs(qa[j] - qa_old[j]) / max(t - t_old, window_time)
    top = 0.0
    for j in range(4):
        if qa[j] != seen[j]:
            still_since[j] = t
        top = max(top, t - still_since[j])
    return top


@_jit
def jump_bounds(qa: Vector, qa_accepted: Vector, rates: Vector, elapsed: float, p: Vector, p_accepted: Vector,
                settled: bool, twist: Vector, jump_speed: float, max_acceleration: float, tau_filter: float,
                J_h: Vector, resolution: Vector, offset: Vector) -> tuple[float, float]:
    """The impossible-step check of the haptic loop: ``(d, bound)`` [m], and the readings' ``offset`` (4,).

    ``d = |p - p_accepted|``; the bound ``min(jump_speed dt, |v| dt + a (tau + dt / 2) dt)`` (the
    second once the velocity estimate has ``settled``) plus one count of every encoder through the
    handle Jacobian; ``offset = qa - (qa_accepted + rates dt)``, the readings' departure from their
    extrapolation (``dt = elapsed`` [s]).
    """
    for j in range(4):
        offset[j] = qa[j] - (qa_accepted[j] + rates[j] * elapsed)
    dx, dy, dz = p[0] - p_accepted[0], p[1] - p_accepted[1], p[2] - p_accepted[2]
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    reach = jump_speed * elapsed
    if settled:
        vn = math.sqrt(twist[0] * twist[0] + twist[1] * twist[1] + twist[2] * twist[2])
        reach = min(reach, vn * elapsed + max_acceleration * (tau_filter + 0.5 * elapsed) * elapsed)
    quantum = 0.0
    for c in range(4):
        quantum += math.sqrt(J_h[0, c] * J_h[0, c] + J_h[1, c] * J_h[1, c] + J_h[2, c] * J_h[2, c]) * resolution[c]
    return d, reach + quantum


@_jit
def _norm3(x0: float, x1: float, x2: float) -> float:
    """``|x|`` without overflow (as ``math.hypot``)."""
    m = max(abs(x0), abs(x1), abs(x2))
    if m == 0.0 or not math.isfinite(m):
        return m
    y0, y1, y2 = x0 / m, x1 / m, x2 / m
    return m * math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)


@_jit
def limit_wrench_into(F: Vector, fade: float, ramp: float, v: Vector, speed: float, limits: Vector, out: Vector
                      ) -> bool:
    """:func:`~nhh_pin.control.safety.limit_wrench` of the faded wrench ``F`` into ``out`` (6,) [N, N m].

    ``fade`` scales the overspeed damping too (``F`` comes faded); ``limits = (speed_limit [m/s],
    overspeed_damping [N s/m], max_force [N], max_torque [N m])``. False (``out`` untouched) if
    ``F`` is not finite.
    """
    for j in range(6):
        if not math.isfinite(F[j]):
            return False
    for j in range(6):
        out[j] = F[j] * ramp if ramp < 1.0 else F[j]
    if speed > limits[0]:
        k = fade * limits[1] * (1.0 - limits[0] / speed)
        for j in range(3):
            out[j] -= k * v[j]
    nf = _norm3(out[0], out[1], out[2])
    nm = _norm3(out[3], out[4], out[5])
    if nf > limits[2]:
        s = limits[2] / nf
        for j in range(3):
            out[j] *= s
    if nm > limits[3]:
        s = limits[3] / nm
        for j in range(3, 6):
            out[j] *= s
    return True


@_jit
def output_into(tau: Vector, command: Vector, limits: Vector, step: float) -> None:
    """The final command in place: ``tau``, non-finite entries zeroed, clipped, slew-limited from ``command``, clipped."""
    for j in range(4):
        lim = limits[j]
        x = tau[j] if math.isfinite(tau[j]) else 0.0
        x = min(max(x, -lim), lim)
        x = min(max(x, command[j] - step), command[j] + step)
        command[j] = min(max(x, -lim), lim)


# ---------------------------------------------------------------------------- the kernel object
class CycleKernel:
    """The compiled per-cycle kinematics of a :class:`~nhh_pin.Device` (module docstring).

    Parameters
    ----------
    device : Device
        The device; its model's constants are read once.
    blend : SingularityBlend, optional
        The blend of the gravity compensation near parallel singularities (as for
        :func:`~nhh_pin.model.handle_terms`); without it the compensation is exact and
        ``fade = 1``.

    Raises
    ------
    InputError
        A model the kernel does not support (module docstring).
    """

    def __init__(self, device: Device, blend: SingularityBlend | None = None) -> None:
        self.device = device
        self.blend = blend
        model, chain = device.model, device.chain
        #: the compiled handle terms (:class:`~nhh_pin.model.compiled_terms.CompiledTerms`) the cycle reads
        self.compiled = CompiledTerms(chain, device.handle_frame, blend)
        self._ci, self._cf = self.compiled.ci, self.compiled.cf
        nv = model.nv
        if len(TREE_JOINTS) != nv:
            raise InputError(f"CycleKernel: expected the {len(TREE_JOINTS)} joints of the nHH tree, got {nv}")
        kin = device.kinematics
        #: the compiled warm step (:class:`~nhh_pin.kinematics.compiled_warm.CompiledWarm`) of the cycle
        self.warm_step = kin.compiled_warm()
        self._wi, self._wf = self.warm_step.wi, self.warm_step.wf
        self._nq = nv
        self._ca: Vector | None = None
        q_home = device.home()
        self.warm(device.actuated(q_home), q_home)  # compile (or load the cache) now, not in a cycle
        self.terms(q_home)
        self.terms(q_home, gravity=False)
        z4, z6 = np.zeros(4), np.zeros(6)
        r4, r3 = read_only(z4), read_only(z4[:3])  # the loop hands the previous cycle's arrays read-only
        for a4, a3 in ((z4, z4[:3]), (r4, r3)):
            update_rates(z4, a4, True, 1e-3, 100.0, np.zeros(4), z4[:3], a3, z4[:3], True, 1e-3, 100.0, np.zeros(6))
            jump_bounds(z4, a4, z4, 1e-3, z4[:3], a3, True, np.zeros(6), 1.0, 1.0, 1.0, np.zeros((6, 4)), z4,
                        np.zeros(4))
        self.warm(device.actuated(q_home), read_only(q_home))
        limit_wrench_into(z6, 1.0, 1.0, z4[:3], 0.0, np.ones(4), np.zeros(6))
        limit_wrench_into(z6, 1.0, 1.0, r3, 0.0, np.ones(4), np.zeros(6))
        output_into(z4, np.zeros(4), np.ones(4), 1.0)
        stillness_into(z4, z4, 1.0, True, 0.0, z4, 0.02, np.zeros(4), np.zeros(4))

    def warm(self, qa: Vector, q_guess: Vector, max_step: float = 0.3) -> WarmResult:
        """:meth:`~nhh_pin.kinematics.ForwardKinematics.warm_checked` (same arguments, same results)."""
        q = np.empty(self._nq)
        code, det = warm_entry(self._wi, self._wf, qa, q_guess, float(max_step), q)
        return WarmResult(q if code == 0 else None, _WARM_STATUS[code], det)  # type: ignore[arg-type]

    @staticmethod
    def unpack(out: Vector) -> HandleTerms:
        """The :class:`~nhh_pin.model.HandleTerms` of packed outputs (views of ``out``, the placement a copy)."""
        return CompiledTerms.unpack(out)

    def terms(self, q: Vector, gravity: bool = True) -> HandleTerms:
        """:func:`~nhh_pin.model.handle_terms` at the assembled configuration ``q`` (nq,) (not checked).

        Raises
        ------
        SingularConfigurationError
            At a parallel singularity (the passive closure Jacobian cannot be inverted).
        """
        return self.compiled.terms(q, gravity)

    def configure(self, centers: Vector, lower: Vector, upper: Vector, range_margin: float, min_dt: float,
                  stale_timeout: float, max_step: float, uncertain_below: float, ratios: Vector, limits: Vector
                  ) -> None:
        """The loop's constants for :meth:`pre_pose` (see :class:`~nhh_pin.HapticLoop`; SI units)."""
        self._ca = np.concatenate([centers, lower, upper, [range_margin, min_dt, stale_timeout, max_step,
                                                           uncertain_below], ratios, limits]).astype(float)
        q_home = self.device.home()
        self.pre_pose(self.device.actuated(q_home), 1e-3, 0.0, q_home)  # compile (or load the cache) now
        self.pre_pose(self.device.actuated(q_home), 1e-3, 0.0, read_only(q_home))
        self.pre_terms(q_home)
        self.pre_terms(read_only(q_home))

    def pre_pose(self, qa: Vector, t: float, t_prev: float, q_guess: Vector) -> tuple[int, Vector]:
        """The pose of a normal cycle: ``(code, q)``.

        ``qa`` (4,) is checked (finite, within the range margin) and unwrapped in place, the time
        step ``t - t_prev`` [s] checked and the warm step taken from ``q_guess``. Code 0
        (:data:`PRE_CODES`) for a normal cycle; otherwise the caller runs the general path.
        Needs :meth:`configure`.
        """
        if self._ca is None:
            raise InputError("CycleKernel.pre_pose: call configure() first")
        q = np.empty(self._nq)
        return _pre_pose(self._wi, self._wf, self._ca, qa, t, t_prev, q_guess, q), q

    def pre_terms(self, q: Vector) -> tuple[int, Vector, HandleTerms | None, Vector, Vector, Vector]:
        """The terms of a normal cycle at ``q``: ``(code, packed, terms, R, p, gravity fallback)``.

        Code 0 (:data:`PRE_CODES`) when the terms are finite and away from a parallel singularity
        (index at least the tracker's ``uncertain_below``); ``packed`` the kernel's outputs (for
        :func:`render_exact`, :func:`qp_prepare`), ``terms`` the
        :class:`~nhh_pin.model.HandleTerms` (None unless code 0), ``R`` (3, 3) and ``p`` (3,) the
        handle placement [m] (arrays of their own), the gravity fallback (4,) [N m] clipped to the
        limits.
        """
        if self._ca is None:
            raise InputError("CycleKernel.pre_terms: call configure() first")
        out = np.empty(O_SIZE)
        J_h, Jt, tau_g = np.empty((6, 4)), np.empty((4, 4)), np.empty(4)
        R, p, gfb = np.empty((3, 3)), np.empty(3), np.empty(4)
        code = _pre_terms(self._ci, self._cf, self.compiled.gravity, self._ca, q, out, J_h, Jt, tau_g, R, p, gfb)
        if code:
            return code, out, None, R, p, gfb
        return code, out, HandleTerms(J_h, Jt, tau_g, pin.SE3(R, p), float(out[O_INDEX]), float(out[O_FADE])), R, p, gfb
