"""The passivity boundary of a wall on the full twin, found by bisection on its stiffness.

:func:`~nhh_pin.analysis.zwidth.twin_port.twin_port_energy` tells whether one wall (``factor`` times the stiffness
cap at a pose, along a normal) absorbs the energy of a hand's motion (passive) or gives some back (active).
:func:`passivity_boundary` bisects ``factor`` between a passive ``low`` and an active ``high`` wall for ``steps``
steps, at one pose, direction and loop rate: the boundary lies in the bracket it returns, in units of the cap (1:
the cap's own prediction, from the 1-DoF theory of a sampled wall with the device's viscous friction).

**One motion for every run**: the amplitude and the preload are those the highest wall allows (the preload a quarter
of the penetration at :data:`~nhh_pin.analysis.zwidth.twin_port.FORCE_SHARE` of the force limit, at most 1 mm, the
force limit the least of the loop's ``max_force`` and what the motors deliver along the normal at the pose beyond the
gravity compensation; the amplitude :func:`~nhh_pin.analysis.zwidth.twin_port.default_amplitude` with that preload),
and the hand is :data:`HAND_RATIO` times as stiff as the highest wall (at least the study's 3e4 N/m) so that it
imposes the motion: a softer hand leaves the handle only ``k_h / (k_h + K)`` of it (with this one the handle
follows 0.95-0.98 of it between the ends). The factor is then nearly the only change from run to run.

**A verdict** is the sign of the energy summed over the periods the loop rendered throughout, and it is given only
where the run says something (:func:`verdict`): no verdict if fewer than two periods were rendered throughout (or
one's energy is not finite), if the wall's force reached the force limit (a clipped or saturated wall is a constant
force and reads as passive), if the handle left the wall, or if the sum is within :data:`RESOLUTION` standard errors
of zero (the periods' energies scatter with the encoders' counts and the drives' noise: a sum that small is a coin
flip; with four periods, three degrees of freedom, two standard errors are about an 86 % two-sided test, and the
periods' energies are anticorrelated, lag-1 about -0.36 in the study's runs, as a stored energy that telescopes makes
them, so the rule is conservative). The endpoints are run first: if ``low`` is not passive or ``high`` not active the
boundary is outside the bracket or unresolved there, and the result says so (``bracketed`` False). A bisection step
without a verdict stops it (``complete`` False) with the bracket it had: its width is then what the noise lets the
experiment resolve.

**A damped wall** (``damping_ratio`` > 0: ``B`` that times the least friction ``b`` along the normal). The loop
renders its damping through its velocity filter (100 Hz by default), and the cap of a damped wall,
:meth:`StiffnessCap.stiffness_limit <nhh_pin.control.StiffnessCap.stiffness_limit>`, is its passivity condition at
every frequency with that filter (:func:`~nhh_pin.control.stiffness.passivity_terms`). At ``B = b/4`` that condition
binds at 100-222 Hz (1-4 kHz), not as the frequency tends to zero, so the motion runs at the frequency where it binds
(:func:`binding_frequency`, a whole number of cycles per period), and the factor is in units of the damped cap. There
the hand must also impose the motion on the device's inertia: it is :data:`HAND_RATIO` times stiffer than the
device's largest translational apparent mass times ``omega^2`` (about the shaft likewise), and the motion's amplitude
keeps the handle below :data:`DAMPED_SPEED` and the lowest wall's push :data:`PUSH_MARGIN` times above the damper's
largest pull (the wall never pulls: a release is not the linear wall). The motion starts at once (a still handle
pushed for 30 ms is the frozen-encoder rule's fault) and runs :data:`LEAD_IN` before the 40 measured periods. The
energy judged is the balance (:class:`~nhh_pin.analysis.zwidth.twin_port.TwinPortEnergy`: at these frequencies the
port's work carries the integrator's share, 20-100 times the friction's). :attr:`PassivityBoundary.theory` is the
sinusoid's boundary at the run's frequency with the filter, :attr:`PassivityBoundary.backward_difference` without it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ...control import SafetySettings, StiffnessCap
from ...control.stiffness import passivity_terms
from ...errors import InputError
from ...hardware.twin_errors import TwinErrors
from ...model import Device
from ...validation import as_positive, as_vector
from .twin_port import (
    DIRECTIONS,
    FORCE_SHARE,
    HAND_ROTATIONAL_STIFFNESS,
    HAND_STIFFNESS,
    TwinPortEnergy,
    WallMotion,
    default_amplitude,
    sinusoid_terms,
    twin_port_energy,
    wall_cap,
    wall_motion,
)

__all__ = ["HAND_RATIO", "RESOLUTION", "PassivityBoundary", "binding_frequency", "passivity_boundary",
           "sinusoid_boundary", "verdict"]

#: The largest preload [m] (less where a stiff wall needs it).
PRELOAD = 1e-3
#: The hand's stiffness over the highest wall's (the handle then moves ~0.95 of the hand's motion).
HAND_RATIO = 20.0
#: A sum of the periods' energies within this many standard errors of zero has no verdict.
RESOLUTION = 2.0
#: A damped wall's motion: its peak speed [m/s] at the handle, and the wall's least push over the damper's
#: largest pull (the wall never pulls: a push that reaches zero is a release, not the linear wall).
DAMPED_SPEED, PUSH_MARGIN = 0.25, 3.0
#: [s] of a damped wall's motion run before the measured periods (the start's transient dies out in them).
LEAD_IN = 0.3


def binding_frequency(cap: StiffnessCap, viscous: float, damping: float) -> float:
    """[Hz] where the passivity condition of a wall of ``damping`` B [N s/m] on friction ``viscous`` b [N s/m] binds.

    The frequency of the smallest ``(b - B beta) / alpha`` (the condition of :meth:`StiffnessCap.stiffness_limit
    <nhh_pin.control.StiffnessCap.stiffness_limit>`, on 4096 frequencies in ``(0, pi / T]``), rounded to a whole number
    (>= 4) of the loop's cycles per period; 0 where the condition binds as the frequency tends to 0 (at ``B = 0``, and
    with the loop's 100 Hz filter and one cycle of delay up to ``B`` about 0.06 ``b``; 31-90 Hz at 0.07-0.2 ``b``,
    100 Hz at 0.25 ``b`` and 1 kHz).
    """
    if damping == 0:
        return 0.0
    n = 4096
    theta = np.linspace(math.pi / n, math.pi, n)
    T = 1.0 / cap.rate_hz
    alpha, beta = passivity_terms(theta, T, cap.delay, cap.velocity_cutoff)
    ratio = np.where(alpha > 0, (viscous - damping * beta) / np.where(alpha > 0, alpha, 1.0), math.inf)
    at = int(np.argmin(ratio))
    if at == 0 or ratio[at] >= (viscous + damping) / (T * (2 * cap.delay + 1) / 2):   # no lower than its limit at 0
        return 0.0
    cycles = max(4, int(round(2.0 * math.pi / float(theta[at]))))
    return cap.rate_hz / cycles


def sinusoid_boundary(cap: StiffnessCap, viscous: float, damping: float, frequency: float,
                      velocity_cutoff: float | None | str = "cap") -> float:
    """The stiffness [N/m] at which a sinusoid at ``frequency`` [Hz] puts no energy into the wall and friction.

    ``(b / c - B beta) / alpha`` at ``theta = 2 pi f T``, ``c = 2 (1 - cos theta) / theta^2`` (the sinusoid's share,
    :func:`~nhh_pin.control.stiffness.passivity_terms`); ``viscous`` b and ``damping`` B [N s/m]; the velocity
    filter's ``velocity_cutoff`` [Hz] (``"cap"``: the cap's; None: the backward difference, the 1-DoF theory's).
    """
    cutoff = cap.velocity_cutoff if velocity_cutoff == "cap" else velocity_cutoff
    alpha, beta, c = sinusoid_terms(cap, frequency, None if cutoff is None else float(cutoff))
    return (viscous / c - damping * beta) / alpha


def verdict(run: TwinPortEnergy, max_force: float) -> tuple[bool | None, str]:
    """``(passive, why)`` of one run: True passive, False active, None no verdict, and the reason (module docstring).

    ``max_force`` [N]: the force limit of the run (the loop's cap, or the motors' along the normal if less). A verdict
    needs at least two periods rendered throughout (their scatter is the noise the sum is judged against), every
    one's energy finite.
    """
    clean = run.per_period[~run.interrupted]
    if clean.size < 2:
        return None, f"{clean.size} period(s) rendered throughout: fewer than two"
    if not np.all(np.isfinite(clean)):
        return None, "a period's energy is not finite"
    if not run.peak_force < max_force:
        return None, (f"the wall's force reached the limit or is unknown ({run.peak_force:.3g}, limit {max_force:g}; "
                      f"N, or N m about the shaft)")
    if not run.depth > 0:
        return None, "the handle left the wall"
    total = float(np.sum(clean))
    error = float(np.std(clean, ddof=1)) * math.sqrt(clean.size)   # the sum's standard error
    if abs(total) <= RESOLUTION * error:
        return None, f"unresolved: {total * 1e6:+.2f} uJ within {RESOLUTION:g} x {error * 1e6:.2f} uJ"
    return total > 0, "passive" if total > 0 else "active"


@dataclass(frozen=True)
class PassivityBoundary:
    """A bisection's result (module docstring).

    ``low``, ``high``: the bracket, in units of the cap (the last passive and the first active factor);
    ``cap`` [N/m]: the cap of the wall along ``direction`` at the pose and rate; ``amplitude`` [m or rad],
    ``preload`` [m], ``hand_stiffness`` [N/m]: the motion every run kept; ``force_limit`` [N]: the least of the loop's
    ``max_force`` and what the motors deliver along the normal at the pose (their peak efforts less the gravity
    compensation), which the motion keeps the wall below; ``runs``: ``(factor, run, why)`` in the
    order run (``why``: :func:`verdict`'s reason); ``bracketed``: the endpoints were passive and active;
    ``complete``: every run had a verdict. ``damping`` [N s/m]: the wall's B (``cap`` is then the damped wall's,
    through the loop's velocity filter); ``frequency`` [Hz]: the motion's; ``theory``: the sinusoid's boundary
    (:func:`sinusoid_boundary`) in units of the cap, and ``backward_difference`` the same with the velocity taken by
    the backward difference alone (what the cap would be without the filter); ``measure``: the energy judged
    (:class:`~nhh_pin.analysis.zwidth.twin_port.TwinPortEnergy`); ``hand_rotational_stiffness`` [N m/rad]: the hand's
    about the shaft (20 times the highest wall for a ``"torsion"`` wall, whose ``cap`` is in N m/rad and
    ``force_limit`` in N m).
    """

    direction: str
    rate_hz: float
    low: float
    high: float
    cap: float
    amplitude: float
    preload: float
    hand_stiffness: float
    force_limit: float
    runs: tuple[tuple[float, TwinPortEnergy, str], ...]
    bracketed: bool
    complete: bool
    damping: float = 0.0
    frequency: float = 2.0
    theory: float = math.nan
    backward_difference: float = math.nan
    measure: str = "port"
    hand_rotational_stiffness: float = HAND_ROTATIONAL_STIFFNESS

    @property
    def boundary(self) -> float:
        """The bracket's middle, in units of the cap (NaN unless bracketed)."""
        return 0.5 * (self.low + self.high) if self.bracketed else math.nan

    @property
    def interpolated(self) -> float:
        """Where the line through the bracket ends' energies per rendered period crosses zero, in units of the cap.

        NaN unless bracketed. The linear theory's energy is linear in the stiffness (``(1 - factor) pi b omega A^2``
        per period), so this is a finer estimate than :attr:`boundary`, within the bracket by construction (the
        ends' mean energies per period: the two runs may have rendered different numbers of periods).
        """
        if not self.bracketed:
            return math.nan
        mean = {f: float(np.mean(r.per_period[~r.interrupted])) for f, r, _ in self.runs}   # per rendered period
        e0, e1 = mean[self.low], mean[self.high]
        return self.low + (self.high - self.low) * e0 / (e0 - e1)


def _damped_motion(wall: WallMotion, damping: float, frequency: float, low: float, high: float, limit: float,
                   reference: float) -> tuple[float, float]:
    """``(amplitude [m or rad], preload [m])`` of a damped wall's motion at ``frequency`` [Hz].

    The handle's peak speed :data:`DAMPED_SPEED`, the lowest wall's push at least :data:`PUSH_MARGIN` times the
    damper's largest pull (``K_low p >= margin B omega x``, ``x`` the normal amplitude), the highest wall's force at
    its deepest ``K_high (2.5 x + p)`` within :data:`~nhh_pin.analysis.zwidth.twin_port.FORCE_SHARE` of ``limit``.
    """
    omega = 2.0 * math.pi * frequency
    reach = abs(float(wall.normal @ wall.motion))
    kappa = PUSH_MARGIN * damping * omega / (low * reference)   # preload per unit of the normal amplitude
    x = min(FORCE_SHARE * limit / (high * reference * (2.5 + kappa)),
            DAMPED_SPEED * reach / (omega * max(float(np.linalg.norm(wall.motion[:3])), 1e-9)))
    return x / reach, kappa * x


def passivity_boundary(device: Device, q: ArrayLike, direction: str = "least damped", rate_hz: float = 1000.0,
                       seed: int = 11, low: float = 0.7, high: float = 1.5, steps: int = 4,
                       errors: TwinErrors | None = None, frequency: float | None = None, periods: int | None = None,
                       max_force: float | None = None, substeps: int = 4, damping_ratio: float = 0.0,
                       max_torque: float | None = None) -> PassivityBoundary:
    """Bisect the wall's stiffness between ``low`` and ``high`` times the cap (module docstring).

    ``direction``: a key of :data:`~nhh_pin.analysis.zwidth.twin_port.DIRECTIONS` (the wall's outward normal,
    handle frame); the twin ``seed`` with ``errors`` (default: the realistic twin without its Coulomb friction); the
    loop at ``rate_hz``; the motion at ``frequency`` [Hz] (None: 2 Hz, or for a damped wall
    :func:`binding_frequency`), ``periods`` measured (None: 4, or 40 for a damped wall); ``max_force`` [N]: the loop's
    force cap (None: the default of :class:`~nhh_pin.control.SafetySettings`, 10 N; an axial wall needs more, docs);
    ``max_torque`` [N m]: its torque cap, which a ``"torsion"`` wall is kept below (None: the default, 0.2 N m; the
    torsion cap needs more, docs), the stiffness then in N m/rad and the force limit in N m;
    ``substeps``: the twin's integration sub-steps per cycle; ``damping_ratio``: the wall's damping B over the least
    friction b along its normal (module docstring: the factor is then in units of the damped wall's cap, and where
    the condition binds at a frequency the energy judged is the balance).

    Raises
    ------
    InputError
        An unknown direction; a damped ``"torsion"`` wall; ``low`` not below ``high``; ``steps`` not a whole number
        in [0, 20]; a damping for which no stiffness is passive; a bad argument of
        :func:`~nhh_pin.analysis.zwidth.twin_port.twin_port_energy`.
    """
    if not isinstance(direction, str) or direction not in DIRECTIONS:
        raise InputError(f"direction: expected one of {sorted(DIRECTIONS)}, got {direction!r}")
    low, high = as_positive(low, "low", "x the cap"), as_positive(high, "high", "x the cap")
    if not low < high:
        raise InputError(f"low, high: expected low < high, got {low:g}, {high:g}")
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or not 0 <= steps <= 20:
        raise InputError(f"steps: expected a whole number in [0, 20], got {steps!r}")
    if isinstance(damping_ratio, (int, float)) and not isinstance(damping_ratio, bool) and damping_ratio > 10:
        raise InputError(f"damping_ratio: expected a number in [0, 10], got {damping_ratio!r}")
    rate_hz = as_positive(rate_hz, "rate_hz", "Hz")
    q = as_vector(q, device.model.nq, "q")
    errors = TwinErrors().without_coulomb() if errors is None else errors
    normal = DIRECTIONS[direction]
    if isinstance(normal, str) and isinstance(damping_ratio, (int, float)) and damping_ratio > 0:
        raise InputError("a damped torsion wall is not bisected here: its fast motion's bounds are for translations "
                         "(damping_ratio 0 with direction 'torsion')")
    cap = StiffnessCap(device, errors.draw(device, seed), rate_hz)
    wall = wall_motion(cap, q, normal)
    damping, reference = wall_cap(cap, wall, damping_ratio)
    bind = binding_frequency(cap, wall.normal_friction, damping)
    fast = bind > 0   # the condition binds at a frequency, not as it tends to 0: a fast motion, the balance judged
    if frequency is None:
        frequency = bind if fast else 2.0
    frequency = as_positive(frequency, "frequency", "Hz")
    periods = (40 if fast else 4) if periods is None else periods
    # the motion the highest wall allows, kept for every run
    max_force = SafetySettings().max_force if max_force is None else as_positive(max_force, "max_force", "N")
    max_torque = SafetySettings().max_torque if max_torque is None else as_positive(max_torque, "max_torque", "N m")
    torsion = isinstance(normal, str)
    # what the motors deliver along the normal here beyond the gravity compensation they also pay (the wall only
    # pushes, along +normal): a force beyond it saturates them, a clip like max_force's
    terms = device.terms(q, check_closure=False, gravity=True)
    per_newton = terms.Jt.T @ wall.normal   # joint efforts [N m x 3, N] per N of the wall
    room = device.transmission.peak_joint_efforts - np.sign(per_newton) * terms.tau_g
    capacity = float(np.min(np.where(per_newton != 0, np.maximum(room, 0.0) / np.maximum(np.abs(per_newton), 1e-300),
                                     math.inf)))
    limit = min(max_torque if torsion else max_force, capacity)
    omega = 2.0 * math.pi * frequency
    if torsion:   # the hand stiff about the shaft
        hand, hand_rot = HAND_STIFFNESS, max(HAND_ROTATIONAL_STIFFNESS, HAND_RATIO * high * reference)
    else:
        hand, hand_rot = max(HAND_STIFFNESS, HAND_RATIO * high * reference), HAND_ROTATIONAL_STIFFNESS
    if not fast:
        preload = min(PRELOAD, 0.25 * FORCE_SHARE * limit / (high * reference))
        amplitude = default_amplitude(wall, high * reference, frequency, preload, limit)
        measure, settle, lead = "port", 0.3, 0
    else:   # at the binding frequency the hand must also impose the motion on the device's inertia
        amplitude, preload = _damped_motion(wall, damping, frequency, low, high, limit, reference)
        inertia = device.apparent_inertia(q)
        hand = max(hand, HAND_RATIO * omega ** 2 * float(np.linalg.eigvalsh(inertia[:3, :3])[-1]))
        hand_rot = max(hand_rot, HAND_RATIO * omega ** 2 * float(inertia[3, 3]))
        # the motion starts before the frozen-encoder rule (30 ms of a still handle pushed) takes the wall away
        measure, settle, lead = "balance", 0.02, int(math.ceil(LEAD_IN * frequency))
    runs: list[tuple[float, TwinPortEnergy, str]] = []

    def judge(factor: float) -> bool | None:
        r = twin_port_energy(device, q, factor, errors, seed, amplitude, frequency, periods, settle, rate_hz=rate_hz,
                             normal=normal, preload=preload, max_force=max_force, substeps=substeps,
                             hand_stiffness=hand, damping_ratio=float(damping_ratio),
                             hand_rotational_stiffness=hand_rot, measure=measure, lead_in=lead,
                             max_torque=max_torque)
        passive, why = verdict(r, limit)
        runs.append((factor, r, why))
        return passive

    lo, hi = judge(low), judge(high)
    bracketed, complete = lo is True and hi is False, lo is not None and hi is not None
    a, b = low, high
    if bracketed:
        for _ in range(steps):
            mid = 0.5 * (a + b)
            v = judge(mid)
            if v is None:
                complete = False
                break
            a, b = (mid, b) if v else (a, mid)
    b_n = wall.normal_friction
    return PassivityBoundary(direction, rate_hz, a, b, reference, amplitude, preload, hand, limit, tuple(runs),
                             bracketed, complete, damping, frequency,
                             sinusoid_boundary(cap, b_n, damping, frequency) / reference,
                             sinusoid_boundary(cap, b_n, damping, frequency, None) / reference, measure, hand_rot)
