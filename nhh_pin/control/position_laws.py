"""The laws of the position-control cycle, each written once: pure functions on arrays, compiled or not.

In the style of :mod:`nhh_pin.control.laws` (whose reading check, rate filter and output law the
position cycle runs too): plain functions that ``numba`` compiles after their definitions
(``nopython``, cached on disk), :data:`COMPILED` the compiled ones and :data:`PYTHON` the same functions
uncompiled (their ``py_func``; under ``NUMBA_DISABLE_JIT=1`` both are the plain functions).
:class:`~nhh_pin.control.position.PositionLoop` takes one of the two sets.

* :func:`reference_into`: the reference at a time stamp, interpolated in a uniformly sampled
  trajectory (positions, rates, feed-forward, damping matrix), held at its last sample after its end;
* :func:`friction_into`: the friction feed-forward, Coulomb (smoothed near zero speed) + viscous per motor;
* :func:`tracking_check`: the first joint whose tracking error exceeds its bound; :func:`rate_check`, the same
  for the rate tracking error (low-passed);
* :func:`position_command_into`: joint-space PID (its integral clamped, its effort capped; the stiffness and the
  damping matrices of the reference: :class:`~nhh_pin.control.position.PositionSettings`) + the reference's
  feed-forward + friction,
  as motor torques.

Units: SI. Joints in the order ``(theta1, theta2, theta3, T)`` [rad, rad, rad, m]; joint efforts
[N m, N m, N m, N]; motor torques [N m] (efforts = ``ratios`` x motor torques, motor speeds =
``ratios`` x joint rates, :class:`~nhh_pin.model.transmission.Transmission`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numba
import numpy as np
from numpy.typing import NDArray

from .laws import check_reading, clock_ok, filter_gain, output_into, update_rates

__all__ = ["COMPILED", "PYTHON", "R_D", "R_FF", "R_K", "R_Q", "R_QD", "R_SIZE", "PositionLawSet", "friction_into",
           "position_command_into", "rate_check", "reference_into", "tracking_check"]

Vector = NDArray[np.float64]
_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


#: Layout of a reference row (:func:`reference_into`): the joints, their rates, the feed-forward motor torques
#: [N m], the damping matrix (4, 4) row-major [N m s/rad x 3, N s/m] and the stiffness matrix (4, 4) row-major
#: [N m/rad x 3, N/m].
R_Q, R_QD, R_FF, R_D, R_K, R_SIZE = 0, 4, 8, 12, 28, 44


def reference_into(t: float, t0: float, dt: float, table: Vector, out: Vector) -> bool:
    """The reference row at time ``t`` [s] of a trajectory started at ``t0`` [s], into ``out`` (44,).

    ``table`` (n, 44) holds one row per sample, every ``dt`` [s] (layout :data:`R_Q` ...: the joints [rad x 3,
    m], their rates [rad/s x 3, m/s], the feed-forward motor torques [N m], the damping and stiffness matrices), interpolated
    linearly between the two samples around ``t - t0``. Before ``t0`` the first row; at and after the last
    sample, the last row at rest (its rates zero). Returns True once the trajectory has ended.
    """
    n, m = table.shape[0], table.shape[1]
    s = (t - t0) / dt
    if not s > 0.0:  # before the start (or a non-finite stamp): the first sample
        s = 0.0
    if s >= n - 1:
        for c in range(m):
            out[c] = table[n - 1, c]
        for c in range(R_QD, R_FF):
            out[c] = 0.0
        return True
    k = int(s)
    a = s - k
    for c in range(m):
        out[c] = table[k, c] + a * (table[k + 1, c] - table[k, c])
    return False


def friction_into(qd: Vector, ratios: Vector, coulomb: Vector, viscous: Vector, smoothing: float, out: Vector) -> None:
    """The friction feed-forward (4,) [N m] at the motors for joint rates ``qd`` (4,), into ``out``.

    Per motor, at its speed ``w = ratios qd`` [rad/s]: ``coulomb tanh(w / smoothing) + viscous w``
    (``coulomb`` [N m], ``viscous`` [N m s/rad], ``smoothing`` [rad/s] the speed over which the Coulomb
    term changes sign: continuous through zero speed).
    """
    for j in range(4):
        w = ratios[j] * qd[j]
        out[j] = coulomb[j] * math.tanh(w / smoothing) + viscous[j] * w


def tracking_check(q_des: Vector, qa: Vector, bound: Vector, error: Vector) -> int:
    """The tracking error ``q_des - qa`` (4,) into ``error``; the first joint (0-3) beyond its ``bound``, or -1.

    Units [rad x 3, m]. A non-finite error counts as beyond the bound.
    """
    first = -1
    for j in range(4):
        e = q_des[j] - qa[j]
        error[j] = e
        if first < 0 and not abs(e) <= bound[j]:
            first = j
    return first


def rate_check(qd_des: Vector, qa: Vector, qa_prev: Vector, dt: float, gain: float, error: Vector,
               bound: Vector) -> int:
    """The rate tracking error, low-passed in place, and the first joint (0-3) beyond its ``bound``, or -1.

    ``error`` (4,) [rad/s x 3, m/s] moves by ``gain`` (:func:`~nhh_pin.control.laws.filter_gain`) towards
    ``qd_des - (qa - qa_prev) / dt`` (the reference rates minus the readings' difference over ``dt`` [s]).
    A jammed joint stops at once while its reference moves on: its rate error is the reference's rate
    within a few filter time constants, long before its position error grows to a position bound.
    A non-finite error counts as beyond the bound.
    """
    first = -1
    for j in range(4):
        error[j] += gain * (qd_des[j] - (qa[j] - qa_prev[j]) / dt - error[j])
        if first < 0 and not abs(error[j]) <= bound[j]:
            first = j
    return first


def position_command_into(qa: Vector, qd: Vector, ref: Vector, friction: Vector, ki: Vector, max_effort: Vector,
                          max_integral: Vector, ratios: Vector, dt: float, integral: Vector, out: Vector) -> None:
    """The motor torques (4,) [N m] of joint-space PID + feed-forward at the reference row ``ref`` (44,), into ``out``.

    With ``e = q_des - qa`` and ``ed = qd_des - qd`` (``ref``'s joints and rates, layout :data:`R_Q`), per joint
    the integral effort ``integral`` [N m x 3, N] grows by ``ki e dt`` (``ki`` [N m/(rad s) x 3, N/(m s)],
    ``dt`` [s] the time step) and is clamped to ``+- max_integral`` (in place: the anti-windup); the feedback
    effort ``K e + D ed + integral`` (``K``, ``D`` (4, 4) the reference's stiffness [N m/rad x 3, N/m] and
    damping [N m s/rad x 3, N s/m] matrices) is capped to ``+- max_effort`` and brought to the motor through
    ``ratios``; the reference's feed-forward (gravity, inertia) [N m] and the friction feed-forward ``friction``
    [N m] (:func:`friction_into` at the reference rates) are added. The output law
    (:func:`~nhh_pin.control.laws.output_into`) clips and slew-limits the result.
    """
    for j in range(4):
        e = ref[R_Q + j] - qa[j]
        integral[j] = min(max(integral[j] + ki[j] * e * dt, -max_integral[j]), max_integral[j])
        u = integral[j]
        for k in range(4):
            u += ref[R_K + 4 * j + k] * (ref[R_Q + k] - qa[k]) + ref[R_D + 4 * j + k] * (ref[R_QD + k] - qd[k])
        u = min(max(u, -max_effort[j]), max_effort[j])
        out[j] = u / ratios[j] + ref[R_FF + j] + friction[j]


# Compiled here, not by decorators (see nhh_pin.control.laws): mutmut mutates undecorated functions only.
reference_into = _jit(reference_into)
rate_check = _jit(rate_check)
friction_into = _jit(friction_into)
tracking_check = _jit(tracking_check)
position_command_into = _jit(position_command_into)


class PositionLawSet(NamedTuple):
    """One implementation of every law of the position cycle: :data:`COMPILED` or :data:`PYTHON`."""

    check_reading: Callable[..., int]
    clock_ok: Callable[..., bool]
    update_rates: Callable[..., float]
    reference_into: Callable[..., bool]
    tracking_check: Callable[..., int]
    rate_check: Callable[..., int]
    filter_gain: Callable[..., float]
    friction_into: Callable[..., None]
    position_command_into: Callable[..., None]
    output_into: Callable[..., None]
    compiled: bool


def _python(f: Any) -> Any:
    """The uncompiled function of a compiled one (itself under ``NUMBA_DISABLE_JIT=1``)."""
    return getattr(f, "py_func", f)


_LAWS = (check_reading, clock_ok, update_rates, reference_into, tracking_check, rate_check, filter_gain, friction_into,
         position_command_into, output_into)
#: The laws compiled (the default of :class:`~nhh_pin.control.position.PositionLoop`).
COMPILED = PositionLawSet._make([*_LAWS, True])
#: The same laws uncompiled (``compiled=False``: the reference path of the tests).
PYTHON = PositionLawSet._make([*(_python(f) for f in _LAWS), False])
