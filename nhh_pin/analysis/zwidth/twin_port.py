"""The stiffness cap checked on the full twin: the energy a hand that imposes a motion puts into a wall.

The 1-DoF checks (:mod:`~nhh_pin.analysis.zwidth.one_dof`) reduce the device to one direction. Here the whole
realistic twin runs (:class:`~nhh_pin.hardware.SimulatedDevice`: its inertias, its viscous friction, the encoders'
counts, the current loop's noise and the DAC's quantum, the cycle of actuation delay), behind the haptic loop as
deployed (:class:`~nhh_pin.hardware.DeployedLoop`), rendering a :class:`~nhh_pin.control.VirtualWall` of stiffness
``factor`` times the cap at the pose (:class:`~nhh_pin.control.StiffnessCap`, made with the twin's own friction)
and no damping, or a damping ``B`` (``damping_ratio`` times the least friction along the normal), which the loop
renders through its velocity filter.

**The motion** (:func:`wall_motion`): the wall's normal ``u`` is a stated handle-frame direction (lateral x, y, axial),
the torsion (a :class:`~nhh_pin.control.TorsionWall` about the shaft: the same with angles, torques and the cap about
the shaft), or, by default, the translational direction of least friction (the least-damped wall the cap is made
for), and the hand moves the handle along the motion that dissipates least for it, ``w = D^-1 u / |D^-1 u|`` in the rendered
coordinates (lateral x, y, axial [m], torsion [rad]): the hand (:class:`~nhh_pin.hardware.Hand`, a stiff
spring-damper) aims at ``p0 + R0 w[:3] a(t)`` and turns the handle about its shaft by ``w[3] a(t)``, ``a(t) = A sin(2
pi f t)`` after a settling time, its amplitude ramped in over two periods. The wall's normal is its outward one (it
pushes the handle along ``+u``), and its surface lies ``1.5 A |u . w| + preload`` beyond the motion's centre along
``u`` (``preload`` 1 mm by default): the handle, at least ``0.5 A |u . w| + preload`` deep where the hand imposes
the motion, stays inside.

**The energy** (:func:`twin_port_energy`): the hand's work on the device over each whole period after the ramp
(:attr:`~nhh_pin.hardware.SimulatedDevice.hand_work`); positive: the device and the wall absorbed energy
(passive), negative: the wall gave some back (active). That is the work of the hand's efforts held over each of the
twin's sub-steps, and a held force on a moving inertia does ``1/2 m (h a)^2`` more work per sub-step ``h`` than the
kinetic energy it adds (the semi-implicit integrator's own dissipation, ``~ pi m h omega^3 A^2`` per period): a few
percent of the friction's at 2 Hz, ten to a hundred times it at the 100-250 Hz where a damped wall's condition
binds. ``measure="balance"`` books instead the energy that the hand supplies in continuous time over a period,
the viscous friction's dissipation (``sum_j b_j v_j^2`` over the tree's joints, by the trapezoid rule on the
cycles' velocities, exact for a sinusoid) less the motors' work (their held torques times the actuated
coordinates' motion over each cycle, exact); at 2 Hz axially the two agree to 4 % (measured 103 and 106 uJ).
A period in which the loop did not render every cycle (a fault of its safety layer: the wall then drops and ramps back
in over the loop's ramp time) or that holds that
ramp is marked ``interrupted``; the verdict is the sign of the sum over the others (the passivity observer's
integral). The default amplitude is the one at which the motion's viscous friction dissipates :data:`ENERGY` per
period (between 0.01 and 0.03), lowered where the wall's force at the deepest point, ``K (2.5 A |u . w| + preload)``,
would exceed :data:`FORCE_SHARE` of the loop's ``max_force``: the safety layer clips the force there, and a clipped
wall is a constant force, whose delay does no work (found at 2 and 4 kHz, where the cap is 2-4 times higher: walls
at 1.5x the cap driven to 15-31 N came out passive). The linear theory's value is
``pi omega A^2 (b - (u . w)^2 c (K alpha + B beta))`` (``omega = 2 pi f``, ``theta = omega T``), ``b = w^T D w`` the
friction of the motion (the wall along ``u`` works on
``w`` through ``u . w``), ``alpha``, ``beta`` the sampled wall's terms with the loop's delay and velocity filter and
``c`` the sinusoid's share (:func:`~nhh_pin.control.stiffness.passivity_terms`): at ``B = 0`` and low frequencies
``(1 - factor) pi b omega A^2``. The
Coulomb friction would mask it (:func:`~nhh_pin.analysis.zwidth.theory.coulomb_masked_rate`): run it on
:meth:`TwinErrors.without_coulomb <nhh_pin.hardware.TwinErrors.without_coulomb>`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ...control import HapticLoop, SafetySettings, StiffnessCap, TorsionWall, VirtualWall
from ...control.stiffness import least_friction, passivity_terms
from ...errors import InputError
from ...hardware import DeployedLoop, Hand, SimulatedDevice
from ...hardware.twin_errors import TwinErrors
from ...model import Device
from ...validation import as_positive, as_vector

__all__ = ["DIRECTIONS", "TwinPortEnergy", "WallMotion", "check_whole_cycles", "default_amplitude", "sinusoid_terms",
           "twin_port_energy", "wall_cap", "wall_motion"]

Array = NDArray[np.float64]

#: The hand that imposes the motion: [N/m], [N s/m]; about the shaft [N m/rad], [N m s/rad].
HAND_STIFFNESS, HAND_DAMPING = 3e4, 30.0
HAND_ROTATIONAL_STIFFNESS, HAND_ROTATIONAL_DAMPING = 50.0, 0.05
#: The viscous energy per period [J] the default amplitude is chosen for, and its bounds [m or rad].
ENERGY = 1e-4
AMPLITUDES = (0.01, 0.03)
#: The share of the loop's ``max_force`` the default amplitude keeps the wall's force below.
FORCE_SHARE = 0.8
#: The walls' normals by name, handle frame (``None``: the least-damped wall; ``"torsion"``: a
#: :class:`~nhh_pin.control.TorsionWall` about the shaft).
DIRECTIONS: dict[str, tuple[float, float, float] | str | None] = {
    "least damped": None, "lateral x": (1.0, 0.0, 0.0), "lateral y": (0.0, 1.0, 0.0), "axial": (0.0, 0.0, 1.0),
    "torsion": "torsion"}


@dataclass(frozen=True)
class WallMotion:
    """A wall's normal at a pose and the motion that dissipates least for it (module docstring).

    ``normal`` (4,) and ``motion`` (4,): unit vectors of the rendered coordinates (handle frame; the normal's
    torsion is 0, or the normal is the torsion ``(0, 0, 0, 1)``); ``cap`` [N/m, or N m/rad]: the stiffness cap of a
    wall along that normal (``B = 0``); ``friction`` [N s/m per unit of the motion squared]: ``motion^T D motion``;
    ``normal_friction`` [N s/m, or N m s/rad]: the least friction along the normal, ``1 / (u^T D^-1 u)``
    (``friction / (u . motion)^2``), the ``b`` of the cap.
    """

    normal: Array
    motion: Array
    cap: float
    friction: float
    normal_friction: float = math.nan


def wall_motion(cap: StiffnessCap, q: ArrayLike, normal: ArrayLike | str | None = None) -> WallMotion:
    """The wall along ``normal`` (3,) [handle frame; None: the least-damped; ``"torsion"``: the shaft's], and its motion.

    At ``q``, with ``cap``. The least-dissipating motion for a wall along the rendered direction ``u = (normal, 0)``
    (or ``(0, 0, 0, 1)``) is ``D^-1 u`` (the
    hand moves the other directions freely, :func:`~nhh_pin.control.stiffness.least_friction`), and the wall's cap
    is the cap along that normal (:meth:`StiffnessCap.caps <nhh_pin.control.StiffnessCap.caps>`).

    Raises
    ------
    SingularConfigurationError
        At a singularity (:meth:`StiffnessCap.damping <nhh_pin.control.StiffnessCap.damping>`).
    InputError
        A handle damping matrix that is not positive definite (a direction without friction); a normal that is not
        a finite, non-zero 3-vector.
    """
    D = cap.damping(q)
    w, Q = np.linalg.eigh(0.5 * (D + D.T))
    if not (np.all(np.isfinite(w)) and w[0] > 1e-12 * max(float(w[-1]), 1e-300)):
        raise InputError(f"the handle damping matrix is not positive definite at this pose (eigenvalues {w.tolist()})")
    Dinv = (Q / w) @ Q.T
    if isinstance(normal, str):
        if normal != "torsion":
            raise InputError(f"normal: expected a handle-frame direction (3,), None or 'torsion', got {normal!r}")
        u = np.array([0.0, 0.0, 0.0, 1.0])
        motion = Dinv @ u
        motion /= float(np.linalg.norm(motion))
        return WallMotion(u, motion, cap.caps(D)[1], float(motion @ D @ motion), least_friction(D, torsion=True))
    if normal is None:
        n = np.linalg.eigh(Dinv[:3, :3])[1][:, -1]
    else:
        n = as_vector(normal, 3, "normal (handle frame)")
        if not float(np.max(np.abs(n))) > 0.0:
            raise InputError(f"normal: expected a non-zero handle-frame direction, got {n.tolist()}")
        n = n / float(np.max(np.abs(n)))   # first, so that the norm cannot overflow
        n = n / float(np.linalg.norm(n))
    u = np.append(n, 0.0)
    motion = Dinv @ u
    motion /= float(np.linalg.norm(motion))
    R = cap.device.pose(q).placement.rotation
    return WallMotion(u, motion, cap.caps(D, R, R @ n)[0], float(motion @ D @ motion), least_friction(D, R, R @ n))


def wall_cap(cap: StiffnessCap, wall: WallMotion, damping_ratio: float) -> tuple[float, float]:
    """``(B, K_cap)`` of a wall damped at ``damping_ratio`` times the least friction along ``wall``'s normal.

    ``B`` [N s/m, or N m s/rad], and its cap ``K_cap`` (``wall.cap`` at ``B = 0``, else
    :meth:`StiffnessCap.stiffness_limit <nhh_pin.control.StiffnessCap.stiffness_limit>`, through the loop's velocity
    filter).

    Raises
    ------
    InputError
        ``damping_ratio`` not a finite number >= 0; a damping for which no stiffness is passive.
    """
    if isinstance(damping_ratio, bool) or not isinstance(damping_ratio, (int, float)) or not (
            math.isfinite(damping_ratio) and damping_ratio >= 0):
        raise InputError(f"damping_ratio: expected a finite number >= 0, got {damping_ratio!r}")
    damping = float(damping_ratio) * wall.normal_friction
    reference = wall.cap if damping == 0 else cap.stiffness_limit(wall.normal_friction, damping)
    if not reference > 0:
        raise InputError(f"damping_ratio {damping_ratio:g}: no stiffness keeps a wall that damped passive here (its "
                         f"damping alone exceeds the friction at high frequencies)")
    return damping, reference


def sinusoid_terms(cap: StiffnessCap, frequency: float, velocity_cutoff: float | None) -> tuple[float, float, float]:
    """``(alpha, beta, c)`` of a sinusoid at ``frequency`` [Hz] on the loop of ``cap``.

    With a velocity filter at ``velocity_cutoff`` [Hz] (None: the backward difference).
    :func:`~nhh_pin.control.stiffness.passivity_terms` at ``theta = 2 pi f T``, and the sinusoid's share ``c = 2 (1 -
    cos theta) / theta^2`` of them (its samples, held).
    """
    theta = 2.0 * math.pi * frequency / cap.rate_hz
    alpha, beta = passivity_terms(np.array([theta]), 1.0 / cap.rate_hz, cap.delay, velocity_cutoff)
    return float(alpha[0]), float(beta[0]), 2.0 * (1.0 - math.cos(theta)) / theta ** 2


@dataclass(frozen=True)
class TwinPortEnergy:
    """One run (module docstring).

    ``per_period`` (periods,) [J]: the energy the hand put in over each whole period (positive: absorbed), by the
    run's ``measure``: ``"port"``, the hand's work across the port
    (:attr:`~nhh_pin.hardware.SimulatedDevice.hand_work`, also in ``port``), or ``"balance"``, the viscous friction's
        dissipation less the motors' work (also in ``balance``; module docstring); ``interrupted`` (periods,): whether
    the loop left a cycle of it unrendered; ``theory`` [J]: the linear theory's
    value per period; ``amplitude`` [m or rad]; ``depth`` [m]: the least penetration while measured (> 0: the
    handle stayed in the wall); ``statuses``: the loop's counts; ``peak_force`` [N]: the wall's largest force while
    measured (its stiffness times the deepest penetration, with a damper's push on the penetration's rate if larger;
    above the loop's ``max_force`` the safety layer clipped it and the linear theory does not apply).
    """

    per_period: Array
    interrupted: NDArray[np.bool_]
    theory: float
    amplitude: float
    depth: float
    statuses: dict[str, int]
    peak_force: float = math.nan
    measure: str = "port"
    port: Array = field(default_factory=lambda: np.zeros(0))
    balance: Array = field(default_factory=lambda: np.zeros(0))

    @property
    def energy(self) -> float:
        """[J] the sum over the periods the loop rendered throughout (NaN if none)."""
        clean = self.per_period[~self.interrupted]
        return float(np.sum(clean)) if clean.size else math.nan

    @property
    def passive(self) -> bool:
        """Whether the rendered periods absorbed energy in sum (False without any)."""
        return bool(self.energy > 0)


def check_whole_cycles(rate_hz: float, frequency: float) -> int:
    """The loop's cycles per period of the motion, ``rate_hz`` [Hz] / ``frequency`` [Hz], a whole number >= 4.

    Raises
    ------
    InputError
        A rate or frequency not finite and > 0; the ratio not a whole number (to 1e-9 of it), or below 4.
    """
    rate_hz, frequency = as_positive(rate_hz, "rate_hz", "Hz"), as_positive(frequency, "frequency", "Hz")
    cycles = rate_hz / frequency
    if not math.isfinite(cycles) or abs(cycles - round(cycles)) > 1e-9 * cycles or round(cycles) < 4:
        raise InputError(f"expected a whole number of cycles (>= 4) of the loop per period of the motion, got "
                         f"{rate_hz:g} Hz / {frequency:g} Hz = {cycles:g}")
    return int(round(cycles))


def default_amplitude(wall: WallMotion, stiffness: float, frequency: float, preload: float, max_force: float) -> float:
    """The motion's default amplitude [m or rad] for a wall of ``stiffness`` along ``wall`` (module docstring).

    ``stiffness`` [N/m, or N m/rad about the shaft]: the one at which the motion's viscous friction dissipates
    :data:`ENERGY` per period at ``frequency`` [Hz], within :data:`AMPLITUDES`, lowered so that the wall's force at
    the deepest point, ``stiffness (2.5 A |u . w| + preload)``, stays below :data:`FORCE_SHARE` of ``max_force``
    [N, or N m about the shaft].

    Raises
    ------
    InputError
        An argument not finite and > 0; the wall's force at the ``preload`` [m] alone exceeds that.
    """
    stiffness, frequency = as_positive(stiffness, "stiffness", "N/m"), as_positive(frequency, "frequency", "Hz")
    preload, max_force = as_positive(preload, "preload", "m"), as_positive(max_force, "max_force", "N")
    amplitude = float(np.clip(math.sqrt(ENERGY / (math.pi * wall.friction * 2.0 * math.pi * frequency)), *AMPLITUDES))
    room = FORCE_SHARE * max_force / stiffness - preload   # [m] of penetration beyond the preload
    if room <= 0:
        raise InputError(f"a wall of {stiffness:.0f} N/m exceeds {FORCE_SHARE:g} of the loop's max_force "
                         f"({max_force:g} N) at the preload, {preload * 1e3:g} mm: no amplitude keeps it linear")
    return min(amplitude, room / (2.5 * max(abs(float(wall.normal @ wall.motion)), 1e-9)))


def twin_port_energy(device: Device, q: ArrayLike, factor: float, errors: TwinErrors | None = None, seed: int = 0,
                     amplitude: float | None = None, frequency: float = 2.0, periods: int = 4, settle: float = 0.3,
                     rate_hz: float = 1000.0, normal: ArrayLike | str | None = None, preload: float = 1e-3,
                     max_force: float | None = None, substeps: int = 4, hand_stiffness: float = HAND_STIFFNESS,
                     damping_ratio: float = 0.0, hand_rotational_stiffness: float = HAND_ROTATIONAL_STIFFNESS,
                     measure: str = "port", lead_in: int = 0, max_torque: float | None = None) -> TwinPortEnergy:
    """The energy a hand moving the twin ``seed`` of ``device`` puts into a wall at ``factor`` times the cap at ``q``.

    Module docstring. ``errors``: the twin (default :meth:`TwinErrors().without_coulomb()
    <nhh_pin.hardware.TwinErrors.without_coulomb>`); ``amplitude`` ``A`` [m or rad, the motion's unit; None: module
    docstring], ``frequency`` [Hz], ``periods`` measured, after ``settle`` [s] and a two-period ramp; the loop runs at
    ``rate_hz``, a whole number of cycles per period (the marks fall on whole periods); ``normal`` (3,): the wall's
    outward normal, handle frame (None: the least-damped wall, :func:`wall_motion`; ``"torsion"``: a
    :class:`~nhh_pin.control.TorsionWall` about the shaft, stiffness in N m/rad, preload in rad, peak force in N m);
    ``preload`` [m]: the surface's distance beyond ``1.5 A |u . w|`` from the motion's centre (module docstring);
    ``max_force`` [N], ``max_torque`` [N m]: the loop's force and torque caps (None: the defaults of
    :class:`~nhh_pin.control.SafetySettings`, 10 N and 0.2 N m; a torsion wall is kept below ``max_torque``);
    ``substeps``: the twin's integration
    sub-steps per cycle; ``hand_stiffness`` [N/m]: the hand's (its damping scaled with its square root from
    :data:`HAND_DAMPING`, the same damping ratio); ``damping_ratio``: the wall's damping ``B`` over the least friction
    ``b`` along its normal (:attr:`WallMotion.normal_friction`), ``factor`` then in units of the damped wall's cap
    (:meth:`StiffnessCap.stiffness_limit <nhh_pin.control.StiffnessCap.stiffness_limit>`, through the loop's velocity
    filter; it needs a stated ``amplitude``); ``hand_rotational_stiffness`` [N m/rad]: the hand's about the shaft
    (its damping scaled alike);
    ``measure``: ``"port"`` or ``"balance"``, the energy :attr:`TwinPortEnergy.per_period` holds (module
        docstring: above ~10 Hz the port's carries the integrator's share); ``lead_in``: whole periods of the motion
    run after the
        ramp and before the measured ones (a start transient's energy dies out in them). The linear theory takes the
    hand's amplitude for the
    handle's: a
    wall of stiffness ``K`` along the motion leaves the handle about ``k_h / (k_h + K)`` of it, so the hand must be
    much stiffer than the wall (:func:`~nhh_pin.analysis.zwidth.twin_boundary.passivity_boundary` makes it 20 times
    the highest wall).

    Raises
    ------
    InputError
        A bad argument; a pose where the cap has no wall along the normal; a damping for which no stiffness is
        passive; ``measure="balance"`` on a twin with Coulomb friction (the balance books the viscous friction only).
    NhhError
        The simulation's (the twin's integrator, the loop's faults are counted in ``statuses``).
    """
    factor = as_positive(factor, "factor", "")
    frequency = as_positive(frequency, "frequency", "Hz")
    if measure not in ("port", "balance"):
        raise InputError(f"measure: expected 'port' or 'balance', got {measure!r}")
    if isinstance(lead_in, bool) or not isinstance(lead_in, (int, np.integer)) or lead_in < 0:
        raise InputError(f"lead_in: expected a whole number of periods >= 0, got {lead_in!r}")
    if amplitude is not None:
        amplitude = as_positive(amplitude, "amplitude", "m")
    settle, rate_hz = as_positive(settle, "settle", "s"), as_positive(rate_hz, "rate_hz", "Hz")
    preload = as_positive(preload, "preload", "m")
    if isinstance(periods, bool) or not isinstance(periods, (int, np.integer)) or periods < 1:
        raise InputError(f"periods: expected an integer >= 1, got {periods!r}")
    q = as_vector(q, device.model.nq, "q")
    errors = TwinErrors().without_coulomb() if errors is None else errors
    dt = 1.0 / rate_hz
    draw = errors.draw(device, seed)
    if measure == "balance" and np.any(draw.coulomb > 0):
        raise InputError("measure='balance' books the viscous friction only: run it on a twin without Coulomb "
                         "friction (TwinErrors.without_coulomb)")
    cap = StiffnessCap(device, draw, rate_hz)
    wall_dir = wall_motion(cap, q, normal)
    placement = device.pose(q).placement
    R0, p0 = placement.rotation.copy(), placement.translation.copy()
    base_normal = R0 @ wall_dir.normal[:3]   # [base frame]
    w = wall_dir.motion
    step, turn, shaft = R0 @ w[:3], float(w[3]), R0[:, 2].copy()
    omega, period = 2.0 * math.pi * frequency, 1.0 / frequency
    ramp = 2.0 * period
    check_whole_cycles(rate_hz, frequency)
    defaults = SafetySettings()
    settings = SafetySettings(
        ramp_time=0.1, max_force=defaults.max_force if max_force is None else as_positive(max_force, "max_force", "N"),
        max_torque=defaults.max_torque if max_torque is None else as_positive(max_torque, "max_torque", "N m"))
    torsion = isinstance(normal, str)
    limit = settings.max_torque if torsion else settings.max_force   # what the wall's push is kept below
    reach = abs(float(wall_dir.normal @ w))   # the wall's normal displacement per unit of the motion
    damping, reference = wall_cap(cap, wall_dir, damping_ratio)
    if damping > 0 and amplitude is None:
        raise InputError("a damped wall needs a stated amplitude (the default is for the slow motions of B = 0; "
                         "twin_boundary.passivity_boundary chooses one)")
    stiffness = factor * reference
    A = default_amplitude(wall_dir, stiffness, frequency, preload, limit) if amplitude is None else amplitude

    def a(t: float) -> float:
        s = t - settle
        return 0.0 if s <= 0 else A * min(1.0, s / ramp) * math.sin(omega * s)

    surface = 1.5 * A * reach + preload
    wall: VirtualWall | TorsionWall = (
        TorsionWall(R0, surface, stiffness, damping) if torsion
        else VirtualWall(p0 + surface * base_normal, base_normal, stiffness, damping))

    def penetration() -> float:   # [m], or [rad] about the shaft
        if isinstance(wall, TorsionWall):
            return wall.penetration(device.pose(sim.q, check_closure=False).placement.rotation)
        return wall.penetration(sim.handle_position())
    hand_stiffness = as_positive(hand_stiffness, "hand_stiffness", "N/m")
    hand_damping = HAND_DAMPING * math.sqrt(hand_stiffness / HAND_STIFFNESS)
    k_rot = as_positive(hand_rotational_stiffness, "hand_rotational_stiffness", "N m/rad")
    c_rot = HAND_ROTATIONAL_DAMPING * math.sqrt(k_rot / HAND_ROTATIONAL_STIFFNESS)
    hand = Hand(lambda t: p0 + step * a(t), stiffness=hand_stiffness, damping=hand_damping, tremor=0.0,
                target_rotation=lambda t: pin.exp3(shaft * (turn * a(t))) @ R0,
                rotational_stiffness=k_rot, rotational_damping=c_rot)
    sim = SimulatedDevice(device, q, dt=dt, errors=errors, seed=seed, hand=hand, substeps=substeps)
    loop = HapticLoop(device, wall, settings)
    ramp_cycles = int(math.ceil(settings.ramp_time / dt))
    deployed = DeployedLoop(loop, sim.encoders, sim.drive)
    loop.start(device.fk(sim.encoders.to_joint(sim.read().counts), q_guess=sim.q))
    per = int(round(period / dt))
    first = int(round((settle + ramp) / dt)) + int(lead_in) * per
    marks, depth, deepest, push, pen_prev = [], math.inf, 0.0, 0.0, math.nan
    affected = np.zeros(first + periods * per, dtype=bool)   # a cycle not rendered, or in the ramp back after one
    last_bad, bad = -(10 ** 9), 0
    assert sim.twin is not None
    viscous, ratios = sim.twin.viscous, device.transmission.ratios
    balance = np.zeros(periods)   # per period: the viscous friction's dissipation less the motors' work [J]
    for k in range(first + periods * per + 1):
        if k >= first and (k - first) % per == 0:
            marks.append(sim.hand_work)
        if k > first:
            pen = penetration()
            depth, deepest = min(depth, pen), max(deepest, pen)
            if math.isfinite(pen_prev):   # the wall's force, its damper on the penetration's rate
                push = max(push, stiffness * pen + damping * (pen - pen_prev) / dt)
            pen_prev = pen
        if k < first + periods * per:
            q_before, v_before = sim.q.copy(), sim.v.copy()
            deployed.cycle(sim)
            if k >= first:
                i = (k - first) // per
                motors = float((ratios * sim.log[-1][2]) @ (device.actuated(sim.q) - device.actuated(q_before)))
                dissipated = 0.5 * dt * float(viscous @ (v_before ** 2 + sim.v ** 2))
                balance[i] += dissipated - motors
            now = sum(loop.cycles.values()) - loop.cycles.get("normal", 0)
            if now > bad:
                last_bad, bad = k, now
            affected[k] = k - last_bad <= ramp_cycles
    interrupted: NDArray[np.bool_] = np.any(affected[first:].reshape(periods, per), axis=1)
    alpha, beta, held = sinusoid_terms(cap, frequency, cap.velocity_cutoff)
    taken = reach ** 2 * held * (stiffness * alpha + damping * beta)
    theory = math.pi * omega * A ** 2 * (wall_dir.friction - taken)
    port = np.diff(marks)
    return TwinPortEnergy(port if measure == "port" else balance, interrupted, theory, A, depth, dict(loop.cycles),
                          max(stiffness * deepest, push), measure, port, balance)
