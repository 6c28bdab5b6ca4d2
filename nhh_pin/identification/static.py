"""The static-pose experiment: random poses, each crossed slowly from both sides, the motor torques logged.

At rest the motors hold the chain against gravity, ``tau_a = Y_g(q) p``
(:meth:`ClosedChainRegressor.gravity_regressor`), plus whatever the joints' **Coulomb friction** holds: any effort
within its band keeps a joint still (the twin's regularised friction lets it creep at ~1e-4 rad/s, a count in
seconds). One holding torque is therefore indeterminate by the friction band. On the twin the band (10-40 mN m per
motor) is larger than the gravity torques of motors 1-3 (a few mN m).

**Measured, and why the poses are crossed rather than held.** Approaching a pose from ``qa - delta`` and from
``qa + delta``, settling and averaging the commands at rest left both-side errors of up to 15-18 mN m (paper
design, twin seed 3): at rest the command is the position loop's integral, set by the approach's history, and the
friction takes up whatever is left, differently on each side. Crossing the pose at a slow constant rate instead,
from ``qa - delta`` to ``qa + delta`` (side 0) and back (side 1), every joint moves, and the friction is an odd
function of the rates (``c tanh(w / v_s) + b w``): the two sides' average cancels it, Coulomb and viscous alike,
to what the loop's ripple and slow transients leave (mostly < 0.5 mN m, 1-3 mN m at some poses and runs, on the
twin). The inertia's part is zero at constant rate, the velocity-product terms ~1e-5 mN m. The window is the
cruise's middle: the mean encoder reading over it is the pose.

:func:`static_plan` draws the poses (:meth:`~nhh_pin.Device.random_pose`, refusing those closer to a parallel
singularity than ``min_index``, or whose approach points leave the joint limits) and orders them by a greedy
nearest-neighbour tour whose legs are straight joint paths that stay assembled and away from singularities.
:func:`run_static_experiment` runs it through a :class:`~nhh_pin.control.PositionLoop` on anything with the
driver interface (``read() -> Reading``, ``write(currents)``; :class:`~nhh_pin.hardware.SimulatedDevice`): per
pose a jerk-limited joint move to ``qa - delta``, then the two :func:`crossing` of ``2 settle + window`` [s] each,
the motor torque commands [N m] averaged over the middle ``window`` (with their standard deviation) and the
encoders' mean reading. The log (:class:`StaticLog`) is what :mod:`nhh_pin.identification.gravity` and
:mod:`nhh_pin.identification.payload` fit; :func:`run_on_twin` runs a plan on a realistic twin.

Units: joints ``(theta1, theta2, theta3, T)`` [rad, rad, rad, m], motor torques [N m], times [s].
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..control import PositionLoop, PositionSettings
from ..control.trajectory import JointTrajectory, handle_move, joint_move
from ..errors import IdentificationError, InputError, NhhError, SingularConfigurationError, UnreachablePose
from ..hardware import Driver, Encoders, MotorDrive, SimulatedDevice, TwinErrors
from ..hardware.payload import Payload
from ..model import Device
from ..validation import as_positive, as_vector

__all__ = ["DEFAULT_DELTA", "EXPERIMENT_SETTINGS", "StaticLog", "StaticPlan", "crossing", "frozen_friction_from",
           "run_on_twin", "run_static_experiment", "static_plan"]

Array = NDArray[np.float64]
#: The singularity index the identification's experiments (static poses, excitations, calibration runs) may plan
#: down to: their moves are slow, and the excitations are designed for twice it on coarse samples; the position
#: controller's default floor (5e-3) is for random moves at full speed.
EXPERIMENT_SINGULARITY_INDEX = 1e-3
#: Position control during the experiment: the defaults but the rate filter's cutoff, 30 Hz instead of 300 (the
#: damping's response to the encoders' quantisation is the torque's ripple: 10 mN m RMS at 300 Hz, 4 at 30 Hz, measured
#: with the damping ratio of 0.4 then; 0.6, today's default, raises it by 15-20 %, e.g. 2.95-3.66 to 3.37-4.29 mN m per motor
#: on twin seed 3 by a review), and with it the rate bound doubled (the filter's lag adds to the rate error of the
#: moves between poses); plans may come to :data:`EXPERIMENT_SINGULARITY_INDEX`.
EXPERIMENT_SETTINGS = PositionSettings(velocity_cutoff=30.0, rate_bound=(0.6, 0.6, 0.6, 0.06),
                                       min_singularity_index=EXPERIMENT_SINGULARITY_INDEX)
#: Default approach offsets ``delta`` (4,) [rad x 3, m]: the crossing of a pose spans ``2 delta``.
DEFAULT_DELTA = (0.01, 0.01, 0.01, 0.001)


@dataclass(frozen=True, eq=False)
class StaticPlan:
    """The poses of a static experiment and how each is approached (module docstring).

    Attributes
    ----------
    poses : numpy.ndarray
        (N, 4) task poses ``(psi, theta, phi, T)`` [rad, rad, rad, m], in the order they are visited.
    configurations : numpy.ndarray
        (N, nq) their assembled configurations.
    approach : numpy.ndarray
        (N, 2, nq) the configurations approached from: ``qa - delta`` (side 0) and ``qa + delta`` (side 1).
    delta : numpy.ndarray
        (4,) the approach offsets [rad x 3, m].
    settle, window : float
        Still time before the averaging window, and the window [s].
    """

    poses: Array
    configurations: Array
    approach: Array
    delta: Array
    settle: float
    window: float

    @property
    def n(self) -> int:
        """The number of poses."""
        return int(self.poses.shape[0])


def static_plan(device: Device, n: int, seed: int = 0, delta: ArrayLike = DEFAULT_DELTA, settle: float = 0.2,
                window: float = 0.3, min_index: float = 0.02, max_tries: int = 10_000) -> StaticPlan:
    """``n`` random static poses of ``device``, each with its two approach points (module docstring).

    Parameters
    ----------
    device : Device
        The model the experiment is planned on (the CAD: only its kinematics matters here).
    n : int
        Poses (>= 1).
    seed : int
        Seed of the poses.
    delta : array_like
        (4,) approach offsets [rad x 3, m] (> 0).
    settle, window : float
        [s] (> 0).
    min_index : float
        Smallest parallel-singularity index (:meth:`~nhh_pin.Device.parallel_singularity_index`) of a pose and of
        its approach points (default 0.02, twenty times position control's limit: nearer, the passive joints' friction,
        reflected through the large velocity map, left errors of ~10 mN m after the two sides' average on the twin).
    max_tries : int
        Random poses drawn at most.

    Raises
    ------
    InputError
        Bad arguments, or fewer than ``n`` acceptable poses in ``max_tries`` draws.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise InputError(f"n: expected an integer >= 1, got {n!r}")
    d = as_vector(delta, 4, "delta [rad x 3, m]")
    if np.any(d <= 0):
        raise InputError(f"delta: expected positive offsets [rad x 3, m], got {d.tolist()}")
    settle, window = as_positive(settle, "settle", "s"), as_positive(window, "window", "s")
    rng = np.random.default_rng(seed)
    act = device.actuated_idx
    lo, hi = device.lower[act], device.upper[act]
    pool: list[tuple[tuple[float, float, float, float], Array, list[Array]]] = []
    tries = 0
    while len(pool) < 3 * n:  # candidates; the tour takes n of them
        tries += 1
        if tries > max_tries:
            break
        pose = device.random_pose(rng)
        try:
            q = device.ik(*pose)
            qa = device.actuated(q)
            if np.any(qa - d < lo) or np.any(qa + d > hi):
                continue
            sides = [device.fk(qa - d, q_guess=q), device.fk(qa + d, q_guess=q)]
            if min(device.parallel_singularity_index(x) for x in [q, *sides]) < min_index:
                continue
        except NhhError:
            continue
        pool.append((pose, q, sides))
    # a greedy nearest-neighbour tour from the home, each leg a straight joint path that stays assembled and away
    # from singularities (what the experiment's joint moves follow)
    scale = np.array([1.0, 1.0, 1.0, 10.0])
    here = device.q_home
    chosen: list[int] = []
    left = list(range(len(pool)))
    while len(chosen) < n and left:
        left.sort(key=lambda i: float(np.linalg.norm((device.actuated(pool[i][2][0]) - device.actuated(here)) * scale)))
        for i in left:
            if _straight_path_ok(device, here, pool[i][2][0], 0.2 * min_index):
                chosen.append(i)
                left.remove(i)
                here = pool[i][2][0]
                break
        else:
            break
    if len(chosen) < n:
        raise InputError(f"static_plan: only {len(chosen)} of {n} poses away from singularities (index >= "
                         f"{min_index}) and joined by straight joint paths ({tries} draws)")
    return StaticPlan(np.array([pool[i][0] for i in chosen]), np.array([pool[i][1] for i in chosen]),
                      np.array([pool[i][2] for i in chosen]), d, settle, window)


def _straight_path_ok(device: Device, q_from: Array, q_to: Array, min_index: float, samples: int = 25) -> bool:
    """Whether the straight joint path from ``q_from`` to ``q_to`` stays assembled, in one mode, above ``min_index``."""
    a0, a1 = device.actuated(q_from), device.actuated(q_to)
    guess = q_from
    try:
        for s in np.linspace(0.0, 1.0, samples)[1:]:
            guess = device.fk(a0 + s * (a1 - a0), q_guess=guess)
            if device.parallel_singularity_index(guess) < min_index:
                return False
    except NhhError:
        return False
    return bool(np.abs(guess - q_to).max() < 1e-6)


@dataclass(frozen=True, eq=False)
class StaticLog:
    """What a static experiment measured (module docstring). Side 0 crossed upwards (from qa - delta), side 1 back.

    Attributes
    ----------
    design_vector : numpy.ndarray
        ``[L1, L2, L3, a, H]`` [m] of the device it ran on.
    poses : numpy.ndarray
        (N, 4) the planned task poses [rad, rad, rad, m].
    qa : numpy.ndarray
        (N, 2, 4) the encoders' mean reading of the actuated joints over each window [rad x 3, m].
    torque : numpy.ndarray
        (N, 2, 4) the mean motor torque commands over each window [N m] (the controller's: nominal torque constants).
    torque_std : numpy.ndarray
        (N, 2, 4) their standard deviation over the window [N m].
    t : numpy.ndarray
        (N, 2) the start of each window [s] (the driver's clock).
    window : float
        The averaging window [s].
    duration : float
        Simulated (or real) time of the whole experiment [s], by the driver's clock.
    compute_time : float
        Wall-clock time the run took [s].
    payload : Payload or None
        The known payload the device carried (None: none).
    """

    design_vector: Array
    poses: Array
    qa: Array
    torque: Array
    torque_std: Array
    t: Array
    window: float
    duration: float = 0.0
    compute_time: float = 0.0
    payload: Payload | None = field(default=None)

    def __post_init__(self) -> None:
        n = np.asarray(self.poses).shape[0] if np.ndim(self.poses) == 2 else -1
        for name, shape in (("design_vector", (5,)), ("poses", (n, 4)), ("qa", (n, 2, 4)), ("torque", (n, 2, 4)),
                            ("torque_std", (n, 2, 4)), ("t", (n, 2))):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != shape:
                raise InputError(f"StaticLog.{name}: expected shape {shape}, got {a.shape}")
            object.__setattr__(self, name, a)
        if self.payload is not None and not isinstance(self.payload, Payload):
            raise InputError(f"StaticLog.payload: expected a Payload or None, got {type(self.payload).__name__}")

    @property
    def n(self) -> int:
        """The number of poses."""
        return int(self.poses.shape[0])

    def check(self) -> None:
        """Raise :class:`~nhh_pin.errors.InputError` unless every reading and torque is finite (names the first pose)."""
        for name in ("qa", "torque"):
            a = getattr(self, name)
            bad = ~np.isfinite(a).all(axis=(1, 2))
            if bad.any():
                k = int(np.flatnonzero(bad)[0])
                raise InputError(f"StaticLog.{name}: non-finite values at pose {k} ({int(bad.sum())} poses in all): "
                                 f"{a[k].tolist()}")

    def both_sides(self) -> tuple[Array, Array]:
        """``(qa, torque)`` (N, 4) each: the two sides averaged (the Coulomb friction's parts cancel)."""
        return self.qa.mean(axis=1), self.torque.mean(axis=1)

    def check_device(self, device: Device, name: str = "log") -> None:
        """Raise :class:`~nhh_pin.errors.InputError` unless the log was measured on ``device``'s design.

        ``name``: the argument's, for the message.
        """
        if not np.allclose(self.design_vector, device.design.design_vector, rtol=0, atol=1e-9):
            raise InputError(f"{name}: measured on the design {np.round(self.design_vector * 1e3, 3).tolist()} mm, "
                             f"the device is {np.round(device.design.design_vector * 1e3, 3).tolist()} mm")

    def friction_band(self) -> Array:
        """(N, 4) half the two sides' difference of the motor torques [N m]: the friction the motors paid at each pose.

        Crossing a pose moves every joint at once at a constant rate, one way and back; what the two sides' commands
        differ by is twice the friction against that motion (motor, capstan and the passive joints' share
        together, Coulomb plus the crossing rate's viscous part), by the controller's nominal torque constants.
        """
        return np.abs(self.torque[:, 0] - self.torque[:, 1]) / 2.0

    def side(self, k: int) -> tuple[Array, Array]:
        """``(qa, torque)`` (N, 4) of one side only (0: crossed upwards, 1: downwards)."""
        if k not in (0, 1):
            raise InputError(f"side: expected 0 or 1, got {k!r}")
        return self.qa[:, k].copy(), self.torque[:, k].copy()

    def select(self, rows: ArrayLike) -> StaticLog:
        """The log of the poses ``rows`` only (indices or a boolean mask)."""
        idx = np.arange(self.n)[np.asarray(rows)]
        return StaticLog(self.design_vector, self.poses[idx], self.qa[idx], self.torque[idx], self.torque_std[idx],
                         self.t[idx], self.window, self.duration, self.compute_time, self.payload)


def frozen_friction_from(log: StaticLog, device: Device, margin: float = 1.25) -> tuple[float, float, float, float]:
    """The static friction of each joint [N m x 3, N] for :attr:`~nhh_pin.control.SafetySettings.frozen_friction`.

    The largest friction band over the log's poses (:meth:`StaticLog.friction_band`, motor torques [N m]) brought to
    the joints through the transmission's ratios, times ``margin`` (>= 1; default 1.25: the band varies over the
    workspace and with the direction of the motion, and the largest seen is not the largest there is). The frozen-
    encoder rule then counts a push as one the device must yield to only beyond it.

    What it is and is not: the friction at the crossings' constant rate (sliding, not a break-away peak, which a real
    device may have above it), by the controller's nominal torque constants, against a motion of all four joints
    at once. Along the shaft that is the translation's own friction (on the twin within 0.3 % of its truth); at the
    revolute joints the friction a push along one joint's motion meets varies with the pose and the direction
    (on a 14-pose log of the paper design, -25 % to +17 % of the twin's), so the value there is an estimate. The
    log records the design's lengths, not its transmission: the device's ratios convert it.

    Raises
    ------
    InputError
        A bad margin, or a log from another design.
    """
    if not isinstance(log, StaticLog):
        raise InputError(f"frozen_friction_from: expected a StaticLog (a static experiment's), got {type(log).__name__}")
    if not isinstance(device, Device):
        raise InputError(f"frozen_friction_from: expected a Device, got {type(device).__name__}")
    log.check()  # (a non-finite torque names its pose)
    if log.n < 2:
        raise InputError(f"frozen_friction_from: expected a log of at least 2 poses (the friction varies over the "
                         f"workspace), got {log.n}")
    m = as_positive(margin, "margin", "-")
    if m < 1.0:
        raise InputError(f"frozen_friction_from: margin {m:g} is below 1: the threshold would be below the friction "
                         "measured")
    log.check_device(device, "frozen_friction_from: log")
    efforts = device.transmission.ratios * log.friction_band().max(axis=0) * m
    return (float(efforts[0]), float(efforts[1]), float(efforts[2]), float(efforts[3]))


def crossing(device: Device, q_from: ArrayLike, q_to: ArrayLike, duration: float, ramp: float,
             dt: float = 1e-3) -> JointTrajectory:
    """A straight joint-space crossing from ``q_from`` to ``q_to`` (nq,), at constant rate but for its two ramps.

    The rate ``(qa_to - qa_from) V r(t)`` with ``r`` rising from 0 to 1 in ``ramp`` [s] as ``(1 - cos)/2``, 1
    over the cruise, falling likewise at the end; ``V`` such that the move lasts ``duration`` [s] (> 2 ramp).
    The configurations by warm-started forward kinematics (the assembly mode of ``q_from`` kept).
    """
    q0, q1 = device.check_q(q_from), device.check_q(q_to)
    duration, ramp = as_positive(duration, "duration", "s"), as_positive(ramp, "ramp", "s")
    if not duration > 2 * ramp:
        raise InputError(f"crossing: expected duration > 2 ramp, got {duration!r} s and {ramp!r} s")
    a0, a1 = device.actuated(q0), device.actuated(q1)
    n = int(round(duration / dt)) + 1
    t = np.arange(n) * dt
    T = (n - 1) * dt
    up = np.clip(t / ramp, 0.0, 1.0)
    down = np.clip((T - t) / ramp, 0.0, 1.0)
    r = 0.5 * (1 - np.cos(np.pi * up)) * 0.5 * (1 - np.cos(np.pi * down))
    rd = (0.5 * np.pi / ramp * np.sin(np.pi * up) * (t < ramp) * 0.5 * (1 - np.cos(np.pi * down))
          - 0.5 * np.pi / ramp * np.sin(np.pi * down) * (t > T - ramp) * 0.5 * (1 - np.cos(np.pi * up)))
    s = np.concatenate([[0.0], np.cumsum(0.5 * (r[1:] + r[:-1]) * dt)])
    V = 1.0 / s[-1]
    qa = a0[None] + (a1 - a0)[None] * (V * s)[:, None]
    Q = np.empty((n, q0.size))
    guess = q0
    for k in range(n):
        guess = Q[k] = device.fk(qa[k], q_guess=guess)
    return JointTrajectory.from_configurations(device, Q, dt, qd=(a1 - a0)[None] * (V * r)[:, None],
                                               qdd=(a1 - a0)[None] * (V * rd)[:, None])


def run_static_experiment(device: Device, driver: Driver, plan: StaticPlan, encoders: Encoders, drive: MotorDrive,
                          settings: PositionSettings | None = None, payload: Payload | None = None,
                          loop_device: Device | None = None, transfer_scale: float = 0.25) -> StaticLog:
    """Run ``plan`` on ``driver`` with a :class:`~nhh_pin.control.PositionLoop` (module docstring).

    The loop starts holding where the encoders say the device is (at rest: e.g. a
    :class:`~nhh_pin.hardware.SimulatedDevice` built at ``plan.configurations[0]``) for ``plan.settle``; then, per
    pose, a jerk-limited joint move (:func:`~nhh_pin.control.trajectory.joint_move`, ``transfer_scale`` of the
    settings' limits) to ``qa - delta``, and two slow :func:`crossing` of the pose, to ``qa + delta`` (side 0) and
    back (side 1), each lasting ``2 plan.settle + plan.window``: the window is the middle of the cruise.

    Parameters
    ----------
    device : Device
        The model the poses were planned on (kinematics).
    driver : Driver
        The device: ``read()`` (counts, IMU, time stamp [s]) and ``write(currents [A])``, one cycle each.
    plan : StaticPlan
        The poses.
    encoders : Encoders
        The driver's calibrated encoders (counts -> joints).
    drive : MotorDrive
        The drives as the controller knows them (the nominal torque constants): the logged torques are commands.
    settings : PositionSettings, optional
        Position control's gains and limits (default :data:`EXPERIMENT_SETTINGS`).
    payload : Payload, optional
        The payload the device carries (recorded in the log).
    loop_device : Device, optional
        The controller's model (default ``device``): e.g. one that knows the payload (its gravity feed-forward).
    transfer_scale : float
        Fraction (0, 1] of the settings' rate, acceleration and jerk limits for the moves between poses.

    Raises
    ------
    IdentificationError
        The position loop stopped (a tracking stop) or faulted during the experiment.
    InputError, UnreachablePose, SingularConfigurationError
        A move that cannot be planned.
    """
    if not isinstance(plan, StaticPlan):
        raise InputError(f"plan: expected a StaticPlan, got {type(plan).__name__}")
    if not (isinstance(transfer_scale, (int, float)) and not isinstance(transfer_scale, bool) and 0 < transfer_scale <= 1):
        raise InputError(f"transfer_scale: expected a fraction in (0, 1], got {transfer_scale!r}")
    wall = time.perf_counter()
    ctrl = loop_device or device
    loop = PositionLoop(ctrl, settings or EXPERIMENT_SETTINGS)
    s = loop.settings
    first = driver.read()
    t_start = first.t
    qa0 = encoders.to_joint(first.counts)
    loop.start(ctrl.fk(qa0, q_guess=plan.configurations[0]))
    q_ref = plan.configurations[0]
    n_settle = int(round(plan.settle / s.dt))
    n_window = max(2, int(round(plan.window / s.dt)))

    def cycle() -> tuple[Array, Array, float]:
        reading = driver.read()
        qa = encoders.to_joint(reading.counts)
        tau = loop.step(qa, reading.t, reading.imu)
        driver.write(drive.currents(tau))
        if loop.stop is not None or loop.fault is not None:
            event = loop.stop or loop.fault
            raise IdentificationError(f"static experiment: the position loop stopped at t = {reading.t:.3f} s "
                                      f"({event.kind if event else ''}: {event.message if event else ''})")
        return qa, tau, reading.t

    for _ in range(n_settle):  # the motors up to the holding torque at the slew limit, the start settled
        cycle()
    N = plan.n
    qa_log, tau_log, std_log, t_log = np.empty((N, 2, 4)), np.empty((N, 2, 4)), np.empty((N, 2, 4)), np.empty((N, 2))
    scale = float(transfer_scale)
    duration = 2 * plan.settle + plan.window
    def joint(q_from: Array, q_to: Array) -> None:
        traj = joint_move(ctrl, q_from, q_to, scale * np.array(s.max_velocity), scale * np.array(s.max_acceleration),
                          scale * np.array(s.max_jerk), s.dt)
        loop.follow(traj)
        for _ in range(traj.samples):
            cycle()

    for k in range(N):
        try:
            joint(q_ref, plan.approach[k, 0])
        except (UnreachablePose, SingularConfigurationError):  # the straight joint path leaves the reach: the handle's
            traj = handle_move(ctrl, q_ref, tuple(plan.poses[k]), scale * s.handle_speed, scale * s.handle_acceleration,
                               scale * s.handle_jerk, scale * s.torsion_speed, scale * s.torsion_acceleration,
                               scale * s.torsion_jerk, s.dt, scale * np.array(s.max_velocity),
                               scale * np.array(s.max_acceleration))
            loop.follow(traj)
            for _ in range(traj.samples):
                cycle()
            joint(traj.configurations[-1], plan.approach[k, 0])
        for side, (a, b) in enumerate(((0, 1), (1, 0))):
            traj = crossing(ctrl, plan.approach[k, a], plan.approach[k, b], duration, min(0.05, plan.settle / 2), s.dt)
            loop.follow(traj)
            rows = [cycle() for _ in range(traj.samples)]
            mid = traj.samples // 2
            rows = rows[mid - n_window // 2: mid - n_window // 2 + n_window]
            qa_w, tau_w = np.array([r[0] for r in rows]), np.array([r[1] for r in rows])
            qa_log[k, side], tau_log[k, side], std_log[k, side] = qa_w.mean(0), tau_w.mean(0), tau_w.std(0, ddof=1)
            t_log[k, side] = rows[0][2]
        q_ref = plan.approach[k, 0]
    for _ in range(n_window):  # still at the last approach point
        cycle()
    t_end = driver.read().t
    return StaticLog(device.design.design_vector.copy(), plan.poses.copy(), qa_log, tau_log, std_log, t_log,
                     plan.window, float(t_end - t_start), time.perf_counter() - wall, payload)


def run_on_twin(device: Device, plan: StaticPlan, seed: int, errors: TwinErrors | None = None,
                payload: Payload | None = None, loop_device: Device | None = None,
                settings: PositionSettings | None = None) -> tuple[StaticLog, SimulatedDevice]:
    """:func:`run_static_experiment` on a realistic twin of ``device`` (``errors`` default :class:`TwinErrors`).

    The twin (:class:`~nhh_pin.hardware.SimulatedDevice`, seed ``seed``, carrying ``payload``) starts at rest at
    the plan's first pose, held by its fixture for the first 50 ms while the loop's command ramps up; its encoders
    are calibrated there (their offsets are the twin's); the controller knows the nominal drives. Returns the log
    and the twin (its :attr:`~nhh_pin.hardware.SimulatedDevice.twin` holds the truth).
    """
    sim = SimulatedDevice(device, plan.configurations[0], errors=errors or TwinErrors(), seed=seed, held_until=0.05,
                          payload=payload)
    log = run_static_experiment(device, sim, plan, sim.encoders, sim.drive, settings, payload, loop_device)
    return log, sim
