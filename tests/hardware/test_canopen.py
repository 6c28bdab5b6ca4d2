"""The haptic loop over CANopen (CiA 402 drives, cyclic synchronous torque) on python-can's virtual bus.

The drives are simulated (:class:`SimulatedDrives`, canopen local nodes whose motor shafts are the twin's); the
host is :class:`CanopenDriver`. A reference :class:`SimulatedDevice` fed the same quantised torques, without any
bus, must give exactly the same readings, statuses and torques; each fault over the bus must stop the motors in
the cycle it is seen, as a named event.
"""

import math
import uuid

import can
import numpy as np
import pytest

import nhh_pin
from nhh_pin.control import ConstantWrench, HapticLoop, SafetySettings, Spring
from nhh_pin.hardware import DeployedLoop, Hand, MotorDrive, SimulatedDevice, SimulatedIMU
from nhh_pin.hardware.canopen_driver import CanopenDriver, CanopenSettings, DriveBringUpError
from nhh_pin.hardware.cia402 import (
    STATES,
    controlword_towards,
    next_state,
    permille_to_torque,
    state_of,
    statusword_of,
    torque_to_permille,
)
from nhh_pin.hardware.recording import SessionRecorder, read_session, replay_session
from nhh_pin.hardware.simulated_drives import FaultyVirtualBus, SimulatedDrives, permille_currents
from nhh_pin.hardware.twin_errors import TwinErrors


class Bus:
    """Simulated drives and the host on one virtual channel; closed at the end of the test."""

    def __init__(self, sim, **settings):
        self.channel = channel = f"nhh-{uuid.uuid4().hex}"
        self.host = None
        self.drives = SimulatedDrives(sim, can.Bus(interface="virtual", channel=channel))
        self.bus = FaultyVirtualBus(channel)
        # wall clock, and ended by the answers: the plant takes ~1 ms a step, but its first compiles (seconds, cold)
        settings.setdefault("pdo_timeout", 60.0)
        self.host = CanopenDriver(self.bus, settings=CanopenSettings(**settings), imu=lambda: self.drives.imu_sample)

    def close(self):
        try:
            if self.host is not None:
                self.host.shutdown()  # never raises
        finally:
            self.drives.close()


@pytest.fixture
def buses():
    made = []

    def make(sim, **settings):
        b = Bus(sim, **settings)
        made.append(b)
        return b

    yield make
    errors = []
    for b in made:
        try:
            b.close()
        except Exception as exc:  # noqa: BLE001 - close every bus, then report
            errors.append(exc)
    assert not errors, errors


# ---------------------------------------------------------------------------------------------- the profile
def test_the_state_machine_goes_up_as_the_host_drives_it_and_a_fault_needs_a_rising_reset():
    for start in STATES[:5]:
        state, cw = start, 0
        for _ in range(6):
            nxt = controlword_towards(state, cw)
            state, cw = next_state(state, nxt, cw), nxt
        assert state == "OPERATION ENABLED", start
    assert next_state("FAULT", 0x0080, 0x0080) == "FAULT"  # no edge: stays
    assert next_state("FAULT", 0x0080, 0x0000) == "SWITCH ON DISABLED"
    state, cw = "FAULT", 0x0080  # the host's last controlword had the bit: it clears it first
    for _ in range(8):
        nxt = controlword_towards(state, cw)
        state, cw = next_state(state, nxt, cw), nxt
    assert state == "OPERATION ENABLED"
    assert next_state("OPERATION ENABLED", 0x0002, 0x000F) == "QUICK STOP ACTIVE"
    assert next_state("OPERATION ENABLED", 0x0000, 0x000F) == "SWITCH ON DISABLED"
    assert next_state("OPERATION ENABLED", 0x0007, 0x000F) == "SWITCHED ON"  # disable operation


def test_statuswords_round_trip_and_decode_as_cia_402_tabulates():
    for state in STATES:
        assert state_of(statusword_of(state)) == state
    # CiA 402's table, with unrelated bits (warning, remote, target reached) set
    assert state_of(0x0637) == "OPERATION ENABLED" and state_of(0x0250) == "SWITCH ON DISABLED"
    assert state_of(0x0008) == "FAULT" and state_of(0x0231) == "READY TO SWITCH ON"


def test_per_mille_conversions():
    rated = np.array([0.8, 0.8, 0.8, 1.6])
    pm = torque_to_permille([0.4, -0.0004, 0.00041, 100.0], rated)
    assert pm.tolist() == [500, 0, 1, 32767]  # rounded; INT16 at most
    np.testing.assert_allclose(permille_to_torque(pm[:3], rated[:3]), [0.4, 0.0, 0.0008])
    with pytest.raises(nhh_pin.InputError, match="finite"):
        torque_to_permille([math.nan, 0, 0, 0], rated)
    with pytest.raises(nhh_pin.InputError, match="positive rated"):
        torque_to_permille(np.zeros(4), [0.8, 0.8, 0.0, 0.8])


# ---------------------------------------------------------------------------------------------- bring-up
def test_bring_up_configures_every_drive_and_enables_it(device, buses):
    b = buses(SimulatedDevice(device, device.home()), heartbeat_ms=20)
    syncs = b.host.bring_up()
    assert b.host.states == ("OPERATION ENABLED",) * 4 and 1 <= syncs <= 5
    for d in b.drives.drives:
        sdo = d.node.sdo
        assert sdo[0x6060].raw == 10 and sdo[0x1017].raw == 20 and sdo[0x1006].raw == 1000
        assert [sdo[0x1600][k].raw for k in range(3)] == [2, 0x60400010, 0x60710010]
        assert [sdo[0x1A00][k].raw for k in range(3)] == [2, 0x60410010, 0x60640020]
        assert sdo[0x1800][1].raw == 0x180 + d.node.id and sdo[0x1400][2].raw == 1
    np.testing.assert_allclose(b.host.rated, 0.8)


def test_a_drive_that_is_not_cia_402_is_refused(device, buses):
    b = buses(SimulatedDevice(device, device.home()))
    b.drives.drives[2].node.data_store.setdefault(0x1000, {})[0] = (0x00000191).to_bytes(4, "little")
    with pytest.raises(DriveBringUpError, match="node 3: device type 0x00000191"):
        b.host.bring_up()


def test_settings_are_checked():
    with pytest.raises(nhh_pin.InputError, match="node_ids"):
        CanopenSettings(node_ids=(1, 2, 2, 3))
    with pytest.raises(nhh_pin.InputError, match="pdo_timeout"):
        CanopenSettings(pdo_timeout=-1.0)
    with pytest.raises(nhh_pin.InputError, match="heartbeat_ms"):
        CanopenSettings(heartbeat_ms=0)


# ---------------------------------------------------------------------------------------------- end to end
def _hand(device, q0, seed):
    p0 = device.pose(q0).placement.translation.copy()
    rng = np.random.default_rng(seed)
    d = rng.normal(size=3)
    d *= 0.02 / np.linalg.norm(d)
    return Hand(lambda t: p0 + d * math.sin(2 * math.pi * 1.5 * t), stiffness=3000.0, damping=30.0)  # a firm hand


class Recorder:
    """A driver that passes everything through and keeps the last reading."""

    def __init__(self, driver):
        self.driver, self.last = driver, None

    def read(self):
        self.last = self.driver.read()
        return self.last

    def write(self, currents):
        self.driver.write(currents)


@pytest.mark.parametrize("seed", [0, 3])
def test_the_loop_over_the_bus_equals_the_plant_fed_the_same_quantised_torques(device, buses, seed):
    """The realistic twin, a hand moving the handle against a spring: readings, stamps, statuses, torques and
    events cycle for cycle equal to a SimulatedDevice driven directly with the same per-mille targets."""
    q0 = device.ik(0.4, 0.2, 0.1, 0.26)
    target = device.pose(q0).placement.translation + [0.01, 0.0, 0.0]

    def plant():
        # a Device of its own: the drives' plant runs on the bus's listener thread, while this thread runs the
        # reference (Pinocchio's data are not to be shared between threads)
        own = nhh_pin.Device(device.design)
        return SimulatedDevice(own, q0, errors=TwinErrors(), seed=seed, imu=SimulatedIMU(seed=seed),
                               hand=_hand(own, q0, seed))

    def loop():
        lp = HapticLoop(device, Spring(target_position=target, stiffness=150.0, damping=1.0),
                        SafetySettings(ramp_time=0.02))
        lp.start(q0)
        return lp

    sim = plant()
    b = buses(sim)
    n_bring = b.host.bring_up()
    can_loop = DeployedLoop(loop(), sim.encoders, sim.drive)
    # the reference: the same plant, the drives' semantics (the plant advances at each SYNC after the first, with
    # the currents of the targets sent before it), no bus
    ref = plant()
    ref_loop = loop()
    assert b.host.syncs == n_bring
    ref.read()
    for _ in range(n_bring - 1):
        ref.write(np.zeros(4))
        ref.read()
    pending = np.zeros(4)
    seen = Recorder(b.host)
    for k in range(400):
        tau_can = can_loop.cycle(seen)
        ref.write(pending)
        r = ref.read()
        tau_ref = ref_loop.step(ref.encoders.to_joint(r.counts), r.t, r.imu)
        pending = permille_currents(b.host.permille(ref.drive.currents(tau_ref)), b.host.rated, ref.drive)
        got = seen.last
        assert got.t == r.t and np.array_equal(got.counts, r.counts) and got.drive is None, k
        np.testing.assert_array_equal(tau_can, tau_ref)
        assert can_loop.loop.status == ref_loop.status, k
    assert dict(can_loop.loop.cycles) == dict(ref_loop.cycles)
    assert list(can_loop.loop.events) == list(ref_loop.events)
    assert np.abs(sim.q - q0).max() > 1e-3  # the hand moved the handle: the comparison is not of a still plant
    # mostly normal cycles (the twin's friction can hold the shaft against the spring: a frozen-encoder spell)
    assert can_loop.loop.cycles["normal"] > 250 and max(abs(pending)) > 0.0, dict(can_loop.loop.cycles)
    # 4 RPDO1s and a SYNC a cycle, and the host's heartbeat every 100 ms
    assert b.host.syncs == n_bring + 401 and b.host.frames_sent == 5 * b.host.syncs + b.host.syncs // 100


# ---------------------------------------------------------------------------------------------- faults
def _running(device, buses, **settings):
    q0 = device.ik(0.4, 0.2, 0.1, 0.26)
    sim = SimulatedDevice(device, q0, hand=_hand(device, q0, 1))
    b = buses(sim, **settings)
    b.host.bring_up()
    target = device.pose(q0).placement.translation + [0.02, 0.0, 0.0]
    loop = HapticLoop(device, Spring(target_position=target, stiffness=200.0, damping=0.0),
                      SafetySettings(ramp_time=0.01))
    loop.start(q0)
    dep = DeployedLoop(loop, sim.encoders, sim.drive)
    for _ in range(60):
        dep.cycle(b.host)
    assert loop.status in ("exact", "qp") and np.abs(loop.command).max() > 0.05, loop.status
    return b, dep, loop


def _targets(b):
    return b.host.targets.tolist()


def _recovers(b, dep, loop, cycles=60):
    for _ in range(cycles):
        dep.cycle(b.host)
    assert loop.fault is None and loop.status in ("exact", "qp"), (loop.status, loop.fault)


@pytest.mark.parametrize("kind", ["drive_fault", "heartbeat_lost", "pdo_missing", "pdo_late", "malformed_frame",
                                  "bus_error"])
def test_each_fault_over_the_bus_stops_the_motors_in_the_cycle_it_is_seen(device, buses, kind):
    b, dep, loop = _running(device, buses, heartbeat_ms=10)
    if kind in ("pdo_missing", "pdo_late"):  # a short wait for the answers, once the plant is warm
        b.host.settings = CanopenSettings(heartbeat_ms=10, pdo_timeout=0.3)
    if kind == "drive_fault":
        b.drives.fault(2, 0x2310)
    elif kind == "heartbeat_lost":
        b.drives.silence(3)
    elif kind == "pdo_missing":
        b.drives.skip(1, 1)
    elif kind == "pdo_late":
        b.drives.delay(4)
    elif kind == "malformed_frame":
        b.drives.malform(2)
    else:
        b.bus.bus_off = True
    expected = "pdo_missing" if kind == "pdo_late" else kind
    for _ in range(40):
        tau = dep.cycle(b.host)
        if loop.watchdog.counts[expected]:
            break
    else:
        pytest.fail(f"no {expected} fault in 40 cycles; events {list(loop.events)}")
    assert loop.fault.kind == expected and loop.status == "fault"
    np.testing.assert_array_equal(tau, np.zeros(4))  # zero torque in the cycle the fault is seen
    np.testing.assert_array_equal(loop.command, np.zeros(4))
    if kind != "bus_error":
        assert _targets(b) == [0, 0, 0, 0]  # and the drives were sent zero targets
    message = loop.fault.message
    assert {"drive_fault": "node 2 in FAULT (error 0x2310)", "heartbeat_lost": "no heartbeat from node(s) [3]",
            "pdo_missing": "no TPDO1 from node(s) [1]", "pdo_late": "no TPDO1 from node(s) [4]",
            "malformed_frame": "node 2: TPDO1 of 5 bytes", "bus_error": "bus-off"}[kind] in message, message
    if kind == "pdo_late":  # the held answer arrives with the next SYNC's: named late within two cycles
        seen, said = Recorder(b.host), []
        for _ in range(2):
            dep.cycle(seen)
            said.append(None if seen.last.drive is None else seen.last.drive.message)
        assert any(m and "late TPDO1 from node(s) [4]" in m for m in said), said
    # recovery
    if kind == "drive_fault":
        for _ in range(5):
            dep.cycle(b.host)
        assert loop.fault.kind == "drive_fault" and b.host.states[1] == "FAULT"  # latched until reset
        b.host.fault_reset()
    elif kind == "heartbeat_lost":  # a drive lost latches, as a fault does: heard again, then reset
        b.drives.unsilence(3)
        for _ in range(5):
            dep.cycle(b.host)
        assert loop.fault.kind in ("heartbeat_lost", "drive_fault") and _targets(b) == [0, 0, 0, 0]  # latched
        b.host.fault_reset()
    elif kind == "bus_error":
        b.bus.bus_off = False
    _recovers(b, dep, loop)
    assert loop.tracker.status == "tracking"


def test_a_drive_fault_that_loses_the_pose_is_recovered_by_a_fault_reset_and_homing(device, buses, tmp_path):
    """A drive faults while the hand drags the handle 4 cm away: the loop uses no reading while faulted, so after the
    fault reset the readings are far from the tracked pose, the pose is lost (no IMU), and the fixture's homing
    (the handle in its fixture at the mechanical home) brings the loop back. The session, recorded, replays bit
    for bit: the homing's calls and its new encoder calibration included."""
    home = device.home()
    p_home = device.pose(home).placement.translation.copy()
    sim = SimulatedDevice(device, home)
    b = buses(sim)
    b.host.bring_up()
    loop = HapticLoop(device, ConstantWrench(np.zeros(6)))
    loop.start(home)
    dep = DeployedLoop(loop, sim.encoders, sim.drive)
    recorder = SessionRecorder(tmp_path / "rehomed.mcap")
    recorder.attach(loop, dep)
    away = p_home + np.array([0.04, 0.0, 0.0])
    sim.hand = Hand(lambda t: away, stiffness=400.0, damping=10.0, tremor=0.0)
    b.drives.fault(1, 0x3210)  # DC link overvoltage
    for _ in range(300):
        dep.cycle(b.host)
    assert loop.fault.kind == "drive_fault" and "error 0x3210" in loop.fault.message
    assert np.linalg.norm(device.pose(sim.q).placement.translation - p_home) > 0.02  # the handle was dragged away
    b.host.fault_reset()
    for _ in range(100):
        dep.cycle(b.host)
    assert loop.watchdog.counts["pose_lost"] >= 1 and loop.tracker.status == "unhomed"
    np.testing.assert_array_equal(loop.command, np.zeros(4))  # unhomed: nothing rendered, no gravity guessed
    # homing: the handle put in its fixture at the mechanical home
    sim.hand = None
    sim.q, sim.v = home.copy(), np.zeros_like(sim.v)
    sim.held_until = sim.t + 1.0
    dep.home(b.host, samples=50)
    assert loop.tracker.status == "tracking" and np.abs(loop.q - home).max() < 1e-3
    _recovers(b, dep, loop, cycles=30)
    recorder.close()
    session = read_session(tmp_path / "rehomed.mcap")
    methods = [c["method"] for c in session.calls]
    assert methods[-2:] == ["reset", "start"] and set(methods[:-2]) <= {"ramp_down"}
    assert session.calls[-1]["cycle"] == 400
    assert session.calls[-1]["encoders"]["home_counts"] == list(dep.encoders.home_counts)
    assert recorder.events == [] and replay_session(tmp_path / "rehomed.mcap").reproduced


def test_a_drive_that_refuses_its_rpdo_is_a_drive_fault_and_every_drive_is_shut_down(device, buses):
    """Node 2's RPDO mapping no longer matches the host's frame: it signals EMCY 0x8210 (length error) and would
    keep its last target; the host latches, zero targets to all, until fault_reset()."""
    b, dep, loop = _running(device, buses)
    b.host.settings = CanopenSettings(pdo_timeout=0.05)  # the stopped drive answers no more
    b.drives.drives[1].node.sdo[0x1600][0].raw = 1  # one object mapped: the 4-byte RPDO1 is refused
    for _ in range(3):
        tau = dep.cycle(b.host)
    assert loop.fault.kind == "drive_fault" and "error 0x8210" in loop.fault.message, loop.fault
    np.testing.assert_array_equal(tau, np.zeros(4))
    for _ in range(5):
        dep.cycle(b.host)
    assert _targets(b) == [0, 0, 0, 0] and all(s != "OPERATION ENABLED" for s in b.host.states)
    refusing = b.drives.drives[1]  # the drive itself: stopped (NMT), faulted, no torque
    assert refusing.state == "FAULT" and refusing.value(0x6077) == 0
    b.host.fault_reset()  # it still refuses its RPDO: the walk gives up, latched again
    for _ in range(60):
        dep.cycle(b.host)
    assert loop.fault is not None and refusing.value(0x6077) == 0 and _targets(b) == [0, 0, 0, 0]


def test_the_drives_watch_the_host_and_fault_when_its_heartbeat_stops(device, buses, monkeypatch):
    """Bring-up sets each drive's heartbeat consumer (0x1016) on the host and its abort connection option (0x6007 =
    1: fault): a host that stops its heartbeat (crashed while SYNCs still go out) has the drives fault themselves."""
    from nhh_pin.hardware import canopen_driver

    b, dep, loop = _running(device, buses, heartbeat_ms=10)
    for d in b.drives.drives:
        assert d.value(0x1016, 1) == (0x7F << 16) | 25 and d.value(0x6007) == 1
    monkeypatch.setattr(canopen_driver, "HOST_NODE_ID", 0x7E)  # the drives no longer hear the host's heartbeat
    for _ in range(60):
        dep.cycle(b.host)
    assert all(st == "FAULT" for st in b.host.states) and loop.fault.kind == "drive_fault"
    assert "error 0x8130" in loop.fault.message  # heartbeat error


def test_a_drive_that_leaves_operation_enabled_by_itself_is_not_re_enabled_without_a_reset(device, buses):
    b, dep, loop = _running(device, buses)
    b.drives.drives[2].state = "SWITCH ON DISABLED"  # its own input, a power stage it turned off
    for _ in range(20):
        dep.cycle(b.host)
    assert b.host.states[2] != "OPERATION ENABLED" and loop.fault.kind == "drive_fault"
    assert _targets(b) == [0, 0, 0, 0]
    b.host.fault_reset()
    _recovers(b, dep, loop)


def test_bring_up_resets_a_drive_found_in_fault(device, buses):
    b = buses(SimulatedDevice(device, device.home()))
    b.drives.fault(3, 0x5530)
    assert b.host.bring_up() >= 3 and b.host.states == ("OPERATION ENABLED",) * 4


def test_homing_refuses_counts_that_came_with_a_drive_fault(device, buses):
    b, dep, loop = _running(device, buses, heartbeat_ms=10)
    b.host.settings = CanopenSettings(heartbeat_ms=10, pdo_timeout=0.2)
    b.drives.skip(2, 1000)  # node 2 stops answering: its counts would be stale
    with pytest.raises(nhh_pin.HomingError, match="pdo_missing"):
        dep.home(b.host, samples=20)


def test_the_host_clips_currents_and_refuses_what_is_not_four_numbers(device, buses):
    b, dep, loop = _running(device, buses)
    np.testing.assert_array_equal(b.host.permille([1000.0, -1000.0, 9.0, 0.0]), [1000, -1000, 1000, 0])
    # rounded towards zero, never beyond the current limit's per mille of the rated torque
    b.host.drive = MotorDrive(torque_constant=(0.1,) * 4, current_limit=(8.0049,) * 4)
    np.testing.assert_array_equal(b.host.permille([9.0, -9.0, 0.00399, 0.0]), [1000, -1000, 0, 0])
    b.host.rated = np.full(4, 0.4)
    np.testing.assert_array_equal(b.host.permille([8.0, -8.0, 1.9999, 0.0]), [1000, -1000, 499, 0])
    with pytest.raises(nhh_pin.InputError, match="shape"):
        b.host.write(np.zeros((2, 2)))
    with pytest.raises(nhh_pin.InputError, match="4 numbers"):
        b.host.write("abcd")


def test_a_statusword_of_no_state_with_its_fault_bit_is_a_fault():
    for sw in (0x0048, 0x004F, 0x0068, 0xFFFF):
        assert state_of(sw) == "FAULT", hex(sw)
    assert next_state("QUICK STOP ACTIVE", 0x000F, 0x0002) == "QUICK STOP ACTIVE"  # no transition 16


def test_a_sync_that_was_not_sent_does_not_move_the_clock(device, buses):
    b, dep, loop = _running(device, buses)
    t0, n0 = b.host.t, b.host.syncs
    b.bus.bus_off = True
    for _ in range(5):
        dep.cycle(b.host)
    assert b.host.t == t0 and b.host.syncs == n0 and loop.fault.kind == "bus_error"
    b.bus.bus_off = False
    _recovers(b, dep, loop)


def test_an_error_frame_saying_bus_off_is_a_bus_error_and_other_classes_are_counted(device, buses):
    """SocketCAN reports the controller's errors as error frames (canopen drops them): bus-off is a bus error in the
    next reading, with zero torque; a controller warning is counted and is not a fault."""
    b, dep, loop = _running(device, buses)
    controller = can.Bus(interface="virtual", channel=b.channel)
    try:
        controller.send(can.Message(is_error_frame=True, arbitration_id=0x004, data=[0, 0x04, 0, 0, 0, 0, 0, 0],
                                    is_extended_id=True))
        for _ in range(3):
            dep.cycle(b.host)
        assert b.host.error_frames == {"controller": 1} and loop.fault is None
        controller.send(can.Message(is_error_frame=True, arbitration_id=0x040 | 0x004, is_extended_id=True))
        for _ in range(2):  # seen in the next reading, or the one after if the drives' answers came in first
            tau = dep.cycle(b.host)
            if loop.fault is not None:
                break
        assert loop.fault.kind == "bus_error" and "bus-off" in loop.fault.message
        np.testing.assert_array_equal(tau, np.zeros(4))
        assert b.host.error_frames == {"controller": 2, "bus_off": 1}
        controller.send(can.Message(is_error_frame=True, arbitration_id=0x200, is_extended_id=True))
        for _ in range(2):
            dep.cycle(b.host)
        assert b.host.error_frames["error_counter"] == 1
    finally:
        controller.shutdown()
    # another interface's error frame (PCAN puts its own codes in the identifier): counted, never read as bus-off
    from nhh_pin.hardware.canopen_driver import _ErrorFrames, _socketcan_classes

    class PcanBus:  # stands for python-can's PCAN interface
        pass

    wrapped = can.ThreadSafeBus(interface="virtual", channel=b.channel)
    try:
        assert _socketcan_classes(b.bus) and _socketcan_classes(wrapped) and not _socketcan_classes(PcanBus())
    finally:
        wrapped.shutdown()
    seen = loop.watchdog.counts["bus_error"]
    _ErrorFrames(b.host, socketcan=False).on_message_received(
        can.Message(is_error_frame=True, arbitration_id=0x040, is_extended_id=True))
    assert b.host.error_frames["error_frame"] == 1
    for _ in range(3):
        dep.cycle(b.host)
    assert loop.watchdog.counts["bus_error"] == seen  # (not read as bus-off)
    _recovers(b, dep, loop)  # the controller came back (error-active again): the loop goes on


def test_a_drive_that_is_lost_is_named_lost_and_latches(device, buses):
    """No TPDO and no heartbeat: after the heartbeat's time it is heartbeat_lost (latched), not an endless
    pdo_missing; and no write goes out with torque while a reading is faulted."""
    b, dep, loop = _running(device, buses, heartbeat_ms=10)
    b.host.settings = CanopenSettings(heartbeat_ms=10, pdo_timeout=0.05)
    b.drives.silence(3)
    b.drives.skip(3, 10**6)
    kinds = set()
    for _ in range(60):
        r = b.host.read()
        kinds.add(None if r.drive is None else r.drive.kind)
        b.host.write(np.full(4, 3.0))  # a caller that ignores the fault: the driver gates it
        assert _targets(b) == [0, 0, 0, 0]
    assert "heartbeat_lost" in kinds
    b.drives.unsilence(3)
    b.drives.skip(3, 0)
    for _ in range(10):
        b.host.read()
        b.host.write(np.full(4, 3.0))
    assert _targets(b) == [0, 0, 0, 0]  # latched until fault_reset()


def test_a_fault_that_comes_up_during_the_reset_walk_latches_again(device, buses):
    b, dep, loop = _running(device, buses)
    b.drives.fault(2)
    for _ in range(5):
        dep.cycle(b.host)
    b.host.fault_reset()
    for _ in range(8):
        dep.cycle(b.host)
    b.drives.drives[0].state = "FAULT"  # a new fault, no EMCY
    for _ in range(20):
        b.host.read()
        b.host.write(np.full(4, 3.0))
    assert b.host.states[0] == "FAULT" and _targets(b) == [0, 0, 0, 0]


def test_settings_refuse_a_watchdog_that_would_be_off_or_truncated():
    with pytest.raises(nhh_pin.InputError, match="heartbeat_timeout"):
        CanopenSettings(heartbeat_ms=1, heartbeat_timeout=0.4)
    with pytest.raises(nhh_pin.InputError, match="heartbeat_timeout"):
        CanopenSettings(heartbeat_ms=40000, heartbeat_timeout=2.0)
    with pytest.raises(nhh_pin.InputError, match="host's own"):
        CanopenSettings(node_ids=(1, 2, 3, 127))
