"""The real-time runner: a deployed haptic loop driven at a fixed rate, with per-run deadline statistics.

:class:`RealtimeRunner` calls ``loop.cycle(driver)`` (a :class:`~nhh_pin.hardware.DeployedLoop`:
read the driver, step the :class:`~nhh_pin.HapticLoop`, write the currents) once per period:

* **absolute-time scheduling**: cycle ``k`` is due at ``t0 + k / rate_hz`` on the runner's clock
  (``time.perf_counter``), whatever the previous cycles took; the runner sleeps until ``spin``
  seconds before the due time, then spins to it (``time.sleep`` overshoots by tens of
  microseconds, more on a loaded machine). A cycle that ends after the next one is due is a
  **missed deadline**; a cycle that starts more than a period late skips the slots it missed
  (counted in :attr:`RunStats.skipped`) instead of running a burst of late cycles;
* the **garbage collector** is frozen (:func:`gc.freeze`: what exists is never scanned again) and
  disabled while running, and restored afterwards (enabled again if it was; unfrozen if nothing
  was frozen before);
* **buffers** for the per-cycle time stamps are allocated before the first cycle (for
  ``duration x rate_hz`` cycles); the driver is wrapped once in a proxy that stamps its calls;
* optional **CPU affinity** (``cpu``: pin the calling thread to one core) and **SCHED_FIFO**
  (``fifo_priority``: 1-99) where the process is allowed to (Linux: root or ``CAP_SYS_NICE``,
  and a real-time budget for the container); never required: a refusal is recorded in
  :attr:`RunStats.notes` and the run goes on without it. Both are restored afterwards. Under
  SCHED_FIFO the spin window is capped at half the period, so that the thread sleeps: the
  kernel's real-time throttling (``sched_rt_runtime_us``) stops a FIFO thread that uses more than
  95 % of a CPU for 50 ms every second;
* if a cycle raises (a driver error: the loop itself never raises), the motors are commanded
  to zero current at once, the run stops and :class:`RunnerError` carries the statistics so far.

:class:`RunStats` gives the cycle-time histogram, the jitter of the start times, the missed
deadlines and the longest stall with the phase it was in (late wake-up, read, step, write).
"""

from __future__ import annotations

import gc
import math
import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError, NhhError
from .driver import Driver, Reading

__all__ = ["PHASES", "Cycler", "RealtimeRunner", "RunStats", "RunnerError", "realtime_settings"]

Array = NDArray[np.float64]
#: Phases of a cycle, in order: late wake-up (start - due), read, step, write.
PHASES = ("wake", "read", "step", "write")


class Cycler(Protocol):
    """What the runner drives: one cycle through a driver (:meth:`~nhh_pin.hardware.DeployedLoop.cycle`).

    A cycler may also have ``motors_stopped()`` (as :class:`~nhh_pin.hardware.DeployedLoop` has): the
    runner calls it after commanding the motors to zero on an error, so that a later run slews from zero.
    """

    def cycle(self, driver: Driver) -> NDArray[np.float64]:
        """Read the driver, compute the command, write it; returns the motor torques [N m]."""
        ...


class RunnerError(NhhError):
    """A cycle raised: the motors were commanded to zero and the run stopped (``stats``: what ran)."""

    def __init__(self, message: str, stats: RunStats) -> None:
        super().__init__(message)
        self.stats = stats


class _StampingDriver:
    """The driver, with the runner's clock read around its calls into preallocated buffers."""

    def __init__(self, driver: Driver, clock: Callable[[], float], read_end: Array, write_start: Array) -> None:
        self.driver = driver
        self.clock = clock
        self.read_end = read_end
        self.write_start = write_start
        self.k = 0

    def read(self) -> Reading:
        reading = self.driver.read()
        self.read_end[self.k] = self.clock()
        return reading

    def write(self, currents: NDArray[np.float64]) -> None:
        self.write_start[self.k] = self.clock()
        self.driver.write(currents)


@dataclass
class RunStats:
    """Per-cycle time stamps of one run [s, on the runner's clock, from the first due time] and summaries.

    Attributes
    ----------
    rate_hz : float
        The commanded rate [Hz].
    due, start, read_end, write_start, end : numpy.ndarray
        Per executed cycle: when it was due, when it started, when the driver's read returned,
        when the write was called, when the cycle ended [s].
    skipped : int
        Slots skipped because a cycle started more than a period late.
    notes : list of str
        What the runner applied or was refused (affinity, SCHED_FIFO, GC).
    error : str or None
        The exception that stopped the run, if any.
    """

    rate_hz: float
    due: Array
    start: Array
    read_end: Array
    write_start: Array
    end: Array
    skipped: int = 0
    notes: list[str] = field(default_factory=list)
    error: str | None = None

    @property
    def period(self) -> float:
        """The period [s]."""
        return 1.0 / self.rate_hz

    @property
    def cycles(self) -> int:
        """Executed cycles."""
        return int(self.start.size)

    @property
    def cycle_time(self) -> Array:
        """Duration of each cycle, start to end [s]."""
        return self.end - self.start

    @property
    def jitter(self) -> Array:
        """Start time minus due time of each cycle [s] (>= 0: the runner never starts early)."""
        return self.start - self.due

    @property
    def missed(self) -> NDArray[np.bool_]:
        """Cycles that ended after the next one was due (their command came a period late)."""
        return self.end > self.due + self.period

    def phases(self) -> Array:
        """Durations (cycles, 4) [s] of :data:`PHASES` in each cycle."""
        return np.stack([self.start - self.due, self.read_end - self.start, self.write_start - self.read_end,
                         self.end - self.write_start], axis=1)

    def longest_stall(self) -> tuple[int, float, str]:
        """The cycle that ended latest after it was due: ``(index, end - due [s], phase that took longest)``."""
        if not self.cycles:
            return -1, 0.0, "none"
        late = self.end - self.due
        k = int(np.argmax(late))
        return k, float(late[k]), PHASES[int(np.argmax(self.phases()[k]))]

    def missed_by_phase(self) -> dict[str, int]:
        """How many missed deadlines each phase of :data:`PHASES` took the longest part of."""
        out = dict.fromkeys(PHASES, 0)
        if self.cycles:
            for k in np.argmax(self.phases()[self.missed], axis=1):
                out[PHASES[int(k)]] += 1
        return out

    def histogram(self, bins: int = 60, top: float | None = None) -> tuple[NDArray[np.int64], Array]:
        """Counts and edges [s] of the cycle times (``top`` default: the period; longer ones in the last bin)."""
        top = self.period if top is None else top
        edges = np.linspace(0.0, top, bins + 1)
        counts, _ = np.histogram(np.minimum(self.cycle_time, top), edges)
        return counts, edges

    def summary(self) -> dict[str, float]:
        """Key figures [s, counts]: cycle-time and jitter percentiles, misses, the longest stall."""
        if not self.cycles:
            return {"cycles": 0.0}
        ct, jit = self.cycle_time, self.jitter
        k, late, _ = self.longest_stall()
        return {
            "cycles": float(self.cycles), "missed": float(self.missed.sum()), "skipped": float(self.skipped),
            "cycle_median": float(np.median(ct)), "cycle_p99": float(np.percentile(ct, 99)),
            "cycle_p999": float(np.percentile(ct, 99.9)), "cycle_max": float(ct.max()),
            "jitter_median": float(np.median(jit)), "jitter_p99": float(np.percentile(jit, 99)),
            "jitter_max": float(jit.max()), "period_std": float(np.std(np.diff(self.start))) if self.cycles > 1 else 0.0,
            "stall_cycle": float(k), "stall": late,
        }

    def report(self) -> str:
        """A few lines for a person: rate, cycles, misses, cycle time, jitter, the longest stall."""
        if not self.cycles:
            return f"{self.rate_hz:g} Hz: no cycle ran" + (f" ({self.error})" if self.error else "")
        s = self.summary()
        k, late, phase = self.longest_stall()
        ph = self.phases()[k] * 1e6
        us = 1e6
        lines = [
            f"{self.rate_hz:g} Hz for {self.cycles / self.rate_hz:.1f} s: {self.cycles} cycles, {int(s['missed'])} missed "
            f"deadlines ({100 * s['missed'] / self.cycles:.3f} %), {self.skipped} skipped slots",
            f"  cycle time: median {s['cycle_median'] * us:.1f} us, p99 {s['cycle_p99'] * us:.1f} us, "
            f"p99.9 {s['cycle_p999'] * us:.1f} us, max {s['cycle_max'] * us:.1f} us (period {self.period * us:.0f} us)",
            f"  start jitter: median {s['jitter_median'] * us:.1f} us, p99 {s['jitter_p99'] * us:.1f} us, "
            f"max {s['jitter_max'] * us:.1f} us; std of the start intervals {s['period_std'] * us:.1f} us",
            f"  longest stall: cycle {k}, ended {late * us:.0f} us after it was due, mostly in '{phase}' "
            f"(wake {ph[0]:.0f}, read {ph[1]:.0f}, step {ph[2]:.0f}, write {ph[3]:.0f} us)",
        ]
        if s["missed"]:
            by = ", ".join(f"{name} {n}" for name, n in self.missed_by_phase().items())
            lines.append(f"  missed deadlines by the phase that took longest: {by}")
        if self.notes:
            lines.append("  " + "; ".join(self.notes))
        if self.error:
            lines.append(f"  stopped by: {self.error}")
        return "\n".join(lines)


@contextmanager
def realtime_settings(cpu: int | None = None, fifo_priority: int | None = None) -> Iterator[list[str]]:
    """Pin the calling thread to ``cpu`` and run it under ``SCHED_FIFO`` at ``fifo_priority``, where permitted.

    Yields the notes (what was applied or refused); restores the affinity and the scheduling
    policy on exit. Neither is required: a refusal (no ``CAP_SYS_NICE``, no such CPU) is a note.
    """
    notes: list[str] = []
    affinity: set[int] | None = None
    scheduler: tuple[int, int] | None = None
    if cpu is not None:
        try:
            affinity = os.sched_getaffinity(0)
            os.sched_setaffinity(0, {cpu})
            notes.append(f"pinned to CPU {cpu}")
        except (OSError, AttributeError, ValueError) as exc:
            affinity = None
            notes.append(f"CPU affinity refused ({exc})")
    if fifo_priority is not None:
        try:
            scheduler = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(fifo_priority))
            notes.append(f"SCHED_FIFO priority {fifo_priority}")
        except (OSError, AttributeError) as exc:
            scheduler = None
            notes.append(f"SCHED_FIFO refused ({exc})")
    try:
        yield notes
    finally:
        if scheduler is not None:
            try:
                os.sched_setscheduler(0, scheduler[0], os.sched_param(scheduler[1]))
            except OSError:
                pass
        if affinity is not None:
            try:
                os.sched_setaffinity(0, affinity)
            except OSError:
                pass


class RealtimeRunner:
    """Drive ``loop.cycle(driver)`` at ``rate_hz`` (module docstring).

    Parameters
    ----------
    loop : Cycler
        The deployed loop (:class:`~nhh_pin.hardware.DeployedLoop`), homed or started.
    driver : Driver
        The device.
    rate_hz : float
        Cycle rate [Hz] (> 0).
    spin : float
        Time [s] before each due time from which the runner spins instead of sleeping (under
        ``SCHED_FIFO`` at most half the period: a real-time thread that never sleeps is throttled
        by the kernel for 50 ms every second).
    cpu : int, optional
        Pin the calling thread to this core while running.
    fifo_priority : int, optional
        Run under ``SCHED_FIFO`` at this priority (1-99) while running, where permitted.
    clock, sleep : callable
        The clock [s] and the sleep [s] (tests pass their own).
    """

    def __init__(self, loop: Cycler, driver: Driver, rate_hz: float = 1000.0, spin: float = 3e-4,
                 cpu: int | None = None, fifo_priority: int | None = None,
                 clock: Callable[[], float] = time.perf_counter, sleep: Callable[[float], None] = time.sleep) -> None:
        if not hasattr(loop, "cycle"):
            raise InputError(f"loop: expected an object with a cycle(driver) method (a DeployedLoop), got {loop!r}")
        if not isinstance(driver, Driver):
            raise InputError(f"driver: expected a Driver (read() and write(currents)), got {driver!r}")
        for name, v, what in (("rate_hz", rate_hz, "positive rate [Hz]"), ("spin", spin, "time >= 0 [s]")):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0 or (
                    name == "rate_hz" and v == 0):
                raise InputError(f"RealtimeRunner.{name}: expected a finite {what}, got {v!r}")
        if fifo_priority is not None and (isinstance(fifo_priority, bool) or not isinstance(fifo_priority, int)
                                          or not 1 <= fifo_priority <= 99):
            raise InputError(f"RealtimeRunner.fifo_priority: expected an integer in [1, 99], got {fifo_priority!r}")
        if cpu is not None and (isinstance(cpu, bool) or not isinstance(cpu, int) or cpu < 0):
            raise InputError(f"RealtimeRunner.cpu: expected a core number >= 0, got {cpu!r}")
        self.loop = loop
        self.driver = driver
        self.rate_hz = float(rate_hz)
        self.spin = float(spin)
        self.cpu = cpu
        self.fifo_priority = fifo_priority
        self.clock = clock
        self.sleep = sleep
        self._stop = False

    def stop(self) -> None:
        """Ask :meth:`run` to end after the current cycle (from another thread or a signal handler).

        Asked before a run, the next run ends at once (0 cycles); each run spends the request.
        """
        self._stop = True

    # ------------------------------------------------------------------ the run
    def run(self, duration: float | None = None, cycles: int | None = None) -> RunStats:
        """Run for ``duration`` [s] or ``cycles`` cycles (or until :meth:`stop`); the statistics.

        Raises
        ------
        RunnerError
            A cycle raised: the motors were commanded to zero current, the statistics of the
            cycles that ran are in ``exc.stats``.
        InputError
            Neither or a non-positive ``duration`` / ``cycles``.
        """
        if cycles is None:
            if duration is None or isinstance(duration, bool) or not (math.isfinite(duration) and duration > 0):
                raise InputError(f"run: expected a positive duration [s] or a number of cycles, got {duration!r}")
            cycles = int(round(duration * self.rate_hz))
        if isinstance(cycles, bool) or not isinstance(cycles, int) or cycles < 1:
            raise InputError(f"run: expected a positive number of cycles, got {cycles!r}")
        n = cycles
        notes: list[str] = []
        with realtime_settings(self.cpu, self.fifo_priority) as applied:
            notes += applied
            fifo = any(note.startswith("SCHED_FIFO priority") for note in applied)
            return self._run(n, notes, fifo)

    def _run(self, n: int, notes: list[str], fifo: bool) -> RunStats:
        due, start, end = np.zeros(n), np.zeros(n), np.zeros(n)
        read_end, write_start = np.zeros(n), np.zeros(n)
        clock, sleep, spin = self.clock, self.sleep, self.spin
        period = 1.0 / self.rate_hz
        proxy = _StampingDriver(self.driver, clock, read_end, write_start)
        loop = self.loop
        gc_was_enabled, frozen_before = gc.isenabled(), gc.get_freeze_count()
        if fifo and spin > 0.5 * period:
            # a SCHED_FIFO thread that never sleeps is throttled by the kernel's real-time budget
            # (sched_rt_runtime_us, 950 ms of every second by default): a 50 ms stall every second
            spin = 0.5 * period
            notes.append(f"spin window capped at half the period ({spin * 1e6:.0f} us) under SCHED_FIFO")
        k = 0
        skipped = 0
        error: BaseException | None = None
        slot = 0
        try:
            gc.collect()
            gc.freeze()
            gc.disable()
            notes.append("GC frozen and disabled")
            t0 = clock() + period  # the first cycle is due one period from now
            while k < n and not self._stop:
                target = t0 + slot * period
                now = clock()
                if now - target > period:  # more than a period late: skip the missed slots
                    missed_slots = int((now - target) / period)
                    skipped += missed_slots
                    slot += missed_slots
                    target = t0 + slot * period
                remaining = target - now
                if remaining > spin:
                    sleep(remaining - spin)
                while clock() < target:
                    pass
                proxy.k = k
                begin = clock()
                loop.cycle(proxy)
                stop = clock()
                due[k], start[k], end[k] = target - t0, begin - t0, stop - t0
                read_end[k] -= t0
                write_start[k] -= t0
                k += 1
                slot += 1
        except BaseException as exc:  # noqa: BLE001 - whatever stops the cycle, the motors get zero first
            error = exc
            try:
                self.driver.write(np.zeros(4))
            except BaseException as exc2:  # noqa: BLE001 - keep the first error, report both
                notes.append(f"the zero command failed too: {type(exc2).__name__}: {exc2}")
            stopped = getattr(loop, "motors_stopped", None)
            if callable(stopped):  # the loop's command restarts from the zero the motors have
                try:
                    stopped()
                except Exception as exc3:  # noqa: BLE001 - keep the first error
                    notes.append(f"motors_stopped() failed: {type(exc3).__name__}: {exc3}")
        finally:
            self._stop = False  # a stop asked for before the run starts ends it at once, and is then spent
            if frozen_before == 0:
                gc.unfreeze()
            if gc_was_enabled:
                gc.enable()
        stats = RunStats(self.rate_hz, due[:k], start[:k], read_end[:k], write_start[:k], end[:k], skipped, notes,
                         None if error is None else f"{type(error).__name__}: {error}")
        if error is not None:
            if not isinstance(error, Exception):  # KeyboardInterrupt, SystemExit: motors at zero, then propagate
                raise error
            raise RunnerError(f"cycle {k} raised {type(error).__name__}: {error}; motors commanded to zero",
                              stats) from error
        return stats
