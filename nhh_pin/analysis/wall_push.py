"""Closed-loop simulation of the haptic loop, as deployed.

The device (constrained dynamics, :class:`~nhh_pin.hardware.SimulatedDevice`) behind the driver
protocol: quantised encoder counts and a simulated IMU in, motor currents out, one cycle per
millisecond through :class:`~nhh_pin.hardware.DeployedLoop`. The run starts with the homing
procedure (the device held in its fixture at the mechanical home while the encoder offsets are
calibrated: the encoders power up with unknown offsets); then a simulated surgeon's hand (a
spring-damper with tremor, driven along a target path) brings the handle to the start pose and
pushes it into a virtual wall.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .._progress import progress as progress_bar
from ..control import HapticLoop, SafetySettings, VirtualWall
from ..control.safety import Event
from ..errors import InputError
from ..hardware import DeployedLoop, Encoders, Hand, SimulatedDevice, SimulatedIMU
from ..model import Device

__all__ = ["WallPushResult", "simulate_wall_push"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class WallPushResult:
    """Samples every cycle after homing.

    ``t`` [s] (from power-up: homing took ``homing_time``), the true handle ``position`` (N, 3) and
    the loop's ``measured`` one (from the quantised encoders) [m], ``target`` (N, 3) of the hand [m],
    ``penetration`` (N,) of the true position [m], wall force along its normal: ``wanted`` (the
    loop's request after safety) and ``rendered`` (applied by the motors) [N], ``motor`` (N, 4)
    [N m], ``currents`` (N, 4) [A] written to the drives, ``limits`` (4,) [N m], ``status`` of each
    cycle, and the loop's watchdog ``events``.
    """

    t: Array
    position: Array
    measured: Array
    target: Array
    penetration: Array
    wanted: Array
    rendered: Array
    motor: Array
    currents: Array
    limits: Array
    status: list[str]
    events: list[Event]
    wall: VirtualWall
    homing_time: float
    push_start: float


def simulate_wall_push(device: Device, duration: float = 3.0, dt: float = 1e-3, depth: float = 0.01,
                       gap: float = 0.01, approach_time: float = 0.8, push_time: float = 1.0,
                       wall_stiffness: float = 2000.0, wall_damping: float = 5.0, hand_stiffness: float = 200.0,
                       hand_damping: float = 10.0, start: tuple[float, float, float, float] = (0.6, 0.15, 0.0, 0.276),
                       safety: SafetySettings | None = None, imu: bool = True, homing_samples: int = 100,
                       seed: int = 5, progress: bool = False) -> WallPushResult:
    """Home, bring the handle to ``start``, push it along base ``+x`` into a wall ``gap`` [m] away.

    After homing (``homing_samples`` cycles), the hand's target moves from the home to the start
    pose's handle position over ``approach_time`` [s], then ``depth`` [m] beyond the wall surface
    over ``push_time`` [s]; ``duration`` [s] counts from the end of homing. ``imu``: the device
    carries the simulated IMU (default, as the real nHH does). The encoders power up with offsets
    drawn from ``seed``.
    """
    for name, v in (("duration", duration), ("dt", dt), ("approach_time", approach_time), ("push_time", push_time),
                    ("wall_stiffness", wall_stiffness), ("hand_stiffness", hand_stiffness)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise InputError(f"{name}: expected a positive number, got {v!r}")
    for name, v in (("depth", depth), ("gap", gap), ("wall_damping", wall_damping), ("hand_damping", hand_damping)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise InputError(f"{name}: expected a number >= 0, got {v!r}")
    rng = np.random.default_rng(seed)
    q_home = device.home()
    q0 = device.ik(*start)
    p_home = device.pose(q_home).placement.translation
    p0 = device.pose(q0).placement.translation
    u = np.array([1.0, 0.0, 0.0])
    wall = VirtualWall(point=p0 + gap * u, normal=-u, stiffness=wall_stiffness, damping=wall_damping)
    homing_time = homing_samples * dt
    push_start = homing_time + approach_time

    def target(t: float) -> Array:
        s = min(max((t - homing_time) / approach_time, 0.0), 1.0)
        s = s * s * (3.0 - 2.0 * s)
        r = min(max((t - push_start) / push_time, 0.0), 1.0)
        return p_home + (p0 - p_home) * s + u * (gap + depth) * r

    # the physical encoders power up with unknown offsets; the controller's copy knows only their resolution
    raw = Encoders.for_device(device)
    physical = raw.calibrated(rng.integers(-50_000, 50_000, 4).astype(float), device.actuated(q_home))
    sim = SimulatedDevice(device, q_home, dt=dt, encoders=physical, imu=SimulatedIMU(seed=seed) if imu else None,
                          hand=Hand(target, stiffness=hand_stiffness, damping=hand_damping), held_until=homing_time)
    loop = HapticLoop(device, wall, safety)
    deployed = DeployedLoop(loop, raw, sim.drive)
    deployed.home(sim, samples=homing_samples)
    log: dict[str, list] = {k: [] for k in ("t", "position", "measured", "target", "wanted", "rendered", "motor",
                                            "currents", "status")}
    n = int(round(duration / dt))
    for _ in progress_bar(range(n), progress, "wall push"):
        t = sim.t
        tau_m = deployed.cycle(sim)
        log["t"].append(t)
        log["position"].append(sim.device.pose(sim.log[-1][1], check_closure=False).placement.translation)
        log["measured"].append(loop.state.position.copy() if loop.q is not None and loop.state is not None
                               else np.full(3, np.nan))
        log["target"].append(target(t))
        log["wanted"].append(float(loop.wanted[:3] @ wall.normal))
        log["rendered"].append(float(loop.applied_force(tau_m) @ wall.normal) if loop.q is not None else 0.0)
        log["motor"].append(tau_m)
        log["currents"].append(sim.drive.currents(tau_m))
        log["status"].append(loop.status)
    pos = np.array(log["position"])
    return WallPushResult(t=np.array(log["t"]), position=pos, measured=np.array(log["measured"]),
                          target=np.array(log["target"]), penetration=np.array([wall.penetration(p) for p in pos]),
                          wanted=np.array(log["wanted"]), rendered=np.array(log["rendered"]),
                          motor=np.array(log["motor"]), currents=np.array(log["currents"]), limits=loop.limits.copy(),
                          status=log["status"], events=list(loop.events), wall=wall, homing_time=homing_time,
                          push_start=push_start)
