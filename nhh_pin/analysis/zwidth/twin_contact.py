"""The stability of a held contact on the full twin, against the exact z-domain analysis of its linearisation.

The 1-DoF stability analysis (:mod:`~nhh_pin.analysis.zwidth.theory`) reduces the device to one direction with the
other three held. Here the whole realistic twin (:class:`~nhh_pin.hardware.SimulatedDevice`: the drawn inertias,
viscous friction, torque constants, encoder counts, current noise, DAC quantum and cycle of delay; with or without
its Coulomb friction) runs behind the haptic loop as deployed, rendering an undamped wall, and a hand holds the
handle pressed into it.

**The experiment** (:func:`twin_contact`). At a pose ``q`` (handle at ``p0``, orientation ``R0``) the wall's normal
is a handle-frame direction ``u`` (lateral x, y, axial; or the torsion, a :class:`~nhh_pin.control.TorsionWall`
about the shaft), its stiffness ``K``. The hand (:class:`~nhh_pin.hardware.Hand`, massless: a grip's spring ``k_h``
and damping ``b_h`` in translation, ``k_h l^2`` and ``b_h l^2`` about the shaft at the lever ``l`` = :data:`LEVER`,
:meth:`Grip.range <nhh_pin.analysis.zwidth.one_dof.Grip.range>`)
aims so that it pushes the handle into the wall with :data:`PRESS` at the contact's equilibrium, which lies
``delta = DEVIATION / K`` beyond the start's normal coordinate (about the shaft :data:`TORSION_PRESS` and
:data:`TORSION_DEVIATION`, the loop's torque cap raised to :data:`TORSION_MAX_TORQUE`). The device is held still
(``held_until``) while the loop ramps the wall in, then released: the contact starts ``delta`` off its equilibrium.
Its normal coordinate ``s`` (``u . R0^T (p - p0)``, or the angle) is recorded every cycle over :data:`PERIODS`
periods of the contact's mode (at least :data:`MIN_DURATION`). **The verdict**: the contact is unstable if the
handle left the wall in the run's second half (it chatters), or if the deviation's envelope (``max |s - s_eq|``
over a quarter of the run, ``s_eq`` the mean of the last quarter) grew from the second quarter to the last and is
still above :data:`FLOOR` of ``delta`` (twice what the current noise leaves), or if the loop left a cycle unrendered
(a fault: the wall dropped); else it settles. The loop's "pushed but still"
rule is lifted (``frozen_force`` 1e3 N): a settled contact is a still handle pushed, which that rule cannot tell from
a dead encoder (:class:`~nhh_pin.control.SafetySettings`; its documented remedy, the measured static friction, does
not exist on a twin without Coulomb friction).

**Where it starts** (:func:`contact_boundary`). The gravity compensation's error and the torque constants' move the
other directions, which only the hand holds: with the fingers' grip about the shaft (0.01 N m/rad) the handle
turned 0.23 rad in 8 s, and the contact's limit changed with it, within a run. So the contact is first held for
:data:`SETTLE` at half its limit, and the configuration it comes to is where every run of the bisection starts
and where the theory is linearised.

**The theory** (:func:`contact_model`, :func:`contact_limit`): the same twin linearised at ``q`` in the rendered
coordinates (handle frame: lateral x, y, axial [m], torsion [rad]), ``Lambda x'' + (D + C_h) x' + K_h x = g f``:

* ``Lambda = Jt^-T S^T M_plant S Jt^-1``, the plant's apparent inertia (the twin's drawn inertias, rotor inertia
  included), ``D`` the twin's viscous friction seen at the handle
  (:meth:`StiffnessCap.damping <nhh_pin.control.StiffnessCap.damping>`), ``K_h``, ``C_h`` the hand's (diagonal);
* ``g = Jt^-T (k * Jt^T u)`` (elementwise ``*``): the wall's command ``f`` along ``u`` becomes motor torques
  through ``Jt^T`` (the controller's model) and the plant's torque constants, ``k`` the twin's factors on the
  model's;
* the wall ``f_k = -K u . x_k``, read at each sample, held over the next, one cycle late (the twin's delay).

Under the zero-order hold the loop's state matrix is exact for that linear system, and the limit is the largest
``K`` with every eigenvalue inside the unit circle. With ``substeps`` the plant is discretised as the twin
integrates it instead (semi-implicit Euler, first order: it overstates the hold's limit by ~9 % at 4 sub-steps per
cycle and halves that with each halving of the sub-step), which is what the simulation must match. Left out: the
gravity compensation's error (a constant force and a stiffness of order ``m g / L`` ~ 10 N/m), the preload's
geometric stiffness, the encoders' quantisation and the current noise. The 1-DoF reduction along ``u`` (the other
directions held still, its mass ``u^T Lambda u``, with the model's mass) is :func:`one_dof_limit`, for comparison.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from ...control import HapticLoop, SafetySettings, StiffnessCap, TorsionWall, VirtualWall
from ...errors import ConvergenceError, InputError
from ...hardware import DeployedLoop, Hand, SimulatedDevice
from ...hardware.twin_errors import TwinErrors
from ...model import Device
from ...validation import as_positive, as_vector
from .boundaries import bisect_limit
from .one_dof import Grip, SampledWall
from .reduction import reduce_along
from .theory import z_domain_stiffness_limit

__all__ = ["ContactBoundary", "ContactModel", "ContactRun", "DIRECTIONS", "GRIPS", "contact_boundary",
           "contact_limit", "contact_matrix", "contact_model", "one_dof_limit", "run_duration", "twin_contact"]

Array = NDArray[np.float64]

#: The walls' normals in the rendered coordinates (handle frame), by name.
DIRECTIONS: dict[str, tuple[float, float, float, float]] = {
    "lateral x": (1.0, 0.0, 0.0, 0.0), "lateral y": (0.0, 1.0, 0.0, 0.0), "axial": (0.0, 0.0, 1.0, 0.0),
    "torsion": (0.0, 0.0, 0.0, 1.0)}
#: The grips the hand holds the handle with (massless on the full twin: :class:`~nhh_pin.hardware.Hand`).
GRIPS = ("light", "firm")
#: The grip's lever about the shaft [m] (:meth:`Grip.range`): the hand's turn of the handle, the wrist's. At the
#: fingers' 0.01 m (0.01 N m/rad with the light grip) the torque constants' error turned the handle by 0.45 rad in
#: 0.75 s under a lateral wall's 3-5 N, until the loop lost its pose; 0.05 m holds it to ~20 mrad, and presses
#: :data:`TORSION_PRESS` within 0.4 rad of the hand's aim.
LEVER = 0.05
#: The hand's push into the wall at the equilibrium and the start's extra wall force [N]; about the shaft [N m],
#: with the loop's torque cap raised to :data:`TORSION_MAX_TORQUE` [N m] (the start's deviation about the shaft,
#: ``TORSION_DEVIATION / K``, is 2-8 of the torsion's encoder steps, ~0.5 mrad at 4096 counts, at 7-64 N m/rad).
PRESS, DEVIATION = 3.0, 2.0
TORSION_PRESS, TORSION_DEVIATION, TORSION_MAX_TORQUE = 0.1, 0.06, 1.0
#: Oscillation periods of the contact's mode per run, and the shortest run [s].
PERIODS, MIN_DURATION = 40, 0.5
#: The envelope below which a contact counts as settled, in units of the start's deviation: twice the largest
#: deviation the current noise leaves in a quarter of a settled run (~0.1, its standard deviation ~3.4 %).
FLOOR = 0.2
#: How long the contact is held at half its limit before the bisection [s] (:func:`contact_boundary`).
SETTLE = 10.0


def _grip(name: str) -> Grip:
    grips = Grip.range()
    if name not in GRIPS:
        raise InputError(f"grip: expected one of {list(GRIPS)}, got {name!r}")
    return grips[name]


def _direction(direction: str) -> Array:
    if direction not in DIRECTIONS:
        raise InputError(f"direction: expected one of {list(DIRECTIONS)}, got {direction!r}")
    return np.array(DIRECTIONS[direction])


@dataclass(frozen=True)
class ContactModel:
    """The twin held against a wall, linearised at a pose (module docstring), rendered coordinates.

    ``mass`` (4, 4) [kg, kg m^2]; ``damping`` (4, 4) [N s/m, N m s/rad], the twin's viscous friction and the hand's;
    ``stiffness`` (4, 4) [N/m, N m/rad], the hand's; ``gain`` (4,): the plant's efforts per unit of the wall's
    command; ``normal`` (4,): the wall's; ``rate_hz`` [Hz] and ``delay`` [cycles]; ``hand_damping`` (4, 4): the
    hand's share of ``damping`` (the twin evaluates it at each sub-step's start, its friction implicitly).
    """

    mass: Array
    damping: Array
    stiffness: Array
    gain: Array
    normal: Array
    rate_hz: float
    delay: int
    hand_damping: Array


def contact_model(device: Device, q: ArrayLike, direction: str, grip: str, rate_hz: float = 1000.0, seed: int = 11,
                  errors: TwinErrors | None = None, at: ArrayLike | None = None) -> ContactModel:
    """The twin ``seed`` of ``device`` with ``errors``, linearised at ``q`` (module docstring).

    ``errors``: default :meth:`TwinErrors().without_coulomb() <nhh_pin.hardware.TwinErrors.without_coulomb>` (the
    linear model has no Coulomb friction); ``direction``: :data:`DIRECTIONS`, the wall's normal in the handle frame
    at ``q``; ``grip``: :data:`GRIPS`; the loop at ``rate_hz`` [Hz]; ``at``: the configuration to linearise at (None:
    ``q``; a held contact's equilibrium, :attr:`ContactRun.final`), where the same base-frame normal is
    ``R_at^T R_q u``.

    Raises
    ------
    InputError
        An unknown direction or grip; a bad pose or rate.
    SingularConfigurationError
        At a singularity.
    """
    u, g = _direction(direction), _grip(grip)
    rate_hz = as_positive(rate_hz, "rate_hz", "Hz")
    q = as_vector(q, device.model.nq, "q")
    if at is not None:
        at = as_vector(at, device.model.nq, "at")
        if direction != "torsion":
            u = np.append(device.pose(at).placement.rotation.T @ device.pose(q).placement.rotation @ u[:3], 0.0)
        q = at
    errors = TwinErrors().without_coulomb() if errors is None else errors
    sim = SimulatedDevice(device, q, dt=1.0 / rate_hz, errors=errors, seed=seed)
    assert sim.twin is not None
    cap = StiffnessCap(device, sim.twin, rate_hz)
    Jt = device.terms(q, gravity=False).Jt
    S = device.velocity_map(q)
    Jinv = np.linalg.inv(Jt)
    mass = Jinv.T @ (S.T @ sim.plant.mass_matrix(q) @ S) @ Jinv
    lever = np.array([1.0, 1.0, 1.0, LEVER ** 2])
    gain = Jinv.T @ (sim.twin.torque_constant_factor * (Jt.T @ u))
    hand = np.diag(g.damping * lever)
    return ContactModel(0.5 * (mass + mass.T), cap.damping(q, Jt) + hand, np.diag(g.stiffness * lever), gain, u,
                        rate_hz, int(errors.delay_cycles), hand)


def _euler(model: ContactModel, substeps: int) -> tuple[Array, Array]:
    """The twin's integrator over one sample, ``substeps`` semi-implicit Euler steps: ``(phi, gamma)``.

    Per sub-step ``h`` (:mod:`~nhh_pin.closed_chain.friction`): the hand's spring and damper at the sub-step's
    start, the viscous friction implicit, ``M (v+ - v) = h (g f - K_h x - C_h v) - h D v+``, then ``x+ = x + h v+``.
    """
    n = model.mass.shape[0]
    h = 1.0 / (model.rate_hz * substeps)
    friction = model.damping - model.hand_damping
    W = np.linalg.inv(model.mass + h * friction)
    step = np.zeros((2 * n, 2 * n + 1))
    step[n:, :n] = -h * W @ model.stiffness
    step[n:, n:2 * n] = W @ (model.mass - h * model.hand_damping)
    step[n:, 2 * n] = h * W @ model.gain
    step[:n, :] = h * step[n:, :]
    step[:n, :n] += np.eye(n)
    full = np.eye(2 * n + 1)
    one = np.vstack([step, np.eye(2 * n + 1)[2 * n]])
    for _ in range(substeps):
        full = one @ full
    return full[:2 * n, :2 * n], full[:2 * n, 2 * n]


def contact_matrix(model: ContactModel, stiffness: float, substeps: int | None = None) -> Array:
    """The sampled loop's state matrix at the wall's ``stiffness``; state ``[x_k, v_k, f_{k-1}, ..., f_{k-d}]``.

    The plant under the zero-order hold, exactly (the matrix exponential of the augmented continuous system;
    ``substeps`` None) or as the twin integrates it (``substeps`` semi-implicit Euler steps per sample); the wall's
    command ``f_k = -K u . x_k`` applied ``delay`` samples later (at once for ``delay = 0``).
    """
    n = model.mass.shape[0]
    if substeps is None:
        Minv = np.linalg.inv(model.mass)
        a = np.zeros((2 * n + 1, 2 * n + 1))
        a[:n, n:2 * n] = np.eye(n)
        a[n:2 * n, :n] = -Minv @ model.stiffness
        a[n:2 * n, n:2 * n] = -Minv @ model.damping
        a[n:2 * n, 2 * n] = Minv @ model.gain
        e = scipy.linalg.expm(a / model.rate_hz)
        phi, gamma = e[:2 * n, :2 * n], e[:2 * n, 2 * n]
    else:
        phi, gamma = _euler(model, substeps)
    d = model.delay
    read = np.zeros(2 * n)
    read[:n] = -stiffness * model.normal   # f_k as a function of the plant's state
    if d == 0:
        return phi + np.outer(gamma, read)
    m = 2 * n + d
    out = np.zeros((m, m))
    out[:2 * n, :2 * n] = phi
    out[:2 * n, 2 * n + d - 1] = gamma     # f_{k-d} acts over this sample
    out[2 * n, :2 * n] = read              # f_k, one step down the register
    for i in range(1, d):
        out[2 * n + i, 2 * n + i - 1] = 1.0
    return out


def contact_limit(model: ContactModel, substeps: int | None = None, rel_tol: float = 1e-6) -> float:
    """The largest wall stiffness [N/m, or N m/rad] at which the linearised contact is stable (module docstring).

    Bisection on the spectral radius of :func:`contact_matrix` (< 1: stable; ``substeps`` as there) from the first
    unstable stiffness of a geometric scan. Raises :class:`~nhh_pin.errors.InputError` if the loop is unstable
    without a wall.
    """
    def stable(k: float) -> bool:
        return float(np.max(np.abs(np.linalg.eigvals(contact_matrix(model, k, substeps))))) < 1.0

    if not stable(0.0):
        raise InputError("the held device is unstable without a wall: no contact limit")
    return bisect_limit(stable, start=1.0, rel_tol=rel_tol)


def one_dof_limit(device: Device, q: ArrayLike, normal: ArrayLike, grip: str, rate_hz: float = 1000.0,
                  seed: int = 11, errors: TwinErrors | None = None) -> float:
    """The 1-DoF reduction's z-domain limit along ``normal`` (4,) at ``q`` [N/m, or N m/rad], the others held still.

    ``normal``: a unit vector of the rendered coordinates at ``q`` (:attr:`ContactModel.normal`).
    :func:`~nhh_pin.analysis.zwidth.reduction.reduce_along` with the twin's friction (the model's mass), the hand
    massless as on the full twin (about the shaft, at :data:`LEVER`), the twin's delay.
    """
    errors = TwinErrors().without_coulomb() if errors is None else errors
    draw = errors.draw(device, seed)
    w = as_vector(normal, 4, "normal")
    one = reduce_along(device, q, w, draw).linear
    g = Grip.range(LEVER if abs(w[3]) == 1.0 else None)[grip]
    return z_domain_stiffness_limit(one, Grip(0.0, g.damping, g.stiffness),
                                    SampledWall(0.0, 0.0, rate_hz, int(errors.delay_cycles)))


def run_duration(model: ContactModel, stiffness: float) -> float:
    """[s] :data:`PERIODS` periods of the contact's mode along the normal at ``stiffness``, at least :data:`MIN_DURATION`.

    ``w = sqrt((K + k_h) / m)``, ``m`` and ``k_h`` the model's along its normal.
    """
    u = model.normal
    w = math.sqrt((stiffness + float(u @ model.stiffness @ u)) / float(u @ model.mass @ u))
    return max(MIN_DURATION, PERIODS * 2.0 * math.pi / w)


@dataclass(frozen=True)
class ContactRun:
    """One held contact (module docstring).

    ``coordinate`` (cycles,): the normal coordinate ``s`` [m, or rad] after the release; ``deviation`` [m, or rad]:
    ``delta``, the start's distance from the equilibrium; ``growth``: the envelope's, last quarter over second
    (< 1: decaying); ``envelope`` [m, or rad]: the last quarter's; ``separated``: whether the handle left the wall in
    the run's second half; ``statuses``: the loop's counts; ``peak_force`` [N, or N m]: the wall's largest;
    ``final`` (nq,): the configuration at the end.
    """

    coordinate: Array
    deviation: float
    growth: float
    envelope: float
    separated: bool
    statuses: dict[str, int]
    peak_force: float
    final: Array

    @property
    def rendered(self) -> bool:
        """Whether the loop rendered every cycle (no fault dropped the wall)."""
        return set(self.statuses) <= {"normal"}

    @property
    def settled(self) -> bool:
        """The verdict: every cycle rendered, the contact held, its envelope decayed or fell below :data:`FLOOR`."""
        return self.rendered and not self.separated and (self.growth < 1.0 or self.envelope < FLOOR * self.deviation)


def twin_contact(device: Device, q: ArrayLike, direction: str, stiffness: float, grip: str = "light",
                 rate_hz: float = 1000.0, seed: int = 11, errors: TwinErrors | None = None, substeps: int = 4,
                 duration: float | None = None, start: ArrayLike | None = None) -> ContactRun:
    """A contact held against a wall of ``stiffness`` [N/m, or N m/rad] along ``direction`` at ``q`` (module docstring).

    The twin ``seed`` of ``device`` with ``errors`` (default :meth:`TwinErrors().without_coulomb()
    <nhh_pin.hardware.TwinErrors.without_coulomb>`; pass :class:`~nhh_pin.hardware.TwinErrors` for its Coulomb
    friction), integrated in ``substeps`` per cycle of the loop at ``rate_hz`` [Hz]; ``duration`` [s]
    after the release (None: :func:`run_duration` of the twin linearised at the start).
    ``q`` sets the wall's frame (``p0``, ``R0``); the device starts at ``start`` (None: ``q``; an earlier run's
    :attr:`ContactRun.final`, where the hand and the gravity's error have settled the other directions), the
    equilibrium ``delta`` beyond the start's normal coordinate, the hand's aim ``p0`` across the normal.

    Raises
    ------
    InputError
        A bad argument.
    NhhError
        The simulation's (the loop's faults are counted in ``statuses``).
    """
    u, g = _direction(direction), _grip(grip)
    stiffness = as_positive(stiffness, "stiffness", "N/m")
    rate_hz = as_positive(rate_hz, "rate_hz", "Hz")
    q = as_vector(q, device.model.nq, "q")
    errors = TwinErrors().without_coulomb() if errors is None else errors
    torsion = direction == "torsion"
    k_h, b_h = g.stiffness, g.damping
    press, delta = (TORSION_PRESS, TORSION_DEVIATION / stiffness) if torsion else (PRESS, DEVIATION / stiffness)
    q0 = q if start is None else as_vector(start, device.model.nq, "start")
    if duration is None:
        duration = run_duration(contact_model(device, q, direction, grip, rate_hz, seed, errors, q0), stiffness)
    duration = as_positive(duration, "duration", "s")
    dt = 1.0 / rate_hz
    placement = device.pose(q).placement
    R0, p0 = placement.rotation.copy(), placement.translation.copy()
    shaft = R0[:, 2].copy()
    settings = SafetySettings(ramp_time=0.1, frozen_force=1e3, max_torque=TORSION_MAX_TORQUE if torsion else
                              SafetySettings().max_torque)
    hold = settings.ramp_time + 0.05
    def normal_coordinate(qc: Array) -> float:
        pose = device.pose(qc, check_closure=False).placement
        if torsion:
            return float(pin.log3(R0.T @ pose.rotation)[2])
        return float(u[:3] @ (R0.T @ (pose.translation - p0)))

    equilibrium = normal_coordinate(q0) + delta
    surface = equilibrium + press / stiffness
    if torsion:
        wall: VirtualWall | TorsionWall = TorsionWall(R0, surface, stiffness, 0.0)
        aim_p, aim_R = p0, pin.exp3(shaft * (equilibrium - press / (k_h * LEVER ** 2))) @ R0
    else:
        n = R0 @ u[:3]
        wall = VirtualWall(p0 + surface * n, n, stiffness, 0.0)
        aim_p, aim_R = p0 + n * (equilibrium - press / k_h), R0
    hand = Hand(lambda t: aim_p, stiffness=k_h, damping=b_h, tremor=0.0, target_rotation=aim_R,
                rotational_stiffness=k_h * LEVER ** 2, rotational_damping=b_h * LEVER ** 2)
    sim = SimulatedDevice(device, q0, dt=dt, errors=errors, seed=seed, hand=hand, substeps=substeps,
                          held_until=hold)
    loop = HapticLoop(device, wall, settings)
    deployed = DeployedLoop(loop, sim.encoders, sim.drive)
    loop.start(device.fk(sim.encoders.to_joint(sim.read().counts), q_guess=sim.q))
    first = int(math.ceil(hold / dt))
    n_cycles = int(math.ceil(duration / dt))
    s = np.empty(n_cycles)
    depth = np.empty(n_cycles)
    for k in range(first + n_cycles):
        deployed.cycle(sim)
        if k >= first:
            s[k - first] = normal_coordinate(sim.q)
            depth[k - first] = surface - s[k - first]
    quarter = n_cycles // 4
    e = np.abs(s - float(np.mean(s[3 * quarter:])))
    early, late = float(np.max(e[quarter:2 * quarter])), float(np.max(e[3 * quarter:]))
    growth = late / early if early > 0 else (math.inf if late > 0 else 0.0)
    return ContactRun(s, delta, growth, late, bool(np.any(depth[n_cycles // 2:] <= 0.0)), dict(loop.cycles),
                      float(stiffness * np.max(depth)), sim.q.copy())


@dataclass(frozen=True)
class ContactBoundary:
    """The stability boundary of a held contact on the full twin, by bisection (:func:`contact_boundary`).

    ``low``, ``high``: the largest stiffness found settled and the smallest unstable, in units of ``theory`` [N/m,
    or N m/rad], the linearised twin's :func:`contact_limit` as the twin integrates it (its sub-steps);
    ``exact``: the zero-order hold's exact limit, and ``one_dof``: the 1-DoF reduction's, same units;
    ``bracketed``: the first ``low`` settled and the first ``high`` not (else the boundary lies outside them);
    ``rest`` (nq,): the held contact's configuration, where the runs start; ``runs``: each stiffness tried (in units
    of ``theory``) and its run, the settle first.
    """

    low: float
    high: float
    theory: float
    exact: float
    one_dof: float
    bracketed: bool
    rest: Array
    runs: tuple[tuple[float, ContactRun], ...] = ()

    @property
    def boundary(self) -> float:
        """The bracket's (geometric) middle, in units of ``theory`` (NaN unless bracketed)."""
        return math.sqrt(self.low * self.high) if self.bracketed else math.nan


def contact_boundary(device: Device, q: ArrayLike, direction: str, grip: str = "light", rate_hz: float = 1000.0,
                     seed: int = 11, errors: TwinErrors | None = None, low: float = 0.8, high: float = 1.25,
                     steps: int = 4, substeps: int = 4, settle: float = SETTLE, geometric: bool = False
                     ) -> ContactBoundary:
    """Bisect the held contact's stability between ``low`` and ``high`` times the linearised twin's limit.

    First the contact is held for ``settle`` [s] against a wall at half the limit linearised at ``q``, and the
    configuration it comes to (the hand's and the gravity error's equilibrium across the normal) is where the
    limit is linearised and every run starts (:func:`twin_contact`, ``start``); then ``steps`` halvings after the
    two ends (at their geometric mean if ``geometric``: a wide bracket), each run judged by
    :attr:`ContactRun.settled`.

    Raises
    ------
    InputError
        A bad argument (``0 < low < high``, ``steps >= 0``).
    ConvergenceError
        The settle did not settle (:attr:`ContactRun.settled`).
    """
    if not (0 < low < high) or isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
        raise InputError(f"contact_boundary: expected 0 < low < high and steps >= 0, got {low}, {high}, {steps}")
    errors = TwinErrors().without_coulomb() if errors is None else errors
    first = contact_limit(contact_model(device, q, direction, grip, rate_hz, seed, errors), substeps)
    held = twin_contact(device, q, direction, 0.5 * first, grip, rate_hz, seed, errors, substeps,
                        as_positive(settle, "settle", "s"))
    if not held.settled:
        raise ConvergenceError(f"the contact held at half its linearised limit ({0.5 * first:.4g}) did not settle "
                               f"(growth {held.growth:.3g}, separated {held.separated}, statuses {held.statuses}): "
                               "no rest to start the bisection from")
    rest = held.final
    model = contact_model(device, q, direction, grip, rate_hz, seed, errors, rest)
    theory, exact = contact_limit(model, substeps), contact_limit(model)
    one = one_dof_limit(device, rest, model.normal, grip, rate_hz, seed, errors) / theory

    runs: list[tuple[float, ContactRun]] = [(0.5 * first / theory, held)]

    def settles(factor: float) -> bool:
        k = factor * theory
        run = twin_contact(device, q, direction, k, grip, rate_hz, seed, errors, substeps, run_duration(model, k), rest)
        runs.append((factor, run))
        return run.settled

    lo_ok, hi_ok = settles(low), settles(high)
    if not lo_ok or hi_ok:
        return ContactBoundary(low, high, theory, exact / theory, one, False, rest, tuple(runs))
    for _ in range(steps):
        mid = math.sqrt(low * high) if geometric else 0.5 * (low + high)
        low, high = (mid, high) if settles(mid) else (low, mid)
    return ContactBoundary(low, high, theory, exact / theory, one, True, rest, tuple(runs))
