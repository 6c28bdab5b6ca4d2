"""The false-stop census of position control: random moves on realistic twins, and how close each came to a stop.

Position control latches a **tracking stop** when a joint's position error exceeds ``tracking_bound`` or its rate
error exceeds ``rate_bound`` (:class:`~nhh_pin.control.PositionSettings`). With no fault injected, any stop is a
false one. For each twin (:class:`~nhh_pin.hardware.TwinErrors`' defaults drawn from one seed; or the exact twin)
the device is homed in its fixture, then makes ``moves`` moves with :meth:`~nhh_pin.control.PositionLoop.move_to`
to random task poses (:meth:`~nhh_pin.Device.random_pose`, at least :data:`MIN_INDEX` from a parallel singularity),
alternately along the handle's path and in joint space, each followed by ``settle`` seconds of holding. Every cycle,
the loop's position and rate errors are divided by their bounds ; each move keeps its largest ratio of each kind (1
is a stop) and the joint it came from. Moves the planner refuses (a plan that comes too close to a singularity, or
whose feed-forward exceeds the motors, or a goal within the tracking bound of a joint's range) are counted and drawn
again. A move that ends in a stop or a watchdog fault ends its twin's census.

The margin against a false stop is ``1 / max ratio``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .._progress import progress
from ..control import PositionLoop, PositionSettings
from ..errors import InputError, JointLimitError, NhhError, SingularConfigurationError, UnreachablePose
from ..hardware import DeployedLoop, Encoders, SimulatedDevice, TwinErrors
from ..model import Design, Device

__all__ = ["MIN_INDEX", "CensusMove", "TwinCensus", "position_census"]

Array = NDArray[np.float64]

#: the smallest parallel-singularity index of a goal (the twin study's)
MIN_INDEX = 0.01
#: draws of a goal allowed per move (and plans refused per move) before the census gives up on the twin
_DRAWS = 50


@dataclass(frozen=True)
class CensusMove:
    """One move of the census.

    Its goal ``(psi, theta, phi, T)`` [rad, rad, rad, m], ``space``, planned ``duration`` [s], the largest position
    and rate error over their bounds during the move and its settling (``position_ratio``, ``rate_ratio``,
    dimensionless; 1 is a stop), the joint (0-3) of each, whether it ``stopped`` (the tracking stop) or ``faulted``
    (a watchdog fault: a reading out of the encoders' range, ...).
    """

    goal: tuple[float, float, float, float]
    space: str
    duration: float
    position_ratio: float
    position_joint: int
    rate_ratio: float
    rate_joint: int
    stopped: bool
    faulted: bool = False


@dataclass
class TwinCensus:
    """The moves of one twin (``seed``; None: the exact twin), the planner's refusals, and what ended it early."""

    seed: int | None
    moves: list[CensusMove] = field(default_factory=list)
    refused: int = 0
    failure: str | None = None

    @property
    def stops(self) -> int:
        """The moves that tripped the tracking stop."""
        return sum(m.stopped for m in self.moves)

    @property
    def faults(self) -> int:
        """The moves that ended in a watchdog fault."""
        return sum(m.faulted for m in self.moves)


def _goal(device: Device, rng: np.random.Generator) -> tuple[float, float, float, float]:
    for _ in range(_DRAWS):
        pose = device.random_pose(rng)
        try:
            if device.parallel_singularity_index(device.ik(*pose)) >= MIN_INDEX:
                return pose
        except NhhError:
            continue
    raise UnreachablePose(f"no goal at least {MIN_INDEX} from a singularity in {_DRAWS} draws")


def _twin_census(args: tuple[Design, int | None, int, float, PositionSettings, int]) -> TwinCensus:
    """One twin's census (module docstring); a worker's task."""
    design, seed, moves, settle, settings, goal_seed = args
    device = Device(design)
    errors = None if seed is None else TwinErrors()
    twin = SimulatedDevice(device, device.home(), held_until=0.1, errors=errors, seed=seed or 0)
    loop = PositionLoop(device, settings)
    deployed = DeployedLoop(loop, Encoders.for_device(device), twin.drive)
    out = TwinCensus(seed)
    bound, rate_bound = np.array(settings.tracking_bound), np.array(settings.rate_bound)
    rng = np.random.default_rng([goal_seed, 2**32 if seed is None else seed])  # (the exact twin: a stream of its own)
    try:
        deployed.home(twin)
        draws = 0
        while len(out.moves) < moves:
            space = "handle" if len(out.moves) % 2 == 0 else "joint"
            goal = _goal(device, rng)
            try:
                plan = loop.move_to(goal, space=space)
            except (SingularConfigurationError, UnreachablePose, JointLimitError, InputError):
                out.refused += 1  # (InputError: a plan beyond the limits, a path across a joint's range end)
                draws += 1
                if draws > _DRAWS:  # for this move
                    raise
                continue
            draws = 0
            worst_p = worst_r = 0.0
            jp = jr = 0
            for _ in range(plan.samples + int(round(settle / settings.dt))):
                deployed.cycle(twin)
                p, r = np.abs(loop.error) / bound, np.abs(loop.rate_error) / rate_bound
                if p.max() > worst_p:
                    worst_p, jp = float(p.max()), int(p.argmax())
                if r.max() > worst_r:
                    worst_r, jr = float(r.max()), int(r.argmax())
                if loop.stop is not None or loop.status == "fault":
                    break
            stopped = loop.stop is not None and loop.stop.kind == "tracking_error"
            out.moves.append(CensusMove(goal, space, plan.duration, worst_p, jp, worst_r, jr, stopped,
                                        loop.status == "fault" or (loop.stop is not None and not stopped)))
            if loop.stop is not None:  # the motors are off and the handle falls: this twin's census ends
                out.failure = f"{'tracking stop' if stopped else loop.stop.kind}: {loop.stop.message}"
                break
            if loop.status == "fault":  # a watchdog fault (a reading out of range, ...): the census ends too
                out.failure = f"fault: {loop.watchdog.fault.message if loop.watchdog.fault else loop.status}"
                break
    except NhhError as exc:
        out.failure = f"{type(exc).__name__}: {exc}"
    return out


def position_census(design: Design, seeds: Sequence[int | None] = range(5), moves: int = 10, settle: float = 0.3,
                    settings: PositionSettings | None = None, goal_seed: int = 0, workers: int = 1,
                    show_progress: bool = False) -> list[TwinCensus]:
    """The census (module docstring) of ``design`` over the twins ``seeds`` (None: the exact twin).

    ``moves`` per twin, ``settle`` [s] of holding after each; goals drawn from ``goal_seed`` and the twin's seed;
    ``workers`` processes.

    Raises
    ------
    InputError
        Bad counts or durations.
    """
    if isinstance(moves, bool) or not isinstance(moves, int) or moves < 1:
        raise InputError(f"moves: expected an integer >= 1, got {moves!r}")
    if not (isinstance(settle, (int, float)) and math.isfinite(settle) and settle >= 0):
        raise InputError(f"settle: expected a finite time >= 0 [s], got {settle!r}")
    tasks = [(design, s, moves, float(settle), settings or PositionSettings(), goal_seed) for s in seeds]
    if workers > 1 and len(tasks) > 1:
        with ProcessPoolExecutor(min(workers, len(tasks))) as pool:
            return list(progress(pool.map(_twin_census, tasks), show_progress, "position census", len(tasks)))
    return [_twin_census(t) for t in progress(tasks, show_progress, "position census")]
