"""Transparency in free space: the force a hand feels moving the handle of the realistic twin, and the mass it feels.

A **pass** (:func:`free_space_pass`): on a :class:`~nhh_pin.hardware.SimulatedDevice` with the twin's errors (the
plant is not the controller's model), a firm hand (a spring-damper of :data:`HAND_STIFFNESS`, :data:`HAND_DAMPING`,
no tremor: the figure is the device's, not the hand's) drags the handle along a :class:`PassPath` (an arc at
constant insertion for a lateral motion, a line along the shaft for an axial one) at a constant speed: it holds the
start for ``settle`` [s] (the loop's ramp), accelerates over ``ramp`` [s] (a raised cosine), moves at ``speed``
[m/s], decelerates likewise. The hand's force on the handle is recorded each cycle; the device's pull on the hand is
its opposite. What the hand feels:

* ``rms_force``: the RMS of ``|F|`` [N] over the constant-speed part (its first :data:`TRANSIENT` left out: the hand
  and the handle ring after the acceleration): the gravity the compensation leaves, the friction it leaves, and
  whatever the controller adds;
* ``resistance``: the mean of ``F . u`` [N] there (``u`` the direction of motion): the part that opposes the motion;
* ``apparent_mass`` [kg]: the least-squares ``m`` of ``F . u = m a + b v + f0`` over the moving phase, from the true
  handle's acceleration and velocity along ``u``.

A :class:`Compensation` says what the controller does: nothing (the motors off), the haptic loop with a model's
gravity (the CAD's, or an identification's, with its torque constants), and optionally a friction model paid along
the motion (:class:`~nhh_pin.control.FrictionCompensation`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..control import ConstantWrench, FrictionCompensation, HapticLoop, InertiaCompensation, SafetySettings
from ..control.inertia_compensation import MAX_FRACTION
from ..control.trajectory import task_poses
from ..errors import InputError, NhhError
from ..hardware import DeployedLoop, Hand, MotorDrive, SimulatedDevice
from ..hardware.twin_errors import TwinErrors
from ..identification.study import identification_run
from ..model import Design, Device, IdentifiedModel
from ..validation import as_positive, as_vector
from .identification_check import identify_on_twin

__all__ = ["HAND_DAMPING", "HAND_STIFFNESS", "Compensation", "FreeSpacePass", "Identification", "PassPath",
           "configuration_at", "felt_mass", "free_space_pass", "identify", "pass_distance", "pass_path",
           "standard_passes", "study_compensations", "transparency_study"]

Array = NDArray[np.float64]

#: The firm hand that imposes the motion [N/m], [N s/m] (a 1 N pull stretches it by 0.33 mm).
HAND_STIFFNESS = 3000.0
HAND_DAMPING = 40.0
#: Left out of the constant-speed window after the acceleration [s]: the hand and handle ring at ~10 Hz after it.
TRANSIENT = 0.1
#: The acceleration and deceleration time [s] of a pass.
RAMP = 0.05
#: The distance [m] of the study's passes at constant speed.
STUDY_LENGTH = 0.08
#: The part of the model's inertia the study's inertia row pays (the default of
#: :class:`~nhh_pin.control.InertiaCompensation`), and that row's name.
STUDY_INERTIA = 0.5
INERTIA_ROW = "+ identified friction + half the inertia"
#: The realistic twin's errors (the defaults of :class:`~nhh_pin.hardware.TwinErrors`).
REALISTIC = TwinErrors()


@dataclass(frozen=True, eq=False)
class Compensation:
    """What the controller does during a pass (module docstring).

    Attributes
    ----------
    name : str
        Its label.
    model : Device or None
        The haptic loop's model (its gravity compensation); None: the motors are off.
    drive : MotorDrive or None
        The drives as the controller knows them (None: the nominal ones).
    friction : object or None
        ``coulomb``, ``viscous`` (nv,) per tree joint paid along the motion, ``fraction`` of it; None: none.
    fraction : float
        The part of the friction model paid.
    inertia : float
        The part of the model's inertia paid, in ``[0, 0.8]`` (:class:`~nhh_pin.control.InertiaCompensation`;
        0: none).
    """

    name: str
    model: Device | None = None
    drive: MotorDrive | None = None
    friction: object | None = None
    fraction: float = 0.8
    inertia: float = 0.0

    def __post_init__(self) -> None:
        if self.model is None and self.friction is not None:
            raise InputError(f"Compensation {self.name!r}: a friction model needs the loop (a model), got none")
        inertia = self.inertia
        if isinstance(inertia, bool) or not isinstance(inertia, (int, float)) or not 0.0 <= inertia <= MAX_FRACTION:
            raise InputError(f"Compensation {self.name!r}: inertia expected a number in [0, {MAX_FRACTION:g}], "
                             f"got {inertia!r}")
        if self.model is None and self.inertia != 0.0:
            raise InputError(f"Compensation {self.name!r}: an inertia compensation needs the loop (a model), got none")
        if self.model is not None and not isinstance(self.model, Device):
            raise InputError(f"Compensation {self.name!r}: model expected an nhh_pin.Device or None, "
                             f"got {type(self.model).__name__}")


@dataclass
class FreeSpacePass:
    """One pass (module docstring): SI units, base frame.

    Attributes
    ----------
    compensation : str
    speed : float
        [m/s].
    path : PassPath
    t : numpy.ndarray
        (n,) [s] from the start of the motion.
    hand_force : numpy.ndarray
        (n, 3) [N] the hand's force on the handle.
    along : numpy.ndarray
        (n,) [N] its component along the motion (the path's tangent at the hand's target).
    position : numpy.ndarray
        (n, 3) [m] the true handle's position.
    window : slice
        The constant-speed samples.
    rms_force, resistance, apparent_mass : float
        [N], [N], [kg].
    status : dict
        The loop's statuses' counts (empty with the motors off).
    """

    compensation: str
    speed: float
    path: PassPath
    t: Array
    hand_force: Array
    along: Array
    position: Array
    window: slice
    rms_force: float
    resistance: float
    apparent_mass: float
    status: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class PassPath:
    """A pass's path: ``point(s)`` (3,) [m] and its unit tangent at the distance ``s`` [m] from its start.

    ``kind`` "line": from ``start`` along ``axis``; "arc": ``start`` turned about the unit ``axis`` through the
    remote centre O by ``s / |start|`` (a lateral motion at constant insertion).
    """

    kind: str
    start: Array
    axis: Array

    def point(self, s: float) -> Array:
        """The point [m] at distance ``s`` [m] along the path."""
        if self.kind == "line":
            return self.start + s * self.axis
        return _rotate(self.axis, s / float(np.linalg.norm(self.start))) @ self.start

    def tangent(self, s: float) -> Array:
        """The unit direction of motion at distance ``s`` [m]."""
        if self.kind == "line":
            return self.axis.copy()
        t = np.cross(self.axis, self.point(s))
        return t / float(np.linalg.norm(t))


def _rotate(axis: Array, angle: float) -> Array:
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


def pass_path(kind: str, centre: ArrayLike, direction: ArrayLike, length: float) -> PassPath:
    """The path of ``length`` [m] centred on ``centre`` (3,) [m], moving along ``direction`` (3,) there.

    ``kind`` "line" (straight) or "arc" (at constant distance from the remote centre: ``direction`` is projected
    on the plane normal to ``centre``).
    """
    c = as_vector(centre, 3, "centre [m]")
    u = as_vector(direction, 3, "direction")
    length = as_positive(length, "length", "m")
    if kind == "line":
        n = float(np.linalg.norm(u))
        if n == 0:
            raise InputError("direction: expected a non-zero vector (3,)")
        return PassPath("line", c - 0.5 * length * u / n, u / n)
    if kind != "arc":
        raise InputError(f"kind: expected 'line' or 'arc', got {kind!r}")
    axis = np.cross(c, u)
    n = float(np.linalg.norm(axis))
    if n == 0 or float(np.linalg.norm(c)) == 0:
        raise InputError("direction: expected a direction not along the centre's radius (an arc needs one)")
    axis = axis / n
    return PassPath("arc", _rotate(axis, -0.5 * length / float(np.linalg.norm(c))) @ c, axis)


def pass_distance(t: ArrayLike, speed: float, ramp: float, cruise: float) -> Array:
    """Distance [m] along a pass at the times ``t`` [s] from its start.

    Raised-cosine ramps of ``ramp`` [s] around ``cruise`` [s] at ``speed`` [m/s]; 0 before, ``speed (cruise + ramp)``
    after.
    """
    t = np.asarray(t, dtype=float)
    s = np.zeros_like(t)
    a = (t > 0) & (t <= ramp)
    s[a] = 0.5 * speed * (t[a] - ramp / math.pi * np.sin(math.pi * t[a] / ramp))
    s_ramp = 0.5 * speed * ramp
    b = (t > ramp) & (t <= ramp + cruise)
    s[b] = s_ramp + speed * (t[b] - ramp)
    c = (t > ramp + cruise) & (t <= 2 * ramp + cruise)
    tc = t[c] - ramp - cruise
    s[c] = s_ramp + speed * cruise + speed * tc - 0.5 * speed * (tc - ramp / math.pi * np.sin(math.pi * tc / ramp))
    s[t > 2 * ramp + cruise] = 2 * s_ramp + speed * cruise
    return s


def configuration_at(device: Device, p: ArrayLike, phi: float = 0.0) -> Array:
    """The assembled ``q`` whose handle centre is at ``p`` (3,) [m], base frame, with self-rotation ``phi`` [rad].

    The task pose of ``p`` (:func:`~nhh_pin.control.trajectory.task_poses`) through the inverse kinematics.

    Raises
    ------
    InputError
        ``p`` not (3,) finite.
    UnreachablePose
        ``p`` outside the task workspace.
    """
    p = as_vector(p, 3, "p [m]")
    return device.ik(*task_poses(device, p[None, :], [phi])[0])


def free_space_pass(device: Device, path: PassPath, speed: float, compensation: Compensation,
                    length: float = STUDY_LENGTH, errors: TwinErrors | None = REALISTIC, seed: int = 0, ramp: float = RAMP,
                    settle: float = 0.6, after: float = 0.1, dt: float = 1e-3, phi: float = 0.0) -> FreeSpacePass:
    """Drag the twin's handle along ``path`` at ``speed`` [m/s] (module docstring).

    ``length`` [m]: the distance at constant speed; the ramps add ``speed * ramp``. ``errors`` and ``seed``: the
    realistic twin, drawn from ``device`` (the CAD); ``errors=None``: the exact twin (the plant is the model, no
    friction).

    Raises
    ------
    InputError
        The start is not a task pose, or an argument out of range.
    """
    speed = as_positive(speed, "speed", "m/s")
    length, ramp = as_positive(length, "length", "m"), as_positive(ramp, "ramp", "s")
    settle, dt = as_positive(settle, "settle", "s"), as_positive(dt, "dt", "s")
    if isinstance(after, bool) or not isinstance(after, (int, float)) or not 0.0 <= after < math.inf:
        raise InputError(f"after: expected a time >= 0 [s], got {after!r}")
    if not isinstance(compensation, Compensation):
        raise InputError(f"compensation: expected a Compensation, got {type(compensation).__name__}")
    if not isinstance(path, PassPath):
        raise InputError(f"path: expected a PassPath, got {type(path).__name__}")
    cruise = length / speed
    q0 = configuration_at(device, path.start, phi)

    def target(t: float) -> Array:
        return path.point(float(pass_distance(np.array([t - settle]), speed, ramp, cruise)[0]))

    sim = SimulatedDevice(device, q0, dt=dt, errors=errors, seed=seed,
                          hand=Hand(target, stiffness=HAND_STIFFNESS, damping=HAND_DAMPING, tremor=0.0))
    deployed, loop = None, None
    if compensation.model is not None:
        model = compensation.model
        env: object = ConstantWrench(np.zeros(6))
        if compensation.friction is not None:
            env = FrictionCompensation(model, compensation.friction, None, compensation.fraction)
        if compensation.inertia != 0.0:
            env = InertiaCompensation(model, env if compensation.friction is not None else None,  # type: ignore[arg-type]
                                      compensation.inertia)
        loop = HapticLoop(model, env, SafetySettings(ramp_time=0.2))  # type: ignore[arg-type]
        deployed = DeployedLoop(loop, sim.encoders, compensation.drive or sim.drive)
        loop.start(model.fk(sim.encoders.to_joint(sim.read().counts), q_guess=sim.q))
    n = int(round((settle + 2 * ramp + cruise + after) / dt))
    t = np.empty(n)
    F = np.empty((n, 3))
    P = np.empty((n, 3))
    for k in range(n):
        if deployed is None:
            sim.write(np.zeros(4))
        else:
            deployed.cycle(sim)
        t[k] = sim.t - settle
        F[k] = sim.hand_force
        P[k] = sim.handle_position()
    first = int(round((settle + ramp + TRANSIENT) / dt))
    last = int(round((settle + ramp + cruise) / dt))
    if last - first < 10:
        raise InputError(f"the constant-speed part ({cruise:.3f} s) is too short to measure: lengthen the pass")
    window = slice(first, last)
    s = pass_distance(t, speed, ramp, cruise)
    U = np.array([path.tangent(float(x)) for x in s])
    along = np.sum(F * U, axis=1)
    rms = float(np.sqrt(np.mean(np.sum(F[window] ** 2, axis=1))))
    V = np.gradient(P, dt, axis=0)
    v = np.sum(V * U, axis=1)
    a = np.sum(np.gradient(V, dt, axis=0) * U, axis=1)
    moving = slice(int(round(settle / dt)), int(round((settle + 2 * ramp + cruise) / dt)))
    A = np.c_[a[moving], v[moving], np.ones(moving.stop - moving.start)]
    m = float(np.linalg.lstsq(A, along[moving], rcond=None)[0][0])
    status = dict(loop.cycles) if loop is not None else {}
    return FreeSpacePass(compensation.name, speed, path, t, F, along, P, window, rms, float(np.mean(along[window])), m,
                         status)


#: The tilt [rad] of the study's passes' centre (azimuth 0, mid-stroke).
STUDY_TILT = 0.2


def standard_passes(device: Device, length: float = STUDY_LENGTH, tilt: float = STUDY_TILT) -> dict[str, PassPath]:
    """The three paths of the study: their first ``length`` [m] centred at ``tilt`` [rad], azimuth 0, mid-stroke.

    A pass at ``speed`` runs on for ``speed * ramp`` beyond that (the two ramps).

    ``"lateral x"``, ``"lateral y"``: arcs at constant insertion along the handle frame's x and y at the centre;
    ``"axial"``: a line along the shaft.
    """
    qc = device.ik(0.0, tilt, 0.0, device.design.workspace.mid_stroke)
    pose = device.pose(qc).placement
    c, R = pose.translation.copy(), pose.rotation
    return {name: pass_path(kind, c, R[:, i], length) for name, kind, i in
            (("lateral x", "arc", 0), ("lateral y", "arc", 1), ("axial", "line", 2))}


def felt_mass(device: Device, q: ArrayLike, direction: ArrayLike) -> float:
    """The mass [kg] a hand that holds the handle's position (not its self-rotation) feels along ``direction`` (3,).

    The apparent inertia ``Lambda`` (:meth:`~nhh_pin.Device.apparent_inertia`) with the torsion left free: the Schur
    complement of its torsion in the translational block, along the handle-frame direction ``R^T u``.
    """
    L = device.apparent_inertia(q)
    schur = L[:3, :3] - np.outer(L[:3, 3], L[3, :3]) / L[3, 3]
    u = device.pose(q).placement.rotation.T @ as_vector(direction, 3, "direction")
    u = u / float(np.linalg.norm(u))
    return float(u @ schur @ u)


@dataclass(frozen=True, eq=False)
class Identification:
    """What the study identified on one twin.

    ``gravity``: the static identification's model (gravity base parameters and torque constants,
    :func:`~nhh_pin.analysis.identification_check.identify_on_twin`); ``friction``: the dynamic identification's
    model (:func:`~nhh_pin.identification.study.identification_run`: its Coulomb and viscous friction per tree joint).
    """

    gravity: IdentifiedModel
    friction: IdentifiedModel


def identify(device: Device, seed: int) -> Identification:
    """Both identifications of the twin ``seed`` of ``device`` (:class:`Identification`)."""
    dynamic = identification_run(device, seed).model
    assert dynamic is not None
    return Identification(identify_on_twin(device, seed).model, dynamic)


def study_compensations(device: Device, seed: int, identified: Identification) -> list[Compensation]:
    """The study's compensations on the twin ``seed`` of ``device``, with the identifications ``identified``.

    Motors off; the CAD gravity (nominal drives); the identified gravity (and the identified torque constants in
    the drives); plus 0.8 and 1.0 of the identified friction; plus all of it and :data:`STUDY_INERTIA` of the
    model's inertia (:class:`~nhh_pin.control.InertiaCompensation`, the inertia of the loop's model, the static
    identification's); plus the twin's own friction
    (what a perfect friction identification would pay: a reference, not a result).
    """
    if not isinstance(identified, Identification):
        raise InputError(f"identified: expected an Identification, got {type(identified).__name__}")
    model = Device(device.design, identified=identified.gravity)
    drive = MotorDrive().with_identified(identified.gravity)
    friction = identified.friction
    draw = REALISTIC.draw(device, seed=seed)
    return [Compensation("motors off"), Compensation("CAD gravity", device),
            Compensation("identified gravity", model, drive),
            Compensation("+ identified friction x 0.8", model, drive, friction, 0.8),
            Compensation("+ identified friction", model, drive, friction, 1.0),
            Compensation(INERTIA_ROW, model, drive, friction, 1.0, STUDY_INERTIA),
            Compensation("+ the twin's own friction (reference)", model, drive, draw, 1.0)]


def _identify(args: tuple[Design, int]) -> Identification:
    design, seed = args
    return identify(Device(design), seed)


def _passes(args: tuple[Design, int, Identification, str, tuple[float, ...], float, bool]) -> list[dict[str, Any]]:
    design, seed, identified, direction, speeds, length, traces = args
    device = Device(design)
    path = standard_passes(device, length)[direction]
    centre = device.ik(0.0, STUDY_TILT, 0.0, design.workspace.mid_stroke)
    mass = felt_mass(device, centre, path.tangent(0.5 * length))   # the tangent at the path's centre
    rows: list[dict[str, Any]] = []
    for c in study_compensations(device, seed, identified):
        for v in speeds:
            row: dict[str, Any] = {"direction": direction, "compensation": c.name, "speed": float(v), "felt_mass": mass}
            try:
                r = free_space_pass(device, path, float(v), c, length, seed=seed)
                row.update(rms_force=r.rms_force, resistance=r.resistance, apparent_mass=r.apparent_mass,
                           statuses=r.status)
                if traces and v == min(speeds):
                    w = r.t[r.window]
                    row["trace"] = {"t": r.t, "along": r.along, "window": (float(w[0]), float(w[-1]))}
            except NhhError as exc:
                row["error"] = f"{type(exc).__name__}: {exc}"
            rows.append(row)
    return rows


def transparency_study(designs: Mapping[str, Design], seed: int = 0, speeds: Sequence[float] = (0.1, 0.2, 0.3),
                       workers: int = 2, length: float = STUDY_LENGTH,
                       progress: Callable[[Iterable[Any], str, int], Iterable[Any]] | None = None,
                       traces: bool = False) -> tuple[dict[str, Identification], list[dict[str, Any]]]:
    """The identification of each design's twin ``seed``, then every standard pass under every compensation.

    In ``workers`` processes (0: here): the identifications (:func:`identify`) per design, then one task per design
    and direction.
    Returns the identifications and one row per pass: ``design``, ``direction``, ``compensation``, ``speed``
    [m/s], ``rms_force`` [N], ``resistance`` [N], ``apparent_mass`` [kg], ``felt_mass`` [kg] (the CAD's,
    :func:`felt_mass` at the pass's centre), ``statuses`` (the loop's); a failed pass has ``error`` instead.
    With ``traces``, each pass at the lowest speed also keeps ``trace``: ``t`` (n,) [s] from the start of the motion,
    ``along`` (n,) [N] the hand's force along the motion, ``window`` (first, last) [s] of the RMS window (arrays:
    pop it before writing the rows as JSON).
    """
    names = list(designs)
    show = progress or (lambda it, label, n: it)
    speeds = tuple(as_positive(v, "speed", "m/s") for v in speeds)
    pool = ProcessPoolExecutor(workers) if workers > 0 else None
    try:
        def run(fn: Callable[[Any], Any], jobs: list[Any], label: str) -> list[Any]:
            if pool is None:
                return [fn(j) for j in show(jobs, label, len(jobs))]
            futures = [pool.submit(fn, j) for j in jobs]
            for _ in show(as_completed(futures), label, len(futures)):
                pass
            return [f.result() for f in futures]

        models = dict(zip(names, run(_identify, [(designs[n], seed) for n in names], "identification"), strict=True))
        jobs = [(designs[n], seed, models[n], d, speeds, length, traces) for n in names
                for d in ("lateral x", "lateral y", "axial")]
        chunks = run(_passes, jobs, "passes")
    finally:
        if pool is not None:
            pool.shutdown()
    rows = [{"design": name, **row} for name, chunk in zip([n for n in names for _ in range(3)], chunks, strict=True)
            for row in chunk]
    return models, rows
