"""The haptic loop: watchdog without cascade, safety layer, no kicks, environments, the closed-loop wall."""

import math

import numpy as np
import pytest

import nhh_pin
from nhh_pin.control import (
    DRIVE_FAULT_KINDS,
    FAULT_KINDS,
    NORMAL_STATUSES,
    DriveFault,
    HapticLoop,
    SafetySettings,
    WrenchRenderer,
    limit_wrench,
)
from nhh_pin.control.environments import HandleState, Spring, VirtualTrocar, VirtualWall, ViscousField

DT = 1e-3


class Zero:
    def wrench(self, state):
        return np.zeros(6)


class Broken:
    def wrench(self, state):
        raise RuntimeError("simulator crashed")


class NaNs:
    def wrench(self, state):
        return np.full(6, np.nan)


class BrokenRenderer(WrenchRenderer):
    """A renderer whose solver crashes (fault injection through the loop's ``renderer`` seam)."""

    def command(self, terms, F):
        raise RuntimeError("solver crashed")


START = (0.3, math.radians(10), 0.0, 0.28)


def _running_loop(device, env, renderer=None, **safety):
    safety.setdefault("max_torque_step", 100.0)  # the slew limit has its own tests
    loop = HapticLoop(device, Zero(), SafetySettings(**safety))
    q = device.ik(*START)
    loop.start(q)
    qa = device.actuated(q)
    for k in range(3):
        loop.step(qa, k * DT)
    assert loop.status == "exact" and loop.fault is None
    loop.environment = env  # then the component under test
    if renderer is not None:
        loop.renderer = renderer
    return loop, qa, q


@pytest.mark.parametrize("mode", ["gravity", "zero"])
def test_watchdog_trips_on_every_fault_kind(device, mode):
    seen = set()

    def check(loop, tau, kind, q_fallback):
        assert loop.fault is not None and loop.fault.kind == kind, loop.fault
        assert loop.status == "fault"
        assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= loop.limits + 1e-12)
        expected = np.zeros(4) if mode == "zero" or q_fallback is None else device.gravity_motor_torques(q_fallback)
        np.testing.assert_allclose(tau, expected, atol=1e-12)
        seen.add(kind)

    loop, qa, q = _running_loop(device, Zero(), fault_mode=mode)
    check(loop, loop.step(np.r_[qa[:3], np.nan], 0.003), "non_finite_encoder", q)
    check(loop, loop.step(np.r_[qa[:3], 1.0], 0.004), "encoder_out_of_range", q)
    check(loop, loop.step(qa, 0.002), "clock", q)  # time going backwards
    loop, qa, q = _running_loop(device, Zero(), fault_mode=mode)
    check(loop, loop.step(qa, 0.5), "clock", q)  # a 0.5 s gap
    loop, qa, q = _running_loop(device, Zero(), fault_mode=mode)
    check(loop, loop.step(qa, 0.002 + 5e-324), "clock", q)  # closer than the minimum dt
    loop, qa, q = _running_loop(device, Zero(), fault_mode=mode)
    check(loop, loop.step(qa, 0.003, imu=[0.0, 0.0, 2.0]), "imu", q)  # not a unit axis
    loop, qa, q = _running_loop(device, Zero(), fault_mode=mode)
    far = qa.copy()
    far[0] += math.radians(40)  # a jump no warm step follows: the pose is lost, nothing is rendered
    check(loop, loop.step(far, 0.003), "pose_lost", None)
    assert loop.q is None and loop.tracker.status == "unhomed"
    loop, qa, q = _running_loop(device, Zero(), fault_mode=mode)  # the same jump, the IMU sees the handle still
    check(loop, loop.step(far, 0.003, imu=device.kinematics.shaft_rotation(q)), "encoder_jump", q)
    np.testing.assert_allclose(loop.q, q, atol=1e-12)  # the pose is kept
    loop, qa, q = _running_loop(device, Broken(), fault_mode=mode)
    check(loop, loop.step(qa, 0.003), "environment", q)
    loop, qa, q = _running_loop(device, NaNs(), fault_mode=mode)
    check(loop, loop.step(qa, 0.003), "environment", q)
    loop, qa, q = _running_loop(device, Zero(), fault_mode=mode, max_speed=0.01, speed_limit=0.005)
    check(loop, loop.step(qa + np.r_[0.002, -0.002, 0.002, 0.0], 0.003), "overspeed", loop.q)
    loop, qa, q = _running_loop(device, Zero(), renderer=BrokenRenderer(device), fault_mode=mode)
    check(loop, loop.step(qa, 0.003), "solver", q)
    # frozen encoders: a spring pulls, the readings stop changing
    target = device.pose(q).placement.translation + [0.03, 0.0, 0.0]
    loop, qa, q = _running_loop(device, Spring(target_position=target, stiffness=200.0, damping=0.0),
                                fault_mode=mode, ramp_time=1e-3)
    loop.step(qa + 1e-6, 3 * DT)  # the last reading that moves
    n = round(loop.safety.frozen_time / DT)  # cycles at 1 kHz
    for k in range(4, 4 + n - 1):
        loop.step(qa + 1e-6, k * DT)
        assert loop.fault is None  # still readings, not yet a fault
    q_still = loop.q.copy()
    check(loop, loop.step(qa + 1e-6, (4 + n - 1) * DT), "frozen_encoder", q_still)  # the n-th identical reading
    assert loop.q is not None and np.abs(loop.q - q_still).max() < 1e-12  # pushed but still: the pose is kept
    loop.step(qa + 2e-6, (4 + n) * DT)  # the readings move again: the fault clears after the recovery cycles
    for k in range(loop.safety.recovery_cycles + 1):
        loop.step(qa + 2e-6 + 1e-7 * (k + 1), (5 + n + k) * DT)
    assert loop.fault is None
    # an exact stop right after moving (0.9 rad/s on the base joints): the pose is lost
    loop, qa, q = _running_loop(device, Zero(), fault_mode=mode)
    u = np.array([0.9, -0.9, 0.9, 0.0])
    for k in range(3, 30):
        loop.step(qa + u * (k - 2) * DT, k * DT)
    stopped = qa + u * 27 * DT
    for k in range(30, 30 + n - 1):
        loop.step(stopped, k * DT)
        assert loop.fault is None
    check(loop, loop.step(stopped, (30 + n - 1) * DT), "frozen_encoder", None)
    assert loop.q is None and loop.tracker.status == "unhomed"  # the pose is lost
    # a fault the driver reports: zero torque at once, whatever the fault mode and the previous command
    for kind in DRIVE_FAULT_KINDS:
        target = device.pose(q).placement.translation + [0.03, 0.0, 0.0]
        loop, qa, q = _running_loop(device, Spring(target_position=target, stiffness=200.0, damping=0.0),
                                    fault_mode=mode, ramp_time=1e-3)
        for k in range(3, 40):
            loop.step(qa + 1e-7 * k, k * DT)
        assert np.abs(loop.command).max() > 0.05  # the spring pulls: a command to cut
        tau = loop.step(qa, 40 * DT, None, DriveFault(kind, "node 2: what happened"))
        assert loop.fault.kind == kind and loop.fault.message == "node 2: what happened" and loop.status == "fault"
        np.testing.assert_array_equal(tau, np.zeros(4))
        np.testing.assert_array_equal(loop.command, np.zeros(4))
        for k in range(41, 41 + loop.safety.recovery_cycles + 2):  # the drives are back: the loop recovers
            tau = loop.step(qa + 1e-7 * k, k * DT)
            assert np.abs(tau).max() <= loop.safety.max_torque_step * (k - 40) + 1e-12  # from zero, slew-limited
        assert loop.fault is None and loop.watchdog.counts["clock"] == 0
        seen.add(kind)
    assert seen == set(FAULT_KINDS)


def test_a_fault_clears_after_the_recovery_cycles_then_ramps_in_once(device):
    target = device.pose(device.ik(*START)).placement.translation + [0.02, 0, 0]
    loop, qa, _ = _running_loop(device, Spring(target_position=target, stiffness=100.0, damping=0.0), ramp_time=0.01,
                                recovery_cycles=5)
    for k in range(3, 20):
        loop.step(qa + k * 1e-6, k * DT)
    assert np.linalg.norm(loop.wanted[:3]) == pytest.approx(2.0, rel=1e-2)
    loop.step(np.r_[qa[:3], np.nan], 20 * DT)
    statuses = []
    for k in range(21, 40):
        loop.step(qa + k * 1e-6, k * DT)
        statuses.append(loop.status)
    assert statuses[:4] == ["recovering"] * 4 and statuses[4] in NORMAL_STATUSES  # clears at the 5th good cycle
    assert loop.fault is None and loop.watchdog.last_fault.kind == "non_finite_encoder"
    assert len(loop.events) == 1 and loop.watchdog.counts["non_finite_encoder"] == 1
    # one ramp, from the cycle the fault cleared: 10 ms to full force
    assert np.linalg.norm(loop.wanted[:3]) == pytest.approx(2.0, rel=1e-2)


def test_a_long_fault_does_not_cascade_into_clock_faults(device):
    """Readings lost for 20 ms: one fault episode, then the loop is back; the time stamps kept advancing."""
    loop, qa, _ = _running_loop(device, Zero(), recovery_cycles=3)
    for k in range(3, 23):
        loop.step(np.r_[qa[:3], np.nan], k * DT)
    for k in range(23, 30):
        loop.step(qa, k * DT)
    assert loop.fault is None and loop.status == "exact"
    assert [e.kind for e in loop.events] == ["non_finite_encoder"]
    assert loop.watchdog.counts["non_finite_encoder"] == 20 and loop.watchdog.counts["clock"] == 0


def test_events_are_a_bounded_ring_buffer_with_counts(device):
    loop, qa, _ = _running_loop(device, Zero(), event_log_size=8, recovery_cycles=1)
    for k in range(3, 403):
        bad = k % 2 == 0
        loop.step(np.r_[qa[:3], np.nan] if bad else qa, k * DT)
    assert len(loop.events) == 8
    assert loop.watchdog.counts["non_finite_encoder"] == 200


def test_a_denormal_clock_step_leaves_no_nan_behind(device):
    loop, qa, _ = _running_loop(device, Zero(), recovery_cycles=2)
    loop.step(qa, 0.002 + 5e-324)
    for k in range(3, 12):
        tau = loop.step(qa + 1e-5 * k, k * DT)
        assert np.all(np.isfinite(tau)) and np.all(np.isfinite(loop.qa_dot))
    assert loop.status == "exact" and loop.fault is None


def test_unhomed_before_start_renders_nothing(device):
    loop = HapticLoop(device, Spring(target_position=[0.1, 0.0, 0.3], stiffness=500.0))
    qa = device.actuated(device.ik(*START))
    for k in range(5):
        tau = loop.step(qa, k * DT)
        assert loop.status == "unhomed"
        np.testing.assert_array_equal(tau, 0.0)
    loop.start(device.ik(*START))
    loop.step(qa, 5 * DT)
    assert loop.status in NORMAL_STATUSES


def test_start_defaults_to_the_mechanical_home(device):
    loop = HapticLoop(device, Zero())
    loop.start()
    np.testing.assert_allclose(loop.q, device.ik(*device.design.home_pose))
    loop.step(device.actuated(loop.q), 0.0)
    assert loop.status == "exact"


@pytest.mark.parametrize("compiled", [False, True], ids=["python", "compiled"])
def test_a_normal_cycle_runs_one_kinematics_pass_on_the_python_path_and_none_compiled(device, compiled):
    """Issue 12's budget, counted: the Python path's cycle runs Pinocchio's kinematics once and inverts
    the passive closure Jacobian once; the compiled path runs neither (its own kernel does); no Newton
    iteration of the generic assembler on either (the warm fk is the reduced 3-RRR step)."""
    p = device.pose(device.ik(*START)).placement.translation
    wall = VirtualWall(point=p + [0.005, 0, 0], normal=[-1.0, 0, 0], stiffness=2e4)  # 5 mm inside: 100 N saturates
    loop = HapticLoop(device, wall, SafetySettings(max_force=200.0, ramp_time=0.01), compiled=compiled)
    q = device.ik(*START)
    loop.start(q)
    warm_up, cycles = 100, 50
    readings = [device.actuated(device.ik(START[0] + 2e-3 * k, START[1], START[2], START[3] + 5e-5 * k))
                for k in range(warm_up + cycles)]
    for k in range(warm_up):  # the ramp and the slew limit reach the motors' limits
        loop.step(readings[k], k * DT)
    device.chain.counters.reset()
    statuses = set()
    for k in range(warm_up, warm_up + cycles):
        loop.step(readings[k], k * DT)
        statuses.add(loop.status)
    assert statuses == {"qp"}, statuses  # normal cycles through the saturated box QP
    per_cycle = 0 if compiled else cycles
    counters = device.chain.counters
    assert (counters.kinematics, counters.factorizations, counters.newton_iterations) == (per_cycle, per_cycle, 0)


def test_encoder_angles_in_any_2pi_branch_are_accepted(device, rng):
    """Drivers may deliver revolute readings wrapped into [-pi, pi) (or any branch): the loop unwraps them."""
    for _ in range(40):
        q = device.ik(*device.random_pose(rng))
        loop = HapticLoop(device, Zero(), SafetySettings(max_torque_step=100.0))
        loop.start(q)
        qa = device.actuated(q)
        wrapped = qa.copy()
        wrapped[:3] = np.remainder(qa[:3] + np.pi, 2 * np.pi) - np.pi + 2 * np.pi * rng.integers(-2, 3, 3)
        loop.step(wrapped, 0.0)
        assert loop.fault is None, loop.fault
        np.testing.assert_allclose(loop.q, q, atol=1e-12)


def test_the_command_never_steps_more_than_the_slew_limit(device):
    """A stiff wall met at full speed and a fault while pushing: every cycle's change stays within the limit."""
    q = device.ik(*START)
    p = device.pose(q).placement.translation
    wall = VirtualWall(point=p - [0.0005, 0, 0], normal=[-1, 0, 0], stiffness=1e6, damping=0.0)  # 0.5 mm inside
    loop = HapticLoop(device, wall, SafetySettings(ramp_time=1e-3))
    loop.start(q)
    qa = device.actuated(q)
    prev = np.zeros(4)
    largest = 0.0
    for k in range(60):
        reading = qa + np.r_[0.0, 0.0, 0.0, 0.0] if k != 30 else np.r_[qa[:3], np.nan]
        tau = loop.step(reading + np.r_[0.0, 0.0, 0.0, 1e-5 * k], k * DT)
        largest = max(largest, float(np.abs(tau - prev).max()))
        prev = tau
    assert largest <= loop.safety.max_torque_step + 1e-12
    assert largest > 0.5 * loop.safety.max_torque_step  # the limiter did act


def test_a_reused_encoder_buffer_still_gives_the_velocity(device):
    """Drivers often refill one array every cycle: the loop must copy it."""
    loop = HapticLoop(device, Zero(), SafetySettings(max_speed=0.05, speed_limit=0.01))
    q = device.ik(*START)
    loop.start(q)
    buf = device.actuated(q)
    loop.step(buf, 0.0)
    buf[3] += 0.0005  # 0.5 m/s along the shaft, same array object
    loop.step(buf, 0.001)
    buf[3] += 0.0005
    loop.step(buf, 0.002)
    assert loop.fault is not None and loop.fault.kind == "overspeed"


def test_overspeed_damping_respects_the_force_cap():
    s = SafetySettings(max_force=10.0, speed_limit=0.5, max_speed=2.0, overspeed_damping=50.0, ramp_time=1e-6)
    out = limit_wrench(np.r_[-50.0, 0, 0, 0, 0, 0], 1.0, np.array([1.99, 0.0, 0.0]), 1.99, s)
    assert np.linalg.norm(out[:3]) <= 10.0 + 1e-12
    huge = limit_wrench(np.r_[1e200, 0, 0, 1e200, 0, 0], 1.0, np.zeros(3), 0.0, s)
    assert np.linalg.norm(huge[:3]) == pytest.approx(10.0) and np.linalg.norm(huge[3:]) == pytest.approx(0.2)


def test_a_jumping_clock_faults_every_cycle_and_resets_the_velocity(device):
    loop, qa, _ = _running_loop(device, Zero())
    kinds = []
    for k in range(4):
        loop.step(qa, 1.0 + k)  # one second between readings, every time
        kinds.append(loop.status)
    assert kinds == ["fault"] * 4
    assert np.all(loop.qa_dot == 0)


def test_ramp_limits_the_first_cycles(device):
    q = device.ik(*START)
    p = device.pose(q).placement.translation
    loop = HapticLoop(device, Spring(target_position=p + [0.01, 0, 0], stiffness=500.0, damping=0.0),
                      SafetySettings(ramp_time=0.1))
    loop.start(q)
    qa = device.actuated(q)
    forces = []
    tremor = 1e-7 * np.sin(np.arange(150))  # a hand is never still to the bit: no frozen-encoder alarm
    for k in range(150):
        loop.step(qa + tremor[k], k * DT)
        forces.append(np.linalg.norm(loop.wanted[:3]))
    forces = np.array(forces)
    assert forces[0] == 0.0
    np.testing.assert_allclose(forces[:100], 5.0 * np.arange(100) * DT / 0.1, atol=1e-4)
    assert forces[-1] == pytest.approx(5.0)


def test_force_and_torque_caps(device):
    q = device.ik(*START)
    p = device.pose(q).placement.translation
    loop = HapticLoop(device, Spring(target_position=p + [1.0, 0, 0], stiffness=1000.0, damping=0.0,
                                     target_rotation=np.eye(3), rotational_stiffness=100.0),
                      SafetySettings(ramp_time=0.001, max_force=3.0, max_torque=0.05))
    loop.start(q)
    qa = device.actuated(q)
    for k in range(5):
        tau = loop.step(qa, k * DT)
    assert np.linalg.norm(loop.wanted[:3]) == pytest.approx(3.0)
    assert np.linalg.norm(loop.wanted[3:]) == pytest.approx(0.05)
    assert np.all(np.abs(tau) <= loop.limits)


def test_bad_settings_and_collaborators(device):
    for kw in (dict(max_force=-1), dict(fault_mode="coast"), dict(overspeed_damping=float("nan")),
               dict(speed_limit=3.0, max_speed=2.0), dict(singularity_zero=-1.0), dict(min_dt=0.01),
               dict(recovery_cycles=0), dict(max_torque_step=0.0), dict(singularity_zero=0.01)):
        with pytest.raises(nhh_pin.InputError):
            SafetySettings(**kw)
    with pytest.raises(nhh_pin.InputError, match="normal"):
        VirtualWall(point=[0, 0, 0], normal=[0, 0, 0])
    with pytest.raises(nhh_pin.InputError, match="wrench"):
        HapticLoop(device, None)
    with pytest.raises(nhh_pin.ClosureViolation):
        HapticLoop(device, Zero()).start(np.zeros(14))


def _state(p, v=(0.0, 0.0, 0.0), w=(0.0, 0.0, 0.0)):
    return HandleState(0.0, np.zeros(14), np.zeros(4), np.zeros(4), np.asarray(p, float), np.eye(3),
                       np.asarray(v, float), np.asarray(w, float))


def test_environments():
    wall = VirtualWall(point=[0.1, 0, 0], normal=[-1, 0, 0], stiffness=1000.0, damping=10.0)
    np.testing.assert_allclose(wall.wrench(_state([0.09, 0, 0])), 0)
    np.testing.assert_allclose(wall.wrench(_state([0.102, 0, 0])), [-2.0, 0, 0, 0, 0, 0])
    assert wall.wrench(_state([0.102, 0, 0], v=[-1.0, 0, 0]))[0] == 0.0  # leaving fast: never pulls
    spring = Spring(target_position=[0, 0, 0.3], stiffness=100.0, damping=0.0)
    np.testing.assert_allclose(spring.wrench(_state([0, 0, 0.3])), 0)
    np.testing.assert_allclose(spring.wrench(_state([0.01, 0, 0.3]))[:3], [-1.0, 0, 0])
    visc = ViscousField(damping=4.0, rotational_damping=0.1)
    np.testing.assert_allclose(visc.wrench(_state([0, 0, 0.3], v=[0.1, 0, 0], w=[0, 0, 1])), [-0.4, 0, 0, 0, 0, -0.1])
    trocar = VirtualTrocar(point=[0, 0, 0.2], stiffness=100.0, damping=0.0)
    np.testing.assert_allclose(trocar.wrench(_state([0, 0, 0.3])), 0, atol=1e-15)  # the shaft passes through it
    w = trocar.wrench(_state([0.01, 0, 0.3]))  # shaft shifted by 1 cm: pulled back at z = 0.2
    np.testing.assert_allclose(w[:3], [-1.0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(w[3:], np.cross([0, 0, -0.1], w[:3]), atol=1e-12)
