"""The clutch (re-indexing): while pressed the slave holds its last target and the master moves
freely; on release the mapping is re-indexed at the current poses, so the offset is kept."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .. import InputError


@dataclass
class ClutchSchedule:
    """Clutch presses as ``(t_press, t_release)`` intervals [s], sorted and disjoint."""

    intervals: tuple = ()
    events: list = field(default_factory=list)

    def __post_init__(self):
        last = -math.inf
        for iv in self.intervals:
            if len(iv) != 2 or not (iv[0] < iv[1]) or iv[0] < last:
                raise InputError(f"clutch intervals: expected sorted, disjoint (press, release) pairs [s], "
                                 f"got {self.intervals!r}")
            last = iv[1]

    def pressed(self, t: float) -> bool:
        """Whether the clutch is pressed at time ``t`` [s]."""
        return any(a <= t < b for a, b in self.intervals)
