"""Position control in closed loop on a simulated device, as deployed: homing, a move to the start, a trajectory.

The device behind the driver protocol (:class:`~nhh_pin.hardware.SimulatedDevice`, or anything with its
``read``/``write``, ``t`` and ``q``): quantised encoder counts in, motor currents out, one cycle per ``dt``,
through :class:`~nhh_pin.hardware.DeployedLoop` and a :class:`~nhh_pin.control.PositionLoop`. The run homes the
device (held in its fixture at the mechanical home while the encoder offsets are calibrated), moves to the
trajectory's first pose, settles, then follows the trajectory. The tracking error is the distance between
the **true** handle position (the simulator's configuration, not the encoders) and the reference's.

:func:`circle_path` is the benchmark trajectory: a circle of the handle in a tilted plane (its stroke and
tilt both change), followed rest to rest under a speed limit.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from ..control import JointTrajectory, PositionLoop, time_scaled_path
from ..control.safety import Event
from ..errors import InputError
from ..hardware import DeployedLoop, Encoders, MotorDrive
from ..hardware.driver import Reading
from ..model import Device

__all__ = ["TrackingResult", "TrackingTwin", "circle_path", "simulate_tracking"]

Array = NDArray[np.float64]


class TrackingTwin(Protocol):
    """The simulated device the scenario drives: a driver with its clock ``t`` [s], configuration ``q`` and drive."""

    t: float
    q: Array
    drive: MotorDrive

    def read(self) -> Reading:
        """A sample."""
        ...

    def write(self, currents: Array) -> None:
        """Currents [A] over one cycle."""
        ...


@dataclass(frozen=True)
class TrackingResult:
    """Samples of the followed trajectory, one per cycle.

    ``t`` [s] from the trajectory's start, the true handle ``position`` and the ``reference`` one (N, 3) [m]
    (base frame), ``error`` (N,) their distance [m], ``joints`` (N, 4) the true actuated joints and
    ``joint_error`` (N, 4) the reference minus them [rad x 3, m], ``motor`` (N, 4) [N m], ``status`` of each
    cycle, the loop's ``events``; ``rms`` and ``max`` of ``error`` over the trajectory (up to the tracking stop)
    [m], ``stop_time`` the time [s] (from the start) of the tracking stop, or None.
    """

    t: Array
    position: Array
    reference: Array
    error: Array
    joints: Array
    joint_error: Array
    motor: Array
    status: list[str]
    events: list[Event]
    rms: float
    max: float
    stop_time: float | None


def circle_path(device: Device, speed: float = 0.1, duration: float = 2.0, radius: float = 0.03,
                centre: tuple[float, float, float] = (0.02, -0.01, 0.27), acceleration: float = 1.0,
                jerk: float = 20.0, dt: float = 1e-3) -> JointTrajectory:
    """The benchmark: the handle along a circle of ``radius`` [m] about ``centre`` [m] (base frame), ``phi = 0``.

    The circle's plane holds the base ``y`` axis and ``(0.6, 0, 0.8)`` (the stroke and the tilt change along
    it); the path length is chosen so that ruckig's rest-to-rest profile under ``speed`` [m/s],
    ``acceleration`` [m/s^2] and ``jerk`` [m/s^3] lasts ``duration`` [s] (it may wrap round the circle).

    Raises
    ------
    InputError, UnreachablePose
        Bad values, a duration too short to reach the speed, a circle outside the task workspace.
    """
    ramp = speed / acceleration + acceleration / jerk  # the time lost to the speed's rise and fall
    length = speed * (duration - ramp)
    if not (math.isfinite(length) and length > 0):
        raise InputError(f"duration: {duration!r} s is too short to reach {speed!r} m/s (the ramps take {ramp:.3g} s)")
    c = np.array(centre, dtype=float)
    e1, e2 = np.array([0.0, 1.0, 0.0]), np.array([0.6, 0.0, 0.8])

    def path(s: Array) -> tuple[Array, Array]:
        a = s / radius
        return c + radius * (np.cos(a)[:, None] * e1 + np.sin(a)[:, None] * e2), np.zeros(s.size)

    return time_scaled_path(device, path, length, speed, acceleration, jerk, dt)


def simulate_tracking(device: Device, twin: TrackingTwin, trajectory: JointTrajectory, loop: PositionLoop,
                      settle: float = 0.3, tail: float = 0.1, encoders: Encoders | None = None,
                      after_stop: float = 0.05, on_start: Callable[[float], None] | None = None) -> TrackingResult:
    """Home ``twin``, move to ``trajectory``'s start, settle for ``settle`` [s], follow it (and ``tail`` [s] more).

    A tracking stop ends the run ``after_stop`` [s] later (the motors are off: the device falls under gravity).
    ``on_start(t)`` is called with the twin's clock [s] at the trajectory's start (to inject a fault relative
    to it: ``lambda t: twin.jam(t + 0.5, (2,))``).

    ``twin`` starts held in its homing fixture at the mechanical home (``held_until``). The encoders
    (default :meth:`~nhh_pin.hardware.Encoders.for_device`) are calibrated by the homing. Every cycle of the
    trajectory records the true and the reference handle positions.

    Raises
    ------
    HomingError
        The homing failed.
    InputError, UnreachablePose
        The trajectory's start cannot be reached.
    """
    deployed = DeployedLoop(loop, encoders or Encoders.for_device(device), twin.drive)
    deployed.home(twin)
    first = device.pose(trajectory.configurations[0])
    plan = loop.move_to((first.psi, first.theta, first.phi, first.T))
    for _ in range(plan.samples + int(round(settle / trajectory.dt))):  # the move, then settle
        deployed.cycle(twin)
        if loop.stop is not None:
            break
    if loop.stop is None:
        loop.follow(trajectory)
    n = trajectory.samples + int(round(tail / trajectory.dt))
    reference_positions = trajectory.handle_positions(device)
    t0 = twin.t
    if on_start is not None:
        on_start(t0)
    rows: list[tuple[float, Array, Array, Array, Array, str]] = []
    stop_time: float | None = None
    act = device.actuated_idx
    for _ in range(n):
        t = twin.t - t0
        k = min(trajectory.samples - 1, int(round(t / trajectory.dt)))
        position = device.pose(twin.q, check_closure=False).placement.translation.copy()
        joint_error = trajectory.q[k] - twin.q[act]
        tau = deployed.cycle(twin)
        rows.append((t, position, reference_positions[k], joint_error, tau, loop.status))
        if loop.stop is not None and stop_time is None:
            stop_time = loop.stop.t - t0
        if stop_time is not None and t > stop_time + after_stop:
            break
    t_arr = np.array([r[0] for r in rows])
    pos = np.array([r[1] for r in rows])
    ref = np.array([r[2] for r in rows])
    err = np.linalg.norm(pos - ref, axis=1)
    inside = (t_arr >= 0.0) & (t_arr <= (trajectory.duration if stop_time is None else stop_time) + 1e-9)
    if not inside.any():  # stopped before the trajectory started
        inside = np.ones(t_arr.size, dtype=bool)
    joint_error = np.array([r[3] for r in rows])
    k = np.minimum(np.rint(t_arr / trajectory.dt).astype(int), trajectory.samples - 1)
    return TrackingResult(t_arr, pos, ref, err, trajectory.q[k] - joint_error, joint_error,
                          np.array([r[4] for r in rows]),
                          [r[5] for r in rows], list(loop.events), float(np.sqrt(np.mean(err[inside] ** 2))),
                          float(err[inside].max()), stop_time)
