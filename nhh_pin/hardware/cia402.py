"""The CiA 402 drive profile as the nHH's drives use it: the object dictionary, the state machine, the PDO layouts.

What a CANopen servo drive in cyclic synchronous torque mode (CST, mode 10) exchanges with the host, written once
for the host's driver (:mod:`nhh_pin.hardware.canopen_driver`) and the simulated drive
(:mod:`nhh_pin.hardware.simulated_drives`):

* the **object dictionary** of one drive (:func:`drive_dictionary`): the communication objects (SYNC, heartbeat,
  the PDOs' parameters and mappings) and the profile's objects (controlword 0x6040, statusword 0x6041, modes of
  operation 0x6060, position actual 0x6064 [counts], velocity actual 0x606C [counts/s], target torque 0x6071 and
  torque actual 0x6077 [per mille of the rated torque 0x6076, mN m], max torque 0x6072, error code 0x603F);
* the **state machine** (:func:`state_of` reads a statusword, :func:`next_state` is the drive's side,
  :func:`controlword_towards` the host's way to "operation enabled", fault reset included);
* the **PDO mapping** the host writes at bring-up (:data:`RPDO1_MAP`, :data:`TPDO1_MAP`): RPDO1 = controlword +
  target torque (4 bytes), TPDO1 = statusword + position actual (6 bytes), both synchronous (every SYNC);
* the **unit conversions** (:func:`torque_to_permille`, :func:`permille_to_torque`): a target torque is an
  INT16 in per mille of the motor's rated torque, so it is quantised to ``rated / 1000``.
"""

from __future__ import annotations

import math
import struct
from typing import Final

import numpy as np
from canopen import objectdictionary as od
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError

__all__ = ["ABORT_CONNECTION", "CONTROLWORD", "CST_MODE", "ERROR_CODE", "FAULT_RESET", "MAX_TORQUE", "MODES_OF_OPERATION",
           "MODES_OF_OPERATION_DISPLAY", "POSITION_ACTUAL", "RATED_TORQUE", "RPDO1_FORMAT", "RPDO1_MAP", "STATES",
           "STATUSWORD", "TARGET_TORQUE", "TORQUE_ACTUAL", "TPDO1_FORMAT", "TPDO1_MAP", "VELOCITY_ACTUAL",
           "controlword_towards", "drive_dictionary", "next_state", "permille_to_torque", "state_of", "statusword_of",
           "torque_to_permille"]

ERROR_CODE: Final = 0x603F
#: Abort connection option code: what the drive does on a communication loss (1: its fault).
ABORT_CONNECTION: Final = 0x6007
CONTROLWORD: Final = 0x6040
STATUSWORD: Final = 0x6041
MODES_OF_OPERATION: Final = 0x6060
MODES_OF_OPERATION_DISPLAY: Final = 0x6061
POSITION_ACTUAL: Final = 0x6064
VELOCITY_ACTUAL: Final = 0x606C
TARGET_TORQUE: Final = 0x6071
MAX_TORQUE: Final = 0x6072
RATED_TORQUE: Final = 0x6076
TORQUE_ACTUAL: Final = 0x6077
#: Cyclic synchronous torque mode (0x6060).
CST_MODE: Final = 10

#: The controlword's fault-reset bit (acts on its rising edge).
FAULT_RESET: Final = 0x0080
#: The drive states of CiA 402, in the order of the way up.
STATES: Final = ("NOT READY TO SWITCH ON", "SWITCH ON DISABLED", "READY TO SWITCH ON", "SWITCHED ON",
                 "OPERATION ENABLED", "QUICK STOP ACTIVE", "FAULT REACTION ACTIVE", "FAULT")
# (mask, value) of the statusword for each state, and the statusword a drive reports in it (bit 4, voltage
# enabled, and bit 9, remote, set where the power stage is on)
_DECODE: Final = ((0x4F, 0x00), (0x4F, 0x40), (0x6F, 0x21), (0x6F, 0x23), (0x6F, 0x27), (0x6F, 0x07), (0x4F, 0x0F),
                  (0x4F, 0x08))
_REPORT: Final = (0x0000, 0x0240, 0x0231, 0x0233, 0x0237, 0x0217, 0x021F, 0x0208)

#: RPDO1's mapping (index, subindex, bits): controlword, target torque. Little-endian layout :data:`RPDO1_FORMAT`.
RPDO1_MAP: Final = ((CONTROLWORD, 0, 16), (TARGET_TORQUE, 0, 16))
RPDO1_FORMAT: Final = struct.Struct("<Hh")
#: TPDO1's mapping: statusword, position actual value. Layout :data:`TPDO1_FORMAT` (6 bytes).
TPDO1_MAP: Final = ((STATUSWORD, 0, 16), (POSITION_ACTUAL, 0, 32))
TPDO1_FORMAT: Final = struct.Struct("<Hi")


def state_of(statusword: int) -> str:
    """The CiA 402 state (one of :data:`STATES`) a statusword reports.

    A pattern of no state is read as FAULT when its fault bit (3) is set, else NOT READY TO SWITCH ON.
    """
    for name, (mask, value) in zip(STATES, _DECODE, strict=True):
        if statusword & mask == value:
            return name
    return "FAULT" if statusword & 0x0008 else "NOT READY TO SWITCH ON"


def statusword_of(state: str) -> int:
    """The statusword a drive reports in ``state``."""
    return _REPORT[STATES.index(state)]


def next_state(state: str, controlword: int, previous: int) -> str:
    """The drive's transition on a new ``controlword`` (``previous``: the one before it, for the fault reset's edge).

    CiA 402's transitions 2-12 and 15: shutdown (``xxxx x110``), switch on (``0111``), enable operation (``1111``),
    disable voltage (``xx0x``), quick stop (``x01x``), disable operation (``0111`` when enabled), fault reset
    (bit 7 rising) from FAULT only. NOT READY TO SWITCH ON moves on by itself, FAULT REACTION ACTIVE ends in FAULT;
    a quick stop (option code 2) does not return to OPERATION ENABLED: the drive completes it to SWITCH ON DISABLED.
    """
    if state == "FAULT":
        rising = bool(controlword & FAULT_RESET) and not previous & FAULT_RESET
        return "SWITCH ON DISABLED" if rising else "FAULT"
    if state == "FAULT REACTION ACTIVE":
        return "FAULT"
    if state == "NOT READY TO SWITCH ON":
        return "SWITCH ON DISABLED"
    if controlword & FAULT_RESET:
        return state  # a fault reset outside FAULT does nothing
    if not controlword & 0x02:  # disable voltage
        return "SWITCH ON DISABLED"
    if not controlword & 0x04:  # quick stop
        return "QUICK STOP ACTIVE" if state == "OPERATION ENABLED" else \
            ("QUICK STOP ACTIVE" if state == "QUICK STOP ACTIVE" else "SWITCH ON DISABLED")
    low = controlword & 0x0F
    if low in (0x06, 0x0E):  # shutdown
        return "READY TO SWITCH ON" if state in ("SWITCH ON DISABLED", "READY TO SWITCH ON", "SWITCHED ON",
                                                 "OPERATION ENABLED") else state
    if low == 0x07:  # switch on, or disable operation
        return "SWITCHED ON" if state in ("READY TO SWITCH ON", "SWITCHED ON", "OPERATION ENABLED") else state
    if low == 0x0F:  # enable operation (from SWITCHED ON; not back from a quick stop: option code 2, no transition 16)
        if state in ("SWITCHED ON", "OPERATION ENABLED"):
            return "OPERATION ENABLED"
        return "SWITCHED ON" if state == "READY TO SWITCH ON" else state
    return state


def controlword_towards(state: str, previous: int) -> int:
    """The host's next controlword to bring a drive in ``state`` to OPERATION ENABLED (``previous``: its last one).

    In FAULT the reset needs a rising edge of bit 7: 0x0000 first if the last controlword had it set, then 0x0080.
    """
    if state == "FAULT":
        return 0x0000 if previous & FAULT_RESET else FAULT_RESET
    return {"SWITCH ON DISABLED": 0x0006, "READY TO SWITCH ON": 0x0007, "SWITCHED ON": 0x000F,
            "OPERATION ENABLED": 0x000F, "QUICK STOP ACTIVE": 0x0000}.get(state, 0x0000)


def torque_to_permille(torque: ArrayLike, rated: ArrayLike) -> NDArray[np.int64]:
    """Torques [N m] as target-torque values: per mille of ``rated`` [N m], rounded, within INT16.

    Raises
    ------
    InputError
        A torque or a rated torque that is not finite, or a rated torque that is not positive.
    """
    tau = np.asarray(torque, dtype=float)
    r = np.asarray(rated, dtype=float)
    if not (np.all(np.isfinite(tau)) and np.all(np.isfinite(r)) and np.all(r > 0)):
        raise InputError(f"torque_to_permille: expected finite torques [N m] and positive rated torques, got "
                         f"{tau.tolist()} and {r.tolist()}")
    return np.clip(np.rint(1000.0 * tau / r), -32768, 32767).astype(np.int64)


def permille_to_torque(permille: ArrayLike, rated: ArrayLike) -> NDArray[np.float64]:
    """Target- or actual-torque values (per mille of ``rated`` [N m]) as torques [N m]."""
    return np.asarray(permille, dtype=float) * np.asarray(rated, dtype=float) / 1000.0


def _var(name: str, index: int, subindex: int, data_type: int, access: str, default: int | None = None
         ) -> od.ODVariable:
    v = od.ODVariable(name, index, subindex)
    v.data_type, v.access_type = data_type, access
    if default is not None:
        v.default = default
    return v


def _pdo_objects(dictionary: od.ObjectDictionary, comm: int, cob_id: int, mapping_index: int,
                 mapping: tuple[tuple[int, int, int], ...], name: str) -> None:
    rec = od.ODRecord(f"{name} communication parameter", comm)
    rec.add_member(_var("Highest sub-index supported", comm, 0, od.UNSIGNED8, "const", 2))
    rec.add_member(_var("COB-ID", comm, 1, od.UNSIGNED32, "rw", cob_id))
    rec.add_member(_var("Transmission type", comm, 2, od.UNSIGNED8, "rw", 1))  # synchronous, every SYNC
    dictionary.add_object(rec)
    rec = od.ODRecord(f"{name} mapping parameter", mapping_index)
    rec.add_member(_var("Number of mapped objects", mapping_index, 0, od.UNSIGNED8, "rw", len(mapping)))
    for k in range(1, 9):
        entry = mapping[k - 1] if k <= len(mapping) else (0, 0, 0)
        rec.add_member(_var(f"Mapped object {k}", mapping_index, k, od.UNSIGNED32, "rw",
                            (entry[0] << 16) | (entry[1] << 8) | entry[2]))
    dictionary.add_object(rec)


def drive_dictionary(node_id: int, rated_torque: float, heartbeat_ms: int = 100,
                     cycle_period: float = 1e-3) -> od.ObjectDictionary:
    """The object dictionary of one nHH drive (node ``node_id``, 1-127), its defaults as a drive ships.

    ``rated_torque`` [N m] (0x6076, stored in mN m), ``heartbeat_ms`` (0x1017), ``cycle_period`` [s] (0x1006, in
    us). The PDOs default to the mapping the host writes anyway (:data:`RPDO1_MAP`, :data:`TPDO1_MAP`).

    Raises
    ------
    InputError
        A node id outside 1-127, a rated torque or period that is not positive, a heartbeat outside 1-65535 ms.
    """
    if isinstance(node_id, bool) or not isinstance(node_id, int) or not 1 <= node_id <= 127:
        raise InputError(f"node_id: expected an integer in 1-127, got {node_id!r}")
    if not (isinstance(rated_torque, (int, float)) and math.isfinite(rated_torque) and rated_torque > 0):
        raise InputError(f"rated_torque: expected a positive torque [N m], got {rated_torque!r}")
    if isinstance(heartbeat_ms, bool) or not isinstance(heartbeat_ms, int) or not 1 <= heartbeat_ms <= 65535:
        raise InputError(f"heartbeat_ms: expected an integer in 1-65535 [ms], got {heartbeat_ms!r}")
    if not (isinstance(cycle_period, (int, float)) and math.isfinite(cycle_period) and cycle_period > 0):
        raise InputError(f"cycle_period: expected a positive period [s], got {cycle_period!r}")
    d = od.ObjectDictionary()
    d.node_id = node_id
    d.add_object(_var("Device type", 0x1000, 0, od.UNSIGNED32, "ro", 0x00020192))  # CiA 402, servo drive
    d.add_object(_var("Error register", 0x1001, 0, od.UNSIGNED8, "ro", 0))
    d.add_object(_var("COB-ID SYNC", 0x1005, 0, od.UNSIGNED32, "rw", 0x80))
    d.add_object(_var("Communication cycle period", 0x1006, 0, od.UNSIGNED32, "rw", round(cycle_period * 1e6)))
    d.add_object(_var("Producer heartbeat time", 0x1017, 0, od.UNSIGNED16, "rw", heartbeat_ms))
    consumer = od.ODArray("Consumer heartbeat time", 0x1016)
    consumer.add_member(_var("Highest sub-index supported", 0x1016, 0, od.UNSIGNED8, "const", 1))
    consumer.add_member(_var("Consumer heartbeat time 1", 0x1016, 1, od.UNSIGNED32, "rw", 0))  # node << 16 | ms
    d.add_object(consumer)
    d.add_object(_var("Abort connection option code", ABORT_CONNECTION, 0, od.INTEGER16, "rw", 0))
    _pdo_objects(d, 0x1400, 0x200 + node_id, 0x1600, RPDO1_MAP, "RPDO1")
    _pdo_objects(d, 0x1800, 0x180 + node_id, 0x1A00, TPDO1_MAP, "TPDO1")
    d.add_object(_var("Error code", ERROR_CODE, 0, od.UNSIGNED16, "ro", 0))
    d.add_object(_var("Controlword", CONTROLWORD, 0, od.UNSIGNED16, "rw", 0))
    d.add_object(_var("Statusword", STATUSWORD, 0, od.UNSIGNED16, "ro", 0))
    d.add_object(_var("Modes of operation", MODES_OF_OPERATION, 0, od.INTEGER8, "rw", 0))
    d.add_object(_var("Modes of operation display", MODES_OF_OPERATION_DISPLAY, 0, od.INTEGER8, "ro", 0))
    d.add_object(_var("Position actual value", POSITION_ACTUAL, 0, od.INTEGER32, "ro", 0))
    d.add_object(_var("Velocity actual value", VELOCITY_ACTUAL, 0, od.INTEGER32, "ro", 0))
    d.add_object(_var("Target torque", TARGET_TORQUE, 0, od.INTEGER16, "rw", 0))
    d.add_object(_var("Max torque", MAX_TORQUE, 0, od.UNSIGNED16, "rw", 1000))
    d.add_object(_var("Motor rated torque", RATED_TORQUE, 0, od.UNSIGNED32, "rw", round(rated_torque * 1000)))
    d.add_object(_var("Torque actual value", TORQUE_ACTUAL, 0, od.INTEGER16, "ro", 0))
    return d
