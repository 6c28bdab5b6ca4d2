"""Checks of the safety layer on scenarios and under fuzzing, with their figures.

* :func:`wall_scenario`: the README's wall (``point = (0.1, 0, 0.3)`` m, ``normal = (-1, 0, 0)``,
  2000 N/m) and a handle tilting towards +x at ``T = 0.30`` m (with the hand's tremor along the
  shaft), replayed at 1 kHz on clean time stamps into the wall and out again: faults by kind, the
  force rendered inside the wall;
* :func:`kick_replay`: a fault-free replay over the whole task workspace (every rim lobe) with a
  wall the gesture crosses again and again: the largest change of a motor command from one cycle
  to the next, with the per-cycle slew limit and without it (what the rest of the safety layer
  leaves to it);
* :func:`fuzz`: random poses and garbage requests to the renderer, garbage streams to the loop:
  commands beyond the limits, non-finite commands and untyped exceptions (all 0 expected).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .._progress import progress
from ..control import NORMAL_STATUSES, HapticLoop, SafetySettings, VirtualWall, WrenchRenderer
from ..errors import NhhError
from ..hardware import SimulatedIMU
from ..model import Device
from .pose_sensing import hand_tremor, workspace_path

__all__ = ["FuzzResult", "KickResult", "WallResult", "fuzz", "kick_replay", "wall_scenario"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class WallResult:
    """:func:`wall_scenario`: the run's statuses, faults, and the wall force.

    Attributes
    ----------
    t : numpy.ndarray
        Cycle times (N,) [s].
    penetration : numpy.ndarray
        Depth of the handle in the wall (N,) [m].
    wanted, rendered : numpy.ndarray
        The wall's force along its normal (N,) [N]: asked by the environment (capped at the
        safety layer's force cap), and rendered by the motors (after fade and safety).
    status : list of str
        Loop status of each cycle.
    faults : dict of str to int
        Faulted cycles per kind.
    events : int
        Watchdog events.
    """

    t: Array
    penetration: Array
    wanted: Array
    rendered: Array
    status: list[str]
    faults: dict[str, int]
    events: int

    def summary(self) -> dict[str, object]:
        """The figures as plain numbers (JSON-ready)."""
        inside = self.penetration > 0
        ratio = self.rendered[inside] / np.maximum(self.wanted[inside], 1e-12) if inside.any() else np.zeros(1)
        statuses: dict[str, int] = {}
        for st in self.status:
            statuses[st] = statuses.get(st, 0) + 1
        return {"cycles": len(self.t), "statuses": statuses, "faults": dict(self.faults), "events": self.events,
                "max_depth_mm": float(self.penetration.max() * 1000), "cycles_inside": int(inside.sum()),
                "rendered_over_wanted_inside_median": float(np.median(ratio)),
                "max_rendered": float(self.rendered.max())}


def wall_scenario(device: Device, with_imu: bool = True, theta_max: float = math.radians(23.0),
                  duration: float = 3.0, seed: int = 7) -> WallResult:
    """Tilt the handle towards +x into the README's wall and back (module docstring)."""
    wall = VirtualWall(point=np.array([0.1, 0.0, 0.3]), normal=np.array([-1.0, 0.0, 0.0]), stiffness=2000.0,
                       damping=5.0)
    loop = HapticLoop(device, wall)
    t = np.arange(0.0, duration, 1e-3)
    theta = theta_max * np.sin(math.pi * t / duration) ** 2
    T = 0.30 + hand_tremor(t)
    qs = [device.ik(math.pi / 2, th, 0.0, float(Tk)) for th, Tk in zip(theta, T, strict=True)]
    loop.start(qs[0])
    imu = SimulatedIMU(seed=seed) if with_imu else None
    pen, wanted, rendered, status = [], [], [], []
    n = wall.normal
    for k, q in enumerate(qs):
        meas = imu.measure(device.kinematics.shaft_rotation(q)) if imu is not None else None
        tau = loop.step(device.actuated(q), float(t[k]), meas)
        p = device.pose(q, check_closure=False).placement.translation
        pen.append(wall.penetration(p))
        wanted.append(min(wall.stiffness * pen[-1], loop.safety.max_force))
        rendered.append(float(loop.applied_force(tau) @ n) if loop.terms is not None and loop.q is not None else 0.0)
        status.append(loop.status)
    wd = loop.watchdog
    return WallResult(t, np.array(pen), np.array(wanted), np.array(rendered), status,
                      {k: v for k, v in wd.counts.items() if v}, len(wd.events))


@dataclass(frozen=True)
class KickResult:
    """:func:`kick_replay` for one wall stiffness.

    Attributes
    ----------
    stiffness : float
        Of the wall [N/m].
    largest_step : float
        Largest change of a motor command between two cycles [N m], the slew limit on.
    largest_step_unlimited : float
        The same with the slew limit lifted (what the fade, the blended gravity and the
        tie-break leave).
    largest_step_unlimited_away : float
        The same, over the cycles away from parallel singularities (estimated index above
        the safety layer's ``singularity_full`` in this cycle and the previous one).
    limited_cycles : int
        Cycles in which the slew limit changed the command.
    faults : dict of str to int
        Faulted cycles per kind (0 expected: the replay is fault-free).
    normal_share : float
        Share of the cycles in normal operation.
    """

    stiffness: float
    largest_step: float
    largest_step_unlimited: float
    largest_step_unlimited_away: float
    limited_cycles: int
    faults: dict[str, int]
    normal_share: float

    def summary(self) -> dict[str, object]:
        """The figures as plain numbers (JSON-ready)."""
        return {"stiffness": self.stiffness, "largest_step": self.largest_step,
                "largest_step_unlimited": self.largest_step_unlimited,
                "largest_step_unlimited_away": self.largest_step_unlimited_away, "limited_cycles": self.limited_cycles,
                "faults": dict(self.faults), "normal_share": self.normal_share}


def _kick_run(device: Device, stiffness: float, step: float, duration: float, seed: int
              ) -> tuple[float, float, int, dict[str, int], float]:
    t, poses = workspace_path(device, duration)
    qs = [device.ik(*p) for p in poses]
    x_wall = float(np.median([device.pose(q, check_closure=False).placement.translation[0] for q in qs[::50]]))
    wall = VirtualWall(point=np.array([x_wall, 0.0, 0.0]), normal=np.array([-1.0, 0.0, 0.0]), stiffness=stiffness,
                       damping=0.0)
    loop = HapticLoop(device, wall, SafetySettings(max_torque_step=step))
    loop.start(qs[0])
    imu = SimulatedIMU(seed=seed)
    prev = np.zeros(4)
    largest, away, limited, normal = 0.0, 0.0, 0, 0
    full = loop.safety.singularity_full
    index_prev = 0.0
    for k, q in enumerate(qs):
        tau = loop.step(device.actuated(q), float(t[k]), imu.measure(device.kinematics.shaft_rotation(q)))
        d = float(np.abs(tau - prev).max())
        largest = max(largest, d)
        index = loop.terms.singularity_index if loop.terms is not None and loop.q is not None else 0.0
        if min(index, index_prev) > full:
            away = max(away, d)
        index_prev = index
        limited += int(d >= step - 1e-12)
        normal += int(loop.status in NORMAL_STATUSES)
        prev = tau
    faults = {k: v for k, v in loop.watchdog.counts.items() if v}
    return largest, away, limited, faults, normal / len(qs)


def kick_replay(device: Device, stiffnesses: tuple[float, ...] = (2e3, 2e4, 2e5, 1e6), duration: float = 20.0,
                show_progress: bool = False) -> list[KickResult]:
    """The fault-free whole-workspace replay against walls of ``stiffnesses`` [N/m] (module docstring)."""
    out = []
    default_step = SafetySettings().max_torque_step
    for k in progress(stiffnesses, show_progress, "kick replay"):
        largest, _, limited, faults, normal = _kick_run(device, k, default_step, duration, seed=11)
        unlimited, away, _, _, _ = _kick_run(device, k, 1e9, duration, seed=11)
        out.append(KickResult(k, largest, unlimited, away, limited, faults, normal))
    return out


@dataclass(frozen=True)
class FuzzResult:
    """:func:`fuzz`: calls made and what went wrong (all counts 0 expected but ``typed_errors``).

    Attributes
    ----------
    renderer_calls, loop_calls : int
        Calls made.
    beyond_limits : int
        Commands beyond the motor limits.
    non_finite : int
        Commands with a non-finite value.
    untyped_errors : int
        Exceptions that are not :class:`~nhh_pin.NhhError` (renderer), or any exception (loop).
    typed_errors : int
        :class:`~nhh_pin.InputError` refusals of non-finite requests by the renderer (expected).
    steps_beyond_slew : int
        Loop commands that changed by more than the slew limit from the previous one.
    """

    renderer_calls: int
    loop_calls: int
    beyond_limits: int
    non_finite: int
    untyped_errors: int
    typed_errors: int
    steps_beyond_slew: int

    def summary(self) -> dict[str, int]:
        """The counts (JSON-ready)."""
        return {"renderer_calls": self.renderer_calls, "loop_calls": self.loop_calls,
                "beyond_limits": self.beyond_limits, "non_finite": self.non_finite,
                "untyped_errors": self.untyped_errors, "typed_errors": self.typed_errors,
                "steps_beyond_slew": self.steps_beyond_slew}


def _garbage(rng: np.random.Generator, n: int) -> Array:
    pool = np.array([np.nan, np.inf, -np.inf, 1e308, -1e308, 5e-324, 0.0, 1e12, -1e12])
    x = rng.normal(0.0, 10.0 ** rng.uniform(-3, 6), n)
    mask = rng.random(n) < 0.2
    x[mask] = rng.choice(pool, int(mask.sum()))
    return x


def fuzz(device: Device, renderer_calls: int = 100_000, loop_calls: int = 100_000, seed: int = 0,
         show_progress: bool = False) -> FuzzResult:
    """Fuzz the renderer and the loop (module docstring)."""
    rng = np.random.default_rng(seed)
    renderer = WrenchRenderer(device)
    lim = renderer.limits
    beyond = non_finite = untyped = typed = slew = 0
    poses = [device.ik(*device.random_pose(rng)) for _ in range(200)]
    for k in progress(range(renderer_calls), show_progress, "fuzz renderer"):
        q = poses[k % len(poses)]
        F = _garbage(rng, 6)
        try:
            tau = renderer.torques(q, F)
        except NhhError:
            typed += 1
            continue
        except Exception:  # noqa: BLE001 - counting untyped failures is the point
            untyped += 1
            continue
        beyond += int(np.any(np.abs(tau) > lim + 1e-12))
        non_finite += int(not np.all(np.isfinite(tau)))

    class _Env:
        value = np.zeros(6)

        def wrench(self, state: object) -> Array:
            return self.value

    env = _Env()
    loop = HapticLoop(device, env)
    q0 = poses[0]
    sensor = SimulatedIMU(seed=seed)
    shaft0 = device.kinematics.shaft_rotation(q0)
    loop.start(q0)
    qa0 = device.actuated(q0)
    step = loop.safety.max_torque_step
    prev = np.zeros(4)
    t = 0.0
    for k in progress(range(loop_calls), show_progress, "fuzz loop"):
        r = rng.random()
        env.value = _garbage(rng, 6) if r < 0.3 else rng.normal(0, 2, 6)
        if r < 0.1:
            reading = _garbage(rng, 4)
        elif r < 0.2:
            reading = qa0 + rng.normal(0, 0.5, 4)
        else:
            reading = qa0 + rng.normal(0, 1e-4, 4)
        t = t + (1e-3 if rng.random() > 0.05 else float(_garbage(rng, 1)[0]))
        imu: Array | None = None
        r_imu = rng.random()
        if r_imu >= 0.75:
            size = int(rng.choice([3, 4, 9]))
            imu = _garbage(rng, size).reshape((3, 3) if size == 9 else (size,))
        elif r_imu >= 0.5:  # a plausible measurement of the pose the readings are near
            imu = sensor.measure(shaft0)
        if k % 1000 == 999:
            loop.start(q0)  # now and then a fresh start, as after a homing
            qa0 = device.actuated(q0)
        try:
            tau = loop.step(reading, t, imu)
        except Exception:  # noqa: BLE001 - the loop must never raise
            untyped += 1
            continue
        beyond += int(np.any(np.abs(tau) > lim + 1e-12))
        non_finite += int(not np.all(np.isfinite(tau)))
        slew += int(np.any(np.abs(tau - prev) > step + 1e-12))
        prev = tau
    return FuzzResult(renderer_calls, loop_calls, beyond, non_finite, untyped, typed, slew)
