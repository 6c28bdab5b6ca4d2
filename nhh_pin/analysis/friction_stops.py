"""Stops by the device's own friction on the realistic twin, which the frozen-encoder rule must not take for a dead encoder.

A firm, tremor-free hand (:data:`~nhh_pin.analysis.transparency.HAND_STIFFNESS`) drags the twin's handle along one
of the transparency study's paths (:func:`~nhh_pin.analysis.transparency.standard_passes`) at ``speed`` [m/s],
under the haptic loop with the CAD's gravity and no wrench, then either lets go (``"release"``: the friction stops
the handle) or stops dead (``"stop"``: the hand holds its last aim). A physical stop must not lose the pose; the
rate each reading had when it stopped (:attr:`~nhh_pin.HapticLoop.stop_rates`) against the rule's thresholds is
the margin.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .._progress import progress
from ..control import ConstantWrench, HapticLoop, SafetySettings
from ..errors import InputError
from ..hardware import DeployedLoop, Hand, SimulatedDevice
from ..hardware.twin_errors import TwinErrors
from ..model import Device
from ..validation import as_positive
from .transparency import HAND_DAMPING, HAND_STIFFNESS, PassPath, configuration_at, pass_distance, standard_passes

__all__ = ["KINDS", "FrictionStop", "friction_stop", "friction_stop_census"]

Array = NDArray[np.float64]

#: How the hand ends the motion.
KINDS = ("release", "stop")


@dataclass(frozen=True)
class FrictionStop:
    """One stop: whether the pose was lost, and the fastest stop rate of a still reading (revolute, translation).

    The rates are 0 after a pose loss (the rule's bookkeeping restarts with it).
    """

    path: str
    speed: float  # [m/s]
    kind: str
    seed: int
    lost: str | None  # the frozen_encoder or pose_lost message, or None
    revolute_rate: float  # [rad/s] the largest stop rate of the still revolute readings
    translation_rate: float  # [m/s] the stop rate of the translation reading, if still

    def summary(self) -> dict[str, object]:
        """The figures as plain data."""
        return {"path": self.path, "speed": self.speed, "kind": self.kind, "seed": self.seed, "lost": self.lost,
                "revolute_rate": self.revolute_rate, "translation_rate": self.translation_rate}


def friction_stop(device: Device, path: PassPath, speed: float, kind: str, seed: int = 0, name: str = "",
                  distance: float = 0.04, ramp: float = 0.05, settle: float = 0.3, after: float = 0.15,
                  errors: TwinErrors | None = None) -> FrictionStop:
    """Drag the twin's handle ``distance`` [m] along ``path`` at ``speed`` [m/s], then ``kind`` (module docstring).

    ``errors``: the twin's (default :class:`~nhh_pin.hardware.twin_errors.TwinErrors`, drawn with ``seed``).
    ``after`` [s] of stillness follow the stop (longer than the rule's 30 ms); a still reading is one unchanged for
    the last 10 ms.

    Raises
    ------
    InputError
        An unknown ``kind``, or an argument out of range.
    """
    if kind not in KINDS:
        raise InputError(f"kind: expected one of {KINDS}, got {kind!r}")
    speed, distance = as_positive(speed, "speed", "m/s"), as_positive(distance, "distance", "m")
    ramp, settle = as_positive(ramp, "ramp", "s"), as_positive(settle, "settle", "s")
    after = as_positive(after, "after", "s")
    cruise = distance / speed
    end = ramp + cruise  # the hand stops or lets go mid-motion, at full speed

    def target(t: float) -> Array:
        tt = t - settle
        if kind == "stop":
            tt = min(tt, end)
        return path.point(float(pass_distance(np.array([tt]), speed, ramp, cruise)[0]))

    release = settle + end if kind == "release" else math.inf
    sim = SimulatedDevice(device, configuration_at(device, path.start, 0.0), errors=errors or TwinErrors(), seed=seed,
                          hand=Hand(target, stiffness=HAND_STIFFNESS, damping=HAND_DAMPING, tremor=0.0,
                                    release_time=release))
    loop = HapticLoop(device, ConstantWrench(np.zeros(6)), SafetySettings(ramp_time=0.2))
    deployed = DeployedLoop(loop, sim.encoders, sim.drive)
    loop.start(device.fk(sim.encoders.to_joint(sim.read().counts), q_guess=sim.q))
    for _ in range(int(round((settle + end + after) / sim.dt))):
        deployed.cycle(sim)
    lost = next((e.message for e in loop.events if e.kind in ("frozen_encoder", "pose_lost")), None)
    still = (sim.t - sim.dt) - loop.still_since >= 0.01 - 1e-9  # the last sample was stamped before the last step
    rates = np.where(still, loop.stop_rates, 0.0)
    return FrictionStop(name, float(speed), kind, int(seed), lost, float(rates[:3].max()), float(rates[3]))


def friction_stop_census(devices: dict[str, Device], seeds: Iterable[int] = range(5),
                         speeds: Iterable[float] = (0.2, 0.3), show_progress: bool = False) -> list[FrictionStop]:
    """:func:`friction_stop` for every design, path, speed, kind and seed (names ``"<design> <path>"``)."""
    jobs = [(dn, d, pn, p, v, kind, s) for dn, d in devices.items() for pn, p in standard_passes(d).items()
            for v in speeds for kind in KINDS for s in seeds]
    return [friction_stop(d, p, v, kind, s, f"{dn} {pn}") for dn, d, pn, p, v, kind, s in
            progress(jobs, show_progress, "friction stops")]
