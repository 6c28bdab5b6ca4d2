"""A fixed communication delay between master and slave, in whole cycles."""

from __future__ import annotations

import math
from collections import deque

from .. import InputError

MAX_DELAY = 0.1  # [s] largest one-way delay accepted (the range is 0-50 ms)


class DelayLine:
    """One channel delaying every message by ``delay`` [s] (rounded to whole cycles of ``dt`` [s]).

    :meth:`transmit` sends a message and returns the one sent ``delay`` ago (``initial`` until the
    first message has come through).
    """

    def __init__(self, delay: float, dt: float, initial=None):
        if not (isinstance(delay, (int, float)) and math.isfinite(delay) and 0.0 <= delay <= MAX_DELAY):
            raise InputError(f"delay: expected a one-way delay in [0, {MAX_DELAY}] s, got {delay!r}")
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise InputError(f"dt: expected a positive cycle time [s], got {dt!r}")
        self.steps = int(round(delay / dt))
        self.delay = self.steps * dt
        self._queue: deque = deque([initial] * self.steps)

    def transmit(self, message):
        """Send ``message``; return the message that arrives now."""
        if self.steps == 0:
            return message
        self._queue.append(message)
        return self._queue.popleft()
