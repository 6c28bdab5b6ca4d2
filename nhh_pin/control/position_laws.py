"""The laws of the position-control cycle, each written once: pure functions on arrays, compiled or not.

In the style of :mod:`nhh_pin.control.laws` (whose reading check, rate filter and output law the
position cycle runs too): plain functions that ``numba`` compiles after their definitions
(``nopython``, cached on disk), :data:`COMPILED` the compiled ones and :data:`PYTHON` the same functions
uncompiled (their ``py_func``; under ``NUMBA_DISABLE_JIT=1`` both are the plain functions).
:class:`~nhh_pin.control.position.PositionLoop` takes one of the two sets.

* :func:`reference_into`: the reference at a time stamp, interpolated in a uniformly sampled
  trajectory (positions, rates, gravity compensation), held at its last sample after its end;
* :func:`friction_into`: the friction feed-forward, Coulomb (smoothed near zero speed) + viscous per motor;
* :func:`tracking_check`: the first joint whose tracking error exceeds its bound;
* :func:`position_command_into`: joint-space PD (its effort capped) + gravity + friction feed-forward,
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

from .laws import check_reading, clock_ok, output_into, update_rates

__all__ = ["COMPILED", "PYTHON", "PositionLawSet", "friction_into", "position_command_into", "reference_into",
           "tracking_check"]

Vector = NDArray[np.float64]
_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


def reference_into(t: float, t0: float, dt: float, Q: Vector, QD: Vector, G: Vector, q: Vector, qd: Vector,
                   g: Vector) -> bool:
    """The reference at time ``t`` [s] of a trajectory started at ``t0`` [s], into ``q``, ``qd``, ``g`` (4,).

    ``Q``, ``QD`` (n, 4) are the joint positions [rad x 3, m] and rates [rad/s x 3, m/s] sampled every
    ``dt`` [s], ``G`` (n, 4) the gravity compensation's motor torques [N m] at the samples; each is
    interpolated linearly between the two samples around ``t - t0``. Before ``t0`` the first sample; at
    and after the last one, the last sample at rest (``qd = 0``). Returns True once the trajectory has ended.
    """
    n = Q.shape[0]
    s = (t - t0) / dt
    if not s > 0.0:  # before the start (or a non-finite stamp): the first sample
        s = 0.0
    if s >= n - 1:
        for j in range(4):
            q[j] = Q[n - 1, j]
            qd[j] = 0.0 if n > 1 else QD[n - 1, j]
            g[j] = G[n - 1, j]
        return True
    k = int(s)
    a = s - k
    for j in range(4):
        q[j] = Q[k, j] + a * (Q[k + 1, j] - Q[k, j])
        qd[j] = QD[k, j] + a * (QD[k + 1, j] - QD[k, j])
        g[j] = G[k, j] + a * (G[k + 1, j] - G[k, j])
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


def position_command_into(qa: Vector, qd: Vector, q_des: Vector, qd_des: Vector, g_des: Vector, friction: Vector,
                          kp: Vector, kd: Vector, max_effort: Vector, ratios: Vector, out: Vector) -> None:
    """The motor torques (4,) [N m] of joint-space PD + gravity + friction feed-forward, into ``out``.

    Per joint the feedback effort ``kp (q_des - qa) + kd (qd_des - qd)`` [N m x 3, N] (``kp`` [N m/rad x 3,
    N/m], ``kd`` [N m s/rad x 3, N s/m]) is capped to ``+- max_effort`` and brought to the motor through
    ``ratios``; the gravity compensation ``g_des`` [N m] at the reference and the friction feed-forward
    ``friction`` [N m] (:func:`friction_into` at the reference rates) are added. The output law
    (:func:`~nhh_pin.control.laws.output_into`) clips and slew-limits the result.
    """
    for j in range(4):
        e = kp[j] * (q_des[j] - qa[j]) + kd[j] * (qd_des[j] - qd[j])
        e = min(max(e, -max_effort[j]), max_effort[j])
        out[j] = e / ratios[j] + g_des[j] + friction[j]


# Compiled here, not by decorators (see nhh_pin.control.laws): mutmut mutates undecorated functions only.
reference_into = _jit(reference_into)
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
    friction_into: Callable[..., None]
    position_command_into: Callable[..., None]
    output_into: Callable[..., None]
    compiled: bool


def _python(f: Any) -> Any:
    """The uncompiled function of a compiled one (itself under ``NUMBA_DISABLE_JIT=1``)."""
    return getattr(f, "py_func", f)


_LAWS = (check_reading, clock_ok, update_rates, reference_into, tracking_check, friction_into, position_command_into,
         output_into)
#: The laws compiled (the default of :class:`~nhh_pin.control.position.PositionLoop`).
COMPILED = PositionLawSet._make([*_LAWS, True])
#: The same laws uncompiled (``compiled=False``: the reference path of the tests).
PYTHON = PositionLawSet._make([*(_python(f) for f in _LAWS), False])
