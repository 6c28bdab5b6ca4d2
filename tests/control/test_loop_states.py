"""What the haptic loop leaves in its public state when it renders nothing (unhomed, stopped, ramping
down) and how long it tolerates readings that jump away, measured late in a run (t far from 0)."""

import math

import numpy as np
import pytest
from helpers import still_environment

from nhh_pin.control import HapticLoop, SafetySettings, TrackingSettings
from nhh_pin.control.environments import Spring

DT = 1e-3
POSE = (0.3, math.radians(10), 0.0, 0.28)



def _assert_renders_nothing(loop):
    assert loop.wanted.shape == (6,) and not loop.wanted.any()


def test_unhomed_the_velocity_estimate_still_follows_the_encoders(device):
    """Before a pose is known the rates are filtered all the same (ready for the first pose), and
    nothing is rendered: zero wrench, fade 0, zero torque."""
    loop = HapticLoop(device, still_environment())
    qa0 = device.actuated(device.ik(*POSE))
    rate = np.array([0.2, -0.1, 0.05, 0.01])  # [rad/s, m/s]
    t0 = 50.0
    for k in range(400):
        tau = loop.step(qa0 + rate * k * DT, t0 + k * DT)
        assert loop.status == "unhomed" and not tau.any()
    np.testing.assert_allclose(loop.qa_dot, rate, rtol=1e-6)
    _assert_renders_nothing(loop)
    assert loop.fade == 0.0


def test_stopping_and_ramping_down_clear_the_wanted_wrench(device):
    loop = HapticLoop(device, Spring(target_position=[0.1, 0.0, 0.3], stiffness=2000.0),
                      SafetySettings(ramp_time=1e-3))
    q = device.ik(*POSE)
    loop.start(q)
    qa = device.actuated(q)
    for k in range(30):
        loop.step(qa + [0, 0, 0, 1e-6 * k], k * DT)
    assert np.abs(loop.wanted).max() > 1.0 and np.abs(loop.command).max() > 0.1
    previous = loop.command
    tau = loop.ramp_down()
    _assert_renders_nothing(loop)
    assert np.abs(tau - previous).max() == pytest.approx(loop.safety.max_torque_step)  # towards zero, at the limit
    assert np.all(np.abs(tau) <= np.abs(previous))
    loop.step(qa, 30 * DT)
    assert np.abs(loop.wanted).max() > 1.0
    loop.motors_stopped()
    _assert_renders_nothing(loop)
    np.testing.assert_array_equal(loop.command, 0.0)


@pytest.mark.parametrize("lasting, lost", [(0.19, False), (0.21, True)])
def test_readings_that_keep_jumping_lose_the_pose_after_the_timeout_late_in_a_run(device, lasting, lost):
    """A motor that slipped a turn on its capstan near the rim (as in test_loop_defences.py), no IMU:
    every reading is refused (the pose is kept) until the jump timeout (0.2 s here), then the pose is
    lost and only a homing re-establishes it; the clock starts far from 0."""
    pose0 = np.array([0.67, 0.4515, 0.4005, 0.2809])
    t0, settle = 1000.0, 20
    loop = HapticLoop(device, still_environment(), tracking=TrackingSettings(jump_timeout=0.2))
    loop.start(device.ik(*pose0))
    for k in range(settle + int(round(lasting / DT)) + 1):
        w = 2 * math.pi * k * DT
        q = device.ik(*(pose0 + [0.003 * math.sin(2 * w), 0.0, 0.01 * math.sin(1.3 * w), 0.0]))
        reading = device.actuated(q)
        if k > settle:
            reading[2] += 2 * math.pi / 4.1  # one motor turn through the 4.1 capstan
        loop.step(reading, t0 + k * DT)
        if k == settle:
            assert loop.status == "exact"
    kinds = [e.kind for e in loop.events]
    assert kinds[0] == "encoder_jump" and loop.events[0].t == t0 + (settle + 1) * DT
    if not lost:
        assert loop.q is not None and "pose_lost" not in kinds
        return
    assert loop.q is None and kinds.count("pose_lost") == 1
    message = next(e.message for e in loop.events if e.kind == "pose_lost")
    assert "for 200 ms" in message and "home the device again" in message


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "python"])
def test_after_a_lost_pose_a_fault_never_commands_the_old_pose_gravity(device, compiled):
    """In fault mode "gravity" a fault holds the last pose's gravity compensation; once the pose is
    lost that pose is gone: a fault right after the next start commands nothing."""
    loop = HapticLoop(device, still_environment(), SafetySettings(fault_mode="gravity"), compiled=compiled)
    q = device.ik(*POSE)
    loop.start(q)
    qa = device.actuated(q)
    for k in range(20):
        loop.step(qa + [0.3 * k * DT, 0, 0, 0], k * DT)
    gravity = loop.command
    assert np.abs(gravity).max() > 1e-3  # the compensation held at this pose
    loop.step(np.r_[qa[:3], np.nan], 20 * DT)  # a fault in gravity mode holds it
    assert loop.fault.kind == "non_finite_encoder"
    np.testing.assert_allclose(loop.command, gravity, atol=1e-3)
    assert loop.wanted.shape == (6,) and not loop.wanted.any()
    loop.step(qa + [1.0, 0, 0, 0], 21 * DT)  # a jump no warm step follows (no IMU): the pose is lost
    assert loop.q is None and loop.fault.kind == "pose_lost"
    for k in range(22, 40):
        tau = loop.step(qa, k * DT)
    np.testing.assert_array_equal(tau, 0.0)
    loop.start(q)
    tau = loop.step(np.r_[qa[:3], np.nan], 40 * DT)  # the first reading after the start is garbage
    assert loop.fault.kind == "non_finite_encoder"
    np.testing.assert_array_equal(tau, 0.0)


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "python"])
def test_a_loop_established_from_the_imu_after_unhomed_cycles_renders_from_rest(device, compiled):
    """Unhomed cycles keep no handle placement: once the IMU establishes the pose, the handle's
    twist starts from the new pose, not from anything before."""
    q = device.ik(*POSE)
    qa = device.actuated(q)
    R = device.kinematics.shaft_rotation(q)
    loop = HapticLoop(device, still_environment(), compiled=compiled)
    for k in range(5):
        loop.step(qa, k * DT)  # no IMU yet
    assert loop.status == "unhomed"
    for k in range(5, 40):
        loop.step(qa, k * DT, R)
    assert loop.status == "exact" and np.abs(loop.q - q).max() < 1e-9
    assert np.linalg.norm(loop.state.linear_velocity) < 1e-12 and np.linalg.norm(loop.state.angular_velocity) < 1e-12
