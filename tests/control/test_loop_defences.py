"""Defences of the haptic loop found by an independent review: each test is a reproduction that once failed."""

import math

import numpy as np
import pinocchio as pin
import pytest
from helpers import still_environment

import nhh_pin
from nhh_pin.analysis.pose_sensing import workspace_path
from nhh_pin.control import NORMAL_STATUSES, HapticLoop, SafetySettings, Spring, WrenchRenderer
from nhh_pin.hardware import DeployedLoop, Encoders, Hand, SimulatedDevice, SimulatedIMU

DT = 1e-3



def _R(device, q):
    return device.kinematics.shaft_rotation(q)


@pytest.mark.parametrize("quaternion", [pin.Quaternion(0.0, 0.0, 0.0, 0.0), pin.Quaternion(math.nan, 0.0, 0.0, 0.0),
                                        pin.Quaternion(1e6, 0.0, 0.0, 0.0)])
def test_a_garbage_quaternion_from_the_imu_is_a_fault_never_a_pose(device, quaternion):
    with pytest.raises(nhh_pin.InputError):
        nhh_pin.kinematics.parse_shaft_orientation(quaternion)
    loop = HapticLoop(device, still_environment())  # unhomed: the garbage must not establish a pose
    for k in range(60):
        loop.step(device.actuated(device.home()), k * DT, quaternion)
    assert loop.q is None and loop.watchdog.counts["imu"] == 60


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "python"])
def test_an_encoder_that_slips_a_motor_turn_is_never_followed(device, compiled):
    """One motor turn lost (1.53 rad of joint) near the rim: the IMU is within its tolerance of the slipped pose."""
    pose0 = np.array([0.67, 0.4515, 0.4005, 0.2809])
    imu = SimulatedIMU(seed=3)
    loop = HapticLoop(device, still_environment(), compiled=compiled)
    loop.start(device.ik(*pose0))
    wrong = 0
    for k in range(300):
        pose = pose0 + [0.003 * math.sin(2 * math.pi * 2 * k * DT), 0.0, 0.01 * math.sin(2 * math.pi * 1.3 * k * DT),
                        0.0]
        q = device.ik(*pose)
        reading = device.actuated(q)
        if k >= 20:
            reading[2] += 2 * math.pi / 4.1
        loop.step(reading, k * DT, imu.measure(_R(device, q)))
        wrong += loop.status in NORMAL_STATUSES and np.abs(loop.q - q).max() > 1e-6
    assert wrong == 0
    assert loop.watchdog.counts["encoder_jump"] > 0 and loop.watchdog.counts["pose_lost"] == 1
    assert loop.q is None and "home the device again" in [e for e in loop.events if e.kind == "pose_lost"][0].message
    loop.start(device.ik(*pose0))  # only a new start (homing) re-establishes it
    assert loop.q is not None


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "python"])
def test_a_one_cycle_translation_glitch_is_not_followed(device, compiled):
    loop = HapticLoop(device, still_environment(), compiled=compiled)
    loop.start()
    q = device.home()
    qa = device.actuated(q)
    for k in range(30):
        reading = qa.copy()
        if k == 20:
            reading[3] += 0.002  # 2 mm in 1 ms from rest
        loop.step(reading, k * DT, _R(device, q))
        if k == 20:
            assert loop.fault.kind == "encoder_jump" and np.abs(loop.q - q).max() < 1e-12
            assert np.linalg.norm(loop.state.linear_velocity) < 1e-9  # the glitch did not enter the velocity
    assert np.abs(loop.q - q).max() < 1e-12


def test_no_wrench_while_uncertain_not_even_the_overspeed_damping(device):
    t, poses = workspace_path(device, duration=3.0)  # fast: the damping acts above 0.5 m/s
    imu = SimulatedIMU(seed=2)
    loop = HapticLoop(device, still_environment(), SafetySettings(speed_limit=0.05))
    loop.start(device.ik(*poses[0]))
    uncertain = 0
    for k, pose in enumerate(poses):
        q = device.ik(*pose)
        loop.step(device.actuated(q), float(t[k]), imu.measure(_R(device, q)))
        if loop.status == "uncertain":
            uncertain += 1
            assert np.all(loop.wanted == 0.0) and loop.fade == 0.0
    assert uncertain > 0


def test_a_reading_a_count_past_the_stroke_end_is_read_at_the_stop(device):
    for imu in (False, True):
        loop = HapticLoop(device, still_environment())
        T_end = device.upper[device.actuated_idx][3]
        q = device.ik(0.3, math.radians(8), 0.0, T_end)
        loop.start(q)
        qa = device.actuated(q)
        for k in range(20):
            reading = qa + [0.0, 0.0, 0.0, 6.8e-6 * (k % 2)]  # one count beyond, every other cycle
            loop.step(reading, k * DT, _R(device, q) if imu else None)
        assert loop.status in NORMAL_STATUSES and loop.fault is None
        assert loop.state.qa[3] == T_end


class _Raises:
    def __array__(self, *args, **kwargs):
        raise RuntimeError("driver buffer")

    def __float__(self):
        raise RuntimeError("clock")


@pytest.mark.parametrize("encoders, t, imu", [(np.zeros(4), 10**400, None), ([10**400, 0, 0, 0], 0.0, None),
                                              (_Raises(), 0.0, None), (np.zeros(4), _Raises(), None),
                                              (np.zeros(4), 0.0, [10**400, 0, 0]), (np.zeros(4), 0.0, _Raises())])
def test_step_never_raises_whatever_the_driver_hands_it(device, encoders, t, imu):
    loop = HapticLoop(device, still_environment())
    loop.start()
    tau = loop.step(encoders, t, imu)
    assert loop.status == "fault" and np.all(np.isfinite(tau))


def test_renderer_limits_and_settings_are_checked_at_construction(device):
    class BadLimits(WrenchRenderer):
        @property
        def limits(self):
            return np.full(4, np.nan)

        @limits.setter
        def limits(self, value):
            pass

    with pytest.raises(nhh_pin.InputError, match="limits"):
        HapticLoop(device, still_environment(), renderer=BadLimits(device))
    for kwargs in ({"safety": "fast"}, {"tracking": "strict"}):
        with pytest.raises(nhh_pin.InputError):
            HapticLoop(device, still_environment(), **kwargs)
    with pytest.raises(nhh_pin.InputError, match="Device"):
        HapticLoop(None, still_environment())


def test_start_after_a_lost_pose_restarts_the_velocity_and_frozen_bookkeeping(device):
    loop = HapticLoop(device, still_environment())
    loop.start()
    qa = device.actuated(device.home())
    for k in range(30):  # moving
        loop.step(qa + [0.3 * k * DT, 0, 0, 0], k * DT)
    loop.step(qa + [1.0, 0, 0, 0], 30 * DT)  # a jump no warm step follows (no IMU): the pose is lost
    assert loop.q is None
    for k in range(31, 80):
        loop.step(qa, k * DT)  # unhomed, still readings
    loop.start()
    for k in range(80, 85):
        loop.step(qa, k * DT)
        assert loop.fault is None or loop.fault.kind == "pose_lost", loop.fault  # no false overspeed or frozen fault
    assert np.linalg.norm(loop.state.linear_velocity) < 1e-9


def test_the_velocity_estimate_survives_a_streak_of_imu_faults(device):
    loop = HapticLoop(device, still_environment())
    q0 = device.ik(0.3, math.radians(10), 0.0, 0.25)
    loop.start(q0)
    qa0 = device.actuated(q0)
    u = np.array([0.0, 0.0, 0.0, 0.3])  # 0.3 m/s along the shaft
    for k in range(60):
        imu = [0.0, 0.0, 2.0] if 30 <= k < 45 else None  # 15 malformed IMU packets
        loop.step(qa0 + u * k * DT, k * DT, imu)
    assert loop.fault is None or loop.fault.kind == "imu"
    assert loop.qa_dot[3] == pytest.approx(0.3, rel=1e-6)
    assert np.linalg.norm(loop.state.linear_velocity) == pytest.approx(0.3, rel=1e-3)


def test_mode_enumeration_is_never_run_every_cycle(device):
    loop = HapticLoop(device, still_environment())
    loop.start()
    q = device.home()
    qa, R = device.actuated(q), _R(device, q)
    calls = []
    establish = loop.tracker.establish
    loop.tracker.establish = lambda *a: calls.append(a[2]) or establish(*a)
    bad = qa + [1.0, 0.0, 0.0, 0.0]  # an encoder stuck 1 rad off
    for k in range(200):
        loop.step(qa if k < 10 else bad, k * DT, R)
    assert len(calls) >= 1 and np.all(np.diff(calls) >= loop.tracker.settings.reestablish_period - 1e-12)


def test_the_environment_cannot_write_into_the_loop(device):
    class Aliasing:
        def wrench(self, state):
            d = state.position
            d -= np.array([0.0, 0.0, 0.3])  # a common slip: in place on the loop's array
            return np.zeros(6)

    loop = HapticLoop(device, Aliasing())
    loop.start()
    qa = device.actuated(device.home())
    loop.step(qa, 0.0)
    assert loop.fault.kind == "environment" and "read-only" in loop.fault.message
    np.testing.assert_allclose(loop.q, device.home(), atol=1e-12)  # the tracked pose is intact


@pytest.mark.parametrize("every", [2, 10])
def test_an_imu_slower_than_the_loop_keeps_the_pose_through_singular_zones(device, every):
    t, poses = workspace_path(device, duration=6.0)
    imu = SimulatedIMU(seed=0)
    loop = HapticLoop(device, still_environment())
    loop.start(device.ik(*poses[0]))
    for k, pose in enumerate(poses):
        q = device.ik(*pose)
        loop.step(device.actuated(q), float(t[k]), imu.measure(_R(device, q)) if k % every == 0 else None)
        assert not (loop.status in NORMAL_STATUSES and np.abs(loop.q - q).max() > 1e-6)
    assert loop.watchdog.counts["pose_lost"] == 0


def test_a_frozen_translation_encoder_alone_is_caught(device):
    q0 = device.ik(0.6, math.radians(12), 0.0, 0.25)
    pl = device.pose(q0).placement
    p0, axis = pl.translation.copy(), pl.rotation[:, 2]
    sim = SimulatedDevice(device, q0, imu=SimulatedIMU(seed=3),
                          hand=Hand(lambda t: p0, stiffness=400.0, damping=10.0, release_time=0.1))
    sim.freeze_encoders(0.1, joints=(3,))
    loop = HapticLoop(device, Spring(target_position=p0 + 0.02 * axis, stiffness=200.0, damping=0.0),
                      SafetySettings(ramp_time=0.02))
    loop.start(q0)
    deployed = DeployedLoop(loop, sim.encoders, sim.drive)
    caught = None
    for k in range(200):
        deployed.cycle(sim)
        if caught is None and loop.watchdog.counts["frozen_encoder"]:
            caught = k - 100
    assert caught is not None and caught <= round(loop.safety.frozen_time / 1e-3) + 1  # at 1 kHz
    assert np.linalg.norm(loop.wanted) == 0.0  # no wrench while the reading is frozen


def test_a_smooth_stop_is_not_a_frozen_encoder(device, rng):
    enc = Encoders.for_device(device).calibrated(np.zeros(4), device.actuated(device.home()))
    for _ in range(15):
        psi0, th0, phi0, T0 = rng.uniform(-3, 3), rng.uniform(0.05, 0.4), rng.uniform(-0.5, 0.5), rng.uniform(0.23, 0.32)
        d = rng.normal(size=4)
        d /= np.linalg.norm(d)
        loop = HapticLoop(device, still_environment())
        loop.start(device.ik(psi0, th0, phi0, T0))
        for k in range(400):  # a raised-cosine move of 0.3 s, then rest
            u = min(k / 300, 1.0)
            frac = u - math.sin(2 * math.pi * u) / (2 * math.pi)
            q = device.ik(psi0 + 0.02 * d[0] * frac, th0 + 0.02 * d[1] * frac, phi0 + 0.02 * d[2] * frac,
                          T0 + 0.002 * d[3] * frac)
            loop.step(enc.to_joint(enc.to_counts(device.actuated(q))), k * DT, _R(device, q))
        assert loop.watchdog.counts["frozen_encoder"] == 0


@pytest.mark.parametrize("compiled", [False, True])
@pytest.mark.parametrize("rate_hz", [1000.0, 4000.0])
def test_the_frozen_rule_counts_time_not_cycles(device, compiled, rate_hz):
    """A spring pulls while the readings stop changing: the fault comes 30 ms after the last change, at any rate."""
    dt = 1.0 / rate_hz
    q = device.ik(0.3, 0.2, 0.1, 0.30)
    qa = device.actuated(q)
    target = device.pose(q).placement.translation + np.array([0.03, 0.0, 0.0])
    loop = HapticLoop(device, Spring(target_position=target, stiffness=200.0, damping=0.0),
                      SafetySettings(ramp_time=1e-3, max_torque_step=100.0), compiled=compiled)
    loop.start(q)
    t_last_change = 3 * dt
    for k in range(4):
        loop.step(qa + 1e-6 * (k == 3), k * dt)  # the last reading that moves is at 3 dt
    assert loop.fault is None
    k = 4
    while loop.watchdog.counts["frozen_encoder"] == 0 and k < 10 * rate_hz:
        loop.step(qa + 1e-6, k * dt)
        k += 1
    t_fault = (k - 1) * dt
    frozen = loop.safety.frozen_time
    assert t_fault - t_last_change == pytest.approx(frozen, abs=1e-9), (t_fault - t_last_change, k)
    assert "ms" in loop.fault.message and np.linalg.norm(loop.wanted) == 0.0


@pytest.mark.parametrize("compiled", [False, True])
def test_a_gap_in_the_samples_is_not_a_frozen_encoder(device, compiled):
    """Two equal readings 33 ms apart (the loop stalled) were not seen still for 30 ms: a clock fault only."""
    q = device.ik(0.3, 0.2, 0.1, 0.30)
    qa = device.actuated(q)
    loop = HapticLoop(device, Spring(target_position=device.pose(q).placement.translation + [0.03, 0.0, 0.0],
                                     stiffness=200.0, damping=0.0),
                      SafetySettings(ramp_time=1e-3, max_torque_step=100.0), compiled=compiled)
    loop.start(q)
    for k in range(40):  # joint 1 moving at 1 rad/s
        loop.step(qa + [1e-3 * k, 0.0, 0.0, 0.0], k * 1e-3)
    assert loop.fault is None and loop.status == "exact"
    same = qa + [1e-3 * 39, 0.0, 0.0, 0.0]
    loop.step(same, 0.039 + 0.033)  # the stall: the same reading, 33 ms later
    assert loop.fault is not None and loop.fault.kind == "clock"
    for k in range(1, 4):  # still the same for three cycles after the stall (a reversal), then moving
        loop.step(same, 0.072 + k * 1e-3)
    for k in range(4, 10):
        loop.step(same - [1e-3 * (k - 3), 0.0, 0.0, 0.0], 0.072 + k * 1e-3)
    assert loop.watchdog.counts["frozen_encoder"] == 0 and loop.tracker.status != "unhomed"



RES = np.array(SafetySettings().encoder_resolution)


@pytest.mark.parametrize("compiled", [False, True])
@pytest.mark.parametrize("break_kind", ["none", "late sample", "NaN samples", "out-of-range samples"])
def test_a_dead_encoder_is_caught_after_a_break_in_the_samples(device, compiled, break_kind):
    """Joints 1 and 4 moving, then the feed dies, with or without a break first: an exact stop ~30 ms later."""
    q = device.ik(0.3, 0.2, 0.1, 0.30)
    qa = device.actuated(q)
    loop = HapticLoop(device, still_environment(), SafetySettings(), compiled=compiled)  # no IMU, no push: rule A alone
    loop.start(q)
    t = 0.0
    for k in range(40):  # 1 rad/s and 0.1 m/s
        loop.step(qa + [1e-3 * k, 0.0, 0.0, 1e-4 * k], t)
        t += 1e-3
    dead = qa + [1e-3 * 39, 0.0, 0.0, 1e-4 * 39]
    if break_kind == "late sample":
        t += 0.009
    elif break_kind != "none":
        bad = np.full(4, np.nan) if break_kind == "NaN samples" else dead + [0.0, 0.0, 0.0, 1.0]
        for _ in range(10):
            loop.step(bad, t)
            t += 1e-3
    first = None
    for k in range(200):
        loop.step(dead, t)
        if first is None and loop.watchdog.counts["frozen_encoder"]:
            first = k
        t += 1e-3
    assert first is not None and first <= 32, first
    assert loop.tracker.status == "unhomed"  # the pose is lost, not rendered on


@pytest.mark.parametrize("compiled", [False, True])
@pytest.mark.parametrize("break_kind", ["NaN samples", "out-of-range samples"])
def test_unusable_samples_are_a_break_too(device, compiled, break_kind):
    """32 unusable samples between two equal readings: not seen still for 30 ms (as a late sample)."""
    q = device.ik(0.3, 0.2, 0.1, 0.30)
    qa = device.actuated(q)
    loop = HapticLoop(device, still_environment(), SafetySettings(), compiled=compiled)
    loop.start(q)
    t = 0.0
    for k in range(40):
        loop.step(qa + [1e-3 * k, 0.0, 0.0, 0.0], t)
        t += 1e-3
    same = qa + [1e-3 * 39, 0.0, 0.0, 0.0]
    bad = np.full(4, np.nan) if break_kind == "NaN samples" else same + [0.0, 0.0, 0.0, 1.0]
    for _ in range(32):
        loop.step(bad, t)
        t += 1e-3
    for _ in range(3):  # the reversal: the same reading for three samples, then moving back
        loop.step(same, t)
        t += 1e-3
    for k in range(1, 6):
        loop.step(same - [1e-3 * k, 0.0, 0.0, 0.0], t)
        t += 1e-3
    assert loop.watchdog.counts["frozen_encoder"] == 0 and loop.tracker.status == "tracking"


@pytest.mark.parametrize("compiled", [False, True])
@pytest.mark.parametrize("rate_hz", [1000.0, 4000.0])
def test_one_count_after_start_is_not_a_fast_motion(device, compiled, rate_hz):
    """The hand settles by one count at the second sample, then holds still: no pose loss at any rate.

    (One count over one 0.25 ms period is 1.5 rad/s: the fit of the earlier readings reads no motion before it.)
    """
    loop = HapticLoop(device, still_environment(), SafetySettings(), compiled=compiled)
    loop.start()
    qa0 = device.actuated(device.home())
    for k in range(int(0.06 * rate_hz)):
        loop.step(qa0 + [RES[0] * (k >= 1), 0.0, 0.0, 0.0], k / rate_hz)
    assert loop.watchdog.counts["frozen_encoder"] == 0 and loop.tracker.status == "tracking"


@pytest.mark.parametrize("compiled", [False, True])
def test_the_shaft_resting_on_its_end_stop_is_not_a_dead_encoder(device, compiled):
    """0.1 m/s into the end of the stroke, then resting there (the count past the stop toggling): pose kept."""
    loop = HapticLoop(device, still_environment(), SafetySettings(), compiled=compiled)
    T_end = float(device.upper[device.actuated_idx][3])
    q = device.ik(0.3, math.radians(8), 0.0, T_end - 0.004)
    loop.start(q)
    qa = device.actuated(q)
    for k in range(100):
        t = k * 1e-3
        T = min(T_end - 0.004 + 0.1 * t, T_end + 1e-5)
        reading = qa.copy()
        reading[3] = np.round(T / RES[3]) * RES[3] + RES[3] * (k % 2)
        loop.step(reading, t)
    assert loop.watchdog.counts["frozen_encoder"] == 0 and loop.tracker.status == "tracking"


def test_a_stale_timeout_as_long_as_the_frozen_time_is_refused():
    with pytest.raises(nhh_pin.InputError, match="stale_timeout"):
        SafetySettings(stale_timeout=0.05)


def _quantised(qa, res=RES):
    return np.round(np.asarray(qa) / res) * res


@pytest.mark.parametrize("compiled", [False, True])
@pytest.mark.parametrize("joint, factor, gap, phase", [
    (j, f, g, ph) for j, f in ((0, 1.3), (2, 1.3), (3, 1.1)) for g in (1e-3, 4.5e-3) for ph in (0.05, 0.5, 0.95)])
def test_a_dead_encoder_that_freezes_between_two_samples_is_caught(device, compiled, joint, factor, phase, gap):
    """A reading moving a little faster than its threshold freezes part-way through a sampling interval (a regular
    1 ms one, or an accepted 4.5 ms one): the exact stop is caught ~30 ms after the freeze (quantised to the
    encoders' counts)."""
    s = SafetySettings()
    rate = factor * (s.frozen_speed if joint == 3 else s.frozen_joint_rate)
    q = device.ik(0.3, 0.2, 0.1, 0.27)
    qa0 = device.actuated(q)
    loop = HapticLoop(device, still_environment(), s, compiled=compiled)  # no IMU, no push: the exact-stop rule alone
    loop.start(q)
    n_move = 40
    stamps = [k * 1e-3 for k in range(n_move)]
    t_freeze = stamps[-1] + phase * gap
    stamps += [stamps[-1] + gap + k * 1e-3 for k in range(200)]

    def reading(t):
        qa = qa0.copy()
        qa[joint] += rate * min(t, t_freeze)
        return _quantised(qa)

    first = None
    for t in stamps:
        loop.step(reading(t), t)
        if first is None and loop.watchdog.counts["frozen_encoder"]:
            first = t
    clock, status = loop.watchdog.counts["clock"], loop.tracker.status
    del loop  # an expected failure's traceback must not keep the loop (and its solver's library) alive
    assert clock == 0
    assert first is not None, "never caught"
    assert first - t_freeze <= s.frozen_time + gap + 1e-3, first - t_freeze
    assert status == "unhomed"


@pytest.mark.parametrize("compiled", [False, True])
@pytest.mark.parametrize("rate_hz", [1000.0, 4000.0])
@pytest.mark.parametrize("joint, rate, stop_time", [(3, 0.3, 0.025), (3, 0.2, 0.02), (2, 2.0, 0.02), (0, 3.0, 0.02)])
def test_a_stop_by_friction_is_not_a_dead_encoder(device, compiled, rate_hz, joint, rate, stop_time):
    """A reading decelerating uniformly from ``rate`` to rest in ``stop_time``: a physical stop, the pose kept
    (quantised to the encoders' counts). The realistic twin's friction stops a released shaft at ~10 m/s^2 (0.2 m/s
    in 20 ms); here up to 12 m/s^2 along the shaft and 150 rad/s^2 at a revolute joint."""
    q = device.ik(0.3, 0.2, 0.1, 0.25)
    qa0 = device.actuated(q)
    loop = HapticLoop(device, still_environment(), SafetySettings(), compiled=compiled)
    loop.start(q)
    dt = 1.0 / rate_hz
    decel = rate / stop_time
    t_stop_start = 0.04
    for k in range(int(0.15 * rate_hz)):
        t = k * dt
        if t < t_stop_start:
            x = rate * t
        else:
            tau = min(t - t_stop_start, stop_time)
            x = rate * t_stop_start + rate * tau - 0.5 * decel * tau * tau
        qa = qa0.copy()
        qa[joint] += x
        loop.step(_quantised(qa), t)
    frozen, status, events = loop.watchdog.counts["frozen_encoder"], loop.tracker.status, list(loop.events)
    stop_rate = loop.stop_rates[joint]
    threshold = SafetySettings().frozen_speed if joint == 3 else SafetySettings().frozen_joint_rate
    del loop  # an expected failure's traceback must not keep the loop (and its solver's library) alive
    assert frozen == 0 and status == "tracking", events
    assert stop_rate < threshold / 1.25, stop_rate  # the fit followed the stop down, with a margin


@pytest.mark.parametrize("compiled", [False, True])
@pytest.mark.parametrize("kind", ["nan", "stamp"])
@pytest.mark.parametrize("joint, rate", [(0, 2.0), (3, 0.2)])
def test_a_dead_encoder_a_few_samples_after_a_break_is_caught(device, compiled, kind, joint, rate):
    """A reading moving at 4x its threshold, one unusable sample (a NaN reading or a repeated stamp), two more
    moving samples, then frozen: the fit carries on across the break and the exact stop is caught (found by
    review: a fit restarted at the break read 0 and never tripped)."""
    q = device.ik(0.3, 0.2, 0.1, 0.27)
    qa0 = device.actuated(q)
    loop = HapticLoop(device, still_environment(), SafetySettings(), compiled=compiled)
    loop.start(q)
    k_bad = 60
    t_freeze = (k_bad + 2) * 1e-3
    for k in range(k_bad + 100):
        t = k * 1e-3
        qa = qa0.copy()
        qa[joint] += rate * min(t, t_freeze)
        qa = _quantised(qa)
        if k == k_bad:
            if kind == "nan":
                qa = np.full(4, np.nan)
            else:
                t = (k - 1) * 1e-3
        loop.step(qa, t)
    frozen = [e for e in loop.events if e.kind == "frozen_encoder"]
    del loop
    assert frozen and "right after moving at" in frozen[0].message


@pytest.mark.parametrize("compiled", [False, True])
@pytest.mark.parametrize("joint", [0, 3])
def test_a_dead_encoder_just_after_a_reversal_is_caught(device, compiled, joint):
    """A reading oscillating at 10 Hz (peak rate 4x its threshold) dies 12 ms after turning back, at ~2.9x: caught
    (found by review: a long rate taken as a net displacement read ~0 there)."""
    threshold = SafetySettings().frozen_speed if joint == 3 else SafetySettings().frozen_joint_rate
    peak, f = 4 * threshold, 10.0
    amplitude = peak / (2 * np.pi * f)
    q = device.ik(0.3, 0.2, 0.1, 0.27)
    qa0 = device.actuated(q)
    loop = HapticLoop(device, still_environment(), SafetySettings(max_speed=2.0), compiled=compiled)
    loop.start(q)
    death = 0.275 + 0.012  # 12 ms after the sine's extreme at 0.275 s (its rate turns there)
    for k in range(400):
        t = k * 1e-3
        qa = qa0.copy()
        qa[joint] += amplitude * np.sin(2 * np.pi * f * min(t, death))
        loop.step(_quantised(qa), t)
    frozen = [e for e in loop.events if e.kind == "frozen_encoder"]
    true_rate = abs(peak * np.cos(2 * np.pi * f * death))
    del loop
    assert true_rate > 2.5 * threshold
    assert frozen and "right after moving at" in frozen[0].message
