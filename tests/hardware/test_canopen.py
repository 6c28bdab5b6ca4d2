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
from nhh_pin.hardware import DeployedLoop, Hand, SimulatedDevice, SimulatedIMU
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
from nhh_pin.hardware.simulated_drives import FaultyVirtualBus, SimulatedDrives, permille_currents
from nhh_pin.hardware.twin_errors import TwinErrors


class Bus:
    """Simulated drives and the host on one virtual channel; closed at the end of the test."""

    def __init__(self, sim, **settings):
        channel = f"nhh-{uuid.uuid4().hex}"
        self.drives = SimulatedDrives(sim, can.Bus(interface="virtual", channel=channel))
        self.bus = FaultyVirtualBus(channel)
        settings.setdefault("pdo_timeout", 5.0)  # wall clock: the simulated plant takes ~1 ms a step
        self.host = CanopenDriver(self.bus, settings=CanopenSettings(**settings), imu=lambda: self.drives.imu_sample)

    def close(self):
        self.host.network.disconnect()
        self.drives.close()


@pytest.fixture
def buses():
    made = []

    def make(sim, **settings):
        b = Bus(sim, **settings)
        made.append(b)
        return b

    yield make
    for b in made:
        b.close()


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
    assert b.host.syncs == n_bring + 401 and b.host.frames_sent == 5 * b.host.syncs  # 4 RPDO1s and a SYNC a cycle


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
    b, dep, loop = _running(device, buses, heartbeat_ms=10, pdo_timeout=5.0 if kind != "pdo_missing" else 0.3)
    if kind == "drive_fault":
        b.drives.fault(2, 0x2310)
    elif kind == "heartbeat_lost":
        b.drives.silence(3)
    elif kind == "pdo_missing":
        b.drives.skip(1, 1)
    elif kind == "pdo_late":
        b.host.settings = CanopenSettings(heartbeat_ms=10, pdo_timeout=0.3)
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
            "pdo_missing": "no TPDO1 from node(s) [1]", "pdo_late": "node(s) [4]",
            "malformed_frame": "node 2: TPDO1 of 5 bytes", "bus_error": "bus-off"}[kind] in message, message
    # recovery
    if kind == "drive_fault":
        for _ in range(5):
            dep.cycle(b.host)
        assert loop.fault.kind == "drive_fault" and b.host.states[1] == "FAULT"  # latched until reset
        b.host.fault_reset()
    elif kind == "heartbeat_lost":
        b.drives.unsilence(3)
    elif kind == "bus_error":
        b.bus.bus_off = False
    _recovers(b, dep, loop)
    assert loop.tracker.status == "tracking"


def test_a_drive_fault_that_loses_the_pose_is_recovered_by_a_fault_reset_and_homing(device, buses):
    """A drive faults while the hand drags the handle 4 cm away: the loop uses no reading while faulted, so after the
    fault reset the readings are far from the tracked pose, the pose is lost (no IMU), and the fixture's homing
    (the handle in its fixture at the mechanical home) brings the loop back."""
    home = device.home()
    p_home = device.pose(home).placement.translation.copy()
    sim = SimulatedDevice(device, home)
    b = buses(sim)
    b.host.bring_up()
    loop = HapticLoop(device, ConstantWrench(np.zeros(6)))
    loop.start(home)
    dep = DeployedLoop(loop, sim.encoders, sim.drive)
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
