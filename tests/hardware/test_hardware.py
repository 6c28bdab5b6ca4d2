"""The path to hardware: encoders, drives, the driver protocol, homing, the loop as deployed."""

import math

import numpy as np
import pinocchio as pin
import pytest
from helpers import still_environment

import nhh_pin
from nhh_pin.analysis.pose_sensing import frozen_runaway
from nhh_pin.analysis.wall_push import simulate_wall_push
from nhh_pin.control import HapticLoop, SafetySettings, Spring
from nhh_pin.hardware import (
    CounterExtender,
    DeployedLoop,
    Driver,
    Encoders,
    MockDriver,
    MotorDrive,
    Reading,
    SimulatedDevice,
    SimulatedIMU,
    calibrate_at_home,
)


def test_encoders_count_through_the_capstans(device, rng):
    enc = Encoders.for_device(device, counts_per_rev=4096, direction=(1, -1, 1, -1))
    qa_home = device.actuated(device.home())
    cal = enc.calibrated([100, -200, 300, 12345], qa_home)
    np.testing.assert_allclose(cal.to_joint([100, -200, 300, 12345]), qa_home, atol=1e-15)
    # one motor revolution is 1/ratio of the joint: 2 pi / 4.1 rad, and 0.015 m x 2 pi / 3.4 along the stroke
    one_rev = cal.to_joint([100 + 4096, -200 - 4096, 300, 12345 - 4096]) - qa_home
    np.testing.assert_allclose(one_rev[:2], 2 * math.pi / device.transmission.ratios[:2], rtol=1e-12)
    assert one_rev[3] == pytest.approx(2 * math.pi / device.transmission.ratios[3], rel=1e-12)
    assert one_rev[3] == pytest.approx(2 * math.pi * 0.015 / 3.4, rel=1e-9)
    for _ in range(50):  # counts -> joint -> counts round trip, within one count of quantisation
        qa = qa_home + rng.uniform(-1, 1, 4) * np.array([1.0, 1.0, 1.0, 0.05])
        back = cal.to_joint(cal.to_counts(qa))
        assert np.all(np.abs(back - qa) <= cal.resolution * (1 + 1e-9))


def test_counts_off_by_whole_joint_turns_give_the_joint_in_its_limit_branch(device):
    # 1000 counts per motor revolution: a joint turn is 4100 counts, a whole number
    cal = Encoders.for_device(device, counts_per_rev=1000).calibrated(np.zeros(4), device.actuated(device.home()))
    qa = device.actuated(device.ik(0.4, math.radians(15), 0.3, 0.3))
    c = cal.to_counts(qa)
    turn = np.round(2 * math.pi / cal.resolution[:3]).astype(int)
    assert np.all(turn == 4100)
    for k in (-3, -1, 1, 2):
        wrapped = c.copy()
        wrapped[:3] += k * turn
        np.testing.assert_allclose(cal.to_joint(wrapped), cal.to_joint(c), atol=1e-9)


def test_overflowing_counters_are_extended_to_multi_turn_counts(rng):
    first = CounterExtender(bits=16)
    start = np.array([65_000, 10, 32_000, 40_000], dtype=np.int64)
    got = first.extend(start)
    path = start.copy()
    for _ in range(2000):  # random motion, up to 3000 counts per cycle, through many overflows
        path = path + rng.integers(-3000, 3000, 4)
        got = first.extend(path % 65536)
    np.testing.assert_array_equal(got - start, path - start)  # the multi-turn count follows the true motion
    with pytest.raises(nhh_pin.InputError, match="65536"):
        first.extend([0, 0, 0, 70_000])
    with pytest.raises(nhh_pin.InputError):
        first.extend([0.5, 0, 0, 0])


def test_encoders_and_drives_refuse_bad_parameters(device):
    with pytest.raises(nhh_pin.InputError, match="direction"):
        Encoders.for_device(device, direction=(1, 1, 0, 1))
    with pytest.raises(nhh_pin.InputError, match="counts_per_rev"):
        Encoders(ratios=(1.0, 1.0, 1.0, 1.0), counts_per_rev=(0, 1, 1, 1))
    with pytest.raises(nhh_pin.InputError):
        Encoders.for_device(device).to_joint([1, 2, 3])
    with pytest.raises(nhh_pin.InputError, match="current_limit"):
        MotorDrive(current_limit=(8.0, 8.0, -1.0, 8.0))


def test_drive_currents_are_torques_over_the_constant_clipped_to_the_limit():
    drive = MotorDrive(torque_constant=(0.1, 0.2, 0.1, 0.05), current_limit=(8.0, 4.0, 8.0, 8.0), direction=(1, 1, -1, 1))
    np.testing.assert_allclose(drive.currents([0.3, -0.4, 0.2, 0.1]), [3.0, -2.0, -2.0, 2.0])
    np.testing.assert_allclose(drive.currents([5.0, 5.0, -5.0, 5.0]), [8.0, 4.0, 8.0, 8.0])  # clipped
    np.testing.assert_allclose(drive.torques(drive.currents([0.3, -0.4, 0.2, 0.1])), [0.3, -0.4, 0.2, 0.1])
    np.testing.assert_allclose(drive.torque_limit, [0.8, 0.8, 0.8, 0.4])


def test_mock_driver_scripts_readings_and_records_writes():
    drv = MockDriver([Reading(np.arange(4), None, 0.0)])
    assert isinstance(drv, Driver)
    assert drv.read().t == 0.0
    drv.write([1, 2, 3, 4])
    np.testing.assert_array_equal(drv.written[0], [1, 2, 3, 4])
    with pytest.raises(nhh_pin.NhhError, match="no more"):
        drv.read()


def _powered_up(device, seed=1, imu=True, held=0.2):
    """A simulated device in its homing fixture, its encoders with unknown power-up offsets."""
    rng = np.random.default_rng(seed)
    physical = Encoders.for_device(device).calibrated(rng.integers(-10**5, 10**5, 4).astype(float),
                                                       device.actuated(device.home()))
    return SimulatedDevice(device, device.home(), encoders=physical, imu=SimulatedIMU(seed=seed) if imu else None,
                           held_until=held)


def test_homing_recovers_the_offsets_from_a_device_held_at_home(device):
    sim = _powered_up(device)
    cal = calibrate_at_home(sim, Encoders.for_device(device), device, samples=50)
    qa_home = device.actuated(device.home())
    np.testing.assert_allclose(cal.to_joint(sim.read().counts), qa_home, atol=1.01 * cal.resolution.max())
    assert sim.t == pytest.approx(0.05)  # one cycle per sample, zero currents written


def test_homing_refuses_a_device_that_moves_or_is_not_at_home(device):
    enc = Encoders.for_device(device)
    moving = MockDriver(Reading(np.array([0, 0, 10 * k, 0]), None, k * 1e-3) for k in range(20))
    with pytest.raises(nhh_pin.HomingError, match="moved"):
        calibrate_at_home(moving, enc, device, samples=20)
    R_tilted = device.kinematics.shaft_rotation(device.ik(0.0, math.radians(12), 0.0, 0.28))
    elsewhere = MockDriver(Reading(np.zeros(4, dtype=int), R_tilted, k * 1e-3) for k in range(20))
    with pytest.raises(nhh_pin.HomingError, match="12.0 deg from the home"):
        calibrate_at_home(elsewhere, enc, device, samples=20)
    # upright but rolled 30 deg about the shaft: the full rotation of the IMU sees it
    R_home = device.kinematics.shaft_rotation(device.home())
    rolled = R_home @ pin.exp3(np.array([0.0, 0.0, math.radians(30)]))
    with pytest.raises(nhh_pin.HomingError, match="with its roll"):
        calibrate_at_home(MockDriver(Reading(np.zeros(4, dtype=int), rolled, k * 1e-3) for k in range(20)), enc,
                          device, samples=20)
    stale = MockDriver([Reading(np.zeros(4, dtype=int), None, 0.0)] * 20)  # one sample repeated
    with pytest.raises(nhh_pin.HomingError, match="stale"):
        calibrate_at_home(stale, enc, device, samples=20)
    for counts in (np.array([0, np.nan, 0, 0]), np.array([0.5, 0, 0, 0]), np.array(["a", "b", "c", "d"]),
                   np.array([True, False, True, False])):
        with pytest.raises(nhh_pin.HomingError, match="counts"):
            calibrate_at_home(MockDriver([Reading(counts, None, 0.0)] * 3), enc, device, samples=2)
    for bad in ({"samples": 1}, {"max_spread": -1}, {"imu_tolerance": float("nan")}, {"imu_tolerance": -1.0}):
        with pytest.raises(nhh_pin.InputError):
            calibrate_at_home(stale, enc, device, **bad)
    with pytest.raises(nhh_pin.InputError, match="Driver"):
        calibrate_at_home(None, enc, device)


def test_homing_ramps_the_motors_down_first_and_starts_from_zero(device):
    """A re-homing while the loop commands torque: no step beyond the slew limit, before or after."""
    sim = _powered_up(device, held=10.0)  # in the fixture all along
    target = device.pose(device.home()).placement.translation + [0.03, 0.0, 0.0]
    loop = HapticLoop(device, Spring(target_position=target, stiffness=200.0, damping=0.0),
                      SafetySettings(ramp_time=0.01))
    deployed = DeployedLoop(loop, Encoders.for_device(device), sim.drive)
    deployed.home(sim, samples=20)
    for _ in range(25):  # (before the still readings under a push are taken for frozen encoders)
        deployed.cycle(sim)
    assert loop.status == "exact" and np.abs(loop.command).max() > 0.1  # a spring pulling 6 N
    deployed.home(sim, samples=20)  # again, with the motors on
    for _ in range(30):
        deployed.cycle(sim)
    written = np.array([tau for _, _, tau in sim.log])
    assert np.abs(np.diff(written, axis=0)).max() <= loop.safety.max_torque_step + 1e-12


def test_hardware_constructors_refuse_bad_values(device):
    r = tuple(float(x) for x in device.transmission.ratios)
    for kwargs in ({"ratios": ("a", 1, 1, 1)}, {"ratios": (1, 1, 1, True)}, {"ratios": r, "home": (np.nan, 0, 0, 0)},
                   {"ratios": r, "home_counts": (np.inf, 0, 0, 0)}, {"ratios": r, "counts_per_rev": (4096.0,) * 4},
                   {"ratios": r, "direction": (True, 1, 1, 1)}):
        with pytest.raises(nhh_pin.InputError):
            Encoders(**kwargs)
    for kwargs in ({"torque_constant": 5}, {"torque_constant": (0.1, 0.1, 0.1, True)}, {"current_limit": (8.0,) * 3},
                   {"direction": (1, 1, 1, 2)}):
        with pytest.raises(nhh_pin.InputError):
            MotorDrive(**kwargs)
    for kwargs in ({"noise_rms": True}, {"seed": "x"}, {"bias": float("nan")}, {"output": "euler"}):
        with pytest.raises(nhh_pin.InputError):
            SimulatedIMU(**kwargs)


def test_deployed_loop_homes_then_holds_the_handle_against_gravity(device):
    """Counts and IMU in, currents out: after homing the released device stays where it is (gravity compensated)."""
    sim = _powered_up(device, held=0.05)
    loop = HapticLoop(device, still_environment())
    deployed = DeployedLoop(loop, Encoders.for_device(device), sim.drive)
    assert loop.status == "unhomed"
    deployed.home(sim, samples=50)
    assert loop.tracker.status == "tracking"
    np.testing.assert_allclose(loop.q, device.home(), atol=1e-12)  # started at the mechanical home
    p0 = sim.handle_position()
    for _ in range(500):
        tau = deployed.cycle(sim)
    assert loop.status == "exact" and not loop.events
    assert np.linalg.norm(sim.handle_position() - p0) < 2e-3  # without compensation it falls (next test)
    np.testing.assert_allclose(tau, loop.terms.tau_g / device.transmission.ratios, atol=1e-9)
    np.testing.assert_allclose(loop.q, sim.q, atol=2e-3)  # the tracked configuration is the simulated one


def test_without_the_currents_the_released_device_falls(device):
    """The previous test's contrast: the same device, zero currents, moves by far more than 2 mm."""
    sim = _powered_up(device, held=0.0)
    p0 = sim.handle_position()
    for _ in range(300):
        sim.write(np.zeros(4))
    assert np.linalg.norm(sim.handle_position() - p0) > 2e-2


def test_the_wall_push_as_deployed(device):
    res = simulate_wall_push(device, duration=2.4, approach_time=0.6, push_time=1.0)
    k = res.wall.stiffness
    steady = res.t > res.t[-1] - 0.4
    pen = res.penetration[steady]
    assert pen.mean() == pytest.approx(0.01 * 200 / (k + 200), rel=0.03)  # hand spring against the wall
    assert np.abs(res.rendered - res.wanted).max() < 1e-9  # the motors render what the loop asks
    assert res.rendered[steady].mean() == pytest.approx(k * pen.mean(), rel=0.03)
    assert np.all(np.abs(res.motor) <= res.limits + 1e-12)
    assert np.all(np.abs(res.currents) <= 8.0)
    assert not res.events and set(res.status) == {"exact"}
    assert np.nanmax(np.abs(res.measured - res.position)) < 2e-4  # encoder quantisation, through the kinematics


def test_a_frozen_encoder_runaway_is_caught_within_the_documented_cycles(device):
    frozen_cycles = round(SafetySettings().frozen_time / 1e-3)  # the runaway runs at 1 kHz
    caught = frozen_runaway(device)
    assert caught.kind == "frozen_encoder"
    assert 0 <= caught.detected_after <= frozen_cycles + 1
    blind = frozen_runaway(device, frozen_detector=False)
    assert blind.detected_after == -1  # the detector is what catches it
    assert blind.max_speed > 3 * caught.speed_at_detection
    assert caught.travel_at_detection < 0.01  # [m]


def test_the_simulated_imu_has_the_stated_noise_and_bias():
    imu = SimulatedIMU(seed=0)
    R = pin.exp3(np.array([0.1, -0.2, 0.3]))
    errs = np.array([pin.log3(imu.measure_rotation(R) @ R.T) for _ in range(4000)])
    bias = pin.log3(imu.bias_rotation)
    assert np.linalg.norm(bias) == pytest.approx(math.radians(1.0), rel=1e-9)
    np.testing.assert_allclose(errs.mean(axis=0), bias, atol=math.radians(0.05))
    spread = np.sqrt(np.mean(np.sum((errs - errs.mean(axis=0)) ** 2, axis=1)))
    assert spread == pytest.approx(math.radians(0.5), rel=0.05)
    q = SimulatedIMU(output="quaternion", seed=0).measure(R)
    assert q.shape == (4,) and abs(np.linalg.norm(q) - 1) < 1e-12
    with pytest.raises(nhh_pin.InputError):
        SimulatedIMU(noise_rms=-1.0)
