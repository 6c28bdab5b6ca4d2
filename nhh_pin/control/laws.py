"""The laws of the haptic cycle, each written once: pure functions on arrays, compiled or not.

Every rule the haptic loop applies to a cycle's numbers lives here, in one function that ``numba``
compiles (``nopython``, cached on disk after the first use) and that Python runs as it is written:
:data:`COMPILED` holds the compiled functions, :data:`PYTHON` the same functions uncompiled
(their ``py_func``; with ``NUMBA_DISABLE_JIT=1`` both are the plain functions, which is how mutation
testing runs them). :class:`~nhh_pin.HapticLoop` and :class:`~nhh_pin.WrenchRenderer` take one of the
two sets, so that the compiled and the Python paths run the same code and differ only in where the
handle terms come from (:class:`~nhh_pin.model.compiled_terms.CompiledTerms` or one Pinocchio pass).

* :func:`check_reading`: the readings finite, unwrapped into the joint-limit branch, within the range
  (with its margin), clamped to the mechanical stops;
* :func:`clock_ok`: the time step within ``[min_dt, stale_timeout]``;
* :func:`stillness_into`: the frozen-encoder bookkeeping (since when each reading is unchanged, its
  rate before it stopped), and :func:`frozen_rule`, the frozen-encoder rules on it;
* :func:`jump_bounds`: the impossible-step test (how far the handle moved, how far it could have);
* :func:`gravity_fallback_into`: the gravity compensation clipped to the motor limits (the fallback);
* :func:`update_rates`: the first-order low-pass rate filters (:func:`low_pass_into`, :func:`filter_gain`) of the
  readings and of the handle twist;
* :func:`limit_wrench_into`: the safety layer on the wrench (ramp, overspeed damping, caps);
* :func:`output_into`: the final command (non-finite entries zeroed, clipped, slew-limited, clipped);
* and the rendering laws of :mod:`nhh_pin.control.wrench_laws` (the exact path, the box QP's set-up
  and its solution as motor torques).

Units: SI (rad, m, s, N, N m); frames as in :mod:`nhh_pin.control.loop`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numba
import numpy as np
from numpy.typing import NDArray

from ..model.compiled_terms import log3_into
from .wrench_laws import qp_finish, qp_prepare, render_exact

__all__ = ["COMPILED", "HELD_FACTOR", "N_MOMENTS", "PYTHON", "LawSet", "check_reading", "clock_ok", "filter_gain",
           "frozen_rule", "gravity_fallback_into", "jump_bounds", "limit_wrench_into", "low_pass_into", "output_into",
           "stillness_into", "stillness_reset", "update_rates"]

Vector = NDArray[np.float64]
_TWO_PI = 2.0 * math.pi
_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


def check_reading(qa: Vector, centers: Vector, lo: Vector, hi: Vector, margin: float) -> int:
    """The readings ``qa`` (4,) [rad, rad, rad, m] checked and normalised in place: 0, 1 (not finite), 2 (out of range).

    Revolute readings (the first three) are unwrapped into the limit branch, ``centers`` +- pi
    [rad]; then every reading must lie within ``[lo - margin, hi + margin]``; then each is clamped
    to ``[lo, hi]`` (a count or two past a mechanical stop reads at the stop). A non-finite reading
    leaves ``qa`` untouched; an out-of-range one leaves it unwrapped, not clamped.
    """
    for j in range(4):
        if not math.isfinite(qa[j]):
            return 1
    for j in range(3):
        c = centers[j]
        qa[j] = c - ((c - qa[j] + math.pi) % _TWO_PI - math.pi)
    for j in range(4):
        if not (qa[j] >= lo[j] - margin and qa[j] <= hi[j] + margin):
            return 2
    for j in range(4):
        qa[j] = min(max(qa[j], lo[j]), hi[j])
    return 0


def clock_ok(dt: float, min_dt: float, stale_timeout: float) -> bool:
    """Whether a time step ``dt`` [s] lies within ``[min_dt, stale_timeout]`` (False if not finite)."""
    return min_dt <= dt <= stale_timeout


#: Per joint, the stop-rate fit's numbers in :func:`stillness_into`'s ``moments``.
N_MOMENTS = 10
#: A rate at a change counts up to this many times the reading's mean speed over the long time (a knock from rest
#: is fast, but short).
HELD_FACTOR = 2.0


def stillness_into(qa: Vector, seen: Vector, t: float, t_seen: float, rate_times: Vector, long_time: float,
                   still_since: Vector, rate_at_change: Vector, moments: Vector) -> float:
    """The frozen-encoder bookkeeping of a reading, in place; returns the longest time [s] a reading is unchanged.

    Per joint ``j``: ``still_since`` [s] is the stamp of the first sample showing the current reading
    (``t`` where it differs from ``seen``, the previous sample's, stamped ``t_seen`` [s]). Where a
    reading changes, ``rate_at_change`` becomes the rate [rad/s, m/s] it had then, the smaller of:

    * the slope at ``t`` of the quadratic fitted by least squares to the earlier readings, each weighted
      ``exp((t_i - t) / rate_times[j])`` (``rate_times`` (4,) [s]). The changed reading itself is not
      in the fit, so a reading that freezes part-way through an interval reads at its full rate. A
      physical stop decelerates, and the fit follows it down to the rate of its last count; a dead
      encoder stops at once, and the fit keeps the rate it had. Fewer than three earlier readings fit
      a line (two) or nothing (one);
    * :data:`HELD_FACTOR` times its mean speed over the long time at the previous sample,
      ``sum w |x_i - x_(i-1)| / sum w (t_i - t_(i-1))`` with ``w = exp((t_i - t_p) / long_time)`` [s] (a speed,
      whatever the direction: a reading that has just turned back is moving): a knock that moves a reading
      from rest for a few milliseconds is not a motion a dead encoder could stop;

    and 0 where the fit goes against the change (a glitch undone, a reading turning back). Where the fit is
    not determined (one earlier reading) the rate is left as it was.

    ``moments`` (4, :data:`N_MOMENTS`) carries both fits of the earlier readings, updated in place: per joint
    ``sum w u^k`` (k = 0..4) then ``sum w (x_i - x) u^k`` (k = 0..2), with ``u = (t_i - t) / rate_times[j]``,
    ``w = exp(u)`` and ``x`` the current reading; then ``sum w |dx|`` and ``sum w dt`` over the intervals,
    with the long time's weights. After a reset it holds the one reading: ``[1, 0, ..., 0]``
    (:func:`stillness_reset`). ``t - t_seen`` must be positive.
    """
    top = 0.0
    dt = t - t_seen
    el = math.exp(-dt / long_time)  # the long time's decay over the interval
    for j in range(4):
        m = moments[j]
        dx = qa[j] - seen[j]
        changed = qa[j] != seen[j]
        held = m[8] / m[9] if m[9] > 0.0 else 0.0  # the mean speed at the previous sample (0 from one reading)
        d = dt / rate_times[j]
        e = math.exp(-d)
        # the origin of u moves to t (u -> u - d, the weights by exp(-d)), that of x to the new reading
        s0, s1, s2, s3, s4, n0, n1, n2 = m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7]
        d2 = d * d
        s4 = e * (s4 - 4.0 * d * s3 + 6.0 * d2 * s2 - 4.0 * d2 * d * s1 + d2 * d2 * s0)
        s3 = e * (s3 - 3.0 * d * s2 + 3.0 * d2 * s1 - d2 * d * s0)
        s2 = e * (s2 - 2.0 * d * s1 + d2 * s0)
        s1 = e * (s1 - d * s0)
        s0 = e * s0
        n2 = e * (n2 - 2.0 * d * n1 + d2 * n0) - dx * s2
        n1 = e * (n1 - d * n0) - dx * s1
        n0 = e * n0 - dx * s0
        if changed:
            still_since[j] = t
            # the slope c1 of x = c0 + c1 u + c2 u^2 (Cramer's rule), a line's if the quadratic is not determined
            det = s0 * (s2 * s4 - s3 * s3) - s1 * (s1 * s4 - s2 * s3) + s2 * (s1 * s3 - s2 * s2)
            lin = s0 * s2 - s1 * s1
            if det > 1e-9 * s0 * s0 * s0:
                c1 = (s0 * (n1 * s4 - s3 * n2) - n0 * (s1 * s4 - s2 * s3) + s2 * (s1 * n2 - n1 * s2)) / det
            elif lin > 1e-9 * s0 * s0:
                c1 = (s0 * n1 - s1 * n0) / lin
            else:
                c1 = math.nan  # one earlier reading: the rate is kept
            fitted = c1 / rate_times[j]
            if fitted * dx > 0.0:
                rate_at_change[j] = min(abs(fitted), HELD_FACTOR * held)
            elif not math.isnan(fitted):
                rate_at_change[j] = 0.0
        m[8] = el * m[8] + abs(dx)
        m[9] = el * m[9] + dt
        m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7] = s0, s1, s2, s3, s4, n0, n1, n2
        m[0] += 1.0  # and this reading
        top = max(top, t - still_since[j])
    return top


def stillness_reset(moments: Vector) -> None:
    """:func:`stillness_into`'s ``moments`` (4, :data:`N_MOMENTS`) holding one reading (after a reset)."""
    for j in range(4):
        for k in range(N_MOMENTS):
            moments[j, k] = 0.0
        moments[j, 0] = 1.0


def frozen_rule(t: float, qa: Vector, still_since: Vector, rate_at_change: Vector, freeze_rates: Vector, lo: Vector,
                hi: Vector, frozen_time: float, J_h: Vector, F: Vector, frozen_force: float,
                frozen_friction: Vector) -> tuple[int, int, float, float, float]:
    """The frozen-encoder rules: ``(code, joint, still time [s], rate or push, its threshold)``; code 0: neither.

    Code 1, an exact stop: a reading still for ``frozen_time`` [s] (``t - still_since``) right after
    moving faster than its ``freeze_rates`` [rad/s, m/s] (``rate_at_change``), not at a mechanical
    stop (``lo``, ``hi``); its rate is returned. Code 2, pushed but still: the translation reading,
    or all four, still while the wrench ``F`` (6,) [N, N m] pushes along the joint's motion,
    ``|J_h[:, k] . F| / max(|J_h[:3, k]|, 1e-3)`` [N], more than ``frozen_force`` [N] beyond what the joint's
    friction holds, ``frozen_friction[k] / max(|J_h[:3, k]|, 1e-3)`` (``frozen_friction`` (4,) the static friction
    efforts at the joints [N m x 3, N]); the push [N] and that threshold [N] are returned.
    The first joint that applies is named (the translation first for code 2).
    """
    slack = 1e-9  # stamps are sums of float periods
    still = np.empty(4, dtype=np.bool_)
    n_still = 0
    for k in range(4):
        still[k] = t - still_since[k] >= frozen_time - slack
        n_still += 1 if still[k] else 0
    if n_still == 0:
        return 0, -1, 0.0, 0.0, 0.0
    for k in range(4):
        if still[k] and rate_at_change[k] > freeze_rates[k] and not (qa[k] <= lo[k] or qa[k] >= hi[k]):
            return 1, k, t - still_since[k], rate_at_change[k], freeze_rates[k]
    push = np.empty(4)
    held = np.empty(4)
    first = -1
    for k in range(4):
        acc = 0.0
        for r in range(6):
            acc += J_h[r, k] * F[r]
        col = math.sqrt(J_h[0, k] * J_h[0, k] + J_h[1, k] * J_h[1, k] + J_h[2, k] * J_h[2, k])
        col = max(col, 1e-3)
        push[k] = abs(acc) / col
        held[k] = frozen_force + frozen_friction[k] / col
        if first < 0 and still[k] and push[k] > held[k]:
            first = k
    if still[3] and push[3] > held[3]:
        return 2, 3, t - still_since[3], push[3], held[3]
    if n_still == 4 and first >= 0:
        return 2, first, t - still_since[first], push[first], held[first]
    return 0, -1, 0.0, 0.0, 0.0


def jump_bounds(qa: Vector, qa_accepted: Vector, rates: Vector, elapsed: float, p: Vector, p_accepted: Vector,
                settled: bool, twist: Vector, jump_speed: float, max_acceleration: float, tau_filter: float,
                J_h: Vector, resolution: Vector, offset: Vector) -> tuple[float, float]:
    """The impossible-step test: ``(d, bound)`` [m], and the readings' ``offset`` (4,) from their extrapolation.

    ``d = |p - p_accepted|`` (the handle's displacement from the last accepted pose); the bound is
    ``min(jump_speed dt, |v| dt + a (tau + dt / 2) dt)`` (the second once the velocity estimate has
    ``settled``) plus one count of every encoder through the handle Jacobian ``J_h`` (6, 4);
    ``offset = qa - (qa_accepted + rates dt)``, with ``dt = elapsed`` [s].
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


def gravity_fallback_into(tau_g: Vector, ratios: Vector, limits: Vector, out: Vector) -> None:
    """The gravity compensation's motor torques ``tau_g / ratios`` (4,) [N m] clipped to ``limits``, into ``out``."""
    for j in range(4):
        out[j] = min(max(tau_g[j] / ratios[j], -limits[j]), limits[j])


def filter_gain(cutoff: float, dt: float) -> float:
    """The gain ``1 - exp(-2 pi f_c dt)`` of a first-order low-pass of cutoff ``f_c`` [Hz] for a period ``dt`` [s]."""
    return 1.0 - math.exp(-2.0 * math.pi * cutoff * dt)


def low_pass_into(value: Vector, x: Vector, gain: float) -> None:
    """One step ``value += gain (x - value)`` of a first-order low-pass, in place."""
    for j in range(value.size):
        value[j] += gain * (x[j] - value[j])


def update_rates(qa: Vector, qa_prev: Vector, has_qa_prev: bool, dtq: float, cutoff_q: float, rates: Vector,
                 p: Vector, p_prev: Vector, R: Vector, R_prev: Vector, has_placement_prev: bool, dtp: float,
                 cutoff_t: float, twist: Vector) -> float:
    """The rate filters of a cycle, in place; returns the handle speed ``|twist[:3]|`` [m/s].

    First-order low-pass filters ``y += a (x - y)`` with ``a = 1 - exp(-2 pi f_c dt)``
    (:class:`~nhh_pin.control.filters.LowPassFilter`): ``rates`` (4,) [rad/s, m/s] follows
    ``(qa - qa_prev) / dtq`` when ``has_qa_prev``; ``twist`` (6,) [m/s, rad/s] follows
    ``((p - p_prev) / dtp, log3(R R_prev^T) / dtp)`` (placements in the base frame [m]) when
    ``has_placement_prev``.
    """
    if has_qa_prev:
        x = np.empty(4)
        for j in range(4):
            x[j] = (qa[j] - qa_prev[j]) / dtq
        low_pass_into(rates, x, filter_gain(cutoff_q, dtq))
    if has_placement_prev:
        Rd = np.empty((3, 3))
        for r in range(3):
            for c in range(3):
                Rd[r, c] = R[r, 0] * R_prev[c, 0] + R[r, 1] * R_prev[c, 1] + R[r, 2] * R_prev[c, 2]
        w = np.empty(3)
        log3_into(Rd, w)
        y = np.empty(6)
        for j in range(3):
            y[j] = (p[j] - p_prev[j]) / dtp
            y[3 + j] = w[j] / dtp
        low_pass_into(twist, y, filter_gain(cutoff_t, dtp))
    return math.sqrt(twist[0] * twist[0] + twist[1] * twist[1] + twist[2] * twist[2])


def _norm3(x0: float, x1: float, x2: float) -> float:
    """``|x|`` without overflow (as ``math.hypot``)."""
    m = max(abs(x0), abs(x1), abs(x2))
    if m == 0.0 or not math.isfinite(m):
        return m
    y0, y1, y2 = x0 / m, x1 / m, x2 / m
    return m * math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)


def limit_wrench_into(F: Vector, fade: float, ramp: float, v: Vector, speed: float, limits: Vector, out: Vector
                      ) -> bool:
    """The safety layer on the (faded) wrench ``F`` (6,) [N, N m], into ``out``; False (``out`` untouched) if not finite.

    The ramp (``ramp`` used below 1, 1 above), then above ``speed_limit`` the overspeed damping
    ``-fade b (1 - v_lim / |v|) v`` on the force (``v`` (3,) [m/s], ``speed = |v|``), then the caps on
    the force's and the torque's norms; ``limits = (speed_limit [m/s], overspeed_damping [N s/m],
    max_force [N], max_torque [N m])`` (:class:`~nhh_pin.control.safety.SafetySettings`).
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


def output_into(tau: Vector, command: Vector, limits: Vector, step: float) -> None:
    """The final command into ``command`` (4,) [N m]: ``tau`` with non-finite entries zeroed, clipped, slewed, clipped.

    Clipped to ``limits``, moved at most ``step`` [N m] from the previous ``command`` (the slew
    limit), clipped again.
    """
    for j in range(tau.size):
        lim = limits[j]
        x = tau[j] if math.isfinite(tau[j]) else 0.0
        x = min(max(x, -lim), lim)
        x = min(max(x, command[j] - step), command[j] + step)
        command[j] = min(max(x, -lim), lim)


# Compiled here, not by decorators: mutmut mutates undecorated functions only, and under
# NUMBA_DISABLE_JIT=1 (how mutation testing runs them) _jit returns each function as it is.
check_reading = _jit(check_reading)
clock_ok = _jit(clock_ok)
stillness_into = _jit(stillness_into)
frozen_rule = _jit(frozen_rule)
jump_bounds = _jit(jump_bounds)
gravity_fallback_into = _jit(gravity_fallback_into)
filter_gain = _jit(filter_gain)
low_pass_into = _jit(low_pass_into)
update_rates = _jit(update_rates)
_norm3 = _jit(_norm3)
limit_wrench_into = _jit(limit_wrench_into)
output_into = _jit(output_into)


class LawSet(NamedTuple):
    """One implementation of every law of the cycle: :data:`COMPILED` or :data:`PYTHON`."""

    check_reading: Callable[..., int]
    clock_ok: Callable[..., bool]
    stillness_into: Callable[..., float]
    frozen_rule: Callable[..., tuple[int, int, float, float, float]]
    jump_bounds: Callable[..., tuple[float, float]]
    gravity_fallback_into: Callable[..., None]
    update_rates: Callable[..., float]
    limit_wrench_into: Callable[..., bool]
    output_into: Callable[..., None]
    render_exact: Callable[..., int]
    qp_prepare: Callable[..., int]
    qp_finish: Callable[..., bool]
    compiled: bool


def _python(f: Any) -> Any:
    """The uncompiled function of a compiled one (itself under ``NUMBA_DISABLE_JIT=1``)."""
    return getattr(f, "py_func", f)


_LAWS = (check_reading, clock_ok, stillness_into, frozen_rule, jump_bounds, gravity_fallback_into, update_rates,
         limit_wrench_into, output_into, render_exact, qp_prepare, qp_finish)
#: The laws compiled (the default of the loop and the renderer).
COMPILED = LawSet._make([*_LAWS, True])
#: The same laws uncompiled (``compiled=False``: the reference path of the tests).
PYTHON = LawSet._make([*(_python(f) for f in _LAWS), False])
