"""Inertia compensation at the handle: the wrench that pays a part of the device's own inertia along the motion.

The motors' torques ``tau_a = fraction M_a a_hat`` [N m x 3, N], with ``M_a = S^T M S`` the model's inertia in
actuated coordinates (rotor inertia included, :meth:`~nhh_pin.closed_chain.ClosedChainDynamics.actuated_inertia`)
and ``a_hat`` the estimated motor accelerations [rad/s^2 x 3, m/s^2]: the backward difference of the loop's
filtered motor rates (``HandleState.qa_dot``) through a first-order low-pass of ``cutoff`` [Hz]. They are rendered
as the handle wrench whose motor torques are exactly those, ``f = Jt^-T tau_a`` in the rendered coordinates
(handle-frame lateral x, y, shaft; torsion about the shaft), put in the base frame at the handle centre, so that the
loop's safety layer, fade and renderer apply to it as to any environment (as
:class:`~nhh_pin.control.FrictionCompensation` does for the friction). The hand then feels, at low frequencies,
``1 - fraction`` of the device's inertia; the velocity-product terms are not paid.

**Stability.** It is positive feedback on the acceleration. Where the model is the plant, the estimate's transfer to
the true acceleration, ``H`` (the backward difference of the loop's filtered, delayed rates through the low-pass),
has ``|H| <= 1`` at every frequency (the backward difference of a sampled rate, ``(1 - z^-1) / T``, has the gain of
``sin(w T / 2) / (w T / 2) <= 1`` against the derivative; the filters and the delay have gains <= 1), and a released
handle's loop gain in the metric of ``M_a`` is ``fraction H M_a s (M_a s + B)^-1``, at most ``fraction``. But the
motors pay ``fraction M_model a_hat`` on a plant of inertia ``M_plant`` through torque constants ``k`` times the
nominal ones: the condition is ``fraction k lambda_max(M_model, M_plant) < 1``, and the realistic twin's draws put
``1 / lambda_max`` at 0.91-1.03 over ten seeds (an independent review's measurement). A firm hand's spring adds a
resonance where the gain is ``fraction |H| sqrt(k_h m) / b`` (``m`` the mass felt, ``b`` the hand's and device's
damping): at ``fraction`` 1, 0.75 laterally and 1.1-1.2 axially (0.66-0.75 kg) for the transparency study's hand
(3000 N/m, 40 N s/m). Hence ``fraction`` at most :data:`MAX_FRACTION` (0.8). The two factors multiply: with
``|H| = 1`` the worst twin and that hand give ``0.8 x 1.2 x 1.046 / 0.91 = 1.10``, below 1 (0.97) only with the
estimate's gain at the resonance (``|H|`` ~0.88 at 10.7 Hz) counted; a stiffer, less damped hand has no such margin
(the Z-width study's, 3e4 N/m and 30 N s/m, ~1.9 at 0.8): the released-handle tests are evidence, not a proof.

**It makes the device active.** Positive acceleration feedback through a lag is a negative damping: through the
low-pass alone ``fraction M omega_c omega^2 / (omega_c^2 + omega^2)``, rising towards ``fraction M omega_c``; with
the loop's rate filter, delay and hold an independent review's discrete model peaks at 67-76 N s/m per unit of
``fraction`` axially (M 0.66-0.75 kg) at 34-42 Hz, so 34-38 N s/m at 0.5 and 54-61 N s/m at 0.8, more than the
transparency study's hand damping (40 N s/m); the review measured the frictionless twin giving a stiff hand
4.3 mW at 8 Hz and 1 mm with half the inertia paid. The :class:`~nhh_pin.control.StiffnessCap` counts on the
device's friction, which this more than cancels: an environment that declares a stiffness or a rotational
stiffness (:func:`~nhh_pin.control.declared_impedance`), at any depth of its ``environment`` / ``env`` chain, is
refused at construction and at every call (an :class:`~nhh_pin.errors.InputError`, which the loop makes an
"environment" fault). It is for free space; an environment that declares nothing, or a container that keeps its
parts elsewhere (a sum of environments), is not looked into: the caller's responsibility.

**The noise**: the second difference of quantised encoders (one translation count at 1 kHz is 6.8 mm/s of rate
before the loop's filter) is amplified by ``M_a``; the ``cutoff`` trades that buzz against the lag, and
``max_force`` / ``max_moment`` bound what the compensation alone may command. The compensation fades out between
``fade_speed`` and twice it, like the friction compensation's. The estimate restarts at zero after a step longer
than ``max_gap`` (default 5 ms, the loop's default ``stale_timeout``: every step the loop's rate filter spans, this
spans; above it the loop faults and restarts its rates) or a step back in time, or when it is not finite; a second
call in the same cycle (the same time stamp) reuses it.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..closed_chain import ChainState
from ..errors import InputError
from ..model import Device
from ..model.handle import handle_terms
from ..validation import as_positive, as_scalar, as_vector
from .environments import Environment, HandleState
from .friction_compensation import FADE_RATE, FADE_SPEED, base_frame_wrench, rendered_force, speed_fade

__all__ = ["MAX_FRACTION", "InertiaCompensation"]

Vector = NDArray[np.float64]

#: Default low-pass of the acceleration estimate [Hz].
CUTOFF = 20.0
#: Default bounds of the compensation's own wrench: force [N], moment about the shaft [N m].
MAX_FORCE = 2.0
MAX_MOMENT = 0.05
#: The default longest time step [s] the estimate spans (above it, or back in time, it restarts at zero): the
#: loop's default ``stale_timeout``.
MAX_GAP = 5e-3
#: The largest part of the inertia accepted (module docstring: the model's error and a firm hand).
MAX_FRACTION = 0.8


def _refuse_walls(environment: object) -> None:
    """:class:`InputError` if anything along ``environment``'s ``environment`` / ``env`` chain declares a stiffness."""
    env, seen = environment, set()
    while env is not None and id(env) not in seen:
        seen.add(id(env))
        if getattr(env, "stiffness", None) is not None or getattr(env, "rotational_stiffness", None) is not None:
            raise InputError(f"environment: {env!r} declares a stiffness (a wall): the inertia compensation makes the "
                             f"device active, and the stiffness cap's passivity would not hold; it is for free space")
        env = getattr(env, "environment", getattr(env, "env", None))


class InertiaCompensation:
    """An environment plus the wrench that pays ``fraction`` of the model's inertia (module docstring).

    Parameters
    ----------
    device : Device
        The controller's model (its inertia ``M_a``, its terms ``Jt``).
    environment : Environment, optional
        What else is rendered (None: free space); one that declares a stiffness (a wall) is refused (module
        docstring).
    fraction : float
        In ``[0, MAX_FRACTION]`` (0.8): the part of the inertia compensated.
    cutoff : float
        [Hz]: the low-pass of the acceleration estimate.
    max_force, max_moment : float
        [N], [N m]: the compensation's own force and moment about the shaft are scaled down together to stay
        within them.
    fade_speed : float
        [m/s]: the compensation fades linearly from full at this handle speed to none at twice it.
    fade_rate : float
        [rad/s]: likewise with the handle's rate about the shaft.
    max_gap : float
        [s]: the longest time step the estimate spans (module docstring).
    """

    def __init__(self, device: Device, environment: Environment | None = None, fraction: float = 0.5,
                 cutoff: float = CUTOFF, max_force: float = MAX_FORCE, max_moment: float = MAX_MOMENT,
                 fade_speed: float = FADE_SPEED, fade_rate: float = FADE_RATE, max_gap: float = MAX_GAP) -> None:
        if not isinstance(device, Device):
            raise InputError(f"device: expected an nhh_pin.Device, got {type(device).__name__}")
        if isinstance(fraction, bool) or not isinstance(fraction, (int, float)) or not 0.0 <= fraction <= MAX_FRACTION:
            raise InputError(f"fraction: expected a number in [0, {MAX_FRACTION:g}] (the margin for the model's inertia "
                             f"error and a firm hand: module docstring), got {fraction!r}")
        if environment is not None and not callable(getattr(environment, "wrench", None)):
            raise InputError(f"environment: expected an Environment (a wrench(state) method) or None, got {environment!r}")
        _refuse_walls(environment)
        self.device = device
        self.environment = environment
        self.fraction = float(fraction)
        self.cutoff = as_positive(cutoff, "cutoff", "Hz")
        self.max_force = as_positive(max_force, "max_force", "N")
        self.max_moment = as_positive(max_moment, "max_moment", "N m")
        self.fade_speed = as_positive(fade_speed, "fade_speed", "m/s")
        self.fade_rate = as_positive(fade_rate, "fade_rate", "rad/s")
        self.max_gap = as_positive(max_gap, "max_gap", "s")
        self._state = ChainState(device.chain)
        self.reset()

    def __repr__(self) -> str:
        return f"InertiaCompensation({self.fraction:g} of the model, {self.cutoff:g} Hz, on {self.environment!r})"

    def reset(self) -> None:
        """Forget the acceleration estimate (the next call starts it again at zero)."""
        self._t: float | None = None
        self._rate = np.zeros(4)
        self._acceleration = np.zeros(4)

    @property
    def acceleration(self) -> Vector:
        """The current estimate of the motor accelerations (4,) [rad/s^2 x 3, m/s^2] (a copy)."""
        return self._acceleration.copy()

    def _estimate(self, t: float, qa_dot: Vector) -> Vector:
        if self._t is not None and t == self._t:   # the same cycle again: the same estimate
            return self._acceleration
        dt = t - self._t if self._t is not None else 0.0
        if self._t is None or not 0.0 < dt <= self.max_gap:
            self._acceleration = np.zeros(4)
        else:
            gain = 1.0 - math.exp(-2.0 * math.pi * self.cutoff * dt)
            with np.errstate(over="ignore", invalid="ignore"):   # checked below
                self._acceleration = self._acceleration + gain * ((qa_dot - self._rate) / dt - self._acceleration)
            if not np.all(np.isfinite(self._acceleration)):   # a step of round-off size: start again
                self._acceleration = np.zeros(4)
        self._t, self._rate = t, qa_dot.copy()
        return self._acceleration

    def compensation(self, t: float, q: ArrayLike, qa_dot: ArrayLike) -> Vector:
        """The compensating wrench (6,) [N, N m] (base frame, at the handle centre) for the cycle at ``t`` [s].

        Updates the acceleration estimate with the motor rates ``qa_dot`` (4,) [rad/s x 3, m/s] (once per time
        stamp: a second call at the same ``t`` reuses it), then ``fraction M_a a_hat`` as a handle wrench, times the
        speed fade, bounded by :attr:`max_force` and :attr:`max_moment`.

        Raises
        ------
        InputError
            ``t`` not finite, ``q`` or ``qa_dot`` not finite or of the wrong size.
        SingularConfigurationError
            The handle Jacobian ``Jt`` is singular at ``q``.
        """
        t = as_scalar(t, "t [s]")
        q = as_vector(q, self.device.model.nq, "q")
        qa_dot = as_vector(qa_dot, 4, "qa_dot [rad/s x 3, m/s]")
        a = self._estimate(t, qa_dot)
        if self.fraction == 0.0 or not np.any(a):
            return np.zeros(6)
        state = self._state.update(q)   # one kinematics pass for the terms and the velocity map
        terms = handle_terms(state, self.device.handle_frame, gravity=False)
        S = state.velocity_map
        tau_a = S.T @ (self.device.dynamics.mass_matrix(q) @ (S @ a))
        f = rendered_force(terms.Jt, tau_a, "inertia compensation")
        fade = speed_fade(terms.Jt, qa_dot, self.fade_speed, self.fade_rate)
        f = self.fraction * fade * f
        scale = min(1.0, self.max_force / max(float(np.linalg.norm(f[:3])), 1e-300),
                    self.max_moment / max(abs(float(f[3])), 1e-300))
        return base_frame_wrench(terms.placement.rotation, scale * f)

    def wrench(self, state: HandleState) -> Vector:
        """The environment's wrench plus :meth:`compensation` at ``state`` (6,) [N, N m].

        Raises
        ------
        InputError
            The environment (replaced, or changed inside, since the construction) declares a stiffness.
        """
        _refuse_walls(self.environment)
        F = self.compensation(state.t, state.q, state.qa_dot)
        if self.environment is not None:
            F = F + np.asarray(self.environment.wrench(state), dtype=float).reshape(6)
        return F
