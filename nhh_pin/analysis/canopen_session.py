"""The haptic loop over CANopen with four simulated CiA 402 drives on python-can's virtual bus, timed.

:func:`run_over_can` is what ``nhh-canopen-drives`` runs and what the tutorial ("bringing up the nHH on CANopen drives")
shows: the realistic twin behind :class:`~nhh_pin.hardware.simulated_drives.SimulatedDrives`, the host's
:class:`~nhh_pin.hardware.canopen_driver.CanopenDriver` brought up, the haptic loop against a spring for
``cycles`` SYNC periods with a firm hand moving the handle, optionally one fault injected half-way and recovered
from. Each cycle is timed in three parts: the whole :meth:`~nhh_pin.hardware.DeployedLoop.cycle` over the bus,
the simulated plant's step (on the drives' thread, while the host waits), and :meth:`~nhh_pin.HapticLoop.step`;
what is left is the CAN path (the host's read and write, python-can, the virtual bus, canopen's dispatch, the
simulated drives' protocol work).
"""

from __future__ import annotations

import dataclasses
import math
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import can
import numpy as np
from numpy.typing import NDArray

from .._progress import progress
from ..control import HapticLoop, SafetySettings, Spring
from ..errors import InputError
from ..hardware import DeployedLoop, Hand, SimulatedDevice, SimulatedIMU
from ..hardware.canopen_driver import CanopenDriver, CanopenSettings
from ..hardware.recording import SessionRecorder
from ..hardware.simulated_drives import FaultyVirtualBus, SimulatedDrives
from ..hardware.twin_errors import TwinErrors
from ..model import Device

__all__ = ["FAULTS", "CanRun", "run_over_can"]

Array = NDArray[np.float64]

#: The faults :func:`run_over_can` can inject (``"none"``: none).
FAULTS = ("none", "drive_fault", "heartbeat_lost", "pdo_missing", "malformed_frame", "bus_error")


def _stats(x: list[float]) -> dict[str, float]:
    a = np.asarray(x) * 1e6
    return {"median_us": float(np.median(a)), "p99_us": float(np.percentile(a, 99)), "n": float(a.size)}


@dataclass
class CanRun:
    """What a run over the bus did and cost."""

    bring_up_syncs: int
    states: tuple[str, ...]
    mapping: dict[str, list[str]]
    cycles: int
    statuses: dict[str, int]
    events: list[str]
    frames_sent: int
    frames_received: int
    cycle_s: list[float] = field(repr=False)
    plant_s: list[float] = field(repr=False)
    loop_s: list[float] = field(repr=False)
    fault: str = "none"
    fault_seen_after: int = -1  # cycles from the injection to the loop's fault (-1: none)
    zero_torque_at_fault: bool = True
    recovered_after: int = -1  # cycles from the recovery action to the loop's normal status again
    write_s: list[float] = field(default_factory=list, repr=False)
    read_cpu_s: list[float] = field(default_factory=list, repr=False)

    @property
    def frames_per_cycle(self) -> float:
        """Frames on the bus per cycle after bring-up (sent and received by the host, heartbeats and EMCYs included)."""
        return (self.frames_sent + self.frames_received) / max(1, self.cycles)

    def timings(self) -> dict[str, dict[str, float]]:
        """Median and p99 [us] per cycle: the cycle, the plant, the loop, the CAN path (the rest), and more.

        The host's write (wall clock) and read (the CPU time of the host's thread, the wait for the drives' answers
        left out).
        """
        rest = [c - p - lp for c, p, lp in zip(self.cycle_s, self.plant_s, self.loop_s, strict=True)]
        return {"DeployedLoop.cycle over CAN": _stats(self.cycle_s), "simulated plant step": _stats(self.plant_s),
                "HapticLoop.step": _stats(self.loop_s), "CAN path (the rest)": _stats(rest),
                "host write() (4 RPDO1s + SYNC)": _stats(self.write_s),
                "host read() CPU (thread time)": _stats(self.read_cpu_s)}

    def summary(self) -> dict[str, object]:
        """The figures as plain data."""
        return {"bring_up_syncs": self.bring_up_syncs, "states": list(self.states), "mapping": self.mapping,
                "cycles": self.cycles, "statuses": self.statuses, "events": self.events,
                "frames_per_cycle": self.frames_per_cycle, "timings": self.timings(), "fault": self.fault,
                "fault_seen_after": self.fault_seen_after, "zero_torque_at_fault": self.zero_torque_at_fault,
                "recovered_after": self.recovered_after}


class _TimedHost:
    """The host driver, its write timed (wall clock) and its read's CPU time on the calling thread."""

    def __init__(self, host: CanopenDriver) -> None:
        self.host = host
        self.write_s: list[float] = []
        self.read_cpu_s: list[float] = []

    def read(self) -> object:
        t0 = time.thread_time()
        out = self.host.read()
        self.read_cpu_s.append(time.thread_time() - t0)
        return out

    def write(self, currents: object) -> None:
        t0 = time.perf_counter()
        self.host.write(currents)  # type: ignore[arg-type]
        self.write_s.append(time.perf_counter() - t0)


class _TimedLoop:
    """The loop, its step timed."""

    def __init__(self, loop: HapticLoop) -> None:
        self.loop, self.seconds = loop, 0.0

    def __getattr__(self, name: str) -> object:
        return getattr(self.loop, name)

    def step(self, encoders: object, t: float, imu: object = None, drive: object = None) -> Array:
        t0 = time.perf_counter()
        out = self.loop.step(encoders, t, imu, drive)  # type: ignore[arg-type]
        self.seconds = time.perf_counter() - t0
        return out


def run_over_can(device: Device, cycles: int = 2000, fault: str = "none", seed: int = 0, exact: bool = False,
                 heartbeat_ms: int = 20, show_progress: bool = False, record: str | Path | None = None,
                 frozen_friction: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)) -> CanRun:
    """The loop over the bus for ``cycles`` periods of 1 ms (module docstring); ``fault`` injected at half-time.

    ``exact``: the exact twin (no friction, no model error) instead of the realistic one drawn from ``seed``.
    ``record``: an MCAP file the session is recorded to (:class:`~nhh_pin.hardware.recording.SessionRecorder`).
    ``frozen_friction``: the joints' static friction [N m x 3, N] the loop's frozen-encoder rule allows for
    (:attr:`~nhh_pin.control.SafetySettings.frozen_friction`; e.g. from a static experiment's log,
    :func:`~nhh_pin.identification.frozen_friction_from`).

    Raises
    ------
    InputError
        An unknown ``fault``, or fewer than 200 cycles.
    """
    if fault not in FAULTS:
        raise InputError(f"fault: expected one of {FAULTS}, got {fault!r}")
    if isinstance(cycles, bool) or not isinstance(cycles, int) or cycles < 200:
        raise InputError(f"cycles: expected an integer >= 200, got {cycles!r}")
    safety = SafetySettings(ramp_time=0.05, frozen_friction=frozen_friction)  # (checked before the bus is up)
    q0 = device.ik(0.4, 0.2, 0.1, device.design.workspace.mid_stroke)
    plant_device = Device(device.design)  # its own: the plant runs on the drives' thread
    p0 = plant_device.pose(q0).placement.translation.copy()
    hand = Hand(lambda t: p0 + np.array([0.015, -0.01, 0.005]) * math.sin(2 * math.pi * 1.0 * t), stiffness=3000.0,
                damping=30.0)
    sim = SimulatedDevice(plant_device, q0, errors=None if exact else TwinErrors(), seed=seed,
                          imu=SimulatedIMU(seed=seed), hand=hand)
    channel = f"nhh-{uuid.uuid4().hex}"
    drives: SimulatedDrives | None = None
    host: CanopenDriver | None = None
    try:
        drives = SimulatedDrives(sim, can.Bus(interface="virtual", channel=channel))
        bus = FaultyVirtualBus(channel)
        # the wait for the answers ends when they arrive; the plant's first step compiles (seconds, cold)
        host = CanopenDriver(bus, settings=CanopenSettings(heartbeat_ms=heartbeat_ms, pdo_timeout=60.0),
                             imu=lambda: drives.imu_sample if drives is not None else None)
        return _run(device, sim, drives, bus, host, q0, p0, cycles, fault, record, show_progress, safety)
    finally:
        if host is not None:
            host.shutdown()
        if drives is not None:
            drives.close()


def _run(device: Device, sim: SimulatedDevice, drives: SimulatedDrives, bus: FaultyVirtualBus, host: CanopenDriver,
         q0: Array, p0: Array, cycles: int, fault: str, record: str | Path | None, show_progress: bool,
         safety: SafetySettings) -> CanRun:
    """:func:`run_over_can` once the bus is up."""
    plant_s: list[float] = []
    recorder: SessionRecorder | None = None
    real_write = sim.write

    def timed_write(currents: object) -> None:
        t0 = time.perf_counter()
        real_write(currents)  # type: ignore[arg-type]
        plant_s.append(time.perf_counter() - t0)

    sim.write = timed_write  # type: ignore[method-assign]
    try:
        n_bring = host.bring_up()
        mapping = {}
        node = drives.drives[0]
        for name, index in (("RPDO1", 0x1600), ("TPDO1", 0x1A00)):
            mapping[name] = [f"0x{node.value(index, k):08X}" for k in range(1, node.value(index, 0) + 1)]
        target = p0 + np.array([0.01, 0.0, 0.0])
        loop = HapticLoop(device, Spring(target_position=target, stiffness=150.0, damping=1.0), safety)
        loop.start(q0)
        timed = _TimedLoop(loop)
        deployed = DeployedLoop(timed, sim.encoders, sim.drive)  # type: ignore[arg-type]
        if record is not None:
            recorder = SessionRecorder(record)
            recorder.attach(loop, deployed)
        sent0, received0 = host.frames_sent, host.frames_received
        run = CanRun(n_bring, host.states, mapping, cycles, {}, [], 0, 0, [], [], [], fault)
        plant_s.clear()
        timed_host = _TimedHost(host)
        inject = cycles // 2 if fault != "none" else -1
        recover_at = -1
        heartbeat_cycles = round(host.settings.heartbeat_ms * 1e-3 / host.settings.cycle_period)
        for k in progress(range(cycles), show_progress, "cycles over CAN"):
            if k == 100:  # the plant is warm (compiled): the wait for the answers can be short now
                host.settings = dataclasses.replace(host.settings, pdo_timeout=0.05)
            if k == inject:
                _inject(fault, drives, bus)
            n_plant = len(plant_s)
            t0 = time.perf_counter()
            tau = deployed.cycle(timed_host)  # type: ignore[arg-type]
            run.cycle_s.append(time.perf_counter() - t0)
            run.loop_s.append(timed.seconds)
            # the plant's step of this cycle (none while the bus is off: no SYNC reaches the drives)
            run.plant_s.append(sum(plant_s[n_plant:]))
            if inject >= 0 and k >= inject and run.fault_seen_after < 0 and loop.fault is not None:
                run.fault_seen_after = k - inject
                run.zero_torque_at_fault = bool(np.all(tau == 0.0))
                recover_at = k + 20
            if k == recover_at:
                _recover(fault, drives, bus, host)
            if fault == "heartbeat_lost" and k == recover_at + 3 * heartbeat_cycles:
                host.fault_reset()  # once the drive is heard again: a lost drive latches as a fault does
            if recover_at >= 0 and k > recover_at and run.recovered_after < 0 and loop.fault is None \
                    and loop.status in ("exact", "qp", "fallback", "gravity_clipped"):
                run.recovered_after = k - recover_at
        run.statuses = dict(loop.cycles)
        run.events = [f"{e.t:.3f} s {e.kind}: {e.message}" for e in loop.events]
        run.frames_sent = host.frames_sent - sent0
        run.frames_received = host.frames_received - received0
        run.cycles = cycles
        run.write_s, run.read_cpu_s = timed_host.write_s, timed_host.read_cpu_s
        return run
    finally:
        if recorder is not None:
            recorder.close()


def _inject(fault: str, drives: SimulatedDrives, bus: FaultyVirtualBus) -> None:
    if fault == "drive_fault":
        drives.fault(2, 0x2310)
    elif fault == "heartbeat_lost":
        drives.silence(3)
    elif fault == "pdo_missing":
        drives.skip(1, 1)
    elif fault == "malformed_frame":
        drives.malform(2)
    elif fault == "bus_error":
        bus.bus_off = True


def _recover(fault: str, drives: SimulatedDrives, bus: FaultyVirtualBus, host: CanopenDriver) -> None:
    if fault == "drive_fault":
        host.fault_reset()
    elif fault == "heartbeat_lost":  # heard again (the reset follows three producer periods later)
        drives.unsilence(3)
    elif fault == "bus_error":
        bus.bus_off = False
