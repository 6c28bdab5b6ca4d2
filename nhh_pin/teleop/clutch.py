"""The clutch (re-indexing) of the teleoperation.

While the clutch is pressed the slave holds its last target and the master moves freely; on
release the mapping is re-indexed at the current poses, so the offset is kept
(:func:`~nhh_pin.teleop.bilateral.simulate_teleoperation` does the re-indexing).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from ..errors import InputError

__all__ = ["ClutchSchedule"]


@dataclass(frozen=True)
class ClutchSchedule:
    """Clutch presses as ``(t_press, t_release)`` intervals [s] of run time, sorted and disjoint.

    Parameters
    ----------
    intervals : sequence of (float, float)
        The presses [s]; the clutch is pressed on ``t_press <= t < t_release``.

    Raises
    ------
    InputError
        An interval is not a pair with ``t_press < t_release``, or the intervals overlap or are not sorted.
    """

    intervals: Sequence[tuple[float, float]] = ()

    def __post_init__(self) -> None:
        last = -math.inf
        for iv in self.intervals:
            if len(iv) != 2 or not all(isinstance(x, (int, float)) and math.isfinite(x) for x in iv) \
                    or not (iv[0] < iv[1]) or iv[0] < last:
                raise InputError(f"clutch intervals: expected sorted, disjoint (press, release) pairs [s], "
                                 f"got {self.intervals!r}")
            last = iv[1]

    def pressed(self, t: float) -> bool:
        """Whether the clutch is pressed at run time ``t`` [s]."""
        return any(a <= t < b for a, b in self.intervals)
