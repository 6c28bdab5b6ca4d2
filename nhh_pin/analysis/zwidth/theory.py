"""The theory of a sampled virtual wall on a 1-DoF device: the exact z-domain loop and two passivity conditions.

* **Stability**, exactly (:func:`z_domain_stiffness_limit`): the device and the hand moving together
  (:class:`~nhh_pin.analysis.zwidth.one_dof.Grip`: mass ``M = m + m_h``, damping ``c = b + b_h``, the hand's
  spring ``k_h``) discretised under the zero-order hold, ``A_d = exp(A_c T)``, ``B_d = int_0^T exp(A_c s) ds B_c``,
  closed by the bilateral wall ``F_k = -(K x_k + B (x_k - x_{k-1}) / T)`` applied ``delay`` samples later; the
  loop is stable when every eigenvalue of its state matrix lies inside the unit circle. Coulomb friction and
  quantisation are left out: this is the linear loop.
* **Passivity**, Colgate & Schenkel (1997): the device with viscous friction ``b`` and the sampled controller
  ``H(z)`` are passive if and only if ``b > T / (2 (1 - cos wT)) Re{(1 - e^{-jwT}) H(e^{jwT})}`` for
  ``0 <= w <= pi / T``; for ``H = K + B (1 - z^-1) / T`` it is ``b > K T / 2 + |B|``
  (:func:`colgate_schenkel_limit`), and :func:`sampled_passivity_limit` evaluates the general condition
  (a delay ``z^-d`` gives ``b > K T (2 d + 1) / 2`` for ``B = 0``).
* **Passivity with quantisation**, Abbott & Okamura (2005): a unilateral spring wall on a device with viscous
  ``b`` and Coulomb ``f_c`` friction read by an encoder of resolution ``delta`` is passive if and only if
  ``K <= min(2 b / T, 2 f_c / delta)`` (:func:`abbott_okamura_limit`): two decoupled modes, the sampling one
  (large motions, the viscous friction must absorb what the hold generates) and the quantisation one (motions
  of less than a count across a count's edge, which only the Coulomb friction absorbs).
* **What the Coulomb friction masks** (:func:`coulomb_masked_rate`): a spring wall above the viscous passivity
  limit is active only for motions fast enough that its excess over the viscous friction outgrows the Coulomb
  friction's dissipation.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from ...control.stiffness import largest_passive_stiffness, passivity_terms
from ...errors import InputError
from ...validation import as_positive, as_scalar
from .one_dof import Grip, OneDofDevice, SampledWall

__all__ = ["abbott_okamura_limit", "closed_loop_matrix", "colgate_schenkel_limit", "coulomb_masked_rate",
           "sampled_passivity_limit", "spectral_radius", "z_domain_stiffness_limit"]

Array = NDArray[np.float64]


def _zoh(M: float, c: float, kh: float, T: float) -> tuple[Array, Array]:
    """The plant ``M x'' + c x' + k_h x = u`` under the zero-order hold: (A_d (2, 2), B_d (2,))."""
    a = np.array([[0.0, 1.0, 0.0], [-kh / M, -c / M, 1.0 / M], [0.0, 0.0, 0.0]])
    e = scipy.linalg.expm(a * T)
    return e[:2, :2], e[:2, 2]


def closed_loop_matrix(device: OneDofDevice, grip: Grip, wall: SampledWall) -> Array:
    """The sampled loop's state matrix; state ``[x_k, v_k, x_{k-1}, F_{k-1}, ..., F_{k-d}]`` (module docstring).

    Only the device's mass and viscous friction enter (the linear loop); the wall is taken bilateral.
    """
    ad, bd = _zoh(device.mass + grip.mass, device.viscous + grip.damping, grip.stiffness, wall.period)
    K, B, T, d = wall.stiffness, wall.damping, wall.period, wall.delay
    n = 3 + d
    f_row = np.zeros(n)   # F_k as a function of the state
    f_row[0] = -(K + B / T)
    f_row[2] = B / T
    a = np.zeros((n, n))
    applied = f_row if d == 0 else np.eye(n)[2 + d]   # the force applied over this sample: F_k or F_{k-d}
    a[:2, :2] = ad
    a[:2] += np.outer(bd, applied)
    a[2, 0] = 1.0          # x_{k-1} <- x_k
    if d:
        a[3] = f_row       # F_{k-1} <- F_k
        for i in range(4, n):
            a[i, i - 1] = 1.0   # the shift register of the delayed forces
    return a


def spectral_radius(device: OneDofDevice, grip: Grip, wall: SampledWall) -> float:
    """The largest eigenvalue modulus of :func:`closed_loop_matrix`: < 1 is a stable loop."""
    return float(np.max(np.abs(np.linalg.eigvals(closed_loop_matrix(device, grip, wall)))))


def z_domain_stiffness_limit(device: OneDofDevice, grip: Grip, wall: SampledWall, rel_tol: float = 1e-6) -> float:
    """The largest stable stiffness [N/m] of the linear sampled loop at ``wall``'s damping, rate and delay.

    The first crossing of the unit circle on a geometric scan of K from 1e-3 N/m up (the loop must be stable
    just above K = 0: a device with some damping), then a bisection to ``rel_tol``. Raises
    :class:`~nhh_pin.errors.InputError` if no stiffness in the scan is stable, and returns ``inf`` if all are.
    """
    def stable(k: float) -> bool:
        return spectral_radius(device, grip, wall.with_stiffness(k)) < 1.0

    grid = np.geomspace(1e-3, 1e12, 301)
    flags = [stable(k) for k in grid]
    if not any(flags):
        raise InputError(f"z_domain_stiffness_limit: no stiffness in [1e-3, 1e12] N/m is stable for {wall}")
    first = flags.index(True)
    unstable = [i for i in range(first + 1, grid.size) if not flags[i]]
    if not unstable:
        return math.inf
    lo, hi = float(grid[unstable[0] - 1]), float(grid[unstable[0]])
    while hi - lo > rel_tol * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def colgate_schenkel_limit(viscous: float, period: float, damping: float = 0.0) -> float:
    """Colgate & Schenkel's largest passive stiffness [N/m]: ``b > K T / 2 + |B|``, i.e. ``2 (b - |B|) / T``.

    0 when the virtual damping's magnitude exceeds the device's viscous friction: no stiffness is passive.
    """
    viscous, period, damping = _checked(viscous, period, damping)
    return max(0.0, 2.0 * (viscous - abs(damping)) / period)


def _checked(viscous: float, period: float, damping: float) -> tuple[float, float, float]:
    b = as_scalar(viscous, "viscous")
    if b < 0:
        raise InputError(f"viscous: expected a value >= 0 [N s/m], got {b!r}")
    return b, as_positive(period, "period", "s"), as_scalar(damping, "damping")


def sampled_passivity_limit(viscous: float, period: float, damping: float = 0.0, delay: int = 0,
                            n_frequencies: int = 20001, velocity_cutoff: float | None = None) -> float:
    """The largest stiffness [N/m] that meets Colgate & Schenkel's general condition (module docstring).

    For ``H(z) = z^-d (K + B F(z) (1 - z^-1) / T)``, on ``n_frequencies`` frequencies in ``(0, pi / T]``; ``F`` the
    velocity estimate's first-order low-pass at ``velocity_cutoff`` [Hz] (the haptic loop's), 1 if None (the backward
    difference): :func:`~nhh_pin.control.stiffness.passivity_terms`.

    The condition is linear in K at each frequency, ``b > K alpha(w) + B beta(w)``, so the limit is the smallest
    ``(b - B beta) / alpha`` over the frequencies where ``alpha > 0`` (0 if ``b - B beta < 0`` where ``alpha <= 0``):
    :func:`~nhh_pin.control.stiffness.largest_passive_stiffness`.
    """
    viscous, period, damping = _checked(viscous, period, damping)
    if isinstance(delay, bool) or not isinstance(delay, (int, np.integer)) or not 0 <= delay <= 16:
        raise InputError(f"delay: expected a whole number of cycles in [0, 16], got {delay!r}")
    if velocity_cutoff is not None:
        velocity_cutoff = as_positive(velocity_cutoff, "velocity_cutoff", "Hz")
    theta = np.linspace(math.pi / n_frequencies, math.pi, n_frequencies)
    alpha, beta = passivity_terms(theta, period, int(delay), velocity_cutoff)
    return largest_passive_stiffness(viscous, damping, alpha, beta)


def abbott_okamura_limit(viscous: float, coulomb: float, period: float, resolution: float) -> float:
    """Abbott & Okamura's largest passive stiffness [N/m] of a unilateral spring wall: ``min(2 b / T, 2 f_c / delta)``.

    ``2 b / T`` with an exact reading (``delta = 0``).
    """
    viscous, period, _ = _checked(viscous, period, 0.0)
    coulomb, resolution = as_scalar(coulomb, "coulomb"), as_scalar(resolution, "resolution")
    if coulomb < 0 or resolution < 0:
        raise InputError(f"coulomb, resolution: expected values >= 0 [N, m], got {coulomb!r}, {resolution!r}")
    sampling = 2.0 * viscous / period
    return sampling if resolution == 0 else min(sampling, 2.0 * coulomb / resolution)


def coulomb_masked_rate(viscous: float, coulomb: float, factor: float) -> float:
    """The peak rate [m/s, or rad/s] of a sinusoidal motion above which a wall can outgrow the Coulomb friction.

    A spring wall (``B = 0``, delayed) at ``factor`` times the device's viscous passivity limit
    (:func:`sampled_passivity_limit`) acts at low frequencies as a negative damping of ``factor`` times the
    device's viscous friction ``b`` [N s/m]: over a period of ``x = A sin(w t)`` it generates ``factor pi b w A^2``
    while the viscous friction dissipates ``pi b w A^2`` and the Coulomb friction ``f_c`` [N] ``4 f_c A``. The wall
    puts energy into a velocity source only if ``(factor - 1) pi b w A^2 > 4 f_c A``, that is for a peak rate
    ``w A > 4 f_c / ((factor - 1) pi b)``: the value returned. At higher frequencies the delayed wall generates
    less, so a sine needs more. Other waveforms need less: by the same balance a back-and-forth at constant speed
    ``V`` (``(factor - 1) b V^2 > f_c V``) needs ``pi / 4`` (0.785) of it. ``inf`` for ``factor <= 1`` or
    ``b = 0`` (no motion makes the wall active: there is none); 0 without Coulomb friction. Quantisation is left
    out (its own mode, Abbott & Okamura's, concerns motions of less than a count).

    Raises
    ------
    InputError
        A negative or non-finite friction or factor.
    """
    b, fc, s = as_scalar(viscous, "viscous"), as_scalar(coulomb, "coulomb"), as_scalar(factor, "factor")
    if b < 0 or fc < 0 or s < 0:
        raise InputError(f"viscous, coulomb, factor: expected values >= 0 [N s/m, N, -], got {b!r}, {fc!r}, {s!r}")
    if s <= 1 or b == 0:
        return math.inf
    if fc == 0:
        return 0.0
    return 4.0 * fc / ((s - 1.0) * math.pi * b)
