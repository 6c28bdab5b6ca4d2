"""The stiffness cap of the safety layer: the largest wall impedance the device keeps passive, at the handle's pose.

**Why at the pose.** A sampled wall (stiffness K, damping B, zero-order hold, ``d`` cycles of delay, period T) on
a device whose viscous friction along the wall's normal is ``b`` is passive if and only if, at every frequency,
``b > K alpha(w) + B beta(w)`` (Colgate & Schenkel 1997, with the delay: :func:`~nhh_pin.analysis.zwidth.theory.
sampled_passivity_limit`); at ``B = 0`` it is ``K < 2 b / (T (2 d + 1))``. On the nHH the friction is that of
every tree joint the motion moves: a motion ``v`` of the rendered coordinates dissipates ``v^T D v`` with the
**handle damping matrix** ``D = V^T diag(b_j) V``, ``V = S Jt^-1`` (the tree rates per unit rendered rate: lateral
x, y, axial [m/s] and torsion [rad/s]). The hand moves the handle as it likes, so the ``b`` that counts for a wall
along ``u`` is the least any motion with a unit rate along ``u`` meets: ``1 / (u^T D^-1 u)``
(:func:`least_friction`), at most ``u^T D u`` and on this device often ten times less (the motion that also turns
the handle's other coordinates dissipates least). Near the legs' folds the passive joints move fast and ``D``
swings by factors of 10 over a few degrees (measured: a map interpolated from a 48 x 12 x 7 x 5 grid is off by
0.74-1.28 x in translation and 0.001-28 x in torsion), so the cap is not looked up in a map: it is computed at
the pose, from the loop's own handle Jacobian ``Jt`` and the velocity map of the tree, the formulas the Z-width
maps evaluate on their grid (:mod:`nhh_pin.analysis.zwidth.maps`).

**What is capped.** An environment that declares a ``stiffness`` [N/m] (and a ``damping`` [N s/m], a ``normal``;
a ``rotational_stiffness`` [N m/rad] and ``rotational_damping`` [N m s/rad]: :class:`~nhh_pin.control.VirtualWall`,
:class:`~nhh_pin.control.Spring`, :class:`~nhh_pin.control.VirtualTrocar`, :class:`~nhh_pin.control.TorsionWall`) has
its whole wrench scaled by
``s = min(1, b / max_w (K alpha + B beta))``: the largest factor at which the scaled wall (sK, sB) meets the
condition. ``b`` is the least friction along the wall's ``normal`` if it has one, else the least over every
translational direction; the torsion's for the rotational terms. Environments that declare nothing are not capped
(the loop says so once); one that declares an invalid value (NaN, negative) is an "environment" fault. The
stiffness is the declared one: lever arms (a trocar point beyond the handle, a spring's rotation) can make the
rendered stiffness at the handle larger, and the cap does not see that. The Coulomb friction is not counted: it
absorbs little of a large motion (the cap is for every motion, not only small ones).

**When it is computed.** ``D`` costs one velocity map of the tree (~50-120 us): :class:`StiffnessCap` recomputes
it when the handle has moved ``refresh_distance`` [m] or turned ``refresh_angle`` [rad] since, or
``refresh_time`` [s] has passed; in between the factor is re-evaluated on the last ``D`` (a few microseconds).
Between refreshes the factor is that of a pose up to 1 mm / 0.01 rad away: not a margin (measured over 0.0099 rad
turns, the least friction drops by 1.7 % at 95 % of random poses, 7.7 % at most; near a fold more).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..closed_chain import ChainState
from ..closed_chain.friction import friction_arrays
from ..errors import InputError, SingularConfigurationError
from ..model import Device
from ..validation import as_positive
from .laws import filter_gain

__all__ = ["VELOCITY_CUTOFF", "StiffnessCap", "WallImpedance", "declared_impedance", "handle_damping",
           "largest_passive_stiffness", "least_friction", "passivity_terms"]

Array = NDArray[np.float64]

#: The haptic loop's velocity filter's default cutoff [Hz] (:class:`~nhh_pin.control.SafetySettings`), the one a
#: wall's damping acts through.
VELOCITY_CUTOFF = 100.0


def passivity_terms(theta: ArrayLike, period: float, delay: int = 0, velocity_cutoff: float | None = None
                    ) -> tuple[Array, Array]:
    """``(alpha, beta)`` of Colgate & Schenkel's condition ``b > K alpha + B beta`` at ``theta = omega T`` in (0, pi].

    For a wall ``H(z) = z^-d (K + B F(z) (1 - z^-1) / T)`` sampled every ``period`` T [s] and held, ``d = delay``
    cycles late. ``F`` is the velocity estimate's first-order low-pass, ``a / (1 - (1 - a) z^-1)`` with ``a = 1 -
    exp(-2 pi f_c T)`` (the haptic loop's rate filter, :func:`~nhh_pin.control.laws.update_rates`), or 1 (the backward
    difference alone, the 1-DoF theory's) when ``velocity_cutoff`` ``f_c`` [Hz] is None. Each is ``T / (2 (1 - cos
    theta)) Re((1 - z^-1) H_i)`` at ``z = exp(j theta)``, ``H_i`` the part of ``H`` that multiplies K (alpha
    [s]), or B (beta, no unit); as ``theta -> 0`` they tend to ``T (2 d + 1) / 2`` and -1 (``F(1) = 1``).

    The condition is for every motion with a given sequence of samples, whose least viscous dissipation is that of
    a constant rate between samples. A sinusoid ``A sin(omega t)`` dissipates more, ``pi b omega A^2`` per period,
    while the wall takes ``-pi omega A^2 (K alpha + B beta) c`` with ``c = 2 (1 - cos theta) / theta^2`` (1 at low
    frequencies, 0.967 at ``theta = 2 pi / 10``).
    """
    theta = np.asarray(theta, dtype=float)
    if not (theta.size and np.all(np.isfinite(theta)) and np.all(theta > 0) and np.all(theta <= math.pi * (1 + 1e-12))):
        raise InputError(f"theta: expected finite normalised frequencies in (0, pi], got {theta.size} values "
                         f"({theta.ravel()[:4].tolist()}...)")
    period = as_positive(period, "period", "s")
    if isinstance(delay, bool) or not isinstance(delay, (int, np.integer)) or not 0 <= delay <= 16:
        raise InputError(f"delay: expected a whole number of cycles in [0, 16], got {delay!r}")
    zi = np.exp(-1j * theta)             # z^-1
    z1 = 1.0 - zi
    lag = np.exp(-1j * delay * theta)
    norm = period / (2.0 * (1.0 - np.cos(theta)))
    rate = z1 / period
    if velocity_cutoff is not None:
        a = float(filter_gain(as_positive(velocity_cutoff, "velocity_cutoff", "Hz"), period))
        rate = rate * a / (1.0 - (1.0 - a) * zi)
    return norm * np.real(z1 * lag), norm * np.real(z1 * rate * lag)


def largest_passive_stiffness(viscous: float, damping: float, alpha: ArrayLike, beta: ArrayLike) -> float:
    """The largest ``K`` [N/m, or N m/rad] with ``viscous > K alpha + damping beta`` at every frequency given.

    The condition is linear in K at each frequency: the smallest ``(b - B beta) / alpha`` over the frequencies where
    ``alpha > 0``; inf if there is none. 0 if that smallest is negative, or if ``b - B beta < 0`` where ``alpha <= 0``
    (there the condition asks a stiffness above ``(b - B beta) / alpha``, a lower bound this cap does not offer: it
    is 0, the safe answer).

    Raises
    ------
    InputError
        Arguments that are not finite, or ``alpha`` and ``beta`` of different or zero sizes.
    """
    alpha, beta = np.asarray(alpha, dtype=float), np.asarray(beta, dtype=float)
    if alpha.shape != beta.shape or not alpha.size or not (
            np.all(np.isfinite(alpha)) and np.all(np.isfinite(beta)) and math.isfinite(viscous)
            and math.isfinite(damping)):
        raise InputError(f"expected finite viscous, damping and alpha, beta of one non-zero size, got {viscous!r}, "
                         f"{damping!r}, {alpha.shape}, {beta.shape}")
    slack = viscous - damping * beta
    if np.any((alpha <= 0) & (slack < 0)):
        return 0.0
    pos = alpha > 0
    return max(0.0, float(np.min(slack[pos] / alpha[pos]))) if np.any(pos) else math.inf


def handle_damping(rates: ArrayLike, viscous: ArrayLike) -> Array:
    """The handle damping matrix ``D = V^T diag(b) V`` (4, 4) [N s/m (translation block), N m s/rad (torsion)].

    From the tree rates ``V^T`` (4, nv) of each rendered direction and the viscous friction ``b`` (nv,) of each tree
    joint. ``rates`` may carry leading axes (a grid of poses): (..., 4, nv) -> (..., 4, 4).
    """
    r = np.asarray(rates, dtype=float)
    return np.einsum("...aj,...bj,j->...ab", r, r, np.asarray(viscous, dtype=float))


def least_friction(D: ArrayLike, rotation: ArrayLike | None = None, normal: ArrayLike | None = None,
                   torsion: bool = False) -> float:
    """The least viscous friction [N s/m, or N m s/rad] a wall's direction meets, the hand moving the others freely.

    A wall along the unit rendered direction ``u`` (4,) works on the motion's component along ``u`` only; the hand
    may move the handle along any ``v`` with ``u . v = 1`` and the device dissipates ``v^T D v``, least for
    ``v = D^-1 u / (u^T D^-1 u)``: the friction that counts is ``1 / (u^T D^-1 u)`` (at most ``u^T D u``, the
    friction of a motion along ``u`` alone). ``u = (R^T n, 0)`` for the base-frame ``normal`` and the handle's
    ``rotation``; without a normal, the least over every translational direction (one over the largest eigenvalue of
    ``D^-1``'s translational block); ``torsion``: ``u`` the torsion. 0 where ``D`` is singular (a direction without
    friction).
    """
    D = np.asarray(D, dtype=float).reshape(4, 4)
    w, Q = np.linalg.eigh(0.5 * (D + D.T))
    if not np.all(np.isfinite(w)) or w[0] <= 1e-12 * max(float(w[-1]), 1e-300):
        return 0.0
    Dinv = (Q / w) @ Q.T
    if torsion:
        return float(1.0 / Dinv[3, 3])
    if normal is None or rotation is None:
        return float(1.0 / np.linalg.eigvalsh(Dinv[:3, :3])[-1])
    u = np.asarray(rotation, dtype=float).reshape(3, 3).T @ np.asarray(normal, dtype=float).reshape(3)
    u = u / float(np.linalg.norm(u))
    return float(1.0 / (u @ Dinv[:3, :3] @ u))


@dataclass(frozen=True)
class WallImpedance:
    """What an environment declares (:func:`declared_impedance`); None where it declares nothing.

    ``stiffness`` [N/m], ``damping`` [N s/m], ``normal`` (3,) base frame (None: any direction),
    ``rotational_stiffness`` [N m/rad], ``rotational_damping`` [N m s/rad].
    """

    stiffness: float | None = None
    damping: float = 0.0
    normal: Array | None = None
    rotational_stiffness: float | None = None
    rotational_damping: float = 0.0


def _number(x: object, name: str) -> float | None:
    """A declared value as a float >= 0, None if not declared; an invalid declaration is an error, not an absence."""
    if x is None:
        return None
    if isinstance(x, np.ndarray) and x.ndim == 0:
        x = x[()]
    if isinstance(x, bool) or not isinstance(x, (int, float, np.floating, np.integer)) or not math.isfinite(float(x)) \
            or float(x) < 0:
        raise InputError(f"the environment declares {name} = {x!r}: expected a finite number >= 0 (or none)")
    return float(x)


def declared_impedance(environment: object) -> WallImpedance:
    """The impedance an environment declares (module docstring).

    Looked for on it, then on the environment it wraps (its ``environment`` or ``env`` attribute, as
    :class:`~nhh_pin.control.PassiveEnvironment`), up to four levels.

    Raises
    ------
    InputError
        A declared value is not a finite number >= 0 (a NaN, negative or non-numeric stiffness or damping), or a
        declared normal is not a finite non-zero (3,): the loop makes that an "environment" fault.
    """
    env = environment
    for _ in range(4):
        k = _number(getattr(env, "stiffness", None), "stiffness")
        k_rot = _number(getattr(env, "rotational_stiffness", None), "rotational_stiffness")
        if k is not None or k_rot is not None:
            n = getattr(env, "normal", None)
            normal = None
            if n is not None:
                try:
                    a = np.asarray(n, dtype=float).reshape(-1)
                except (TypeError, ValueError) as exc:
                    raise InputError(f"the environment declares normal = {n!r}: expected (3,)") from exc
                norm = float(np.linalg.norm(a)) if a.size == 3 and np.all(np.isfinite(a)) else 0.0
                if norm == 0:
                    raise InputError(f"the environment declares normal = {n!r}: expected a finite non-zero (3,)")
                normal = a / norm
            return WallImpedance(k, _number(getattr(env, "damping", None), "damping") or 0.0, normal, k_rot,
                                 _number(getattr(env, "rotational_damping", None), "rotational_damping") or 0.0)
        env = getattr(env, "environment", getattr(env, "env", None))
        if env is None:
            break
    return WallImpedance()


class StiffnessCap:
    """The passivity cap of sampled walls at the handle's pose (module docstring), for one loop rate.

    Parameters
    ----------
    device : Device
        The device (its chain gives the tree's velocity map).
    friction : object
        The device's own viscous friction per tree joint: ``viscous`` (nv,) [N m s/rad or N s/m] (a twin's draw,
        a :class:`~nhh_pin.closed_chain.friction.JointFriction`, an identification).
    rate_hz : float
        The loop rate [Hz] (the caller's statement: the cap does not measure the loop).
    delay : int
        Cycles from the reading to the command taking effect (1 on the twin and most drives).
    refresh_distance, refresh_angle, refresh_time : float
        When ``D`` is recomputed [m, rad, s].
    n_frequencies : int
        Frequencies in (0, pi / T] of the passivity condition.
    velocity_cutoff : float or None
        The cutoff [Hz] of the loop's velocity filter, which a wall's damping acts through
        (:func:`passivity_terms`); the loop's ``SafetySettings.velocity_cutoff``, which the settings check. None: the
        backward difference alone (the 1-DoF theory's; a loop refuses it).
    """

    def __init__(self, device: Device, friction: object, rate_hz: float, delay: int = 1,
                 refresh_distance: float = 1e-3, refresh_angle: float = 0.01, refresh_time: float = 0.02,
                 n_frequencies: int = 512, velocity_cutoff: float | None = VELOCITY_CUTOFF) -> None:
        if not isinstance(device, Device):
            raise InputError(f"device: expected an nhh_pin.Device, got {type(device).__name__}")
        (b,) = friction_arrays(friction, device.model.nv, ("viscous",))
        b = b.copy()
        if isinstance(delay, bool) or not isinstance(delay, (int, np.integer)) or not 0 <= delay <= 16:
            raise InputError(f"delay: expected a whole number of cycles in [0, 16], got {delay!r}")
        if isinstance(n_frequencies, bool) or not isinstance(n_frequencies, (int, np.integer)) or n_frequencies < 16:
            raise InputError(f"n_frequencies: expected an integer >= 16, got {n_frequencies!r}")
        self.device = device
        b.flags.writeable = False
        #: viscous friction per tree joint (nv,), read-only
        self.viscous = b
        self._rate_hz = as_positive(rate_hz, "rate_hz", "Hz")
        self._delay = int(delay)
        self.refresh_distance = as_positive(refresh_distance, "refresh_distance", "m")
        self.refresh_angle = as_positive(refresh_angle, "refresh_angle", "rad")
        self.refresh_time = as_positive(refresh_time, "refresh_time", "s")
        self._velocity_cutoff = None if velocity_cutoff is None else as_positive(velocity_cutoff, "velocity_cutoff", "Hz")
        T = 1.0 / self.rate_hz
        w = np.linspace(math.pi / n_frequencies, math.pi, int(n_frequencies))
        alpha, beta = passivity_terms(w, T, self.delay, self.velocity_cutoff)
        # the condition b > K alpha + B beta, with its limit at w -> 0 (where alpha peaks: T (2 d + 1) / 2, beta -1)
        self._alpha = np.append(alpha, T * (2 * self.delay + 1) / 2)
        self._beta = np.append(beta, -1.0)
        self._state = ChainState(device.chain)

    @property
    def rate_hz(self) -> float:
        """The loop rate [Hz] the cap was made for (read-only: its frequencies are computed from it)."""
        return self._rate_hz

    @property
    def delay(self) -> int:
        """Cycles from the reading to the command taking effect (read-only)."""
        return self._delay

    @property
    def velocity_cutoff(self) -> float | None:
        """The velocity filter's cutoff [Hz] a wall's damping is rendered through (read-only).

        None: the backward difference alone.
        """
        return self._velocity_cutoff

    def __repr__(self) -> str:
        f = "backward difference" if self.velocity_cutoff is None else f"velocity filter {self.velocity_cutoff:g} Hz"
        return f"StiffnessCap({self.rate_hz:g} Hz, delay {self.delay}, {f}, on {self.device!r})"

    def damping(self, q: ArrayLike, Jt: ArrayLike | None = None) -> Array:
        """The handle damping matrix ``D`` (4, 4) at the assembled configuration ``q`` [N s/m, N m s/rad].

        ``Jt`` (4, 4): the handle Jacobian of the rendered coordinates at ``q`` (the loop's; computed if None).

        Raises
        ------
        SingularConfigurationError
            ``Jt`` singular.
        """
        q = np.asarray(q, dtype=float)
        S = self._state.update(q).velocity_map
        J = self.device.terms(q, check_closure=False, gravity=False).Jt if Jt is None else np.asarray(Jt, dtype=float)
        try:
            V = np.linalg.solve(J.T, S.T)     # (4, nv): row i the tree rates of rendered direction i
        except np.linalg.LinAlgError as exc:
            raise SingularConfigurationError("the handle Jacobian is singular here: no stiffness cap") from exc
        if not np.all(np.isfinite(V)):
            raise SingularConfigurationError("the handle Jacobian is singular here: no stiffness cap")
        return handle_damping(V, self.viscous)

    def _limit(self, b: float) -> float:
        """``K`` cap [N/m or N m/rad] at ``B = 0`` for the friction ``b``."""
        return b / float(np.max(self._alpha))

    def caps(self, D: ArrayLike, rotation: ArrayLike | None = None, normal: ArrayLike | None = None
             ) -> tuple[float, float]:
        """``(translation [N/m], torsion [N m/rad])`` stiffness caps at ``B = 0`` from the damping matrix ``D``.

        Translation: along ``normal`` (3,) base frame, with the handle's ``rotation`` (3, 3); without one the
        smallest over every direction (:func:`least_friction`).
        """
        D = np.asarray(D, dtype=float)
        return (self._limit(least_friction(D, rotation, normal)),
                self._limit(least_friction(D, None, None, torsion=True)))

    def stiffness_limit(self, viscous: float, damping: float = 0.0) -> float:
        """The largest passive stiffness [N/m, or N m/rad] of a wall of ``damping`` B [N s/m, or N m s/rad].

        On a direction of least friction ``viscous`` b (:func:`largest_passive_stiffness` on the cap's frequencies).

        At ``B = 0`` it is ``b / (T (2 d + 1) / 2)``, the cap :meth:`caps` gives.
        """
        return largest_passive_stiffness(float(viscous), float(damping), self._alpha, self._beta)

    def _scale(self, b: float, k: float | None, c: float) -> float:
        if k is None:
            return 1.0
        worst = float(np.max(k * self._alpha + c * self._beta))
        return 1.0 if worst <= b else max(b, 0.0) / worst

    def factor(self, impedance: WallImpedance, D: ArrayLike, rotation: ArrayLike) -> float:
        """The factor in [0, 1] the environment's wrench is scaled by (module docstring), from ``D`` (4, 4)."""
        D = np.asarray(D, dtype=float)
        s = self._scale(least_friction(D, rotation, impedance.normal), impedance.stiffness, impedance.damping)
        return min(s, self._scale(least_friction(D, None, None, torsion=True), impedance.rotational_stiffness,
                                  impedance.rotational_damping))
