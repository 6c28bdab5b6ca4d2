"""Closed-loop simulation of the haptic loop.

The device (constrained dynamics) in the hand of a simulated surgeon (a spring-damper driven along a target
path) pushing into a virtual wall.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..control import HapticLoop, SafetySettings, VirtualWall
from ..control.safety import Event
from ..model import Device

__all__ = ["WallPushResult", "simulate_wall_push"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class WallPushResult:
    """Samples every cycle.

    ``t`` [s], handle ``position`` (N, 3) [m], ``target`` (N, 3) of the hand [m], ``penetration`` (N,)
    [m], wall force along its normal, ``wanted`` (the loop's request after safety) and ``rendered``
    (applied by the motors) [N], ``motor`` (N, 4) [N m], ``limits`` (4,) [N m], ``status`` of each cycle,
    and the loop's watchdog ``events``.
    """

    t: Array
    position: Array
    target: Array
    penetration: Array
    wanted: Array
    rendered: Array
    motor: Array
    limits: Array
    status: list[str]
    events: list[Event]
    wall: VirtualWall


def simulate_wall_push(device: Device, duration: float = 2.0, dt: float = 1e-3, depth: float = 0.01,
                       gap: float = 0.01, push_time: float = 1.0, wall_stiffness: float = 2000.0,
                       wall_damping: float = 5.0, hand_stiffness: float = 200.0, hand_damping: float = 10.0,
                       start: tuple[float, float, float, float] = (0.6, 0.15, 0.0, 0.276),
                       safety: SafetySettings | None = None,
                       progress: bool = False) -> WallPushResult:
    """Push the handle along base ``+x`` into a wall ``gap`` [m] away.

    The hand's target goes ``depth`` [m] beyond the wall surface over ``push_time`` [s]; the loop
    runs every ``dt`` [s].
    """
    q0 = device.ik(*start)
    p0 = device.pose(q0).placement.translation
    u = np.array([1.0, 0.0, 0.0])
    wall = VirtualWall(point=p0 + gap * u, normal=-u, stiffness=wall_stiffness, damping=wall_damping)
    loop = HapticLoop(device, wall, safety)
    loop.start(q0)
    ratios = device.transmission.ratios
    log: dict[str, list] = {k: [] for k in ("t", "position", "target", "wanted", "rendered", "motor", "status")}

    def target(t: float) -> Array:
        return p0 + u * (gap + depth) * min(1.0, t / push_time)

    def efforts(t: float, q: Array, v: Array) -> Array:
        tau_m = loop.step(device.actuated(q), t)
        terms = device.terms(q, check_closure=False, gravity=False)
        J, p = terms.J_h, terms.placement.translation
        f_hand = hand_stiffness * (target(t) - p) - hand_damping * (J[:3] @ v[device.actuated_idx])
        log["t"].append(t)
        log["position"].append(p)
        log["target"].append(target(t))
        log["wanted"].append(float(loop.wanted[:3] @ wall.normal))
        log["rendered"].append(float(loop.applied_force(tau_m) @ wall.normal))
        log["motor"].append(tau_m)
        log["status"].append(loop.status)
        return tau_m * ratios + J[:3].T @ f_hand

    device.simulate(q0, np.zeros(device.model.nv), efforts, dt=dt, duration=duration, progress=progress)
    pos = np.array(log["position"])
    return WallPushResult(t=np.array(log["t"]), position=pos, target=np.array(log["target"]),
                          penetration=np.array([wall.penetration(p) for p in pos]), wanted=np.array(log["wanted"]),
                          rendered=np.array(log["rendered"]), motor=np.array(log["motor"]), limits=loop.limits.copy(),
                          status=log["status"], events=list(loop.events), wall=wall)
