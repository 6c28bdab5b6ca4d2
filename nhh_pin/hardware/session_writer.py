"""The writer process of a session recording, and the ring in shared memory the recorder fills for it.

:class:`~nhh_pin.hardware.recording.SessionRecorder` runs this file as a script in its own process
(``python session_writer.py RING_FD OUT_FD PARENT_PID``, the two file descriptors inherited): it encodes the cycles
(JSON) and writes the MCAP file there, so that none of that work competes with the haptic cycle for the
interpreter's lock. The cycle's side only pickles a tuple of plain Python values and copies the bytes into a
:class:`Ring` (a few microseconds, no lock, no system call). The script imports the standard library and mcap
only (it starts in ~0.2 s), lowers its own priority and moves off the CPUs its parent is pinned to, where there
are others.

The ring: one producer (the cycle), one consumer (this process), in a shared ``mmap``. Records are a 4-byte length
and a pickle. The producer writes a record, then advances its byte counter; the consumer reads a record, then
advances its own; each counter has one writer and is an aligned 8-byte store. That a counter's store is seen after
the data's rests on the processor keeping stores in order (x86-64's TSO; Python issues no barrier), which ARM does
not promise: on ARM a torn record is possible, and would be skipped as unreadable. A record that does not fit, or a
ring that holds ``items`` records already, is dropped by the producer and counted there. The writer's failure
(a full disk) is a flag and a message in the ring's header, read by the cycle's side.

The consumer finishes the file (its summary and index) when the producer sets ``closing`` (or the producer's
recorder is garbage-collected), or when its parent has died: a crashed session still leaves a readable recording.
Not a public interface (POSIX only: inherited file descriptors).
"""

from __future__ import annotations

import json
import math
import mmap
import os
import pickle
import struct
import sys
import time
from typing import Any

HEADER_BYTES = 512
# the header's slots (unsigned 64-bit): the producer's, then the consumer's
W_BYTES, W_ITEMS, CLOSING = 0, 1, 2
R_BYTES, R_ITEMS, WRITTEN, FAILED, DISCARDED, ERROR_LEN, SKIPPED = 3, 4, 5, 6, 7, 8, 9
ERROR_AT, ERROR_MAX = 128, HEADER_BYTES - 128
_LEN = struct.Struct("<I")
#: how long the writer sleeps when the ring is empty [s]
IDLE_SLEEP = 0.002


class Ring:
    """A single-producer, single-consumer ring of byte records in ``mm`` (module docstring)."""

    def __init__(self, mm: mmap.mmap, items: int = 0) -> None:
        self.mm = mm
        self.capacity = len(mm) - HEADER_BYTES
        self.items = items  # the producer's limit on records held (0: only the bytes limit)
        self.header = memoryview(mm)[:HEADER_BYTES].cast("Q")
        self.data = memoryview(mm)[HEADER_BYTES:]

    @staticmethod
    def create(items: int, bytes_per_item: int = 1024) -> tuple[Ring, int]:
        """A new ring in an anonymous file (unlinked), and the file's descriptor (>= 3) for the consumer to inherit.

        The file's pages are allocated here (``posix_fallocate``) and mapped in (``MAP_POPULATE``): a shared-memory
        file system too small for the ring is an ``OSError`` now, not a SIGBUS in the cycle when a page is first
        written, and the cycle takes no page fault on its first pass.

        Raises
        ------
        OSError
            No room for the ring (``ENOSPC``), no temporary directory.
        """
        import fcntl
        import tempfile

        size = HEADER_BYTES + max(items * bytes_per_item, 1 << 20)  # room for the session's metadata too
        shm = "/dev/shm" if os.path.isdir("/dev/shm") and os.access("/dev/shm", os.W_OK) else None
        fd, path = tempfile.mkstemp(prefix="nhh-ring-", dir=shm)
        try:
            os.unlink(path)
            high = fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 3)  # never 0-2, which the writer's stdio takes
            os.close(fd)
            fd = high
            if hasattr(os, "posix_fallocate"):
                os.posix_fallocate(fd, 0, size)
            else:  # pragma: no cover - macOS
                os.ftruncate(fd, size)
            mm = mmap.mmap(fd, size, flags=mmap.MAP_SHARED | getattr(mmap, "MAP_POPULATE", 0))
        except BaseException:
            os.close(fd)
            raise
        return Ring(mm, items), fd

    def release(self) -> None:
        """Drop the views and unmap (the counters are gone after this)."""
        self.header.release()
        self.data.release()
        self.mm.close()

    def push(self, payload: bytes) -> bool:
        """Append one record; False (nothing written) if it does not fit or the ring holds ``items`` records."""
        h = self.header
        w = h[W_BYTES]
        n = _LEN.size + len(payload)
        if w + n - h[R_BYTES] > self.capacity or (self.items and h[W_ITEMS] - h[R_ITEMS] >= self.items):
            return False
        self._copy_in(w, _LEN.pack(len(payload)))
        self._copy_in(w + _LEN.size, payload)
        h[W_BYTES] = w + n  # after the data: the consumer sees a whole record or none
        h[W_ITEMS] += 1
        return True

    def pop(self) -> bytes | None:
        """The oldest record, or None if the ring is empty."""
        h = self.header
        r = h[R_BYTES]
        if r == h[W_BYTES]:
            return None
        (n,) = _LEN.unpack(self._copy_out(r, _LEN.size))
        payload = self._copy_out(r + _LEN.size, n)
        h[R_BYTES] = r + _LEN.size + n
        h[R_ITEMS] += 1
        return payload

    def _copy_in(self, at: int, b: bytes) -> None:
        i, n = at % self.capacity, len(b)
        first = min(n, self.capacity - i)
        self.data[i:i + first] = b[:first]
        if first < n:
            self.data[:n - first] = b[first:]

    def _copy_out(self, at: int, n: int) -> bytes:
        i = at % self.capacity
        first = min(n, self.capacity - i)
        out = bytes(self.data[i:i + first])
        return out if first == n else out + bytes(self.data[:n - first])

    def fail(self, message: str) -> None:
        """The consumer's failure: its message, then the flag."""
        b = message.encode(errors="replace")[:ERROR_MAX]
        self.mm[ERROR_AT:ERROR_AT + len(b)] = b
        self.header[ERROR_LEN] = len(b)
        self.header[FAILED] = 1

    def error(self) -> str:
        """The consumer's failure message ("" if none)."""
        return bytes(self.mm[ERROR_AT:ERROR_AT + self.header[ERROR_LEN]]).decode(errors="replace")


# ---------------------------------------------------------------------------------------------- the writer's side
def stamp(t: float) -> dict[str, int]:
    """A time [s] as the ``{sec, nsec}`` of the foxglove schemas (negative times as 0)."""
    ns = max(0, int(round(t * 1e9)))
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def quaternion(R: list[float]) -> tuple[float, float, float, float]:
    """The unit quaternion (x, y, z, w) of a rotation matrix given row-major (Shepperd's method, w >= 0)."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    tr = r00 + r11 + r22
    if tr >= max(r00, r11, r22):
        s = 2.0 * math.sqrt(max(1.0 + tr, 0.0))
        x, y, z, w = (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s, s / 4.0
    elif r00 >= r11 and r00 >= r22:
        s = 2.0 * math.sqrt(max(1.0 + r00 - r11 - r22, 0.0))
        x, y, z, w = s / 4.0, (r01 + r10) / s, (r02 + r20) / s, (r21 - r12) / s
    elif r11 >= r22:
        s = 2.0 * math.sqrt(max(1.0 + r11 - r00 - r22, 0.0))
        x, y, z, w = (r01 + r10) / s, s / 4.0, (r12 + r21) / s, (r02 - r20) / s
    else:
        s = 2.0 * math.sqrt(max(1.0 + r22 - r00 - r11, 0.0))
        x, y, z, w = (r02 + r20) / s, (r12 + r21) / s, s / 4.0, (r10 - r01) / s
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    sign = -1.0 if w < 0 else 1.0
    return sign * x / norm, sign * y / norm, sign * z / norm, sign * w / norm


def finite(x: Any) -> Any:
    """``x`` with every non-finite float replaced by None (JSON has no NaN or infinity; viewers parse strictly)."""
    if type(x) is float:
        return x if math.isfinite(x) else None
    if isinstance(x, (list, tuple)):
        return [finite(v) for v in x]
    if isinstance(x, dict):
        return {k: finite(v) for k, v in x.items()}
    return x


#: the fields of a cycle's record, in order (then ``currents`` when deployed); what a ``/nhh/cycle`` message holds
CYCLE_FIELDS = ("cycle", "t", "readings", "counts", "imu", "drive", "status", "reason", "q", "requested", "wanted",
                "torques")


class SessionFile:
    """The MCAP file being written: its channels, and one cycle's messages at a time."""

    def __init__(self, out: Any, start: dict[str, Any]) -> None:
        from mcap.writer import CompressionType, Writer

        # small chunks: compressing one is a short pause
        self.writer = Writer(out, chunk_size=64 * 1024, compression=CompressionType.ZSTD)
        self.writer.start(profile="nhh", library="nhh_pin")
        for name, record in start["metadata"]:
            self.writer.add_metadata(name, record)
        self.channels = {}
        for topic, title, schema in start["channels"]:
            sid = self.writer.register_schema(title, "jsonschema", schema.encode())
            self.channels[topic] = self.writer.register_channel(topic, "json", sid)
        self.written = 0
        self.last_ns = 0

    def cycle(self, record: tuple[Any, ...]) -> None:
        """Write one cycle: ``/nhh/cycle``, ``/nhh/pose`` while tracked, ``/nhh/events``."""
        pose, events = record[12], record[13]
        msg = finite(dict(zip(CYCLE_FIELDS, record[:12])))
        msg["currents"] = finite(record[14]) if len(record) > 14 else None
        t = msg["t"] if isinstance(msg["t"], float) and math.isfinite(msg["t"]) else 0.0
        ns = max(0, int(round(t * 1e9)))
        self.last_ns = ns
        w = self.writer
        w.add_message(self.channels["/nhh/cycle"], ns, json.dumps(msg).encode(), ns, sequence=msg["cycle"])
        self.written += 1
        if pose is not None:
            p, R = pose
            qx, qy, qz, qw = quaternion(R)
            message = {"timestamp": stamp(t), "frame_id": "base", "pose": {
                "position": {"x": p[0], "y": p[1], "z": p[2]}, "orientation": {"x": qx, "y": qy, "z": qz, "w": qw}}}
            w.add_message(self.channels["/nhh/pose"], ns, json.dumps(message).encode(), ns)
            self.written += 1
        for te, level, kind, text in events or ():
            log = {"timestamp": stamp(te), "level": level, "message": text, "name": kind, "file": "", "line": 0}
            w.add_message(self.channels["/nhh/events"], ns, json.dumps(log).encode(), ns)
            self.written += 1

    def call(self, record: tuple[Any, ...]) -> None:
        """Write a call that changed the loop between cycles (``/nhh/calls``), stamped with the last cycle's time."""
        _, cycle, method, q, encoders = record
        msg = {"cycle": cycle, "method": method, "q": q, "encoders": encoders}
        self.writer.add_message(self.channels["/nhh/calls"], self.last_ns, json.dumps(msg).encode(), self.last_ns)
        self.written += 1

    def finish(self) -> None:
        """Write the file's summary and index."""
        self.writer.finish()


def _leave_the_loops_cpus() -> None:
    try:
        os.nice(10)
        mine = os.sched_getaffinity(0)  # inherited from the thread that started us: the loop's, maybe pinned
        others = set(range(os.cpu_count() or 1)) - mine
        if others:
            os.sched_setaffinity(0, others)
    except (AttributeError, OSError):  # not Linux, or refused: stay where we are
        pass


def serve(ring: Ring, out: Any, parent: int, failed: bool = False) -> None:
    """Write the ring's records to ``out`` until the producer closes (or the parent dies), then finish the file.

    A record that cannot be read or encoded is skipped and counted (``SKIPPED``, and in ``DISCARDED``); a failed
    write (an ``OSError``: a full disk) stops the writing, said through :meth:`Ring.fail`, and every record after it
    is counted in ``DISCARDED``, the one that failed included.
    """
    h = ring.header
    session: SessionFile | None = None
    finishing = False
    while True:
        payload = ring.pop()
        if payload is None:
            if finishing:
                break
            if h[CLOSING] or os.getppid() != parent:
                finishing = True  # one more pass: a record pushed just before the flag is written too
                continue
            time.sleep(IDLE_SLEEP)
            continue
        if failed:
            h[DISCARDED] += 1
            continue
        try:
            record = pickle.loads(payload)
            if session is None:
                session = SessionFile(out, record)
            elif record[0] == "call":
                session.call(record)
            elif record[0] == "end":
                session.writer.add_metadata("nhh.end", {k: str(v) for k, v in record[1].items()})
            else:
                session.cycle(record)
            h[WRITTEN] = session.written
        except OSError as exc:  # a full disk, a closed file: said, the rest discarded
            ring.fail(f"{type(exc).__name__}: {exc}")
            failed = True
            h[DISCARDED] += 1
        except Exception as exc:  # noqa: BLE001 - one record that cannot be encoded: skipped, counted
            if session is None:  # the session's own start record: nothing can be written
                ring.fail(f"the session's metadata could not be written: {type(exc).__name__}: {exc}")
                failed = True
            h[SKIPPED] += 1
            h[DISCARDED] += 1
    try:
        if session is not None:
            session.finish()  # the summary and index of what was written (a full disk may refuse them too)
            h[WRITTEN] = session.written
        if out is not None:
            out.close()
    except Exception as exc:  # noqa: BLE001
        if not failed:
            ring.fail(f"{type(exc).__name__}: {exc}")


def main(argv: list[str]) -> int:
    """``session_writer.py RING_FD OUT_FD PARENT_PID``: serve the ring until closed."""
    ring_fd, out_fd, parent = (int(a) for a in argv[1:4])
    _leave_the_loops_cpus()
    ring = Ring(mmap.mmap(ring_fd, 0))
    os.close(ring_fd)
    if out_fd < 3:  # the parent gives descriptors >= 3: 0-2 are this process's standard streams, not the file
        ring.fail(f"the output's file descriptor {out_fd} is one of the writer's standard streams")
        serve(ring, None, parent, failed=True)
        return 1
    serve(ring, os.fdopen(out_fd, "wb"), parent)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
