"""A fixed communication delay between master and slave, in whole cycles."""

from __future__ import annotations

import math
from collections import deque
from typing import Generic, TypeVar

from ..errors import InputError

__all__ = ["MAX_DELAY", "DelayLine"]

#: Largest one-way delay accepted [s] (the issue's range is 0-50 ms).
MAX_DELAY = 0.1

T = TypeVar("T")


class DelayLine(Generic[T]):
    """One channel delaying every message by ``delay`` [s], rounded to whole cycles of ``dt`` [s].

    :meth:`transmit` sends a message and returns the one sent ``delay`` ago (``initial`` until the
    first message has come through).

    Parameters
    ----------
    delay : float
        One-way delay [s], in ``[0, MAX_DELAY]``.
    dt : float
        The cycle [s].
    initial : object
        What arrives before the first message has crossed the line.

    Attributes
    ----------
    steps : int
        The delay in cycles.
    delay : float
        The delay actually applied [s] (``steps dt``).

    Raises
    ------
    InputError
        ``delay`` outside ``[0, MAX_DELAY]`` or ``dt`` not positive.
    """

    def __init__(self, delay: float, dt: float, initial: T) -> None:
        if not (isinstance(delay, (int, float)) and math.isfinite(delay) and 0.0 <= delay <= MAX_DELAY):
            raise InputError(f"delay: expected a one-way delay in [0, {MAX_DELAY}] s, got {delay!r}")
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise InputError(f"dt: expected a positive cycle time [s], got {dt!r}")
        self.steps = int(round(delay / dt))
        self.delay = self.steps * dt
        self._queue: deque[T] = deque([initial] * self.steps)

    def transmit(self, message: T) -> T:
        """Send ``message``; return the message that arrives now."""
        if self.steps == 0:
            return message
        self._queue.append(message)
        return self._queue.popleft()
