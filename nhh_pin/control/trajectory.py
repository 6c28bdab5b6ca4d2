"""Reference trajectories of position control: joint trajectories sampled uniformly, planned or given, checked.

A :class:`JointTrajectory` is what :class:`~nhh_pin.control.position.PositionLoop` follows: the actuated
joints ``(theta1, theta2, theta3, T)`` [rad, rad, rad, m], their rates and accelerations, the assembled
configuration and the gravity compensation's motor torques [N m] at every sample, every ``dt`` [s]. Built
from assembled configurations (:meth:`JointTrajectory.from_configurations`), or planned:

* :func:`joint_move`: jerk-limited, time-synchronised, from a state to a configuration in joint space
  (`ruckig <https://github.com/pantor/ruckig>`_), the configurations by warm-started forward kinematics;
* :func:`handle_move`: from a configuration to a task pose along the handle's natural path (the shaft
  direction by spherical interpolation, ``T`` and ``phi`` linearly), time-scaled by ruckig under handle
  speed, acceleration and jerk limits, the configurations by the analytic inverse kinematics;
* :func:`handle_trajectory`: handle positions [m] (base frame) and self-rotations [rad] sampled every
  ``dt``, through the inverse kinematics; :func:`time_scaled_path` samples a geometric handle path
  under speed, acceleration and jerk limits.

Handle position ``p`` and task pose: ``T = |p|``, the shaft axis ``s = p / T = (sin psi sin theta, -cos psi
sin theta, cos theta)`` (:mod:`nhh_pin.kinematics.conventions`). Every pose is checked against the design's
task workspace (cone, stroke, self-rotation) and the joint limits (:class:`~nhh_pin.errors.UnreachablePose`),
every trajectory against the rate and acceleration limits it is checked with (:meth:`JointTrajectory.check`,
:class:`~nhh_pin.errors.InputError`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from ruckig import InputParameter, Result, Ruckig, Trajectory

from ..errors import AssemblyError, InputError, JointLimitError, NhhError, UnreachablePose
from ..model import Device
from ..validation import as_scalar

__all__ = ["JOINT_UNITS", "JointTrajectory", "handle_move", "handle_trajectory", "joint_move", "sample_terms",
           "task_poses", "time_scaled_path"]

Vector = NDArray[np.float64]
#: Name and units of each actuated joint (for messages).
JOINT_UNITS = (("theta1", "rad"), ("theta2", "rad"), ("theta3", "rad"), ("T", "m"))
#: Longest trajectory accepted [samples] (10 min at 1 kHz).
MAX_SAMPLES = 600_000
#: Slack on the rate and acceleration limits (ruckig meets them to round-off; finite differences to O(dt^2)).
_LIMIT_SLACK = 1e-6


def _positive(name: str, value: object) -> float:
    v = as_scalar(value, name)
    if not v > 0:
        raise InputError(f"{name}: expected a positive finite value, got {value!r}")
    return v


def _positive4(name: str, value: object) -> Vector:
    try:
        arr = np.array(value, dtype=float).reshape(4)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: expected 4 positive finite values [rad x 3, m units], got {value!r}") from exc
    if not (np.isfinite(arr).all() and (arr > 0).all()):
        raise InputError(f"{name}: expected 4 positive finite values, got {arr.tolist()}")
    return arr


def _readonly(a: Vector) -> Vector:
    a = np.ascontiguousarray(a, dtype=np.float64)
    a.flags.writeable = False
    return a


def _unit(j: int, order: int) -> str:
    name, unit = JOINT_UNITS[j]
    return f"{name} [{unit}{('', '/s', '/s^2', '/s^3')[order]}]"


def sample_terms(device: Device, q: Vector) -> tuple[Vector, Vector]:
    """What a trajectory carries at the assembled configuration ``q`` (nq,) of ``device``.

    The gravity compensation's motor torques (4,) [N m] and the actuated inertia ``S^T M S`` (4, 4)
    [kg m^2, kg m, kg] (rotor inertia included).
    """
    S = device.velocity_map(q, check_closure=False)
    return device.gravity_motor_torques(q), S.T @ device.dynamics.mass_matrix(q) @ S


@dataclass(frozen=True, eq=False)
class JointTrajectory:
    """A joint trajectory sampled every ``dt`` [s] from its start (arrays read-only).

    Attributes
    ----------
    dt : float
        Sample period [s].
    q : numpy.ndarray
        (n, 4) actuated joints ``(theta1, theta2, theta3, T)`` [rad, rad, rad, m].
    qd : numpy.ndarray
        (n, 4) their rates [rad/s x 3, m/s].
    qdd : numpy.ndarray
        (n, 4) their accelerations [rad/s^2 x 3, m/s^2].
    configurations : numpy.ndarray
        (n, nq) the assembled tree configuration at each sample.
    gravity : numpy.ndarray
        (n, 4) the gravity compensation's motor torques [N m] at each sample
        (:meth:`~nhh_pin.Device.gravity_motor_torques`).
    inertia : numpy.ndarray
        (n, 4, 4) the actuated joints' inertia ``S^T M S`` at each sample [kg m^2, kg m, kg] (rotor inertia
        included; ``S`` the velocity map, ``M`` the tree's mass matrix).
    """

    dt: float
    q: Vector
    qd: Vector
    qdd: Vector
    configurations: Vector
    gravity: Vector
    inertia: Vector

    def __post_init__(self) -> None:
        """Shapes and finiteness (a trajectory built by hand, not through :meth:`from_configurations`)."""
        dt = self.dt
        if not (isinstance(dt, (int, float, np.floating)) and not isinstance(dt, bool) and math.isfinite(dt) and dt > 0):
            raise InputError(f"JointTrajectory.dt: expected a positive period [s], got {dt!r}")
        n = np.shape(self.q)[0] if np.ndim(self.q) == 2 else -1
        shapes = {"q": (n, 4), "qd": (n, 4), "qdd": (n, 4), "gravity": (n, 4), "inertia": (n, 4, 4)}
        for name, shape in shapes.items():
            a = np.asarray(getattr(self, name))
            if n < 1 or a.shape != shape or not np.isfinite(a).all():
                raise InputError(f"JointTrajectory.{name}: expected finite values of shape {shape}, got shape {a.shape}"
                                 + ("" if a.shape != shape else " with non-finite values"))
        c = np.asarray(self.configurations)
        if c.ndim != 2 or c.shape[0] != n or not np.isfinite(c).all():
            raise InputError(f"JointTrajectory.configurations: expected finite values of shape ({n}, nq), got {c.shape}")

    @property
    def samples(self) -> int:
        """Number of samples."""
        return int(self.q.shape[0])

    @property
    def duration(self) -> float:
        """``(samples - 1) dt`` [s]."""
        return (self.samples - 1) * self.dt

    @property
    def times(self) -> Vector:
        """The sample times (n,) [s] from the start."""
        return np.arange(self.samples, dtype=np.float64) * self.dt

    @classmethod
    def from_configurations(cls, device: Device, configurations: ArrayLike, dt: float, qd: ArrayLike | None = None,
                            qdd: ArrayLike | None = None) -> JointTrajectory:
        """The trajectory through assembled configurations (n, nq) sampled every ``dt`` [s].

        Each configuration is checked (shape, finite, closed loops: :meth:`~nhh_pin.Device.check_q`) and must
        lie within the joint limits and away from parallel singularities. The rates and accelerations are
        ``qd``, ``qdd`` (n, 4) when given (a planner's exact values), else second-order finite differences of the
        actuated joints (``numpy.gradient``).

        Raises
        ------
        InputError
            Bad ``dt``, shapes, non-finite values, fewer than 1 or more than 600 000 samples.
        ClosureViolation
            A configuration that does not close the loops.
        JointLimitError
            A joint outside its limits (the message names the sample, its time and the joint).
        SingularConfigurationError
            A configuration at a parallel singularity.
        """
        dt = _positive("dt", dt)
        try:
            Q = np.array(configurations, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InputError(f"configurations: expected an (n, {device.model.nq}) array, got {configurations!r}") \
                from exc
        nq = device.model.nq
        if Q.ndim != 2 or Q.shape[1] != nq or not 1 <= Q.shape[0] <= MAX_SAMPLES:
            raise InputError(f"configurations: expected an (n, {nq}) array with 1 <= n <= {MAX_SAMPLES}, "
                             f"got shape {Q.shape}")
        bad = np.flatnonzero(~np.isfinite(Q).all(axis=1))
        if bad.size:
            raise InputError(f"configurations: sample {bad[0]} (t = {bad[0] * dt:.4f} s) is not finite: "
                             f"{Q[bad[0]].tolist()}")
        lo, hi = device.lower - 1e-9, device.upper + 1e-9
        out = ~((Q >= lo) & (Q <= hi))
        if out.any():
            k, j = (int(x) for x in np.argwhere(out)[0])
            raise JointLimitError(f"configurations: sample {k} (t = {k * dt:.4f} s): joint {device.joint_names[j]} = "
                                  f"{Q[k, j]:.6g} not in [{device.lower[j]:.6g}, {device.upper[j]:.6g}]")
        gravity, inertia = np.empty((Q.shape[0], 4)), np.empty((Q.shape[0], 4, 4))
        for k in range(Q.shape[0]):
            gravity[k], inertia[k] = sample_terms(device, device.check_q(Q[k]))
        qa = Q[:, device.actuated_idx]
        rates = _derivative(qa, dt) if qd is None else _given(qd, qa.shape, "qd")
        acc = _derivative(rates, dt) if qdd is None else _given(qdd, qa.shape, "qdd")
        return cls(dt, _readonly(qa), _readonly(rates), _readonly(acc), _readonly(Q), _readonly(gravity),
                   _readonly(inertia))

    def check(self, max_velocity: ArrayLike, max_acceleration: ArrayLike, max_jerk: ArrayLike | None = None) -> None:
        """Refuse a trajectory faster than ``max_velocity``, ``max_acceleration`` or ``max_jerk`` (4,) each.

        [rad/s x 3, m/s; rad/s^2 x 3, m/s^2; rad/s^3 x 3, m/s^3]. The jerk (checked when ``max_jerk`` is given) is
        the accelerations' difference between consecutive samples over ``dt``: a jerk-limited plan's exact
        accelerations meet their limit to round-off.

        Raises
        ------
        InputError
            The first sample and joint beyond a limit, with its value and the limit.
        """
        checks = [(self.qd, _positive4("max_velocity", max_velocity)),
                  (self.qdd, _positive4("max_acceleration", max_acceleration))]
        if max_jerk is not None:
            checks.append((np.diff(self.qdd, axis=0) / self.dt, _positive4("max_jerk", max_jerk)))
        for order, (values, limit) in enumerate(checks, start=1):
            over = ~(np.abs(values) <= limit * (1 + _LIMIT_SLACK) + _LIMIT_SLACK)  # NaN is over
            if over.any():
                k, j = (int(x) for x in np.argwhere(over)[0])
                what = ("rate", "acceleration", "jerk")[order - 1]
                raise InputError(f"trajectory: joint {_unit(j, order)} {what} {values[k, j]:.6g} at t = "
                                 f"{k * self.dt:.4f} s exceeds the limit {limit[j]:.6g}")

    def handle_positions(self, device: Device) -> Vector:
        """The handle position (n, 3) [m] (base frame) at each sample."""
        return np.array([device.pose(q, check_closure=False).placement.translation for q in self.configurations])


def _given(values: ArrayLike, shape: tuple[int, ...], name: str) -> Vector:
    arr = np.array(values, dtype=float)
    if arr.shape != shape or not np.isfinite(arr).all():
        raise InputError(f"{name}: expected finite values of shape {shape}, got shape {arr.shape}")
    return arr


def _derivative(x: Vector, dt: float) -> Vector:
    """Second-order finite differences along the samples (zeros for fewer than 3 samples)."""
    if x.shape[0] < 3:
        return np.zeros_like(x)
    return np.gradient(x, dt, axis=0, edge_order=2)


def _ruckig_samples(start: Vector, goal: Vector, v: Vector, a: Vector, j: Vector, dt: float,
                    start_rate: Vector | None = None, start_acceleration: Vector | None = None
                    ) -> tuple[Vector, Vector, Vector]:
    """Positions, rates, accelerations (n, dofs) of ruckig's time-optimal synchronised move, every ``dt``."""
    dofs = start.size
    inp = InputParameter(dofs)
    inp.current_position = start.tolist()
    inp.current_velocity = (np.zeros(dofs) if start_rate is None else start_rate).tolist()
    inp.current_acceleration = (np.zeros(dofs) if start_acceleration is None else start_acceleration).tolist()
    inp.target_position = goal.tolist()
    inp.target_velocity = [0.0] * dofs
    inp.target_acceleration = [0.0] * dofs
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = v.tolist(), a.tolist(), j.tolist()
    traj = Trajectory(dofs)
    result = Ruckig(dofs).calculate(inp, traj)
    if result != Result.Working:
        raise InputError(f"no trajectory from {start.tolist()} to {goal.tolist()} within the limits "
                         f"(velocity {v.tolist()}, acceleration {a.tolist()}, jerk {j.tolist()}): ruckig says {result}")
    n = int(math.ceil(traj.duration / dt - 1e-9)) + 1
    if n > MAX_SAMPLES:
        raise InputError(f"the move lasts {traj.duration:.1f} s: more than {MAX_SAMPLES} samples of {dt} s")
    P, V, A = np.empty((n, dofs)), np.empty((n, dofs)), np.empty((n, dofs))
    for k in range(n):
        P[k], V[k], A[k] = traj.at_time(min(k * dt, traj.duration))
    return P, V, A


def joint_move(device: Device, start: ArrayLike, goal: ArrayLike, max_velocity: ArrayLike,
               max_acceleration: ArrayLike, max_jerk: ArrayLike, dt: float = 1e-3,
               start_rate: ArrayLike | None = None, start_acceleration: ArrayLike | None = None) -> JointTrajectory:
    """A jerk-limited move in joint space from the configuration ``start`` to ``goal`` (nq,), at rest at the end.

    ruckig's time-optimal move of the actuated joints, the four synchronised to end together, from the
    rates ``start_rate`` and accelerations ``start_acceleration`` (4,) (default at rest), within
    ``max_velocity``, ``max_acceleration``, ``max_jerk`` (4,) [rad/s x 3, m/s; /s^2; /s^3]; the configurations
    by forward kinematics warm-started from ``start`` (the assembly mode kept).

    Raises
    ------
    InputError
        Bad limits, a start state beyond them, non-finite values.
    UnreachablePose
        The move leaves the assembled set or the joint limits, or reaches ``goal``'s joints in another
        assembly mode (move in handle space instead: :func:`handle_move`).
    """
    q0, q1 = device.check_q(start), device.check_q(goal)
    v, a, j = (_positive4(n, x) for n, x in (("max_velocity", max_velocity), ("max_acceleration", max_acceleration),
                                             ("max_jerk", max_jerk)))
    rate = None if start_rate is None else _given(start_rate, (4,), "start_rate")
    acc = None if start_acceleration is None else _given(start_acceleration, (4,), "start_acceleration")
    P, V, A = _ruckig_samples(device.actuated(q0), device.actuated(q1), v, a, j, _positive("dt", dt), rate, acc)
    Q = np.empty((P.shape[0], device.model.nq))
    guess = q0
    for k in range(P.shape[0]):
        try:
            guess = Q[k] = device.fk(P[k], q_guess=guess)
        except (AssemblyError, JointLimitError) as exc:
            raise UnreachablePose(f"the joint-space move leaves the device's reach at t = {k * dt:.4f} s "
                                  f"(joints {np.round(P[k], 6).tolist()}): {exc}; move in handle space") from exc
    if np.abs(Q[-1] - q1).max() > 1e-6:
        raise UnreachablePose("the joint-space move reaches the goal's joints in another assembly mode "
                              f"(configurations differ by {np.abs(Q[-1] - q1).max():.3g}); move in handle space")
    traj = JointTrajectory.from_configurations(device, Q, dt, V, A)
    traj.check(v, a)
    return traj


def task_poses(device: Device, positions: ArrayLike, phi: ArrayLike) -> Vector:
    """Task poses (n, 4) ``(psi, theta, phi, T)`` [rad, rad, rad, m] of handle positions (n, 3) [m] and ``phi`` (n,).

    ``psi`` is continuous along the samples (kept from the previous sample on the cone axis, where it is
    undefined). Every pose must lie in the design's task workspace.

    Raises
    ------
    InputError
        Shapes, non-finite values.
    UnreachablePose
        A pose outside the task workspace (the message names the sample and what is out).
    """
    try:
        p = np.array(positions, dtype=float)
        f = np.array(phi, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"positions, phi: expected (n, 3) and (n,) numbers, got {positions!r}, {phi!r}") from exc
    if p.ndim != 2 or p.shape[1] != 3 or f.shape != (p.shape[0],) or not 1 <= p.shape[0] <= MAX_SAMPLES:
        raise InputError(f"positions, phi: expected shapes (n, 3) and (n,) with 1 <= n <= {MAX_SAMPLES}, got "
                         f"{p.shape} and {f.shape}")
    for name, arr in (("positions", p), ("phi", f)):
        bad = np.flatnonzero(~np.isfinite(arr.reshape(p.shape[0], -1)).all(axis=1))
        if bad.size:
            raise InputError(f"{name}: sample {bad[0]} is not finite: {arr[bad[0]].tolist()}")
    T = np.linalg.norm(p, axis=1)
    lateral = np.hypot(p[:, 0], p[:, 1])
    theta = np.arctan2(lateral, p[:, 2])
    psi = np.arctan2(p[:, 0], -p[:, 1])
    on_axis = lateral < 1e-12
    for k in range(p.shape[0]):  # psi undefined on the axis: keep the previous one
        if on_axis[k]:
            psi[k] = psi[k - 1] if k else 0.0
    psi = np.unwrap(psi)
    w = device.design.workspace
    lo, hi = w.stroke_range
    checks = ((theta > w.cone_half_angle + 1e-9, "tilt", theta, math.degrees(w.cone_half_angle), "deg", math.degrees),
              (T < lo - 1e-9, "T", T, lo, "m (below the stroke)", float),
              (T > hi + 1e-9, "T", T, hi, "m (beyond the stroke)", float),
              (np.abs(f) > w.self_rotation_max + 1e-9, "|phi|", np.abs(f), math.degrees(w.self_rotation_max), "deg",
               math.degrees))
    for mask, name, values, limit, unit, conv in checks:
        if mask.any():
            k = int(np.flatnonzero(mask)[0])
            raise UnreachablePose(f"sample {k}: handle at {np.round(p[k] * 1000, 3).tolist()} mm, phi = "
                                  f"{math.degrees(f[k]):.3f} deg is outside the task workspace: {name} = "
                                  f"{conv(values[k]):.6g} against the limit {limit:.6g} {unit}")
    return np.column_stack([psi, theta, f, T])


def handle_trajectory(device: Device, positions: ArrayLike, phi: ArrayLike, dt: float = 1e-3) -> JointTrajectory:
    """The joint trajectory of handle positions (n, 3) [m] (base frame) and self-rotations ``phi`` (n,) [rad].

    Sampled every ``dt`` [s]; each pose through the analytic inverse kinematics (:meth:`~nhh_pin.Device.ik`),
    the rates and accelerations by finite differences. Check it against the rate limits
    (:meth:`JointTrajectory.check`) before following it (:meth:`~nhh_pin.control.position.PositionLoop.follow`
    does).

    Raises
    ------
    InputError
        Shapes, non-finite values, bad ``dt``.
    UnreachablePose
        A pose outside the task workspace or the device's reach (the message names the sample).
    """
    dt = _positive("dt", dt)
    poses = task_poses(device, positions, phi)
    Q = np.empty((poses.shape[0], device.model.nq))
    for k, pose in enumerate(poses):
        try:
            Q[k] = device.ik(*pose)
        except UnreachablePose as exc:
            raise UnreachablePose(f"sample {k} (t = {k * dt:.4f} s): {exc}") from exc
    return JointTrajectory.from_configurations(device, Q, dt)


def time_scaled_path(device: Device, path: Callable[[Vector], tuple[ArrayLike, ArrayLike]], length: float,
                     speed: float, acceleration: float, jerk: float, dt: float = 1e-3) -> JointTrajectory:
    """A handle path followed from rest to rest under speed, acceleration and jerk limits along it.

    ``path(s)`` maps path parameters ``s`` (m,) in ``[0, length]`` [m] to handle positions (m, 3) [m]
    (base frame) and self-rotations (m,) [rad]; with ``s`` the arc length (``|dp/ds| = 1``) the limits
    [m/s, m/s^2, m/s^3] are the handle's along the path. ruckig's 1-D time-optimal profile of ``s``,
    sampled every ``dt`` [s], through :func:`handle_trajectory`.

    Raises
    ------
    InputError, UnreachablePose
        As :func:`handle_trajectory`; bad limits or length; a path that does not return the shapes.
    """
    length = _positive("length", length)
    lim = np.array([_positive(n, x) for n, x in (("speed", speed), ("acceleration", acceleration), ("jerk", jerk))])
    s, _, _ = _ruckig_samples(np.zeros(1), np.array([length]), lim[:1], lim[1:2], lim[2:], _positive("dt", dt))
    try:
        positions, phi = path(np.clip(s[:, 0], 0.0, length))
    except NhhError:
        raise
    except Exception as exc:  # noqa: BLE001 - the caller's function
        raise InputError(f"path: expected a function s -> (positions (m, 3), phi (m,)), it raised {exc!r}") from exc
    return handle_trajectory(device, positions, phi, dt)


def handle_move(device: Device, start: ArrayLike, goal: tuple[float, float, float, float], speed: float,
                acceleration: float, jerk: float, torsion_speed: float, torsion_acceleration: float,
                torsion_jerk: float, dt: float = 1e-3, joint_velocity: ArrayLike | None = None,
                joint_acceleration: ArrayLike | None = None) -> JointTrajectory:
    """A move from the configuration ``start`` (nq,) to the task pose ``goal`` ``(psi, theta, phi, T)``.

    The shaft direction by spherical interpolation (a great circle: it stays in the cone), ``T`` and
    ``phi`` linearly in one parameter, time-scaled by ruckig (from rest to rest) so that the handle's
    path speed, acceleration and jerk stay within ``speed`` [m/s], ``acceleration`` [m/s^2], ``jerk``
    [m/s^3] and the self-rotation's within ``torsion_*`` [rad/s, rad/s^2, rad/s^3]; each sample through
    the inverse kinematics.

    With ``joint_velocity`` and ``joint_acceleration`` (4,) [rad/s x 3, m/s; rad/s^2 x 3, m/s^2], the move is
    slowed down along the same path until the actuated joints stay within them too: the handle's limits are scaled
    by ``f``, ``f^2`` and ``f^3`` (ruckig's time-optimal profile is then the same profile ``1/f`` times slower),
    ``f`` from the largest excess, a few times at most.

    Raises
    ------
    InputError
        Bad limits, non-finite values; a move still beyond the joint limits after slowing down.
    UnreachablePose
        ``goal`` (or a pose on the way) outside the task workspace or the device's reach.
    """
    traj = _handle_move(device, start, goal, speed, acceleration, jerk, torsion_speed, torsion_acceleration,
                        torsion_jerk, dt)
    steps = np.abs(np.diff(traj.q[:, :3], axis=0))
    if (steps > math.pi / 2).any():  # a revolute joint wraps from one end of its branch to the other: no time scale helps
        k, j = (int(x) for x in np.argwhere(steps > math.pi / 2)[0])
        raise InputError(f"handle_move: joint {_unit(j, 0)} jumps by {steps[k, j]:.4g} between samples {k} and {k + 1}: "
                         "the path crosses the end of its range; plan the move through another pose")
    if joint_velocity is None and joint_acceleration is None:
        return traj
    if joint_velocity is None or joint_acceleration is None:
        raise InputError("joint_velocity and joint_acceleration: give both, or neither")
    vmax, amax = _positive4("joint_velocity", joint_velocity), _positive4("joint_acceleration", joint_acceleration)
    f = 1.0
    for _ in range(_SLOWDOWNS):
        excess = max(float(np.max(np.abs(traj.qd) / vmax)), math.sqrt(float(np.max(np.abs(traj.qdd) / amax))))
        if excess <= 1.0:
            break
        f /= excess * 1.02
        traj = _handle_move(device, start, goal, speed * f, acceleration * f**2, jerk * f**3, torsion_speed * f,
                            torsion_acceleration * f**2, torsion_jerk * f**3, dt)
    traj.check(vmax, amax)  # the last plan, or the error naming what is still beyond
    return traj


#: how many times :func:`handle_move` slows a move down to keep the joints within their limits
_SLOWDOWNS = 6


def _handle_move(device: Device, start: ArrayLike, goal: tuple[float, float, float, float], speed: float,
                 acceleration: float, jerk: float, torsion_speed: float, torsion_acceleration: float,
                 torsion_jerk: float, dt: float) -> JointTrajectory:
    q0 = device.check_q(start)
    pose0 = device.pose(q0)
    g = tuple(as_scalar(x, n) for x, n in zip(goal, ("psi", "theta", "phi", "T"), strict=True)) \
        if isinstance(goal, (tuple, list, np.ndarray)) and len(goal) == 4 else None
    if g is None:
        raise InputError(f"goal: expected a task pose (psi, theta, phi, T) [rad, rad, rad, m], got {goal!r}")
    psi1, theta1, phi1, T1 = g
    s0 = pose0.placement.rotation[:, 2]
    s1 = np.array([math.sin(psi1) * math.sin(theta1), -math.cos(psi1) * math.sin(theta1), math.cos(theta1)])
    task_poses(device, (T1 * s1)[None], [phi1])  # the goal in the task workspace, before planning
    device.ik(*g)  # ... and within reach
    angle = math.acos(min(1.0, max(-1.0, float(s0 @ s1))))

    def along(u: Vector) -> tuple[Vector, Vector]:
        if angle < 1e-12:
            dirs = np.tile(s0, (u.size, 1))
        else:
            dirs = (np.sin((1 - u) * angle)[:, None] * s0 + np.sin(u * angle)[:, None] * s1) / math.sin(angle)
        T = pose0.T + u * (T1 - pose0.T)
        return dirs * T[:, None], pose0.phi + u * (phi1 - pose0.phi)

    fine = np.linspace(0.0, 1.0, 201)
    p_fine, _ = along(fine)
    length = float(np.linalg.norm(np.diff(p_fine, axis=0), axis=1).sum())  # the handle's path length [m]
    turn = abs(phi1 - pose0.phi)
    scale = np.array([length, length, length, turn, turn, turn])
    limits = np.array([_positive(n, x) for n, x in (("speed", speed), ("acceleration", acceleration), ("jerk", jerk),
                                                    ("torsion_speed", torsion_speed),
                                                    ("torsion_acceleration", torsion_acceleration),
                                                    ("torsion_jerk", torsion_jerk))])
    with np.errstate(divide="ignore"):
        per_unit = np.where(scale > 1e-12, limits / np.maximum(scale, 1e-300), np.inf)
    v, a, j = (min(per_unit[k], per_unit[k + 3]) for k in range(3))
    dt = _positive("dt", dt)
    if not math.isfinite(v):  # already there: hold
        return JointTrajectory.from_configurations(device, q0[None], dt)
    # the path parameter's speed is not uniform in the handle's (T changes along it): bound its stretch
    stretch = float(np.linalg.norm(np.diff(p_fine, axis=0), axis=1).max() * 200.0 / max(length, 1e-300))
    v, a, j = v / max(stretch, 1.0), a / max(stretch, 1.0), j / max(stretch, 1.0)
    u, _, _ = _ruckig_samples(np.zeros(1), np.ones(1), np.array([v]), np.array([a]), np.array([j]), dt)
    positions, phi = along(np.clip(u[:, 0], 0.0, 1.0))
    return handle_trajectory(device, positions, phi, dt)
