"""The safety layer of the haptic loop: settings, the wrench limiter, and watchdog events.

As haptic SDKs provide:

* a force **ramp**: the environment's wrench is scaled from 0 to 1 over ``ramp_time`` [s] after
  the start and after every fault;
* **velocity-based damping**: above ``speed_limit`` [m/s] the handle gets an extra damping
  ``overspeed_damping`` [N s/m] on the excess speed, ``-b (1 - v_lim / |v|) v``; above
  ``max_speed`` it is a fault;
* **caps** on the rendered force ``max_force`` [N] and torque ``max_torque`` [N m] (vector
  norms), applied to the total after the damping;
* a **watchdog** (:data:`FAULT_KINDS`): non-finite or out-of-range encoder readings, a stale
  time stamp, an assembly failure, a pose near a parallel singularity, an environment
  failure, overspeed and a solver failure make the command fall back to gravity compensation
  at the last valid configuration (``fault_mode="zero"``: zero torque).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError

__all__ = ["FAULT_KINDS", "Event", "FaultKind", "FaultMode", "SafetySettings", "limit_wrench"]

Vector = NDArray[np.float64]
FaultKind = Literal["non_finite_encoder", "encoder_out_of_range", "stale", "assembly", "singular", "environment",
                    "overspeed", "solver"]
FaultMode = Literal["gravity", "zero"]
#: Every kind of watchdog fault.
FAULT_KINDS: tuple[str, ...] = ("non_finite_encoder", "encoder_out_of_range", "stale", "assembly", "singular",
                                "environment", "overspeed", "solver")


@dataclass(frozen=True)
class SafetySettings:
    """Limits of the safety layer (SI units; see the module docstring).

    Parameters
    ----------
    ramp_time : float
        Force ramp after start and faults [s].
    max_force, max_torque : float
        Caps on the rendered force [N] and torque [N m].
    speed_limit : float
        Handle speed above which the overspeed damping acts [m/s].
    overspeed_damping : float
        Damping on the excess speed [N s/m].
    max_speed : float
        Handle speed that is a fault [m/s].
    stale_timeout : float
        Largest time between two readings [s].
    velocity_cutoff : float
        Cutoff of the velocity filter [Hz].
    min_singularity_index : float
        Estimated parallel-singularity index below which the pose is a fault.
    fault_mode : {"gravity", "zero"}
        The command while faulted.
    """

    ramp_time: float = 0.5
    max_force: float = 10.0
    max_torque: float = 0.2
    speed_limit: float = 0.5
    overspeed_damping: float = 5.0
    max_speed: float = 2.0
    stale_timeout: float = 0.005
    velocity_cutoff: float = 100.0
    min_singularity_index: float = 1e-3
    fault_mode: FaultMode = "gravity"

    def __post_init__(self) -> None:
        for name in ("ramp_time", "max_force", "max_torque", "speed_limit", "max_speed", "stale_timeout",
                     "velocity_cutoff"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0):
                raise InputError(f"SafetySettings.{name}: expected a positive finite value, got {v!r}")
        for name in ("overspeed_damping", "min_singularity_index"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0):
                raise InputError(f"SafetySettings.{name}: expected a finite value >= 0, got {v!r}")
        if self.speed_limit > self.max_speed:
            raise InputError(f"SafetySettings: speed_limit {self.speed_limit} must not exceed max_speed {self.max_speed}")
        if self.fault_mode not in ("gravity", "zero"):
            raise InputError(f"SafetySettings.fault_mode: expected 'gravity' or 'zero', got {self.fault_mode!r}")


@dataclass(frozen=True)
class Event:
    """A watchdog event: time stamp ``t`` [s], ``kind`` (one of :data:`FAULT_KINDS`) and a message."""

    t: float
    kind: FaultKind
    message: str


def limit_wrench(F: Vector, ramp: float, v: Vector, speed: float, settings: SafetySettings) -> Vector:
    """The environment's wrench ``F`` (6,) [N, N m] after the ramp, the overspeed damping and the caps.

    Parameters
    ----------
    F : numpy.ndarray
        Wanted wrench on the hand.
    ramp : float
        Ramp factor (clipped to [0, 1]).
    v : numpy.ndarray
        Handle velocity (3,) [m/s].
    speed : float
        ``|v|`` [m/s].
    settings : SafetySettings
        The limits.

    Returns
    -------
    numpy.ndarray
        A new wrench (6,).
    """
    s = settings
    out = F * ramp if ramp < 1.0 else F.copy()
    f, m = out[:3], out[3:]  # views into out
    if speed > s.speed_limit:  # safety braking first, then the caps apply to the total
        f -= s.overspeed_damping * (1.0 - s.speed_limit / speed) * v
    nf, nm = math.hypot(*f), math.hypot(*m)  # hypot does not overflow for huge requests
    if nf > s.max_force:
        f *= s.max_force / nf
    if nm > s.max_torque:
        m *= s.max_torque / nm
    return out
