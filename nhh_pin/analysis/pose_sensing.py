"""How sure the haptic loop is of the pose: assembly modes, the IMU, replays, frozen encoders.

* :func:`mode_census`: over random task poses (the whole cone, the full stroke, ``|phi| <= 50 deg``,
  with extra samples near the rim), how many assembly modes the encoders allow, what ``fk`` gives
  without extra sensing (the only mode, or a refusal), and what the IMU-based ``fk`` picks: right,
  wrong (the goal is none), or refused because two modes stay within the sensor's noise;
* :func:`replay`: clean encoder readings (and IMU measurements) along a task-space path, fed to a
  :class:`~nhh_pin.HapticLoop`; counts the cycles of each status and the normal-status cycles on a
  wrong configuration (the goal is none);
* :func:`frozen_runaway`: a spring pulls, the hand lets go and the encoders freeze at the same
  instant; how late the watchdog trips and how far and fast the handle has gone by then.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from .._progress import progress
from ..control import NORMAL_STATUSES, HapticLoop, SafetySettings, Spring, TrackingSettings
from ..errors import AmbiguousAssembly, AssemblyError
from ..hardware import DeployedLoop, Hand, SimulatedDevice, SimulatedIMU
from ..kinematics import parse_shaft_orientation
from ..model import Device

__all__ = ["ModeCensus", "ReplayResult", "RunawayResult", "frozen_runaway", "hand_tremor", "mode_census", "replay",
           "rim_path",
           "sample_poses", "workspace_path"]

Array = NDArray[np.float64]
Pose = tuple[float, float, float, float]


def sample_poses(device: Device, n: int, rng: np.random.Generator, rim_share: float = 0.25) -> list[Pose]:
    """``n`` task poses, uniform over the cone's solid angle, the self-rotation range and the stroke.

    A share ``rim_share`` of them has the tilt in the last 2 deg of the cone (where the parallel
    singularities are).
    """
    w = device.design.workspace
    out = []
    for k in range(n):
        psi, theta, phi, T = device.random_pose(rng)
        if k < rim_share * n:
            theta = rng.uniform(w.cone_half_angle - math.radians(2.0), w.cone_half_angle)
        out.append((psi, theta, phi, T))
    return out


@dataclass
class ModeCensus:
    """Counts of :func:`mode_census` over ``poses`` task poses.

    Attributes
    ----------
    poses : int
        Poses sampled.
    modes : dict of int to int
        Number of poses with each number of assembly modes (in the working mode and the limits).
    unique_right : int
        ``fk`` without a guess nor an IMU returned the pose (one mode) and it is the right one.
    refused : int
        ``fk`` without extra sensing refused (several modes: :class:`~nhh_pin.AmbiguousAssembly`).
    imu_right, imu_wrong, imu_ambiguous, imu_inconsistent : int
        The IMU-based ``fk``: the right mode, a wrong one, refused because another mode stays within
        ``imu_separation`` of the measurement, or refused because no mode is within ``imu_tolerance``.
    missed : int
        Poses whose true configuration is not among the enumerated modes (0 expected).
    imu_fk_times : list of float
        Time [s] of each IMU-based ``fk``.
    ambiguous_examples : list
        Up to 5 poses the IMU could not resolve, with the angle between the two nearest modes [rad].
    rim_poses, imu_ambiguous_rim : int
        Poses with the tilt in the last 2 deg of the cone, and the IMU refusals among them.
    ambiguous_index_max : float
        Largest estimated parallel-singularity index of a pose the IMU could not resolve (how
        close to a singularity the refusals are).
    multi_mode, ambiguous : list of Pose
        The poses with several modes, and those the IMU could not resolve (for the figure).
    """

    poses: int = 0
    modes: dict[int, int] = field(default_factory=dict)
    unique_right: int = 0
    refused: int = 0
    imu_right: int = 0
    imu_wrong: int = 0
    imu_ambiguous: int = 0
    imu_inconsistent: int = 0
    missed: int = 0
    imu_fk_times: list[float] = field(default_factory=list)
    ambiguous_examples: list[tuple[Pose, float]] = field(default_factory=list)
    rim_poses: int = 0
    imu_ambiguous_rim: int = 0
    ambiguous_index_max: float = 0.0
    multi_mode: list[Pose] = field(default_factory=list)
    ambiguous: list[Pose] = field(default_factory=list)

    def summary(self) -> dict[str, object]:
        """The counts as plain numbers (JSON-ready); times in ms."""
        times = np.array(self.imu_fk_times) * 1e3 if self.imu_fk_times else np.zeros(1)
        return {"poses": self.poses, "modes": {str(k): v for k, v in sorted(self.modes.items())},
                "fk_without_imu": {"unique_right": self.unique_right, "refused_ambiguous": self.refused},
                "fk_with_imu": {"right": self.imu_right, "wrong": self.imu_wrong, "ambiguous": self.imu_ambiguous,
                                "inconsistent": self.imu_inconsistent},
                "missed": self.missed, "rim_poses": self.rim_poses, "imu_ambiguous_rim": self.imu_ambiguous_rim,
                "ambiguous_index_max": self.ambiguous_index_max,
                "imu_fk_ms": {"median": float(np.median(times)), "p99": float(np.percentile(times, 99)),
                              "max": float(times.max())}}


def mode_census(device: Device, poses: list[Pose], imu: SimulatedIMU, tracking: TrackingSettings | None = None,
                show_progress: bool = False) -> ModeCensus:
    """Assembly modes, ``fk`` without and with the IMU, over ``poses`` (module docstring)."""
    ts = tracking or TrackingSettings()
    kin = device.kinematics
    rim_from = device.design.workspace.cone_half_angle - math.radians(2.0)
    out = ModeCensus()
    for pose in progress(poses, show_progress, "mode census"):
        q = device.ik(*pose)
        qa = device.actuated(q)
        modes = kin.assembly_modes(qa)
        rim = pose[1] >= rim_from
        out.poses += 1
        out.rim_poses += int(rim)
        out.modes[len(modes)] = out.modes.get(len(modes), 0) + 1
        if not any(np.abs(m - q).max() < 1e-7 for m in modes):
            out.missed += 1
        if len(modes) == 1:
            out.unique_right += int(np.abs(modes[0] - q).max() < 1e-7)
        else:
            out.refused += 1
            out.multi_mode.append(pose)
        measured = parse_shaft_orientation(imu.measure(kin.shaft_rotation(q)))
        t0 = time.perf_counter()
        chosen: Array | None
        try:
            chosen = kin.select_by_orientation(qa, measured, ts.imu_tolerance, ts.imu_separation).q
        except AmbiguousAssembly as exc:
            out.imu_ambiguous += 1
            out.imu_ambiguous_rim += int(rim)
            out.ambiguous.append(pose)
            index = device.terms(q, check_closure=False, gravity=False).singularity_index
            out.ambiguous_index_max = max(out.ambiguous_index_max, float(index))
            if len(out.ambiguous_examples) < 5 and len(exc.candidates) > 1:
                a, b = exc.candidates[:2]
                gap = float(np.linalg.norm(pin.log3(kin.shaft_rotation(a).T @ kin.shaft_rotation(b))))
                out.ambiguous_examples.append((pose, gap))
            chosen = None
        except AssemblyError:
            out.imu_inconsistent += 1
            chosen = None
        out.imu_fk_times.append(time.perf_counter() - t0)
        if chosen is not None:
            if np.abs(chosen - q).max() < 1e-7:
                out.imu_right += 1
            else:
                out.imu_wrong += 1
    return out


def workspace_path(device: Device, duration: float = 20.0, rate: float = 1000.0) -> tuple[Array, Array]:
    """``(t, poses)``: a gesture sweeping the whole task workspace through every rim lobe.

    The tilt oscillates over the full cone (0 to the cone's half-angle) while the azimuth turns
    three times, the self-rotation sweeps +-50 deg and the translation the whole stroke; every
    lobe of parallel singularities near the rim is crossed at several self-rotations.
    """
    w = device.design.workspace
    t = np.arange(0.0, duration, 1.0 / rate)
    theta = w.cone_half_angle * (0.5 - 0.5 * np.cos(2 * math.pi * t / (duration / 6)))
    psi = 2 * math.pi * 3 * t / duration
    phi = w.self_rotation_max * np.sin(2 * math.pi * t / (duration / 2.5))
    T = w.stroke_offset + w.stroke * (0.5 - 0.5 * np.cos(2 * math.pi * t / (duration / 2)))
    return t, np.stack([psi, theta, phi, T], axis=1)


def hand_tremor(t: Array, amplitude: float = 1e-4, frequency: float = 9.0) -> Array:
    """A physiological tremor (N,) [m]: ``amplitude`` at ``frequency`` [Hz], as the simulated hand's.

    Added to the translation of the paths that hold it: a hand never holds the handle still to
    one encoder count (6.8 um along the shaft), and a replay that did would be the case the
    frozen-encoder rule takes for a dead encoder.
    """
    return amplitude * np.sin(2 * math.pi * frequency * np.asarray(t, dtype=float))


def rim_path(device: Device, phi: float, T: float | None = None, duration: float = 6.0,
             rate: float = 1000.0) -> tuple[Array, Array]:
    """``(t, poses)``: a full turn of the azimuth at 98 % of the cone's half-angle.

    At self-rotation ``phi`` [rad] and translation ``T`` [m] (default mid-stroke, kept inside the
    stroke), with the hand's tremor (:func:`hand_tremor`) on the translation.
    """
    w = device.design.workspace
    t = np.arange(0.0, duration, 1.0 / rate)
    psi = 2 * math.pi * t / duration
    T0 = min(max(w.mid_stroke if T is None else T, w.stroke_offset + 1e-4), w.stroke_offset + w.stroke - 1e-4)
    return t, np.stack([psi, np.full_like(t, 0.98 * w.cone_half_angle), np.full_like(t, phi),
                        T0 + hand_tremor(t)], axis=1)


@dataclass
class ReplayResult:
    """A replay: cycles per status, normal-status cycles on a wrong configuration, watchdog counts.

    Attributes
    ----------
    cycles : int
        Cycles replayed.
    statuses : dict of str to int
        Cycles per loop status.
    wrong_normal : int
        Normal-status cycles whose tracked configuration differs from the true one (> 1e-6).
    wrong_any : int
        Cycles with a tracked configuration that differs from the true one, any status.
    worst_normal_error : float
        Largest joint error [rad or m] over the normal-status cycles.
    faults : dict of str to int
        Faulted cycles per kind.
    events : int
        Watchdog events (onsets).
    min_index : float
        Smallest estimated singularity index met.
    t, index, error : numpy.ndarray
        Per cycle: time [s], estimated singularity index of the tracked pose (NaN while unhomed),
        largest joint error of the tracked configuration [rad or m] (NaN while unhomed).
    status : list of str
        Per cycle.
    """

    cycles: int
    statuses: dict[str, int]
    wrong_normal: int
    wrong_any: int
    worst_normal_error: float
    faults: dict[str, int]
    events: int
    min_index: float
    t: Array = field(default_factory=lambda: np.zeros(0))
    index: Array = field(default_factory=lambda: np.zeros(0))
    error: Array = field(default_factory=lambda: np.zeros(0))
    status: list[str] = field(default_factory=list)

    def summary(self) -> dict[str, object]:
        """The counts as plain numbers (JSON-ready)."""
        return {"cycles": self.cycles, "statuses": dict(self.statuses), "wrong_normal": self.wrong_normal,
                "wrong_any": self.wrong_any, "worst_normal_error": self.worst_normal_error, "faults": dict(self.faults),
                "events": self.events, "min_index": self.min_index}


def replay(device: Device, t: Array, poses: Array, imu: SimulatedIMU | None, environment: object = None,
           safety: SafetySettings | None = None, tracking: TrackingSettings | None = None,
           show_progress: bool = False) -> ReplayResult:
    """Feed clean encoder readings (and IMU measurements) along ``poses`` to a started loop."""
    env = environment if environment is not None else Spring(target_position=np.zeros(3), stiffness=0.0,
                                                             damping=0.0)
    loop = HapticLoop(device, env, safety, tracking=tracking)  # type: ignore[arg-type]
    qs = [device.ik(*p) for p in poses]
    loop.start(qs[0])
    statuses: dict[str, int] = {}
    wrong_normal = wrong_any = 0
    worst = 0.0
    min_index = math.inf
    index = np.full(len(t), np.nan)
    error = np.full(len(t), np.nan)
    status: list[str] = []
    for k in progress(range(len(t)), show_progress, "replay"):
        q = qs[k]
        measured = imu.measure(device.kinematics.shaft_rotation(q)) if imu is not None else None
        loop.step(device.actuated(q), float(t[k]), measured)
        statuses[loop.status] = statuses.get(loop.status, 0) + 1
        status.append(loop.status)
        if loop.terms is not None and loop.q is not None:
            min_index = min(min_index, loop.terms.singularity_index)
            index[k] = loop.terms.singularity_index
        if loop.q is not None:
            err = float(np.abs(loop.q - q).max())
            error[k] = err
            if err > 1e-6:
                wrong_any += 1
                if loop.status in NORMAL_STATUSES:
                    wrong_normal += 1
            if loop.status in NORMAL_STATUSES:
                worst = max(worst, err)
    wd = loop.watchdog
    return ReplayResult(len(t), statuses, wrong_normal, wrong_any, worst, {k: v for k, v in wd.counts.items() if v},
                        len(wd.events), min_index, np.asarray(t, dtype=float), index, error, status)


@dataclass(frozen=True)
class RunawayResult:
    """:func:`frozen_runaway`: when the watchdog tripped after the freeze, and the handle then.

    Attributes
    ----------
    detected_after : int
        Cycles from the freeze to the first watchdog event (-1: never within the run).
    kind : str
        Kind of that event.
    speed_at_detection, travel_at_detection : float
        Handle speed [m/s] and distance from the freeze point [m] at that cycle.
    max_speed, max_travel : float
        Over the whole run [m/s, m].
    """

    detected_after: int
    kind: str
    speed_at_detection: float
    travel_at_detection: float
    max_speed: float
    max_travel: float

    def summary(self) -> dict[str, object]:
        """The figures as plain numbers (JSON-ready)."""
        return {"detected_after_cycles": self.detected_after, "kind": self.kind,
                "speed_at_detection": self.speed_at_detection, "travel_at_detection": self.travel_at_detection,
                "max_speed": self.max_speed, "max_travel": self.max_travel}


def frozen_runaway(device: Device, frozen_detector: bool = True, with_imu: bool = False, duration: float = 0.4,
                   pull: float = 0.03) -> RunawayResult:
    """A spring ``pull`` [m] away pulls; at 0.1 s the hand lets go and the encoders freeze (module docstring)."""
    q0 = device.ik(0.6, math.radians(12), 0.0, 0.276)
    p0 = device.pose(q0).placement.translation
    target = p0 + np.array([pull, 0.0, 0.0])
    t_freeze = 0.1
    sim = SimulatedDevice(device, q0, imu=SimulatedIMU(seed=3) if with_imu else None,
                          hand=Hand(lambda t: p0, stiffness=400.0, damping=10.0, release_time=t_freeze))
    sim.freeze_encoders(t_freeze)
    safety = SafetySettings(ramp_time=0.02) if frozen_detector else SafetySettings(ramp_time=0.02,
                                                                                   frozen_time=1e9)
    loop = HapticLoop(device, Spring(target_position=target, stiffness=200.0, damping=0.0), safety)
    loop.start(q0)
    deployed = DeployedLoop(loop, sim.encoders, sim.drive)
    n = int(round(duration / sim.dt))
    detected, kind = -1, ""
    speed_at = travel_at = 0.0
    max_speed = max_travel = 0.0
    p_freeze: Array | None = None
    prev = sim.handle_position()
    for _ in range(n):
        events_before = loop.watchdog.total
        deployed.cycle(sim)
        p = sim.handle_position()
        speed = float(np.linalg.norm(p - prev)) / sim.dt
        prev = p
        if sim.t > t_freeze:
            if p_freeze is None:
                p_freeze = p
            travel = float(np.linalg.norm(p - p_freeze))
            max_speed, max_travel = max(max_speed, speed), max(max_travel, travel)
            if detected < 0 and loop.watchdog.total > events_before:
                detected = int(round((sim.t - t_freeze) / sim.dt))
                kind = loop.watchdog.last_fault.kind if loop.watchdog.last_fault else ""
                speed_at, travel_at = speed, travel
    return RunawayResult(detected, kind, speed_at, travel_at, max_speed, max_travel)

