"""The haptic loop: watchdog, safety layer, environments and the closed-loop wall simulation."""

import math

import numpy as np
import pytest

import nhh_pin
from nhh_pin.analysis.wall_push import simulate_wall_push
from nhh_pin.control import FAULT_KINDS, HapticLoop, SafetySettings, WrenchRenderer, limit_wrench
from nhh_pin.control.environments import HandleState, Spring, VirtualTrocar, VirtualWall, ViscousField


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


def _running_loop(device, env, renderer=None, **safety):
    loop = HapticLoop(device, env, SafetySettings(**safety), renderer=renderer)
    q = device.ik(0.3, math.radians(10), 0.0, 0.28)
    qa = device.actuated(q)
    for k in range(3):
        loop.step(qa, k * 1e-3)
    return loop, qa, q


def _fallback(device, loop):
    return device.gravity_motor_torques(loop.q)


@pytest.mark.parametrize("mode", ["gravity", "zero"])
def test_watchdog_trips_on_every_fault_kind(device, mode):
    seen = set()

    def check(loop, tau, kind):
        assert loop.fault is not None and loop.fault.kind == kind
        assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= loop.limits + 1e-12)
        expected = np.zeros(4) if mode == "zero" else _fallback(device, loop)
        np.testing.assert_allclose(tau, expected, atol=1e-12)
        seen.add(kind)

    loop, qa, _ = _running_loop(device, Zero(), fault_mode=mode)
    check(loop, loop.step(np.r_[qa[:3], np.nan], 0.003), "non_finite_encoder")
    check(loop, loop.step(np.r_[qa[:3], 1.0], 0.004), "encoder_out_of_range")
    check(loop, loop.step(qa, 0.002), "stale")  # time going backwards
    loop, qa, _ = _running_loop(device, Zero(), fault_mode=mode)
    check(loop, loop.step(qa, 0.5), "stale")  # a 0.5 s gap
    loop, qa, _ = _running_loop(device, Zero(), fault_mode=mode)
    far = qa.copy()
    far[0] += math.radians(120)
    check(loop, loop.step(far, 0.003), "assembly")
    loop, qa, _ = _running_loop(device, Broken(), fault_mode=mode)
    check(loop, loop.step(qa, 0.003), "environment")
    loop, qa, _ = _running_loop(device, NaNs(), fault_mode=mode)
    check(loop, loop.step(qa, 0.003), "environment")
    loop, qa, _ = _running_loop(device, Zero(), fault_mode=mode, max_speed=0.01, speed_limit=0.005)
    check(loop, loop.step(qa + np.r_[0.002, -0.002, 0.002, 0.0], 0.003), "overspeed")
    loop, qa, _ = _running_loop(device, Zero(), fault_mode=mode)
    psi, theta = _rim_singular_pose(device)
    loop.step(device.actuated(device.ik(psi, theta, 0.0, 0.28)), 0.0035)
    assert loop.fault is not None and loop.fault.kind == "singular"
    seen.add("singular")
    loop, qa, _ = _running_loop(device, Zero(), renderer=BrokenRenderer(device), fault_mode=mode)
    check(loop, loop.step(qa, 0.003), "solver")
    assert seen == set(FAULT_KINDS)


def _rim_singular_pose(device):
    d = device.design
    psi = np.linspace(0.9, 1.05, 301)
    idx = [device.parallel_singularity_index(device.ik(p, d.cone_half_angle, 0.0, 0.28)) for p in psi]
    return psi[int(np.argmin(idx))], d.cone_half_angle


def test_watchdog_trips_near_a_real_parallel_singularity(device):
    """Approaching the rim singularity the loop falls to gravity compensation, not to saturated
    motors flipping with tiny requests."""
    psi, theta = _rim_singular_pose(device)
    loop = HapticLoop(device, Zero(), SafetySettings())
    q = device.ik(psi, theta, 0.0, 0.28)
    assert device.parallel_singularity_index(q) < 1e-4
    tau = loop.step(device.actuated(q), 0.0)
    assert loop.fault is not None and loop.fault.kind == "singular"
    assert np.all(np.abs(tau) <= loop.limits)


def test_a_reused_encoder_buffer_still_gives_the_velocity(device):
    """Drivers often refill one array every cycle: the loop must copy it."""
    loop = HapticLoop(device, Zero(), SafetySettings(max_speed=0.05, speed_limit=0.01))
    q = device.ik(0.3, math.radians(10), 0.0, 0.28)
    buf = device.actuated(q)
    loop.step(buf, 0.0)
    buf[3] += 0.0005  # 0.5 m/s along the shaft, same array object
    loop.step(buf, 0.001)
    buf[3] += 0.0005
    loop.step(buf, 0.002)
    assert loop.fault is not None and loop.fault.kind == "overspeed"


def test_overspeed_damping_respects_the_force_cap(device):
    s = SafetySettings(max_force=10.0, speed_limit=0.5, max_speed=2.0, overspeed_damping=50.0, ramp_time=1e-6)
    out = limit_wrench(np.r_[-50.0, 0, 0, 0, 0, 0], 1.0, np.array([1.99, 0.0, 0.0]), 1.99, s)
    assert np.linalg.norm(out[:3]) <= 10.0 + 1e-12
    huge = limit_wrench(np.r_[1e200, 0, 0, 1e200, 0, 0], 1.0, np.zeros(3), 0.0, s)
    assert np.linalg.norm(huge[:3]) == pytest.approx(10.0) and np.linalg.norm(huge[3:]) == pytest.approx(0.2)


def test_a_jumping_clock_faults_every_cycle(device):
    loop, qa, _ = _running_loop(device, Zero())
    kinds = []
    for k in range(4):
        loop.step(qa, 1.0 + k)  # one second between readings, every time
        kinds.append(loop.status)
    assert kinds == ["fault"] * 4
    assert np.all(loop.qa_dot == 0)


def test_loop_recovers_after_a_fault_with_a_new_ramp(device):
    target = device.pose(device.ik(0.3, math.radians(10), 0.0, 0.28)).placement.translation + [0.02, 0, 0]
    loop, qa, _ = _running_loop(device, Spring(target_position=target, stiffness=100.0, damping=0.0), ramp_time=0.01)
    for k in range(3, 20):
        loop.step(qa, k * 1e-3)
    assert np.linalg.norm(loop.wanted[:3]) == pytest.approx(2.0, rel=1e-3)
    loop.step(np.r_[qa[:3], np.nan], 0.020)
    tau = loop.step(qa, 0.021)
    assert loop.fault is not None and loop.status != "fault"
    assert np.linalg.norm(loop.wanted[:3]) == 0.0  # the ramp restarts at 0
    assert np.all(np.abs(tau) <= loop.limits)


def test_ramp_limits_the_first_cycles(device):
    q = device.ik(0.3, math.radians(10), 0.0, 0.28)
    p = device.pose(q).placement.translation
    loop = HapticLoop(device, Spring(target_position=p + [0.01, 0, 0], stiffness=500.0, damping=0.0),
                      SafetySettings(ramp_time=0.1))
    qa = device.actuated(q)
    forces = []
    for k in range(150):
        loop.step(qa, k * 1e-3)
        forces.append(np.linalg.norm(loop.wanted[:3]))
    forces = np.array(forces)
    assert forces[0] == 0.0
    np.testing.assert_allclose(forces[:100], 5.0 * np.arange(100) * 1e-3 / 0.1, atol=1e-9)
    assert forces[-1] == pytest.approx(5.0)


def test_force_and_torque_caps(device):
    q = device.ik(0.3, math.radians(10), 0.0, 0.28)
    p = device.pose(q).placement.translation
    loop = HapticLoop(device, Spring(target_position=p + [1.0, 0, 0], stiffness=1000.0, damping=0.0,
                                     target_rotation=np.eye(3), rotational_stiffness=100.0),
                      SafetySettings(ramp_time=0.001, max_force=3.0, max_torque=0.05))
    qa = device.actuated(q)
    for k in range(5):
        tau = loop.step(qa, k * 1e-3)
    assert np.linalg.norm(loop.wanted[:3]) == pytest.approx(3.0)
    assert np.linalg.norm(loop.wanted[3:]) == pytest.approx(0.05)
    assert np.all(np.abs(tau) <= loop.limits)


def test_bad_safety_settings():
    for kw in (dict(max_force=-1), dict(fault_mode="coast"), dict(overspeed_damping=float("nan")),
               dict(speed_limit=3.0, max_speed=2.0), dict(min_singularity_index=-1.0)):
        with pytest.raises(nhh_pin.InputError):
            SafetySettings(**kw)
    with pytest.raises(nhh_pin.InputError, match="normal"):
        VirtualWall(point=[0, 0, 0], normal=[0, 0, 0])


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


def test_closed_loop_wall(device):
    res = simulate_wall_push(device, duration=1.6, push_time=1.0)
    k = res.wall.stiffness
    steady = res.t > 1.3
    pen = res.penetration[steady]
    assert pen.mean() == pytest.approx(0.01 * 200 / (k + 200), rel=0.02)
    assert np.abs(res.rendered[steady] - k * pen).max() < 1e-3  # N
    assert np.all(np.abs(res.motor) <= res.limits + 1e-12)
    assert not res.events
