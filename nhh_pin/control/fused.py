"""The haptic loop's normal cycle in one compiled call: the laws of :mod:`~nhh_pin.control.laws`, composed.

:meth:`~nhh_pin.HapticLoop.step` runs a cycle as a sequence of stages in Python, each calling its laws
(:mod:`nhh_pin.control.loop`). On the compiled path, a cycle that turns out to be a normal one (the pose
tracked, no IMU sample, nothing out of the ordinary) is first tried by :func:`sense_normal`: the same
laws, in the same order, on the same numbers, called from compiled code, so that the cycle costs one
call instead of a dozen. It is all or nothing: the first check that does not pass returns its code
with the loop's state untouched, and the loop runs the cycle through its stages from the start (they
find the same thing and handle it). The laws are not written again here; only their order is, and
the tests compare every cycle with the Python path's stages.

After the environment's wrench, :func:`render_normal` runs the safety layer on it and the exact
rendering, or forms the box QP and solves it with OSQP's generated solver (called from the compiled
code: :func:`~nhh_pin.control.osqp_embedded.embedded_solve`) or with
:class:`~nhh_pin.control.exact_qp.ExactBoxQP`'s solver, then the output law; anything else (another
solver, a request the laws cannot form) goes to the renderer's own path, as in the stages.

Units: SI (rad, m, s, N, N m); frames as in :mod:`nhh_pin.control.loop`.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import types
from numpy.typing import NDArray

from ..kinematics.compiled_warm import warm_entry
from ..model.compiled_terms import O_INDEX, O_JH, O_JT, O_P, O_R, O_TG, chain_terms
from .exact_qp import box_qp_exact
from .laws import (
    check_reading,
    clock_ok,
    gravity_fallback_into,
    jump_bounds,
    limit_wrench_into,
    output_into,
    stillness_into,
    update_rates,
)
from .osqp_embedded import SOLVED, embedded_solve
from .qp import box_data_ok
from .wrench_laws import Q_L, Q_LO, Q_PX, Q_Q, Q_U, qp_finish, qp_prepare, render_exact

__all__ = ["C_SIZE", "SENSE_CODES", "render_normal", "sense_normal", "sense_constants"]

Vector = NDArray[np.float64]

#: Layout of :func:`sense_normal`'s constants: joint-range centres (3), lower and upper readings (4 each),
#: range margin, min_dt, stale_timeout, warm max_step, rate and twist cutoffs, uncertain_below, jump_speed,
#: max_acceleration, the filter's time constant, encoder resolution (4), max_speed, the stop-rate fit's times (4),
#: frozen_rate_window.
(C_CENTERS, C_LO, C_HI, C_MARGIN, C_MIN_DT, C_STALE, C_MAX_STEP, C_CUT_Q, C_CUT_T, C_UNCERTAIN, C_JUMP_SPEED,
 C_MAX_ACC, C_TAU, C_RES, C_MAX_SPEED, C_RATE_T, C_LONG, C_SIZE) = (0, 3, 7, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21,
                                                                   25, 26, 30, 31)
#: Why :func:`sense_normal` left a cycle to the stages (its return code; 0: the cycle was run).
SENSE_CODES = ("run", "reading", "clock", "warm_step", "terms", "uncertain", "jump", "no_rate", "speed")


def sense_constants(centers: Vector, lo: Vector, hi: Vector, margin: float, min_dt: float, stale_timeout: float,
                    rate_times: Vector, long_time: float, max_step: float, cutoff_q: float, cutoff_t: float,
                    uncertain_below: float, jump_speed: float, max_acceleration: float, tau_filter: float,
                    resolution: Vector, max_speed: float) -> Vector:
    """The constants of :func:`sense_normal`, packed (layout ``C_*``), read-only."""
    c = np.concatenate([centers, lo, hi, [margin, min_dt, stale_timeout, max_step, cutoff_q, cutoff_t, uncertain_below,
                                          jump_speed, max_acceleration, tau_filter], resolution, [max_speed],
                        rate_times, [long_time]]).astype(np.float64)
    c.flags.writeable = False
    return c


def sense_normal(qa: Vector, t: float, t_prev: float, consts: Vector, wi: NDArray[np.int64], wf: Vector,
                 q_guess: Vector, ci: NDArray[np.int64], cf: Vector, grav: Vector, seen: Vector, t_seen: float,
                 qa_prev: Vector, t_qa_prev: float, p_prev: Vector, R_prev: Vector,
                 t_p_prev: float, p_accepted: Vector, t_accepted: float, qa_accepted: Vector, settled: bool,
                 ratios: Vector, limits: Vector, still_since: Vector, rate_at_change: Vector, stop_fit: NDArray[np.float64],
                 rates: Vector, twist: Vector, buf: Vector, packed: Vector) -> tuple[int, float, float]:
    """A tracked cycle without an IMU sample, from the reading to the handle state: ``(code, speed, still)``.

    In the order of the loop's stages: :func:`~nhh_pin.control.laws.check_reading` (on ``qa``, the
    loop's copy of the reading, in place), :func:`~nhh_pin.control.laws.clock_ok` (``t - t_prev``),
    :func:`~nhh_pin.control.laws.stillness_into` (the previous reading ``seen`` at ``t_seen``, the fit's
    moments ``stop_fit`` (4, :data:`~nhh_pin.control.laws.N_MOMENTS`)), the warm step from ``q_guess``
    (:func:`~nhh_pin.kinematics.compiled_warm.warm_entry`, constants ``wi``, ``wf``), the handle terms
    (:func:`~nhh_pin.model.compiled_terms.chain_terms`, constants ``ci``, ``cf``, gravity ``grav``), the
    near-singular zone (``uncertain_below``), :func:`~nhh_pin.control.laws.jump_bounds` from the last
    accepted pose, the gravity fallback and
    :func:`~nhh_pin.control.laws.update_rates` from the previous reading and placement, then the
    overspeed limit. ``consts`` holds the settings (:func:`sense_constants`).

    Returns code 0 when every check passed: then ``still_since``, ``rate_at_change``, ``stop_fit``, ``rates``
    (4,) and ``twist`` (6,) are updated, ``packed`` (``O_SIZE``) holds the packed terms and ``buf`` the
    configuration (nq), the gravity fallback (4) [N m], the handle position (3) [m], copies of the
    rates and the twist; ``speed`` [m/s] and ``still`` [s] (the longest still reading) are returned with it.
    Any other code (an index of :data:`SENSE_CODES`): the first check that did not pass, and the five
    state arrays untouched.
    """
    nq = q_guess.size
    if check_reading(qa, consts[C_CENTERS:C_LO], consts[C_LO:C_HI], consts[C_HI:C_MARGIN], consts[C_MARGIN]):
        return 1, 0.0, 0.0
    if not clock_ok(t - t_prev, consts[C_MIN_DT], consts[C_STALE]):
        return 2, 0.0, 0.0
    ss = still_since.copy()
    rc = rate_at_change.copy()
    fit = stop_fit.copy()
    still = stillness_into(qa, seen, t, t_seen, consts[C_RATE_T:C_LONG], consts[C_LONG], ss, rc, fit)
    q = buf[:nq]
    code, _ = warm_entry(wi, wf, qa, q_guess, consts[C_MAX_STEP], q)
    if code != 0:
        return 3, 0.0, 0.0
    if chain_terms(ci, cf, grav, q, True, packed) != 0:
        return 4, 0.0, 0.0
    if packed[O_INDEX] < consts[C_UNCERTAIN]:
        return 5, 0.0, 0.0
    J_h = packed[O_JH:O_JT].reshape((6, 4))
    p = buf[nq + 4:nq + 7]
    for j in range(3):
        p[j] = packed[O_P + j]
    offset = np.empty(4)
    d, bound = jump_bounds(qa, qa_accepted, rates, t - t_accepted, p, p_accepted, settled, twist,
                           consts[C_JUMP_SPEED], consts[C_MAX_ACC], consts[C_TAU], J_h, consts[C_RES:C_MAX_SPEED],
                           offset)
    if d > bound:
        return 6, 0.0, 0.0
    if not (t > t_qa_prev and t > t_p_prev):
        return 7, 0.0, 0.0
    r = rates.copy()
    w = twist.copy()
    R = packed[O_R:O_P].reshape((3, 3))
    speed = update_rates(qa, qa_prev, True, t - t_qa_prev, consts[C_CUT_Q], r, p, p_prev, R, R_prev, True,
                         t - t_p_prev, consts[C_CUT_T], w)
    if not (speed <= consts[C_MAX_SPEED]):  # not finite, or overspeed
        return 8, 0.0, 0.0
    gravity_fallback_into(packed[O_TG:O_R], ratios, limits, buf[nq:nq + 4])
    base = nq + 7
    for j in range(4):
        still_since[j] = ss[j]
        rate_at_change[j] = rc[j]
        for k in range(fit.shape[1]):
            stop_fit[j, k] = fit[j, k]
        rates[j] = r[j]
        buf[base + j] = r[j]
    for j in range(6):
        twist[j] = w[j]
        buf[base + 4 + j] = w[j]
    return 0, speed, still


def render_normal(packed: Vector, F_env: Vector, fade: float, ramp: float, v: Vector, speed: float,
                  wrench_limits: Vector, ratios: Vector, limits: Vector, weights: Vector, tie_break: float,
                  target_cap: float, qp_mode: int, solve_fn: int, cold_fn: int, data: Vector, x: Vector,
                  it: NDArray[np.int32], polish: bool, info: NDArray[np.int64], qbuf: Vector, out_limits: Vector,
                  max_torque_step: float, command: Vector, F: Vector) -> int:
    """The wrench of a normal cycle rendered: the safety layer, the renderer's laws, the output law.

    ``F_env`` (6,) [N, N m] the environment's wrench, faded by ``fade`` and limited
    (:func:`~nhh_pin.control.laws.limit_wrench_into`, ``ramp``, ``v`` (3,) [m/s], ``speed``) into
    ``F``; then :func:`~nhh_pin.control.wrench_laws.render_exact`; for a saturating request the box
    QP (:func:`~nhh_pin.control.wrench_laws.qp_prepare` into ``qbuf``) solved by
    :func:`~nhh_pin.control.exact_qp.box_qp_exact` (``qp_mode`` 1) or by OSQP's generated solver
    (``qp_mode`` 2: :func:`~nhh_pin.control.osqp_embedded.embedded_solve` at ``solve_fn``, ``cold_fn``
    on its buffers ``data``, ``x``, ``it``; its code and whether it polished into ``info``), then
    :func:`~nhh_pin.control.wrench_laws.qp_finish`, with the renderer's ``ratios``, ``limits`` [N m] and
    ``weights``; then :func:`~nhh_pin.control.laws.output_into` into ``command`` (4,) [N m] with the loop's
    ``out_limits`` [N m].

    Returns 0 ("exact"), 1 ("gravity_clipped") or 2 ("qp") when the command was updated; -1 for a
    wrench that is not finite (``F`` untouched); -2 for a rendering the renderer's own path must do
    (``qp_mode`` 0, a request above 1e150 N, a problem the laws cannot form, terms that are not
    finite): ``F`` set, the solver not called; -3 when the generated solver did not solve it
    (``info``, ``qbuf`` and ``x`` tell the outcome; the command untouched).
    """
    faded = np.empty(6)
    for j in range(6):
        faded[j] = F_env[j] * fade
    if not limit_wrench_into(faded, fade, ramp, v, speed, wrench_limits, F):
        return -1
    tau = np.empty(4)
    rc = render_exact(packed, F, ratios, limits, tau)
    if rc == 2 and qp_mode > 0:
        if qp_prepare(packed, F, ratios, limits, weights, tie_break, target_cap, qbuf):
            return -2
        Px, q, lb, ub = qbuf[Q_PX:Q_Q], qbuf[Q_Q:Q_L], qbuf[Q_L:Q_U], qbuf[Q_U:Q_LO]
        if qp_mode == 1:
            if not (box_data_ok(Px, q, lb, ub) and box_qp_exact(Px, q, lb, ub, x)):
                return -2
        else:
            code, polished = embedded_solve(solve_fn, cold_fn, data, x, it, Px, q, lb, ub, polish)
            info[0], info[1] = code, polished
            if code != SOLVED:
                return -3
        if not qp_finish(x, qbuf, limits, tau):
            return -3 if qp_mode == 2 else -2
    elif rc > 1:
        return -2
    output_into(tau, command, out_limits, max_torque_step)
    return rc


_ro1 = types.Array(types.float64, 1, "C", readonly=True)
_ro2 = types.Array(types.float64, 2, "C", readonly=True)
_ri1 = types.Array(types.int64, 1, "C", readonly=True)
_w1 = types.Array(types.float64, 1, "C")
_f, _b = types.float64, types.boolean
# Compiled here, with explicit signatures (read-only arrays: a writable one is taken as well, so that no call
# compiles a new variant in a cycle); under NUMBA_DISABLE_JIT=1 (mutation testing) the plain functions.
sense_normal = numba.njit(types.Tuple((types.int64, _f, _f))(
    _w1, _f, _f, _ro1, _ri1, _ro1, _ro1, _ri1, _ro1, _ro1, _ro1, _f, _ro1, _f, _ro1, _ro2, _f, _ro1, _f, _ro1,
    _b, _ro1, _ro1, _w1, _w1, types.Array(types.float64, 2, "C"), _w1, _w1, _w1, _w1), cache=True, nogil=True,
    error_model="numpy")(sense_normal)
render_normal = numba.njit(types.int64(
    _ro1, _ro1, _f, _f, _ro1, _f, _ro1, _ro1, _ro1, _ro1, _f, _f, types.int64, types.intp, types.intp, _w1, _w1,
    types.Array(types.int32, 1, "C"), _b, types.Array(types.int64, 1, "C"), _w1, _ro1, _f, _w1, _w1),
    cache=True, nogil=True, error_model="numpy")(render_normal)
