"""Four simulated CiA 402 drives on a CAN bus, their motor shafts the simulated device's (the twin's).

Each drive is a ``canopen`` local node with the object dictionary of :func:`~nhh_pin.hardware.cia402.drive_dictionary`
(its SDO server answers the host's configuration, its NMT slave the host's commands) on a python-can bus, in the
tests the virtual bus. **Time runs on SYNC**, not on the wall clock: on each SYNC after the first, the plant
(:class:`~nhh_pin.hardware.SimulatedDevice`) advances by one period with the currents the drives make of their
target torques; then every drive samples its motor's encoder and answers with TPDO1 (statusword, position actual
value [counts]) as mapped in its 0x1A00, and sends its heartbeat every ``heartbeat_ms`` of simulated time.

Which period a target acts over: the one that ends at the SYNC after it arrived, as
:meth:`~nhh_pin.hardware.SimulatedDevice.write` models a command (the twin's stated actuation delay, one cycle,
stands for the drive applying it at the SYNC). A drive applies its target only in OPERATION ENABLED and in cyclic
synchronous torque mode (0x6060 = 10), clipped to its max torque (0x6072); otherwise its current is zero.

Faults to inject, each on one drive (``node``, its node id): :meth:`SimulatedDrives.fault` (the drive enters
FAULT with an error code, sends an EMCY and turns its power stage off), :meth:`~SimulatedDrives.silence` (no more
heartbeats), :meth:`~SimulatedDrives.skip` (no TPDO on the next SYNCs), :meth:`~SimulatedDrives.delay` (the
next TPDO held back until the host's next RPDO: a late answer), :meth:`~SimulatedDrives.malform` (the next TPDO
one byte short). :class:`FaultyVirtualBus` is a virtual bus that can go bus-off (the host's side).

The plant runs on the drives' bus listener thread. Give it a :class:`~nhh_pin.Device` of its own, not the host
loop's: Pinocchio's data are not safe to share between threads, and a shared one makes runs differ in the last
bits (found by the bit-for-bit test when the reference ran beside the drives).
"""

from __future__ import annotations

import struct
import threading
from collections.abc import Sequence
from typing import Any, cast

import can
import canopen
import numpy as np
from can.interfaces.virtual import VirtualBus
from canopen.nmt import NmtSlave
from canopen.objectdictionary import SIGNED_TYPES, ODVariable
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from .cia402 import (
    ABORT_CONNECTION,
    CONTROLWORD,
    CST_MODE,
    ERROR_CODE,
    MAX_TORQUE,
    MODES_OF_OPERATION,
    MODES_OF_OPERATION_DISPLAY,
    POSITION_ACTUAL,
    RATED_TORQUE,
    STATUSWORD,
    TARGET_TORQUE,
    TORQUE_ACTUAL,
    drive_dictionary,
    next_state,
    permille_to_torque,
    statusword_of,
)
from .drives import MotorDrive
from .simulated import SimulatedDevice

__all__ = ["FaultyVirtualBus", "SimulatedDrives", "permille_currents"]

Array = NDArray[np.float64]
_SIGNED = {8: "b", 16: "h", 32: "i"}
_UNSIGNED = {8: "B", 16: "H", 32: "I"}


class FaultyVirtualBus(VirtualBus):
    """python-can's virtual bus that can be put bus-off (:attr:`bus_off`): sends raise, its state is ERROR."""

    def __init__(self, channel: str, **kwargs: Any) -> None:
        super().__init__(channel=channel, **kwargs)
        self.bus_off = False

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Send ``msg``, or raise :class:`can.CanOperationError` while bus-off."""
        if self.bus_off:
            raise can.CanOperationError("bus-off: the controller left the bus after too many errors")
        super().send(msg, timeout)

    @property
    def state(self) -> can.BusState:
        """ERROR while bus-off, else ACTIVE."""
        return can.BusState.ERROR if self.bus_off else can.BusState.ACTIVE

    @state.setter
    def state(self, value: can.BusState) -> None:  # the base class's setter (unused here)
        pass


def permille_currents(permille: ArrayLike, rated: ArrayLike, drive: MotorDrive) -> Array:
    """The currents [A] drives make of target torques ``permille`` (per mille of ``rated`` [N m]).

    With ``drive``'s torque constants: what the plant receives (the host's quantised command).
    """
    return permille_to_torque(np.asarray(permille), np.asarray(rated)) / np.asarray(drive.torque_constant)


def _emcy(node: int, error_code: int, register: int) -> tuple[int, bytes]:
    """An EMCY frame of ``node``: (COB-ID, data) with the error code and the error register (CiA 301)."""
    return 0x80 + node, struct.pack("<HB5x", error_code, register)


class _SimulatedNmt(NmtSlave):
    """An NMT slave whose heartbeat is sent by the simulation on SYNC, not by a wall-clock timer.

    And at once on a change of NMT state (as drives do, so the host hears a start without waiting a period).
    """

    silent = False

    def on_command(self, can_id: int, data: bytearray, timestamp: float) -> None:
        before = self._state
        super().on_command(can_id, data, timestamp)
        if self._state != before and not self.silent and self._heartbeat_time_ms:
            self.network.send_message(0x700 + self.id, bytes([self._state]))

    def start_heartbeat(self, heartbeat_time_ms: int) -> None:
        self._heartbeat_time_ms = heartbeat_time_ms

    def stop_heartbeat(self) -> None:
        self._heartbeat_time_ms = 0

    def update_heartbeat(self) -> None:
        pass


class _Drive:
    """One drive's state beside its object dictionary (the node's data store)."""

    def __init__(self, node: canopen.LocalNode, node_id: int) -> None:
        self.node = node
        self.id = node_id
        self.sdo = cast(Any, node.sdo)
        self.state = "SWITCH ON DISABLED"
        self.controlword = 0
        self.applied = 0  # the controlword of the last SYNC (the fault reset acts on a rising edge)
        self.target = 0
        self.skip = 0
        self.hold = False
        self.held: bytes | None = None
        self.malform = False
        self.silent = False
        self.rpdo_errors = 0
        #: the PDO mappings and layouts read from the dictionary, forgotten on every SDO write
        self.cache: dict[tuple[str, int], object] = {}
        node.add_write_callback(self._forget)

    def _forget(self, **_: object) -> None:
        self.cache.clear()

    def value(self, index: int, subindex: int | None = None) -> int:
        v = self.sdo[index] if subindex is None else self.sdo[index][subindex]
        return int(v.raw)

    def set(self, index: int, value: int) -> None:
        self.sdo[index].raw = value


class SimulatedDrives:
    """Four CiA 402 drives behind one :class:`~nhh_pin.hardware.SimulatedDevice` (module docstring).

    Parameters
    ----------
    sim : SimulatedDevice
        The plant: its motors are the drives' (its IMU is read on each SYNC: :attr:`imu_sample`).
    bus : can.BusABC
        The drives' side of the bus (e.g. ``can.Bus(interface="virtual", channel=...)``).
    node_ids : sequence of int
        The drives' node ids, motor order (default 1-4).
    rated_torque : sequence of float
        Each motor's rated torque [N m] (0x6076; default the drives' current limit times their torque constant).
    drive : MotorDrive
        The torque constants the drives convert torque to current with (default :class:`MotorDrive`).
    heartbeat_ms : int
        The heartbeat producer time until the host writes 0x1017 [ms].
    """

    def __init__(self, sim: SimulatedDevice, bus: can.BusABC, node_ids: Sequence[int] = (1, 2, 3, 4),
                 rated_torque: Sequence[float] | None = None, drive: MotorDrive | None = None,
                 heartbeat_ms: int = 100) -> None:
        if not isinstance(sim, SimulatedDevice):
            raise InputError(f"sim: expected a SimulatedDevice, got {type(sim).__name__}")
        ids = tuple(node_ids)
        if len(ids) != 4 or len(set(ids)) != 4:
            raise InputError(f"node_ids: expected 4 distinct node ids, got {node_ids!r}")
        self.motor_drive = drive or MotorDrive()
        rated = (tuple(float(k * i) for k, i in zip(self.motor_drive.torque_constant, self.motor_drive.current_limit,
                                                    strict=True))
                 if rated_torque is None else tuple(float(x) for x in rated_torque))
        if len(rated) != 4:
            raise InputError(f"rated_torque: expected 4 values [N m], got {rated_torque!r}")
        self.sim = sim
        self.imu_sample: object = None
        self.syncs = 0
        self._lock = threading.Lock()
        self.network = canopen.Network(bus)
        self.drives: list[_Drive] = []
        for node_id, r in zip(ids, rated, strict=True):
            node = canopen.LocalNode(node_id, drive_dictionary(node_id, r, heartbeat_ms, sim.dt))
            node._write_callbacks.remove(node.nmt.on_write)
            nmt = _SimulatedNmt(node_id, node)
            node.nmt = nmt
            node.add_write_callback(nmt.on_write)
            node.nmt._heartbeat_time_ms = heartbeat_ms
            self.network.add_node(node)
            self.drives.append(_Drive(node, node_id))
        self._host_heard: dict[int, int] = {}
        self._emcy_out: list[tuple[int, bytes]] = []
        self.network.subscribe(0x80, self._on_sync)
        for host in range(1, 128):
            if host not in ids:
                self.network.subscribe(0x700 + host, self._on_host_heartbeat)
        for d in self.drives:
            self.network.subscribe(0x200 + d.id, self._on_rpdo)
        self.network.connect()
        for d in self.drives:
            d.node.nmt.state = "PRE-OPERATIONAL"
            self.network.send_message(0x700 + d.id, bytes([0]))  # boot-up

    # ------------------------------------------------------------------ faults to inject
    def _drive(self, node: int) -> _Drive:
        for d in self.drives:
            if d.id == node:
                return d
        raise InputError(f"node: expected one of {[d.id for d in self.drives]}, got {node!r}")

    def fault(self, node: int, error_code: int = 0x2310) -> None:
        """The drive ``node`` enters FAULT with ``error_code`` (0x603F; default 0x2310, overcurrent) and sends EMCY."""
        d = self._drive(node)
        with self._lock:
            d.state = "FAULT"
            d.set(ERROR_CODE, error_code)
        self.network.send_message(*_emcy(node, error_code, 0x01))

    def silence(self, node: int) -> None:
        """The drive ``node`` sends no more heartbeats."""
        d = self._drive(node)
        d.silent = cast(_SimulatedNmt, d.node.nmt).silent = True

    def unsilence(self, node: int) -> None:
        """The drive ``node`` sends its heartbeats again."""
        d = self._drive(node)
        d.silent = cast(_SimulatedNmt, d.node.nmt).silent = False

    def skip(self, node: int, syncs: int = 1) -> None:
        """The drive ``node`` does not answer the next ``syncs`` SYNCs."""
        self._drive(node).skip = int(syncs)

    def delay(self, node: int) -> None:
        """The drive ``node`` holds its next TPDO back until the host's next RPDO to it (a late answer)."""
        self._drive(node).hold = True

    def malform(self, node: int) -> None:
        """The drive ``node``'s next TPDO is one byte short."""
        self._drive(node).malform = True

    def close(self) -> None:
        """Leave the bus (stops the network's listener thread)."""
        self.network.disconnect()

    # ------------------------------------------------------------------ the protocol
    def _on_rpdo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        d = self._drive(can_id - 0x200)
        if d.node.nmt.state != "OPERATIONAL":
            return  # no PDOs outside NMT OPERATIONAL (CiA 301)
        if d.held is not None:  # the late answer goes out now, before the host's next SYNC
            self.network.send_message(0x180 + d.id, d.held)
            d.held = None
        layout = self._layout(d, 0x1600)
        if len(data) != struct.calcsize(layout):
            d.rpdo_errors += 1  # a real drive signals EMCY 0x8210 (PDO not processed, length error)
            self.network.send_message(*_emcy(d.id, 0x8210, 0x10))
            return
        values = struct.unpack(layout, bytes(data))
        with self._lock:
            for (index, _), v in zip(self._mapped(d, 0x1600), values, strict=True):
                if index == CONTROLWORD:
                    d.controlword = v
                elif index == TARGET_TORQUE:
                    d.target = v

    def _mapped(self, d: _Drive, mapping: int) -> list[tuple[int, int]]:
        """The (index, subindex) a PDO mapping (0x1600, 0x1A00) holds, in order."""
        return self._mapping(d, mapping)[0]

    def _layout(self, d: _Drive, mapping: int) -> str:
        """The mapping's little-endian struct layout, each object signed as the dictionary types it."""
        return self._mapping(d, mapping)[1]

    @staticmethod
    def _mapping(d: _Drive, mapping: int) -> tuple[list[tuple[int, int]], str]:
        key = ("mapping", mapping)
        if key not in d.cache:  # read from the dictionary, forgotten on every SDO write
            entries, fmt = [], "<"
            for k in range(1, d.value(mapping, 0) + 1):
                entry = d.value(mapping, k)
                index, sub, bits = entry >> 16, (entry >> 8) & 0xFF, entry & 0xFF
                obj = d.node.object_dictionary[index]
                var = obj if isinstance(obj, ODVariable) else obj[sub]
                entries.append((index, sub))
                fmt += (_SIGNED if var.data_type in SIGNED_TYPES else _UNSIGNED)[bits]
            d.cache[key] = (entries, fmt)
        return d.cache[key]  # type: ignore[return-value]

    def _currents(self) -> Array:
        """The state machines' step on the controlwords, then each drive's current [A] from its target."""
        pm = np.zeros(4, dtype=np.int64)
        rated = np.empty(4)
        for k, d in enumerate(self.drives):
            self._step_state(d)
            self._watch_host(d)
            rated[k] = d.value(RATED_TORQUE) / 1000.0
            if d.state == "OPERATION ENABLED" and d.value(MODES_OF_OPERATION) == CST_MODE \
                    and d.node.nmt.state == "OPERATIONAL":
                limit = d.value(MAX_TORQUE)
                pm[k] = max(-limit, min(limit, d.target))
            d.set(TORQUE_ACTUAL, int(pm[k]))
        return permille_currents(pm, rated, self.motor_drive)

    def _step_state(self, d: _Drive) -> None:
        """The drive's state machine at a SYNC.

        A quick stop completes; the controlword applies in NMT OPERATIONAL; out of it, with 0x6007 = 1, an enabled
        drive faults.
        """
        if d.state == "QUICK STOP ACTIVE":  # the quick stop completes (option code 2): the motor stopped
            d.state = "SWITCH ON DISABLED"
        if d.node.nmt.state != "OPERATIONAL":  # no PDOs: the controlword no longer reaches the drive
            if d.state == "OPERATION ENABLED" and d.value(ABORT_CONNECTION) == 1:
                d.state = "FAULT"  # the abort connection option: a fault on losing the host
                d.set(ERROR_CODE, 0x8100)
                self._emcy_out.append(_emcy(d.id, 0x8100, 0x11))
        else:
            d.state = next_state(d.state, d.controlword, d.applied)
            d.applied = d.controlword

    def _watch_host(self, d: _Drive) -> None:
        """The drive's heartbeat consumer (0x1016): the host unheard for its time, with 0x6007 = 1, is its fault."""
        entry = d.value(0x1016, 1)
        ms = entry & 0xFFFF
        if not ms or d.value(ABORT_CONNECTION) != 1 or d.state in ("FAULT", "FAULT REACTION ACTIVE"):
            return
        host = (entry >> 16) & 0x7F
        heard = self._host_heard.get(host)
        if heard is None:
            self._host_heard[host] = heard = self.syncs  # from the first SYNC it watches
        if (self.syncs - heard) * self.sim.dt * 1000.0 > ms:
            d.state = "FAULT"
            d.set(ERROR_CODE, 0x8130)  # life guard or heartbeat error
            self._emcy_out.append(_emcy(d.id, 0x8130, 0x11))

    def _on_host_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        with self._lock:
            self._host_heard[can_id - 0x700] = self.syncs

    def _heartbeat_due(self, d: _Drive) -> bool:
        ms = d.node.nmt._heartbeat_time_ms
        return bool(ms) and self.syncs % max(1, round(ms * 1e-3 / self.sim.dt)) == 0

    def _on_sync(self, can_id: int, data: bytearray, timestamp: float) -> None:
        with self._lock:
            if self.syncs:
                self.sim.write(self._currents())
            else:  # the first SYNC: the states step, the plant starts its clock
                for d in self.drives:
                    self._step_state(d)
            self.syncs += 1
            reading = self.sim.read()
            self.imu_sample = reading.imu
            frames = []
            for k, d in enumerate(self.drives):
                d.set(MODES_OF_OPERATION_DISPLAY, d.value(MODES_OF_OPERATION))
                d.set(STATUSWORD, statusword_of(d.state))
                d.set(POSITION_ACTUAL, int(reading.counts[k]))
                if d.node.nmt.state != "OPERATIONAL":
                    continue
                values = []
                for index, _ in self._mapped(d, 0x1A00):
                    values.append(d.value(index))
                payload = struct.pack(self._layout(d, 0x1A00), *values)
                if d.skip > 0:
                    d.skip -= 1
                    continue
                if d.malform:
                    d.malform = False
                    payload = payload[:-1]
                if d.hold:
                    d.hold = False
                    d.held = payload
                    continue
                frames.append((0x180 + d.id, payload))
            beats = [(0x700 + d.id, bytes([d.node.nmt._state])) for d in self.drives
                     if not d.silent and self._heartbeat_due(d)]
            emcy, self._emcy_out = self._emcy_out, []
        for cob, payload in emcy + frames + beats:
            self.network.send_message(cob, payload)
