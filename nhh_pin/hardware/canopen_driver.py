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
  or arriving late, a frame of the wrong length, a send that failed or a bus in error: the reading's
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
    torque_to_permille,
)
from .driver import Reading
from .drives import MotorDrive

__all__ = ["CanopenDriver", "CanopenSettings", "DriveBringUpError"]

Array = NDArray[np.float64]
_NMT_OPERATIONAL = 5
_NMT_NAMES = {0: "INITIALISING", 4: "STOPPED", 5: "OPERATIONAL", 127: "PRE-OPERATIONAL"}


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
        self._enable = False
        self._resetting = False
        self.rated = np.ones(4)  # [N m] read from each drive's 0x6076 at bring-up
        #: the target torques last sent [per mille of the rated torque]
        self.targets = np.zeros(4, dtype=np.int64)
        #: SYNCs sent; the time stamp (SYNC schedule) of the last one [s]
        self.syncs = 0
        self.t = 0.0
        #: frames sent and received by the cycle (bring-up's SDO traffic aside)
        self.frames_sent = 0
        self.frames_received = 0
        for i in ids:
            self.network.subscribe(0x180 + i, self._on_tpdo)
            self.network.subscribe(0x700 + i, self._on_heartbeat)
            self.network.subscribe(0x80 + i, self._on_emcy)
        self.network.connect()

    # ------------------------------------------------------------------ what the drives say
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
                if code:
                    self._emcy[can_id - 0x80] = code

    # ------------------------------------------------------------------ bring-up
    def bring_up(self) -> int:
        """Configure the drives and bring them to OPERATION ENABLED (module docstring); returns the SYNCs it took.

        Raises
        ------
        DriveBringUpError
            A drive that does not answer its SDOs, is not a CiA 402 drive, or does not reach OPERATION ENABLED
            within ``bring_up_cycles``.
        """
        s = self.settings
        self.network.nmt.send_command(0x80)  # all nodes: enter pre-operational
        for node_id, node in zip(s.node_ids, self.nodes, strict=True):
            node.sdo.RESPONSE_TIMEOUT = s.sdo_timeout
            sdo = cast(Any, node.sdo)
            try:
                kind = int(sdo[0x1000].raw)
                if kind & 0xFFFF != 402:
                    raise DriveBringUpError(f"node {node_id}: device type 0x{kind:08X} is not a CiA 402 drive")
                self.rated[self._index[node_id]] = int(sdo[RATED_TORQUE].raw) / 1000.0
                sdo[0x1017].raw = s.heartbeat_ms
                sdo[0x1006].raw = round(s.cycle_period * 1e6)
                self._map(sdo, 0x1400, 0x1600, 0x200 + node_id, RPDO1_MAP)
                self._map(sdo, 0x1800, 0x1A00, 0x180 + node_id, TPDO1_MAP)
                sdo[MODES_OF_OPERATION].raw = CST_MODE
            except (canopen.SdoAbortedError, canopen.SdoCommunicationError) as exc:
                raise DriveBringUpError(f"node {node_id}: SDO failed during bring-up ({exc})") from exc
        if not np.all(self.rated > 0):
            raise DriveBringUpError(f"a drive reports a rated torque of zero: {self.rated.tolist()} N m")
        self.network.nmt.send_command(0x01)  # all nodes: start
        with self._cond:
            self._heard = [self.syncs] * 4
        self._enable = True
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

        A drive seen in FAULT shuts every drive down (controlword 0x0006) until this is called.
        """
        with self._cond:
            self._emcy.clear()
            self._resetting = True
        self._enable = True

    # ------------------------------------------------------------------ the cycle
    def _send(self, can_id: int, data: bytes) -> None:
        try:
            self.network.send_message(can_id, data)
            self.frames_sent += 1
        except (can.CanError, RuntimeError) as exc:
            self._bus_error = f"sending 0x{can_id:03X} failed: {exc}"

    def _sync(self) -> None:
        with self._cond:
            self._answered = [False] * 4
            self._awaiting = True
            if self.syncs:
                self.t += self.settings.cycle_period
            self.syncs += 1
        self._send(0x80, b"")

    def read(self) -> Reading:
        """The counts the drives sampled at the last SYNC, the IMU, the stamp [s] and the drive status.

        Sends a SYNC first if none is awaiting an answer (the first read).
        """
        if not self._awaiting:
            self._send_targets(np.zeros(4))
            self._sync()
        deadline = time.perf_counter() + self.settings.pdo_timeout
        with self._cond:
            while not all(self._answered) and self._bus_error is None:
                left = deadline - time.perf_counter()
                if left <= 0 or not self._cond.wait(left):
                    break
            self._awaiting = False
            faulted = any(state_of(st) in ("FAULT", "FAULT REACTION ACTIVE") for st in self._status)
            if faulted and not self._resetting:
                self._enable = False  # a drive fault latches: every drive is shut down until fault_reset()
            elif not faulted:
                self._resetting = False
            fault = self._fault()
            counts = self._counts.copy()
            malformed, self._malformed = self._malformed, []
        if malformed:
            fault = DriveFault("malformed_frame", "; ".join(malformed))
        imu = self.imu() if self.imu is not None else None
        t = self.clock() if self.clock is not None else self.t
        return Reading(counts, imu, t, fault)

    def _fault(self) -> DriveFault | None:
        """The first of: bus error, missing or late TPDO, lost heartbeat, a drive faulted or not enabled."""
        s, ids = self.settings, self.settings.node_ids
        if self._bus_error is not None or getattr(self.network.bus, "state", can.BusState.ACTIVE) == can.BusState.ERROR:
            why, self._bus_error = self._bus_error or "the CAN controller is in bus error (bus-off)", None
            return DriveFault("bus_error", why)
        missing = [ids[k] for k in range(4) if not self._answered[k]]
        if missing:
            return DriveFault("pdo_missing", f"no TPDO1 from node(s) {missing} within "
                                             f"{s.pdo_timeout * 1e3:.3g} ms of SYNC {self.syncs}")
        late = [ids[k] for k in range(4) if self._late[k]]
        if late:
            self._late = [0] * 4
            return DriveFault("pdo_missing", f"late TPDO1 from node(s) {late} (an answer to an earlier SYNC)")
        period = s.heartbeat_ms * 1e-3 / s.cycle_period
        lost = [ids[k] for k in range(4) if self.syncs - self._heard[k] > s.heartbeat_timeout * period]
        if lost:
            return DriveFault("heartbeat_lost", f"no heartbeat from node(s) {lost} for more than "
                                                f"{s.heartbeat_timeout * s.heartbeat_ms:.0f} ms")
        for k, node in enumerate(ids):
            if self._nmt[k] != _NMT_OPERATIONAL:
                return DriveFault("drive_fault", f"node {node} is {_NMT_NAMES.get(self._nmt[k], self._nmt[k])}, "
                                                 "not OPERATIONAL")
            state = state_of(self._status[k])
            if state != "OPERATION ENABLED":
                code = self._emcy.get(node)
                why = f" (error 0x{code:04X})" if code else ""
                return DriveFault("drive_fault", f"node {node} in {state}{why}")
        return None

    def _send_targets(self, currents: Array) -> None:
        torque = np.where(np.isfinite(currents), currents, 0.0) * np.asarray(self.drive.torque_constant)
        permille = torque_to_permille(torque, self.rated)
        for k, node in enumerate(self.settings.node_ids):
            state = state_of(self._status[k])
            cw = controlword_towards(state, self._controlword[k]) if self._enable else 0x0006
            self._controlword[k] = cw
            target = int(permille[k]) if state == "OPERATION ENABLED" and self._enable else 0
            self.targets[k] = target
            self._send(0x200 + node, RPDO1_FORMAT.pack(cw, target))

    def write(self, currents: ArrayLike) -> None:
        """Send the currents [A] as target torques (RPDO1s), then the SYNC that applies them.

        Non-finite currents are sent as zero; a drive not in OPERATION ENABLED gets zero.
        """
        i = np.asarray(currents, dtype=float).reshape(4)
        self._send_targets(i)
        self._sync()

    def permille(self, currents: ArrayLike) -> NDArray[np.int64]:
        """The target torques (per mille of the rated torque) :meth:`write` sends for ``currents`` [A]."""
        i = np.asarray(currents, dtype=float).reshape(4)
        return torque_to_permille(np.where(np.isfinite(i), i, 0.0) * np.asarray(self.drive.torque_constant),
                                  self.rated)

    def shutdown(self) -> None:
        """Zero torque and shutdown (controlword 0x0006) to every drive, NMT pre-operational, leave the bus."""
        self._enable = False
        for node in self.settings.node_ids:
            self._send(0x200 + node, RPDO1_FORMAT.pack(0x0006, 0))
        self._sync()
        self.network.nmt.send_command(0x80)
        self.network.disconnect()
