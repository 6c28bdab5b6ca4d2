"""The host's side of four CiA 402 servo drives over CANopen: a :class:`~nhh_pin.hardware.Driver` on python-can.

:class:`CanopenDriver` brings the drives up (:meth:`~CanopenDriver.bring_up`) and then runs the cycle the loop
needs, one SYNC per :meth:`~CanopenDriver.write`:

* **bring-up**: NMT pre-operational; per drive, over SDO: the device type (a CiA 402 drive), the rated torque
  (0x6076), the heartbeat producer time (0x1017), the communication cycle period (0x1006), the PDO mapping
  (RPDO1 = controlword + target torque, TPDO1 = statusword + position actual; disabled, mapped, re-enabled as
  CiA 301 asks), cyclic synchronous torque mode (0x6060 = 10); NMT start; then SYNC cycles at zero torque while
  the controlwords walk each drive's state machine to OPERATION ENABLED (shutdown, switch on, enable operation;
  a fault reset first if a drive is in FAULT);
* **the cycle**: :meth:`~CanopenDriver.read` waits (``pdo_timeout``, wall clock) for every drive's TPDO1 after
  the last SYNC and returns the counts, the IMU sample (the IMU is not on the bus: ``imu``, a callable of the
  host's), the time stamp (the SYNC schedule, ``k`` periods, unless a ``clock`` is given) and the drive status;
  :meth:`~CanopenDriver.write` turns the currents into target torques (per mille of the rated torque, with the
  drives' torque constants), sends the four RPDO1s, then the SYNC;
* **faults are data**: a drive in FAULT (its EMCY error code named), a drive not in OPERATION ENABLED or out of
  NMT OPERATIONAL, a heartbeat not heard for ``heartbeat_timeout`` producer periods, a TPDO missing after the wait
  or arriving late, a frame of the wrong length, a send that failed or a bus in error (python-can's ``state``,
  or an error frame of class bus-off, as SocketCAN sends them; every error frame is counted in
  :attr:`~CanopenDriver.error_frames`, by SocketCAN's classes on SocketCAN and the virtual bus): the reading's
  :attr:`~nhh_pin.hardware.Reading.drive` (:class:`~nhh_pin.control.DriveFault`), which the loops turn into a
  named fault with zero torque at once. :meth:`~CanopenDriver.fault_reset` walks the drives back up.

Homing on this path: the fixture's (:meth:`~nhh_pin.hardware.DeployedLoop.home`: the handle held at the mechanical
home, the encoder offsets calibrated from the position actual values), not the drive's own CiA 402 homing mode
(0x6098), which would need an index pulse or a limit switch per joint that the nHH does not have.
"""

from __future__ import annotations

import math
import struct
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, cast

import can
import canopen
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..control.safety import DriveFault
from ..errors import InputError, NhhError
from .cia402 import (
    ABORT_CONNECTION,
    CST_MODE,
    MODES_OF_OPERATION,
    RATED_TORQUE,
    RPDO1_FORMAT,
    RPDO1_MAP,
    TPDO1_FORMAT,
    TPDO1_MAP,
    controlword_towards,
    drive_dictionary,
    state_of,
)
from .driver import Reading
from .drives import MotorDrive

__all__ = ["HOST_NODE_ID", "CanopenDriver", "CanopenSettings", "DriveBringUpError"]

Array = NDArray[np.float64]
_NMT_OPERATIONAL = 5
#: The node id the host's heartbeat goes out with (0x700 + id), which the drives consume (0x1016).
HOST_NODE_ID = 0x7F
_NMT_NAMES = {0: "INITIALISING", 4: "STOPPED", 5: "OPERATIONAL", 127: "PRE-OPERATIONAL"}


# SocketCAN's error classes (linux/can/error.h), in an error frame's identifier
_CAN_ERR_BUSOFF = 0x040
_ERROR_CLASSES = {0x001: "tx_timeout", 0x002: "lost_arbitration", 0x004: "controller", 0x008: "protocol",
                  0x010: "transceiver", 0x020: "no_ack", _CAN_ERR_BUSOFF: "bus_off", 0x080: "bus_error",
                  0x100: "restarted", 0x200: "error_counter"}


def _socketcan_classes(bus: can.BusABC) -> bool:
    """Whether the bus's error frames carry SocketCAN's classes.

    SocketCAN's do, and python-can's virtual bus's are read so, since simulations and the tests play SocketCAN's
    part on it. Other interfaces put their own codes there (PCAN: bit, form, stuff errors): counted as
    ``error_frame``, never read as bus-off.
    """
    from can.interfaces.virtual import VirtualBus

    kinds: tuple[type, ...] = (VirtualBus,)
    try:
        from can.interfaces.socketcan import SocketcanBus

        kinds += (SocketcanBus,)
    except ImportError:  # pragma: no cover - not Linux
        pass
    return isinstance(bus, kinds)  # (a ThreadSafeBus passes isinstance for the bus it wraps)


class _ErrorFrames(can.Listener):
    """The bus's error frames, to the driver: bus-off is a bus error at the next read; every class is counted."""

    def __init__(self, driver: CanopenDriver, socketcan: bool) -> None:
        self.driver = driver
        self.socketcan = socketcan

    def on_message_received(self, msg: can.Message) -> None:
        """Pass an error frame's classes on; ignore every other frame."""
        if msg.is_error_frame:
            self.driver._on_error_frame(msg.arbitration_id & 0x1FFFFFFF if self.socketcan else None)


def _as_currents(currents: ArrayLike) -> Array:
    """``currents`` as 4 floats [A], or an InputError naming what arrived."""
    try:
        i = np.asarray(currents, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"currents: expected 4 numbers [A], got {currents!r}") from exc
    if i.shape != (4,):
        raise InputError(f"currents: expected shape (4,) [A], got {i.shape}")
    return i


class DriveBringUpError(NhhError):
    """The drives could not be brought to OPERATION ENABLED (an SDO refused or unanswered, a wrong device, a fault)."""


@dataclass(frozen=True)
class CanopenSettings:
    """How the host runs the drives (SI units unless stated).

    Parameters
    ----------
    node_ids : tuple of int
        The drives' node ids, in motor order.
    cycle_period : float
        The SYNC period [s] (the loop's period).
    heartbeat_ms : int
        The heartbeat producer time written to each drive (0x1017) [ms].
    heartbeat_timeout : float
        Producer periods without a heartbeat after which the drive is lost.
    pdo_timeout : float
        How long :meth:`CanopenDriver.read` waits for the TPDOs after a SYNC [s] (wall clock).
    sdo_timeout : float
        The SDO client's response timeout during bring-up [s].
    bring_up_cycles : int
        SYNC cycles allowed for the state machines to reach OPERATION ENABLED.
    """

    node_ids: tuple[int, int, int, int] = (1, 2, 3, 4)
    cycle_period: float = 1e-3
    heartbeat_ms: int = 100
    heartbeat_timeout: float = 2.5
    pdo_timeout: float = 0.8e-3
    sdo_timeout: float = 0.5
    bring_up_cycles: int = 50

    def __post_init__(self) -> None:
        ids = self.node_ids
        if not (isinstance(ids, tuple) and len(ids) == 4 and len(set(ids)) == 4
                and all(isinstance(i, int) and not isinstance(i, bool) and 1 <= i <= 127 for i in ids)):
            raise InputError(f"CanopenSettings.node_ids: expected 4 distinct node ids in 1-127, got {ids!r}")
        for name in ("cycle_period", "heartbeat_timeout", "pdo_timeout", "sdo_timeout"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0):
                raise InputError(f"CanopenSettings.{name}: expected a positive finite value, got {v!r}")
        for name, lo, hi in (("heartbeat_ms", 1, 65535), ("bring_up_cycles", 1, 10**6)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                raise InputError(f"CanopenSettings.{name}: expected an integer in {lo}-{hi}, got {v!r}")
        if HOST_NODE_ID in ids:
            raise InputError(f"CanopenSettings.node_ids: {HOST_NODE_ID} is the host's own (its heartbeat's COB-ID)")
        consumer = self.heartbeat_timeout * self.heartbeat_ms
        if not (self.heartbeat_timeout >= 1.5 and consumer <= 65535):
            raise InputError(f"CanopenSettings.heartbeat_timeout: expected >= 1.5 producer periods and a consumer "
                             f"time <= 65535 ms, got {self.heartbeat_timeout} x {self.heartbeat_ms} ms")


class CanopenDriver:
    """Four CiA 402 drives in cyclic synchronous torque mode, as a :class:`~nhh_pin.hardware.Driver` (module docstring).

    Parameters
    ----------
    bus : can.BusABC
        The host's CAN interface (python-can), e.g. ``can.Bus(interface="socketcan", channel="can0")``.
    drive : MotorDrive
        The torque constants [N m/A] the currents are converted to torques with (the drives' own).
    settings : CanopenSettings
        Node ids, period, heartbeat, timeouts.
    imu : callable, optional
        The host's IMU: ``imu()`` returns its latest sample (or None), read on each :meth:`read`.
    clock : callable, optional
        The time stamp source [s]; default the SYNC schedule (``k`` periods after the first SYNC).
    """

    def __init__(self, bus: can.BusABC, drive: MotorDrive | None = None, settings: CanopenSettings | None = None,
                 imu: Callable[[], object] | None = None, clock: Callable[[], float] | None = None) -> None:
        self.settings = settings or CanopenSettings()
        self.drive = drive or MotorDrive()
        self.imu = imu
        self.clock = clock
        self.network = canopen.Network(bus)
        ids = self.settings.node_ids
        self.nodes = [self.network.add_node(i, drive_dictionary(i, 1.0)) for i in ids]
        self._index = {i: k for k, i in enumerate(ids)}
        self._cond = threading.Condition()
        self._status = [0] * 4
        self._counts = np.zeros(4, dtype=np.int64)
        self._answered = [False] * 4
        self._malformed: list[str] = []
        self._late = [0] * 4
        self._emcy: dict[int, int] = {}
        self._heard = [0] * 4  # the SYNC count when each heartbeat was last heard
        self._nmt = [127] * 4
        self._bus_error: str | None = None
        self._controlword = [0] * 4
        self._awaiting = False  # a SYNC whose answers read() has not taken
        self._latched = True  # no torque before bring_up() / fault_reset()
        self._walk = 0  # cycles left to a reset's walk to OPERATION ENABLED
        self._walk_start = 0
        self._stopped: set[int] = set()  # drives sent NMT pre-operational by the latch
        self._last_fault: DriveFault | None = None
        self._latch_age = 0
        self.rated = np.ones(4)  # [N m] read from each drive's 0x6076 at bring-up
        #: the target torques last sent [per mille of the rated torque]
        self.targets = np.zeros(4, dtype=np.int64)
        #: SYNCs sent; the time stamp (SYNC schedule) of the last one [s]
        self.syncs = 0
        self.t = 0.0
        #: frames sent and received by the cycle (bring-up's SDO traffic aside)
        self.frames_sent = 0
        self.frames_received = 0
        #: error frames received (SocketCAN delivers the controller's errors as frames), by error class
        self.error_frames: dict[str, int] = {}
        for i in ids:
            self.network.subscribe(0x180 + i, self._on_tpdo)
            self.network.subscribe(0x700 + i, self._on_heartbeat)
            self.network.subscribe(0x80 + i, self._on_emcy)
        self.network.connect()
        # canopen's own listener drops error frames
        cast(Any, self.network.notifier).add_listener(_ErrorFrames(self, _socketcan_classes(bus)))  # (connect made it)

    # ------------------------------------------------------------------ what the drives say
    @property
    def _heartbeat_cycles(self) -> float:
        """The heartbeat producer period, in cycles."""
        return self.settings.heartbeat_ms * 1e-3 / self.settings.cycle_period

    @property
    def states(self) -> tuple[str, ...]:
        """Each drive's CiA 402 state (from its last statusword)."""
        return tuple(state_of(s) for s in self._status)

    def _on_tpdo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        k = self._index[can_id - 0x180]
        with self._cond:
            self.frames_received += 1
            if len(data) != TPDO1_FORMAT.size:
                self._malformed.append(f"node {can_id - 0x180}: TPDO1 of {len(data)} bytes (expected "
                                       f"{TPDO1_FORMAT.size})")
                if self._awaiting:
                    self._answered[k] = True  # it answered, unreadably: no need to wait for it
            elif not self._awaiting:
                self._late[k] += 1  # an answer to a SYNC already given up on
            else:
                if self._answered[k]:  # two answers to one SYNC: the first was late, the newer one counts
                    self._late[k] += 1
                self._status[k], self._counts[k] = TPDO1_FORMAT.unpack(bytes(data))
                self._answered[k] = True
            self._cond.notify_all()

    def _on_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        k = self._index[can_id - 0x700]
        with self._cond:
            self.frames_received += 1
            if len(data) != 1:
                self._malformed.append(f"node {can_id - 0x700}: heartbeat of {len(data)} bytes")
                return
            self._heard[k] = self.syncs
            self._nmt[k] = data[0]

    def _on_emcy(self, can_id: int, data: bytearray, timestamp: float) -> None:
        with self._cond:
            self.frames_received += 1
            if len(data) >= 2:
                code = struct.unpack_from("<H", bytes(data))[0]
                if code:  # any error the drive signals (a refused RPDO included) latches as a drive fault
                    self._emcy[can_id - 0x80] = code
                    self._latched = True

    def _on_error_frame(self, classes: int | None) -> None:
        if classes is None:  # an interface whose error codes are not SocketCAN's
            names = ["error_frame"]
        else:
            names = [name for bit, name in _ERROR_CLASSES.items() if classes & bit] or [f"0x{classes:X}"]
        with self._cond:
            for name in names:
                self.error_frames[name] = self.error_frames.get(name, 0) + 1
            if classes is not None and classes & _CAN_ERR_BUSOFF:
                self._bus_error = "the CAN controller went bus-off (an error frame said so)"
                self._cond.notify_all()  # a read waiting for the drives' answers stops waiting

    # ------------------------------------------------------------------ bring-up
    def bring_up(self) -> int:
        """Configure the drives and bring them to OPERATION ENABLED (module docstring); returns the SYNCs it took.

        A drive found in FAULT is reset on the way (as :meth:`fault_reset` does).

        Raises
        ------
        DriveBringUpError
            A drive that does not answer its SDOs, is not a CiA 402 drive, the bus in error, or the drives not in
            OPERATION ENABLED within ``bring_up_cycles``.
        """
        s = self.settings
        try:
            self.network.nmt.send_command(0x80)  # all nodes: enter pre-operational
            for node_id, node in zip(s.node_ids, self.nodes, strict=True):
                node.sdo.RESPONSE_TIMEOUT = s.sdo_timeout
                sdo = cast(Any, node.sdo)
                kind = int(sdo[0x1000].raw)
                if kind & 0xFFFF != 402:
                    raise DriveBringUpError(f"node {node_id}: device type 0x{kind:08X} is not a CiA 402 drive")
                rated = int(sdo[RATED_TORQUE].raw) / 1000.0
                if not rated > 0:
                    raise DriveBringUpError(f"node {node_id}: a rated torque (0x6076) of {rated} N m")
                self.rated[self._index[node_id]] = rated
                sdo[0x1017].raw = s.heartbeat_ms
                # the drive watches the host: its heartbeat (consumer 0x1016), and a fault on losing it (0x6007 = 1)
                sdo[0x1016][1].raw = (HOST_NODE_ID << 16) | round(s.heartbeat_timeout * s.heartbeat_ms)
                sdo[ABORT_CONNECTION].raw = 1
                sdo[0x1006].raw = round(s.cycle_period * 1e6)
                self._map(sdo, 0x1400, 0x1600, 0x200 + node_id, RPDO1_MAP)
                self._map(sdo, 0x1800, 0x1A00, 0x180 + node_id, TPDO1_MAP)
                sdo[MODES_OF_OPERATION].raw = CST_MODE
            self.network.nmt.send_command(0x01)  # all nodes: start
        except (canopen.SdoAbortedError, canopen.SdoCommunicationError) as exc:
            raise DriveBringUpError(f"an SDO failed during bring-up ({exc})") from exc
        except (can.CanError, OSError, RuntimeError) as exc:
            raise DriveBringUpError(f"the bus failed during bring-up ({type(exc).__name__}: {exc})") from exc
        with self._cond:
            self._heard = [self.syncs] * 4
            self._nmt = [_NMT_OPERATIONAL] * 4  # as commanded; a heartbeat that says otherwise overrides it
            self._emcy.clear()
        self.fault_reset()
        start = self.syncs
        for _ in range(s.bring_up_cycles):
            reading = self.read()
            if all(st == "OPERATION ENABLED" for st in self.states) and reading.drive is None:
                return self.syncs - start
            self.write(np.zeros(4))
        raise DriveBringUpError(f"the drives did not reach OPERATION ENABLED in {s.bring_up_cycles} cycles: "
                                f"{dict(zip(s.node_ids, self.states, strict=True))}")

    @staticmethod
    def _map(sdo: Any, comm: int, mapping: int, cob_id: int, entries: Sequence[tuple[int, int, int]]) -> None:
        """CiA 301's sequence: disable the PDO, clear its mapping, map, set the count, enable it (synchronous)."""
        sdo[comm][1].raw = cob_id | 0x80000000
        sdo[mapping][0].raw = 0
        for k, (index, sub, bits) in enumerate(entries, start=1):
            sdo[mapping][k].raw = (index << 16) | (sub << 8) | bits
        sdo[mapping][0].raw = len(entries)
        sdo[comm][2].raw = 1
        sdo[comm][1].raw = cob_id

    def fault_reset(self) -> None:
        """Walk every drive back to OPERATION ENABLED from the next :meth:`write` (a fault reset where in FAULT).

        Once the drives are enabled, any drive that leaves OPERATION ENABLED, any EMCY and any lost drive latch: every
        drive is shut down (controlword 0x0006, zero target) until this is called. The walk gives up (latched again)
        after ``bring_up_cycles`` cycles.
        """
        with self._cond:
            self._emcy.clear()
            self._latched = False
            self._walk = self.settings.bring_up_cycles
            self._walk_start = self.syncs
            restart = bool(self._stopped) or any(n != _NMT_OPERATIONAL for n in self._nmt)
            self._stopped = set()
        if self.syncs and restart and self._send(0x000, bytes([0x01, 0])):  # NMT start: stopped drives take PDOs
            with self._cond:
                self._nmt = [_NMT_OPERATIONAL] * 4

    # ------------------------------------------------------------------ the cycle
    def _send(self, can_id: int, data: bytes) -> bool:
        """Send one frame; a failure of any kind is the next reading's bus error, never an exception."""
        try:
            self.network.send_message(can_id, data)
        except Exception as exc:  # noqa: BLE001 - python-can, canopen's re-raised listener errors, OS errors
            self._bus_error = f"sending 0x{can_id:03X} failed ({type(exc).__name__}: {exc})"
            return False
        self.frames_sent += 1
        return True

    def _sync(self) -> None:
        with self._cond:
            self._answered = [False] * 4
            self._awaiting = True
        if self._send(0x80, b""):
            with self._cond:
                if self.syncs:
                    self.t += self.settings.cycle_period
                self.syncs += 1
                beat = self.syncs % max(1, round(self._heartbeat_cycles)) == 0
            if beat:
                self._send(0x700 + HOST_NODE_ID, bytes([_NMT_OPERATIONAL]))  # the host's heartbeat
        else:
            with self._cond:
                self._awaiting = False  # no SYNC went out: nothing to wait for, the clock does not move

    def read(self) -> Reading:
        """The counts the drives sampled at the last SYNC, the IMU, the stamp [s] and the drive status.

        Sends a SYNC first if none is awaiting an answer (the first read). Never raises.
        """
        if not self._awaiting:
            self._send_targets(np.zeros(4))
            self._sync()
        deadline = time.perf_counter() + self.settings.pdo_timeout
        with self._cond:
            waited = self._awaiting
            while (self._awaiting and self._bus_error is None
                   and not all(a or n != _NMT_OPERATIONAL for a, n in zip(self._answered, self._nmt, strict=True))):
                left = deadline - time.perf_counter()
                if left <= 0 or not self._cond.wait(left):
                    break
            self._awaiting = False
            fault = self._fault(waited)
            if fault is not None and self._walk <= 0 and fault.kind in ("drive_fault", "heartbeat_lost"):
                self._latched = True
            counts = self._counts.copy()
            malformed, self._malformed = self._malformed, []
        if malformed and (fault is None or fault.kind == "pdo_missing"):
            fault = DriveFault("malformed_frame", "; ".join(malformed))
        try:
            imu = self.imu() if self.imu is not None else None
        except Exception as exc:  # noqa: BLE001 - the host's IMU failing is the loop's IMU fault, not an exception
            imu = f"the IMU failed: {type(exc).__name__}: {exc}"
        t = self.t
        if self.clock is not None:
            try:
                t = float(self.clock())
            except Exception:  # noqa: BLE001 - a failing clock: the SYNC schedule's stamp
                t = self.t
        self._last_fault = fault
        return Reading(counts, imu, t, fault)

    def _fault(self, waited: bool) -> DriveFault | None:
        """The reading's fault, or None.

        The first of: bus error, a drive out of NMT OPERATIONAL, missing or late TPDO, lost heartbeat, an EMCY, a
        drive faulted or not enabled, the latch.
        """
        s, ids = self.settings, self.settings.node_ids
        if self._bus_error is not None or getattr(self.network.bus, "state", can.BusState.ACTIVE) == can.BusState.ERROR:
            why, self._bus_error = self._bus_error or "the CAN controller is in bus error (bus-off)", None
            return DriveFault("bus_error", why)
        for k, node in enumerate(ids):
            if self._nmt[k] != _NMT_OPERATIONAL:
                return DriveFault("drive_fault", f"node {node} is {_NMT_NAMES.get(self._nmt[k], self._nmt[k])}, "
                                                 "not OPERATIONAL (a reboot needs bring_up() again)")
        lost = [ids[k] for k in range(4) if self.syncs - self._heard[k] > s.heartbeat_timeout * self._heartbeat_cycles]
        if lost:
            return DriveFault("heartbeat_lost", f"no heartbeat from node(s) {lost} for more than "
                                                f"{s.heartbeat_timeout * s.heartbeat_ms:.0f} ms")
        missing = [ids[k] for k in range(4) if not self._answered[k]]
        if missing or not waited:
            return DriveFault("pdo_missing", f"no TPDO1 from node(s) {missing or list(ids)} within "
                                             f"{s.pdo_timeout * 1e3:.3g} ms of SYNC {self.syncs}")
        late = [ids[k] for k in range(4) if self._late[k]]
        if late:
            self._late = [0] * 4
            return DriveFault("pdo_missing", f"late TPDO1 from node(s) {late} (an answer to an earlier SYNC)")
        for k, node in enumerate(ids):
            code = self._emcy.get(node)
            state = state_of(self._status[k])
            if code or state != "OPERATION ENABLED":
                why = f" (error 0x{code:04X})" if code else ""
                return DriveFault("drive_fault", f"node {node} in {state}{why}")
        if self._latched:
            return DriveFault("drive_fault", "the drives are shut down after a fault: fault_reset() to go on")
        return None

    def _permille(self, currents: Array) -> NDArray[np.int64]:
        """Target torques [per mille] for ``currents`` [A].

        Clipped to the current limits, rounded towards zero, never beyond the limits' per mille of the rated torque
        nor 1000.
        """
        i = np.where(np.isfinite(currents), currents, 0.0)
        lim = np.asarray(self.drive.current_limit)
        kt = np.asarray(self.drive.torque_constant)
        cap = np.minimum(np.floor(1000.0 * kt * lim / self.rated), 1000.0)
        pm = np.trunc(1000.0 * np.clip(i, -lim, lim) * kt / self.rated)
        return np.clip(pm, -cap, cap).astype(np.int64)

    def _send_targets(self, currents: Array) -> None:
        permille = self._permille(currents)
        states = [state_of(st) for st in self._status]
        enabled = all(st == "OPERATION ENABLED" for st in states)
        if self._walk > 0:  # a reset's walk: until every drive is enabled, or the walk's budget is spent
            late_fault = self.syncs - self._walk_start > 4 and any(st in ("FAULT", "FAULT REACTION ACTIVE")
                                                                  for st in states)
            self._walk = 0 if enabled or late_fault else self._walk - 1
            if self._walk == 0 and not enabled:
                self._latched = True  # given up, or a fault that came up during the walk: latched again
        elif not enabled and not self._latched:
            self._latched = True  # a drive left OPERATION ENABLED by itself: latch
        walking = self._walk > 0
        self._latch_age = self._latch_age + 1 if self._latched else 0
        quiet = self._last_fault is not None  # a faulted reading: no torque until a clean one
        for k, node in enumerate(self.settings.node_ids):
            cw = controlword_towards(states[k], self._controlword[k]) if walking or not self._latched else 0x0006
            target = 0 if (states[k] != "OPERATION ENABLED" or self._latched or walking or quiet) else int(permille[k])
            self._controlword[k] = cw
            if self._send(0x200 + node, RPDO1_FORMAT.pack(cw, target)):
                self.targets[k] = target  # what the drive was sent (a failed send keeps what it has)
            if self._latch_age > 3 and states[k] == "OPERATION ENABLED" and node not in self._stopped:
                # latched, yet this drive still says OPERATION ENABLED (it refuses its RPDO, say): NMT
                # pre-operational, on which it drops its PDOs and faults (0x6007 = 1)
                if self._send(0x000, bytes([0x80, node])):
                    self._stopped.add(node)
                    with self._cond:
                        self._status[k] = 0  # unknown until it answers again

    def write(self, currents: ArrayLike) -> None:
        """Send the currents [A] as target torques (RPDO1s), then the SYNC that applies them.

        The currents are clipped to the drives' current limits; non-finite ones are sent as zero; a drive not in
        OPERATION ENABLED, or any drive while the drives are latched after a fault, gets zero. Never raises for
        what the bus does (the next reading's fault).

        Raises
        ------
        InputError
            ``currents`` is not 4 numbers.
        """
        self._send_targets(_as_currents(currents))
        self._sync()

    def permille(self, currents: ArrayLike) -> NDArray[np.int64]:
        """The target torques (per mille of the rated torque) :meth:`write` sends for ``currents`` [A] when enabled.

        Raises
        ------
        InputError
            ``currents`` is not 4 numbers.
        """
        return self._permille(_as_currents(currents))

    def shutdown(self) -> None:
        """Zero torque and shutdown (controlword 0x0006) to every drive, NMT pre-operational, leave the bus.

        Never raises: a bus that fails meanwhile leaves the drives to their own watchdog (0x6007).
        """
        self._latched, self._walk = True, 0
        for node in self.settings.node_ids:
            self._send(0x200 + node, RPDO1_FORMAT.pack(0x0006, 0))
        self._sync()
        try:
            self.network.nmt.send_command(0x80)
        except Exception:  # noqa: BLE001, S110 - leaving anyway
            pass
        try:
            self.network.disconnect()
        except Exception:  # noqa: BLE001, S110 - the listener's own error, re-raised on leaving
            pass
