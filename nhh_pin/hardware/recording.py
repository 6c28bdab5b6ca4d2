"""Session recordings in MCAP: every cycle of a haptic loop, written off the cycle's thread, and played back.

A :class:`SessionRecorder` attached to a :class:`~nhh_pin.HapticLoop` (:meth:`SessionRecorder.attach`, right after
:meth:`~nhh_pin.HapticLoop.start`) receives each cycle from :meth:`~nhh_pin.HapticLoop.step`: the readings as given
(and, through a :class:`~nhh_pin.hardware.DeployedLoop`, the raw counts and the currents), the IMU sample, the
drive status, the time stamp, the tracked configuration, the handle's pose, the environment's request, the wrench
after the safety layer, the motor torques, the status, and the watchdog's events and the loop's notices. The
cycle only pickles these (plain Python values) into a bounded ring in shared memory: it never blocks on the disk and
never waits for a lock. A writer process of its own (:mod:`~nhh_pin.hardware.session_writer`, which imports the
standard library and mcap only) encodes them (JSON, with JSON schemas) and writes them to an MCAP file (zstd
chunks), so that its work never competes with the cycle for the interpreter's lock. A full ring drops the cycle and
counts it (:attr:`~SessionRecorder.dropped`); a failed write (a full disk) or a writer that dies is an event
(:attr:`~SessionRecorder.events`) and stops the writing, never the loop. Recordings are opt-in: a loop without a
recorder does one ``is None`` test a cycle.

Topics (standard viewers, Foxglove's among them, plot the JSON fields and show the two ``foxglove.*`` schemas):

* ``/nhh/cycle`` (``nhh.Cycle``): one message a cycle (fields in :data:`CYCLE_SCHEMA`);
* ``/nhh/pose`` (``foxglove.PoseInFrame``): the handle's frame in the base frame, while tracked;
* ``/nhh/events`` (``foxglove.Log``): the watchdog's events and the loop's notices.
* ``/nhh/calls`` (``nhh.Call``): the calls that changed the loop between cycles (fields in :data:`CALL_SCHEMA`).

Metadata records: ``nhh.session`` (the design as TOML, the safety and tracking settings, the solver, the start
configuration, the compiled flag, the encoders and the drives when deployed) and ``nhh.versions`` (the library's,
Python's and the dependencies'). :func:`read_session` reads a file back; :func:`replay_session` rebuilds the loop
from the metadata, feeds it the recorded environment's requests (:class:`RecordedEnvironment`) and the recorded
samples (through a :class:`~nhh_pin.hardware.ReplayDriver` when the counts were recorded) and compares its torques
with the recorded ones, bit for bit; the versions that differ from the recording's are reported.

The calls that change the loop between cycles (:meth:`~nhh_pin.HapticLoop.reset`, ``start``, ``motors_stopped``,
``ramp_down``: a homing makes the last three, and recalibrates the encoders) are recorded too (``/nhh/calls``,
``nhh.Call``) and made again by the replay before the cycle they came before.

Not recorded: a renderer or stiffness cap of the user's own (:func:`replay_session` refuses such a recording), an
identified model loaded into the device, position control.
"""

from __future__ import annotations

import dataclasses
import fcntl
import importlib.metadata
import json
import math
import os
import pickle
import platform
import shutil
import struct
import subprocess
import sys
import tempfile
import threading
import time
import weakref
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, cast

import numpy as np
from numpy.typing import NDArray

from ..control import DriveFault, HapticLoop, SafetySettings, TrackingSettings
from ..control.environments import HandleState
from ..control.safety import drive_fault_of
from ..errors import InputError, NhhError
from ..model import Design, Device
from .deployed import DeployedLoop
from .driver import ReplayDriver
from .drives import MotorDrive
from .encoders import Encoders
from .session_writer import CLOSING, DISCARDED, FAILED, R_ITEMS, SKIPPED, W_ITEMS, WRITTEN, Ring

__all__ = ["CALL_SCHEMA", "CYCLE_SCHEMA", "RecordedEnvironment", "ReplayResult", "Session", "SessionRecorder",
           "read_session", "recorded_numbers", "replay_session", "versions"]

Array = NDArray[np.float64]

# JSON has no NaN or infinity: a non-finite number is written as null (a reading the loop refused, say)
_NUMBERS = {"type": "array", "items": {"type": ["number", "null"]}}
_MAYBE_NUMBERS = {"type": ["array", "object", "null"], "items": {"type": ["number", "null"]}}
#: The JSON schema of a ``/nhh/cycle`` message (SI units: s, rad and m, N and N m, A).
CYCLE_SCHEMA: dict[str, Any] = {
    "type": "object", "title": "nhh.Cycle",
    "properties": {
        "cycle": {"type": "integer", "description": "the cycle's number in the session"},
        "t": {"type": ["number", "null", "object"],
              "description": "the sample's time stamp [s] (null: not finite; {object: text}: not a number)"},
        "readings": {**_MAYBE_NUMBERS, "description": "theta1, theta2, theta3 [rad], T [m] as given to step() (null: "
                                                      "not finite; {object: text}: not numbers)"},
        "counts": {**_MAYBE_NUMBERS, "description": "the encoders' counts (deployed)"},
        "imu": {"type": ["array", "object", "null"], "items": {"type": "number"},
                "description": "the IMU's sample, flattened as given (rotation, quaternion or axis), or {object: text}"},
        "drive": {"type": ["object", "null"], "description": "the driver's fault (kind, message), or null"},
        "status": {"type": "string"}, "reason": {"type": "string", "description": "the cycle's reason or fault kind"},
        "q": {**_MAYBE_NUMBERS, "description": "the tracked configuration, or null while unhomed"},
        "requested": {"type": ["array", "object", "null"], "items": {"type": "number"},
                      "description": "the environment's wrench this cycle [N, N m] if asked, or {raised: [type, "
                                     "message]}, {none: true}, {object: repr}"},
        "wanted": {**_NUMBERS, "description": "the wrench after the safety layer [N, N m]"},
        "torques": {**_NUMBERS, "description": "the motor torque command [N m]"},
        "currents": {**_MAYBE_NUMBERS, "description": "the current command [A] (deployed)"},
    },
}
#: The JSON schema of a ``/nhh/calls`` message: a call that changed the loop between two cycles.
CALL_SCHEMA: dict[str, Any] = {
    "type": "object", "title": "nhh.Call",
    "properties": {
        "cycle": {"type": "integer", "description": "the cycle it came before"},
        "method": {"type": "string", "enum": ["reset", "start", "motors_stopped", "ramp_down"]},
        "q": {**_MAYBE_NUMBERS, "description": "start(): the configuration [rad, m]"},
        "encoders": {"type": ["object", "null"], "description": "start() when deployed: the encoders' calibration"},
    },
}
_POSE_SCHEMA = {"type": "object", "title": "foxglove.PoseInFrame", "properties": {
    "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
    "frame_id": {"type": "string"},
    "pose": {"type": "object", "properties": {
        "position": {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}},
        "orientation": {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}}}}}
_LOG_SCHEMA = {"type": "object", "title": "foxglove.Log", "properties": {
    "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
    "level": {"type": "integer", "description": "3 warning, 4 error"}, "message": {"type": "string"},
    "name": {"type": "string"}, "file": {"type": "string"}, "line": {"type": "integer"}}}
_PACKAGES = ("nhh_pin", "pin", "numpy", "scipy", "numba", "osqp", "python-can", "canopen", "mcap")


def versions() -> dict[str, str]:
    """Python's and the installed versions of the library and its dependencies (``"absent"`` if not installed)."""
    out = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "absent"
    return out


class _Tap:
    """The loop's environment, its requests kept for the recorder (everything else passed through)."""

    def __init__(self, environment: object) -> None:
        self.inner = environment
        self.last: object = None  # this cycle's request: a list, or what else happened (raised, None, not numbers)

    def wrench(self, state: HandleState) -> object:
        try:
            F = self.inner.wrench(state)  # type: ignore[attr-defined]
        except Exception as exc:
            self.last = {"raised": [type(exc).__name__, str(exc)]}
            raise
        if F is None:
            self.last = {"none": True}
        else:
            try:
                self.last = np.array(F, dtype=float).reshape(-1).tolist()
            except (TypeError, ValueError):
                self.last = {"object": repr(F)}
        return F

    def __getattr__(self, name: str) -> object:
        return getattr(self.inner, name)


def _flat(x: object) -> list[float] | dict[str, str] | None:
    """An array as a flat list of floats, None as None, anything else as ``{"object": its text}``."""
    if x is None:
        return None
    if type(x) is np.ndarray and (x.dtype == np.float64 or x.dtype == np.int64):  # the common cases, as they are
        return x.ravel().tolist()
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        return {"object": str(x)}  # not numbers (a driver's message, ragged readings): replayed as its text
    return a.reshape(-1).tolist()


def _number(x: object) -> float | dict[str, str]:
    """A time stamp as a float, or ``{"object": its text}`` if it is not a number (the loop's clock fault)."""
    if type(x) is float:
        return x
    try:
        return float(x)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return {"object": str(x)}


#: how long :meth:`SessionRecorder.close` waits for the writer process to finish the file [s]
CLOSE_TIMEOUT = 60.0
#: the cycles between two checks that the writer process is alive
_LIVENESS_EVERY = 256


def _writer_may_finish(ring: Ring, process: subprocess.Popen[bytes]) -> None:
    """A recorder collected without :meth:`SessionRecorder.close`: its writer finishes the file and exits.

    A thread reaps it (no zombie left behind).
    """
    try:
        ring.header[CLOSING] = 1
    except (ValueError, TypeError):  # released already
        return
    threading.Thread(target=process.wait, name="nhh-recorder-reaper", daemon=True).start()


class SessionRecorder:
    """An MCAP recording of a loop's cycles (module docstring), written by a process of its own.

    Parameters
    ----------
    output : path or binary file
        Where the MCAP file goes. A path is opened here (its errors raised here) and written by the writer
        process; a file object receives the recording at :meth:`close` (the process writes a temporary file) and is
        not closed by it.
    queue_size : int
        Cycles the queue holds before it drops (default 4096: 4 s at 1 kHz), in a ring of ``queue_size`` KiB
        (1 MiB at least).

    Attributes
    ----------
    dropped : int
        Cycles not recorded: the queue was full, or the recording had failed.
    written : int
        Messages written to the file (as far as the writer process has gone; final after :meth:`close`).
    events : list of (kind, message)
        What went wrong with the recording, e.g. ``("recording_failed", "OSError: [Errno 28] ...")``.

    Use it as a context manager, or call :meth:`close`: a recorder never closed is finished by its writer process
    when this process exits (the file stays readable after a crash).
    """

    def __init__(self, output: str | Path | IO[bytes], queue_size: int = 4096) -> None:
        if isinstance(queue_size, bool) or not isinstance(queue_size, int) or queue_size < 1:
            raise InputError(f"queue_size: expected an integer >= 1, got {queue_size!r}")
        self._user_stream: IO[bytes] | None = output if hasattr(output, "write") else None  # type: ignore[assignment]
        # the file the writer process writes: the path's, or a temporary one copied into the user's stream at close
        self._file: IO[bytes] = (tempfile.TemporaryFile() if self._user_stream is not None  # noqa: SIM115
                                 else open(output, "wb"))  # type: ignore[arg-type]  # noqa: SIM115
        self._queue_size = queue_size
        self._ring: Ring | None = None
        self._process: subprocess.Popen[bytes] | None = None
        self._stderr: IO[bytes] | None = None
        self._dropped = 0
        self._written = 0
        self.events: list[tuple[str, str]] = []
        self._failed = False
        self._loop: HapticLoop | None = None
        self._cycle = 0
        self._counts: object = None
        self._deployed_loop: object = None
        self._held: tuple[Any, ...] | None = None
        self._last_event: object = None
        self._notices = 0
        self._used = False  # closed: a recorder records one session
        self._skipped = 0
        self._calls_dropped = 0
        self._finalizer: weakref.finalize | None = None

    def __enter__(self) -> SessionRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def dropped(self) -> int:
        """Cycles not recorded: the ring was full, or the recording had failed."""
        ring = self._ring
        return self._dropped + (int(ring.header[DISCARDED]) if ring is not None else 0)

    @property
    def writer_pid(self) -> int | None:
        """The writer process's id while it runs (None before :meth:`attach` and after :meth:`close`)."""
        process = self._process
        return None if process is None or process.returncode is not None else process.pid

    @property
    def written(self) -> int:
        """Messages written to the file so far (final after :meth:`close`)."""
        ring = self._ring
        return int(ring.header[WRITTEN]) if ring is not None else self._written

    # ------------------------------------------------------------------ the cycle's side
    def attach(self, loop: HapticLoop, deployed: object = None) -> None:
        """Record ``loop`` from its next cycle; call right after :meth:`~nhh_pin.HapticLoop.start`.

        ``deployed``: the :class:`~nhh_pin.hardware.DeployedLoop` running it, whose encoders and drives are recorded
        (it records the counts and currents itself). Starts the writer process.

        Raises
        ------
        InputError
            Not a HapticLoop, one that has run cycles, a recorder already attached, or one used already.
        NhhError
            The writer process could not be started.
        """
        if not isinstance(loop, HapticLoop):
            raise InputError(f"loop: expected a HapticLoop, got {type(loop).__name__}")
        if self._loop is not None or self._ring is not None:
            raise InputError("this recorder is attached already: one recorder per loop and session")
        if self._used:
            raise InputError("this recorder has recorded its session: a recorder records one session, make a new one")
        ran = int(sum(loop.cycles.values()))
        if ran:  # its motor command and its watchdog's record are not a fresh loop's: a replay would differ
            raise InputError(f"attach the recorder to a loop that has run no cycle (right after start()); this one "
                             f"has run {ran}")
        meta = {"design": loop.device.design.to_toml(), "safety": json.dumps(_settings(loop.safety)),
                "tracking": json.dumps(dataclasses.asdict(loop.tracker.settings)),
                "solver": type(getattr(loop.renderer, "qp", None)).__name__,
                "renderer": type(loop.renderer).__name__, "compiled": json.dumps(bool(loop.laws.compiled)),
                "start": json.dumps(None if loop.q is None else loop.q.tolist()),
                "cycles_before": json.dumps(ran)}
        if deployed is not None:
            meta["encoders"] = json.dumps(_plain(deployed.encoders))  # type: ignore[attr-defined]
            meta["drive"] = json.dumps(_plain(deployed.drive))  # type: ignore[attr-defined]
        start = {"metadata": [("nhh.session", meta), ("nhh.versions", versions())],
                 "channels": [(topic, title, json.dumps(schema)) for topic, title, schema in (
                     ("/nhh/cycle", "nhh.Cycle", CYCLE_SCHEMA), ("/nhh/pose", "foxglove.PoseInFrame", _POSE_SCHEMA),
                     ("/nhh/events", "foxglove.Log", _LOG_SCHEMA), ("/nhh/calls", "nhh.Call", CALL_SCHEMA))]}
        self._start_writer(start)
        if deployed is not None:
            deployed.recorder = self  # type: ignore[attr-defined]
        self._deployed_loop = deployed
        self._tap = _Tap(loop.environment)
        loop.environment = self._tap  # type: ignore[assignment]
        self._loop = loop
        self._last_event = loop.watchdog.last_fault
        self._notices = len(loop.notices)
        loop.recorder = self

    def _start_writer(self, start: dict[str, Any]) -> None:
        payload = pickle.dumps(start, protocol=pickle.HIGHEST_PROTOCOL)
        try:
            ring, ring_fd = Ring.create(self._queue_size)
        except OSError as exc:
            raise NhhError(f"no room for the recorder's ring of {self._queue_size} cycles in shared memory: {exc}; "
                           "give a smaller queue_size") from exc
        out_fd = -1
        try:
            # descriptors >= 3 for the writer: 0-2 become its standard streams (a process started without them
            # would otherwise hand it its own output as its stderr)
            out_fd = fcntl.fcntl(self._file.fileno(), fcntl.F_DUPFD_CLOEXEC, 3)
            self._stderr = tempfile.TemporaryFile()  # noqa: SIM115 - read at close, if the process failed
            self._process = subprocess.Popen(
                [sys.executable, str(Path(__file__).with_name("session_writer.py")), str(ring_fd), str(out_fd),
                 str(os.getpid())], pass_fds=(ring_fd, out_fd), stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL, stderr=self._stderr, close_fds=True)
        except OSError as exc:
            ring.release()
            if self._stderr is not None:
                self._stderr.close()
                self._stderr = None
            raise NhhError(f"the recorder's writer process could not be started: {exc}") from exc
        finally:
            os.close(ring_fd)
            if out_fd >= 0:
                os.close(out_fd)
        self._ring = ring
        self._finalizer = weakref.finalize(self, _writer_may_finish, ring, self._process)  # dropped unclosed
        if not ring.push(payload):
            self._fail(f"the session's metadata ({len(payload)} bytes) does not fit the ring: nothing is recorded")

    def call(self, method: str, q: object = None) -> None:
        """A call that changes the loop between cycles, replayed before the next cycle; never raises.

        Called by :meth:`~nhh_pin.HapticLoop.reset`, ``start``, ``motors_stopped`` and ``ramp_down``. A ``start``
        records the configuration [rad, m], and the encoders' calibration when deployed (a homing changes it).
        """
        try:
            encoders = None
            if method == "start" and self._deployed_loop is not None:
                encoders = _plain(self._deployed_loop.encoders)  # type: ignore[attr-defined]
            if self._failed or self._writer_failed():
                return
            record = ("call", self._cycle, method, None if q is None else np.asarray(q, dtype=float).tolist(),
                      encoders)
            if not self._ring.push(pickle.dumps(record, protocol=pickle.HIGHEST_PROTOCOL)):  # type: ignore[union-attr]
                self._calls_dropped += 1
                if self._calls_dropped == 1:
                    self.events.append(("recording_failed", f"cycle {self._cycle}: the ring was full when the loop's "
                                                            f"{method}() was called; a replay diverges from here"))
        except Exception as exc:  # noqa: BLE001 - the recording never stops the loop
            if not self._failed:
                self._fail(f"{type(exc).__name__}: {exc}")

    def deployed_counts(self, counts: object) -> None:
        """The counts of the sample the next cycle steps on (called by :meth:`~nhh_pin.hardware.DeployedLoop.cycle`)."""
        self._counts = counts

    def cycle(self, loop: HapticLoop, encoders: object, t: object, imu: object, drive: object, tau: Array) -> None:
        """One cycle, copied into the queue (called by :meth:`~nhh_pin.HapticLoop.step`); never blocks, never raises."""
        try:
            tap = self._tap
            if loop.environment is not tap:  # replaced after attach: record the new one from the next cycle
                self.events.append(("environment_replaced", f"cycle {self._cycle}: the loop's environment was "
                                                            "replaced; a replay diverges from here"))
                self._tap = _Tap(loop.environment)
                loop.environment = self._tap  # type: ignore[assignment]
            requested, tap.last = tap.last, None
            new_event = loop.watchdog.last_fault
            events = None
            if new_event is not self._last_event and new_event is not None:
                events = [(float(new_event.t), 4, new_event.kind, new_event.message)]
            self._last_event = new_event
            if len(loop.notices) > self._notices:
                events = (events or []) + [(float(e.t), 3, e.kind, e.message) for e in loop.notices[self._notices:]]
                self._notices = len(loop.notices)
            tracked = loop.q is not None
            state = loop.state if tracked else None
            item = (self._cycle, _number(t), _flat(encoders), _flat(self._counts), _flat(imu),
                    None if drive is None else _drive_record(drive),
                    loop.status, loop._reason, loop.q.tolist() if tracked else None, requested,  # type: ignore[union-attr]
                    loop.wanted.tolist(), _flat(tau),
                    None if state is None else (state.position.tolist(), state.rotation.ravel().tolist()), events)
        except Exception as exc:  # noqa: BLE001 - the recording never stops the loop: this cycle is skipped
            self._skip(exc)
            return
        finally:
            self._counts = None
            self._cycle += 1
        ring = self._ring
        if self._failed or ring is None or (self._cycle % _LIVENESS_EVERY == 0 or ring.header[FAILED]) \
                and self._writer_failed():
            self._dropped += 1
            return
        if self._deployed_loop is not None:  # queued with its currents, by deployed_currents()
            self._held = item
            return
        self._push(item)

    def _fail(self, message: str) -> None:
        """The recording stops (the loop never does): said in :attr:`events`."""
        self.events.append(("recording_failed", message))
        self._failed = True

    def _skip(self, exc: Exception) -> None:
        """A cycle the recorder could not take (said once): counted in :attr:`dropped`, the recording goes on."""
        self._dropped += 1
        self._skipped += 1
        if self._skipped == 1:
            self.events.append(("recording_skipped", f"cycle {self._cycle}: {type(exc).__name__}: {exc} (this and "
                                                     "any later such cycle are skipped, counted in dropped)"))

    def deployed_currents(self, currents: object) -> None:
        """The currents [A] the last cycle commanded; the cycle goes to the queue with them.

        Called by :meth:`~nhh_pin.hardware.DeployedLoop.cycle`.
        """
        item, self._held = self._held, None
        if item is None:
            return
        try:
            item = (*item, _flat(currents))
        except Exception as exc:  # noqa: BLE001 - the recording never stops the loop
            self._skip(exc)
            return
        self._push(item)

    def _push(self, item: tuple[Any, ...]) -> None:
        try:
            payload = pickle.dumps(item, protocol=pickle.HIGHEST_PROTOCOL)
        except Exception as exc:  # noqa: BLE001 - something unpicklable (a driver's object): skipped
            self._skip(exc)
            return
        if not self._ring.push(payload):  # type: ignore[union-attr]
            self._dropped += 1

    def _writer_failed(self) -> bool:
        """Whether the writer process has failed or died (said once in :attr:`events`); checked every cycle."""
        ring = self._ring
        if ring is None:
            return True
        if ring.header[FAILED]:
            self._fail(ring.error())
            return True
        if self._cycle % _LIVENESS_EVERY == 0 and self._process is not None and self._process.poll() is not None:
            self._fail(f"the writer process exited (code {self._process.returncode}) before the session's end: "
                       f"{self._process_stderr()}")
            return True
        return False

    def _process_stderr(self) -> str:
        if self._stderr is None:
            return ""
        self._stderr.seek(0)
        text = self._stderr.read().decode(errors="replace").strip()
        return text.splitlines()[-1] if text else "(nothing on its stderr)"

    def close(self) -> None:
        """Finish the recording and detach from the loop.

        The writer process writes what the ring holds and finishes the file (its summary and index); this waits for
        it (up to :data:`CLOSE_TIMEOUT`), then copies the file into the stream given, if one was.
        """
        self._used = True
        if self._ring is not None:
            self._finish_writer()
        if self._loop is not None:
            self._loop.recorder = None
            if self._loop.environment is self._tap:  # the user's environment back (unless they replaced it)
                self._loop.environment = self._tap.inner  # type: ignore[assignment]
            self._loop = None
        if self._deployed_loop is not None and getattr(self._deployed_loop, "recorder", None) is self:
            self._deployed_loop.recorder = None  # type: ignore[attr-defined]
        if not self._file.closed:
            self._file.close()

    def _finish_writer(self) -> None:
        ring, process = self._ring, self._process
        assert ring is not None and process is not None
        if self._finalizer is not None:
            self._finalizer.detach()
        # what the file lacks, in its metadata (nhh.end): the replay says it cannot be whole
        end = pickle.dumps(("end", {"dropped": self._dropped, "calls_dropped": self._calls_dropped,
                                    "skipped": self._skipped}), protocol=pickle.HIGHEST_PROTOCOL)
        deadline = time.monotonic() + 2.0
        while not ring.push(end) and time.monotonic() < deadline and process.poll() is None:
            time.sleep(0.005)  # the writer is draining a full ring
        ring.header[CLOSING] = 1
        try:
            code = process.wait(CLOSE_TIMEOUT)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
            code = 0
            self._fail(f"the writer process did not finish in {CLOSE_TIMEOUT:g} s and was killed: the file has no "
                       "summary")
        if ring.header[FAILED] and not self._failed:
            self._fail(ring.error())
        elif code != 0 and not self._failed:
            self._fail(f"the writer process exited with code {code}: {self._process_stderr()}")
        if ring.header[SKIPPED]:
            self.events.append(("recording_skipped", f"{ring.header[SKIPPED]} record(s) could not be encoded and "
                                                     "were skipped (counted in dropped)"))
        self._dropped += int(ring.header[DISCARDED]) + (ring.header[W_ITEMS] - ring.header[R_ITEMS])
        self._written = int(ring.header[WRITTEN])
        self._ring = None
        ring.release()
        if self._stderr is not None:
            self._stderr.close()
        if self._user_stream is not None:  # what was written, even after a failure (as a path keeps it)
            try:
                self._file.seek(0)
                shutil.copyfileobj(self._file, self._user_stream)
                self._user_stream.flush()
            except Exception as exc:  # noqa: BLE001 - a full disk: an event
                self._fail(f"{type(exc).__name__}: {exc}")


def _plain(obj: object) -> dict[str, Any]:
    return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj) if f.init}  # type: ignore[arg-type]


def _settings(s: SafetySettings) -> dict[str, Any]:
    out = {}
    for f in dataclasses.fields(s):
        if not f.init:
            continue
        v = getattr(s, f.name)
        out[f.name] = v if f.name != "stiffness_cap" or v is None else repr(v)  # a cap is named, not carried
    return out


@dataclass
class Session:
    """A recording read back.

    Its metadata, versions, cycles (``/nhh/cycle`` messages, in order), events, and the calls that changed the loop
    between cycles (``/nhh/calls``, in order).
    """

    meta: dict[str, str]
    versions: dict[str, str]
    cycles: list[dict[str, Any]]
    events: list[dict[str, Any]] = field(default_factory=list)
    poses: int = 0
    calls: list[dict[str, Any]] = field(default_factory=list)
    #: the file had no summary (a full disk, a killed writer): read up to where it was cut
    truncated: bool = False
    #: what the recorder could not record, as it said at close (``dropped``, ``calls_dropped``, ``skipped``)
    end: dict[str, str] = field(default_factory=dict)

    def add_metadata(self, name: str, record: dict[str, str]) -> None:
        """A metadata record of the file."""
        if name == "nhh.session":
            self.meta = record
        elif name == "nhh.versions":
            self.versions = record
        elif name == "nhh.end":
            self.end = record

    def add_message(self, topic: str, data: bytes) -> None:
        """A message of the file, by its topic."""
        if topic == "/nhh/cycle":
            self.cycles.append(json.loads(data))
        elif topic == "/nhh/events":
            self.events.append(json.loads(data))
        elif topic == "/nhh/pose":
            self.poses += 1
        elif topic == "/nhh/calls":
            self.calls.append(json.loads(data))


def read_session(path: str | Path) -> Session:
    """The recording at ``path`` (:class:`Session`).

    A file without its summary (a disk that filled, a writer killed) is read record by record up to where it was
    cut: what its complete chunks hold, with :attr:`Session.truncated` set.

    Raises
    ------
    NhhError
        Not an MCAP file of this library (no ``nhh.session`` metadata, not MCAP at all).
    """
    from mcap.reader import make_reader

    session = Session({}, {}, [])
    try:
        with open(path, "rb") as f:
            reader = make_reader(f)
            for m in reader.iter_metadata():
                session.add_metadata(m.name, dict(m.metadata))
            for _, channel, message in reader.iter_messages(log_time_order=False):
                session.add_message(channel.topic, message.data)
    except Exception as exc:  # noqa: BLE001 - McapError, struct.error, ... from a file cut short: read it streaming
        try:
            session = _stream_session(path)
        except Exception:  # noqa: BLE001 - not MCAP at all
            session = Session({}, {}, [])
        if not session.meta:
            raise NhhError(f"{path}: not a readable MCAP recording ({type(exc).__name__}: {exc})") from exc
    if not session.meta:
        raise NhhError(f"{path}: no nhh.session metadata (not a recording of this library)")
    session.cycles.sort(key=lambda c: c["cycle"])
    session.calls.sort(key=lambda c: c["cycle"])  # stable: in the order made
    return session


def _stream_session(path: str | Path) -> Session:
    """A file without its summary, read record by record until it ends (:func:`read_session`)."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Metadata
    from mcap.stream_reader import StreamReader

    session = Session({}, {}, [], truncated=True)
    topics: dict[int, str] = {}
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, validate_crcs=True).records:
                if isinstance(record, Metadata):
                    session.add_metadata(record.name, dict(record.metadata))
                elif isinstance(record, Channel):
                    topics[record.id] = record.topic
                elif isinstance(record, Message) and record.channel_id in topics:
                    session.add_message(topics[record.channel_id], record.data)
        except (McapError, ValueError, EOFError, struct.error):  # where the file was cut
            pass
    return session


class RecordedEnvironment:
    """The recorded environment's requests, returned in order (checked against the asking state's time stamp)."""

    def __init__(self, cycles: list[dict[str, Any]]) -> None:
        self._asks: Iterator[tuple[float, Any]] = iter(
            [(c["t"], c["requested"]) for c in cycles if c["requested"] is not None])

    def wrench(self, state: HandleState) -> Array:
        """The next recorded request (6,) [N, N m].

        Raises
        ------
        NhhError
            The replay asks at another time than the recording did, or more often (the replay diverged).
        """
        try:
            t, F = next(self._asks)
        except StopIteration:
            raise NhhError(f"replay diverged: the loop asks the environment at t = {state.t} s, the recording "
                           "has no more requests") from None
        if t != state.t:
            raise NhhError(f"replay diverged: the loop asks the environment at t = {state.t} s, the recording at {t} s")
        if isinstance(F, dict):  # what the recorded environment did instead of a wrench
            if "raised" in F:
                name, message = F["raised"]
                raise type(name, (Exception,), {})(message)
            if "none" in F:
                return None  # type: ignore[return-value]
            raise NhhError(f"the recorded environment returned {F['object']}, which a replay cannot reproduce")
        return np.array(F, dtype=float)


@dataclass
class ReplayResult:
    """What a replay reproduced, against the recording.

    The cycles, those whose torques equal the recording's bit for bit, the largest difference [N m], the statuses
    that differ, the versions that differ from the recording's, and what the recording lacks.
    """

    cycles: int
    equal: int
    max_difference: float
    status_mismatches: int
    version_mismatches: dict[str, tuple[str, str]]
    #: cycles missing from the recording's numbering (dropped by a full ring), and calls between cycles it lost
    missing: int = 0
    lost_calls: int = 0

    @property
    def reproduced(self) -> bool:
        """Every cycle's torques and status as recorded, from a recording with nothing missing."""
        return (self.equal == self.cycles and self.status_mismatches == 0 and self.missing == 0
                and self.lost_calls == 0)


def replay_session(path: str | Path, clock_check: Callable[[], None] | None = None) -> ReplayResult:
    """Play the recording at ``path`` back through a loop rebuilt from its metadata (module docstring).

    Raises
    ------
    NhhError
        Not a recording, or one that cannot be replayed (a renderer or stiffness cap of the user's own, a loop
        recorded after unhomed cycles, no cycles).
    """
    session = read_session(path)
    meta = session.meta
    if meta.get("renderer") != "WrenchRenderer":
        raise NhhError(f"{path}: recorded with a renderer of the user's own ({meta.get('renderer')}): not replayable")
    safety_fields = json.loads(meta["safety"])
    if safety_fields.get("stiffness_cap") is not None:
        raise NhhError(f"{path}: recorded with a stiffness cap, which the recording does not carry: not replayable")
    safety_fields.pop("stiffness_cap", None)
    safety_fields["encoder_resolution"] = tuple(safety_fields["encoder_resolution"])
    start = json.loads(meta["start"])
    if not session.cycles:
        raise NhhError(f"{path}: no cycles: nothing to replay")
    device = Device(Design.from_toml(meta["design"]))
    tracking = TrackingSettings(**json.loads(meta["tracking"]))
    loop = HapticLoop(device, RecordedEnvironment(session.cycles), SafetySettings(**safety_fields), tracking=tracking,
                      compiled=json.loads(meta["compiled"]))
    if start is not None:  # else attached to a fresh loop before its start (or its IMU homing): unhomed, as it was
        loop.start(np.array(start))
    cycles = session.cycles
    calls = _Calls(loop, session.calls)
    taus: list[Array] = []
    statuses: list[str] = []
    if "encoders" in meta and all(c["counts"] is not None for c in cycles):
        enc = json.loads(meta["encoders"])
        encoders = Encoders(**{k: tuple(v) for k, v in enc.items()})
        drive = MotorDrive(**{k: tuple(v) for k, v in json.loads(meta["drive"]).items()})
        stamps = iter([0.0] + [cast(float, _value(c["t"])) for c in cycles])  # (a text stamp: the loop's fault)
        imu: list[object] = [None if c["imu"] is None else _imu(c["imu"]) for c in cycles]
        drives: list[DriveFault | None] = [None if c["drive"] is None else _drive(c["drive"]) for c in cycles]
        replay = ReplayDriver(np.array([c["counts"] for c in cycles], dtype=np.int64), clock=lambda: next(stamps),
                              imu=imu, drive=drives)
        deployed = DeployedLoop(loop, encoders, drive)
        for k in range(len(cycles)):
            calls.replay(k, deployed)
            taus.append(deployed.cycle(replay))
            statuses.append(loop.status)
    else:
        for k, c in enumerate(cycles):
            calls.replay(k, None)
            taus.append(loop.step(cast(Any, _values(c["readings"])), cast(float, _value(c["t"])),
                                  None if c["imu"] is None else _imu(c["imu"]),
                                  None if c["drive"] is None else _drive(c["drive"])))
            statuses.append(loop.status)
    recorded = np.array([c["torques"] for c in cycles])
    got = np.array(taus)
    equal = int(np.sum(np.all(got == recorded, axis=1)))
    mismatched = sum(s != c["status"] for s, c in zip(statuses, cycles, strict=True))
    now = versions()
    diff = {k: (v, now.get(k, "absent")) for k, v in session.versions.items() if now.get(k, "absent") != v}
    numbers = [c["cycle"] for c in cycles]
    # the holes in the numbering (from 0), or what the recorder said it dropped (at the end too), the larger
    missing = max(numbers[-1] + 1 - len(set(numbers)), int(session.end.get("dropped", "0")))
    return ReplayResult(len(cycles), equal, float(np.max(np.abs(got - recorded))), mismatched, diff, missing,
                        int(session.end.get("calls_dropped", "0")))


class _Calls:
    """The recorded calls between cycles, made again on the replay's loop before the cycle they came before."""

    def __init__(self, loop: HapticLoop, calls: list[dict[str, Any]]) -> None:
        self.loop = loop
        self.pending = list(reversed(calls))

    def replay(self, cycle: int, deployed: DeployedLoop | None) -> None:
        while self.pending and self.pending[-1]["cycle"] <= cycle:
            c = self.pending.pop()
            method = c["method"]
            if method == "start":
                if deployed is not None and c.get("encoders") is not None:  # a homing recalibrated them
                    deployed.encoders = Encoders(**{k: tuple(v) for k, v in c["encoders"].items()})
                self.loop.start(np.array(c["q"]))
            elif method in ("reset", "motors_stopped", "ramp_down"):
                getattr(self.loop, method)()
            else:
                raise NhhError(f"the recording has a call replay does not know: {method!r}")


def _drive_record(drive: object) -> dict[str, str]:
    """A driver's report as the loop reads it (:func:`~nhh_pin.control.safety.drive_fault_of`): kind, message."""
    fault = drive_fault_of(drive)
    return {"kind": str(fault.kind), "message": str(fault.message)}


def recorded_numbers(x: object, size: int) -> Array:
    """A recorded field as ``size`` floats, for figures and analyses of a session.

    Nulls (non-finite numbers) are NaN; a field that is not ``size`` numbers (null, ``{object: text}``, another
    length) is NaN throughout.
    """
    if isinstance(x, list) and len(x) == size:
        return np.array([math.nan if v is None else v for v in x], dtype=float)
    if size == 1 and isinstance(x, (int, float)) and not isinstance(x, bool):
        return np.array([float(x)])
    return np.full(size, math.nan)


def _value(x: object) -> object:
    """A recorded number back: null as NaN, ``{object: text}`` as the text."""
    if x is None:
        return math.nan
    return x["object"] if isinstance(x, dict) else x


def _values(x: object) -> object:
    """Recorded numbers back: nulls as NaN, ``{object: text}`` as the text."""
    if x is None:
        return None
    return x["object"] if isinstance(x, dict) else np.array(x, dtype=float)


def _imu(flat: list[float] | dict[str, str]) -> object:
    if isinstance(flat, dict):
        return flat["object"]
    a = np.array(flat, dtype=float)
    return a.reshape(3, 3) if a.size == 9 else a


def _drive(d: dict[str, str]) -> DriveFault:
    return DriveFault(d["kind"], d["message"])
