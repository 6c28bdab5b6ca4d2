"""PositionLoop's life cycle: a reset acknowledges the stop, a clock that jumps pauses the reference, what follow()
accepts (another device's trajectory, jerks), motor limits no larger than the motors' peak torques."""

import dataclasses
import math

import numpy as np
import pytest

import nhh_pin
from nhh_pin.control import HapticLoop, PositionLoop, PositionSettings, WrenchRenderer, joint_move
from nhh_pin.control.environments import ConstantWrench
from nhh_pin.errors import ClosureViolation, InputError, NhhError
from nhh_pin.hardware import DeployedLoop, SimulatedDevice

PATHS = [pytest.param(True, id="compiled"), pytest.param(False, id="python")]
DT = 1e-3
GOAL = (0.3, 0.1, 0.0, 0.28)


def _moving(device, compiled):
    loop = PositionLoop(device, compiled=compiled)
    loop.start()
    plan = loop.move_to(GOAL, space="joint")
    return loop, plan


@pytest.mark.parametrize("compiled", PATHS)
def test_reset_acknowledges_the_latched_stop(device, compiled):
    loop = PositionLoop(device, compiled=compiled)
    loop.start()
    qa0 = device.actuated(device.home())
    loop.step(qa0, 0.0)
    loop.step(qa0 + np.array([0.0, 0.0, 0.02, 0.0]), DT)  # 2 bounds off: the stop
    stop = loop.stop
    assert stop is not None and loop.fault is stop
    loop.reset()
    assert loop.stop is None and loop.fault is None  # acknowledged: no longer the active fault ...
    assert loop.watchdog.last_fault is stop and loop.events[-1] is stop  # ... and still on record
    loop.step(qa0, 2 * DT)
    assert loop.status == "idle"
    loop.hold()
    loop.step(qa0, 3 * DT)
    assert loop.status == "holding"  # no recovery period left over from the acknowledged stop


@pytest.mark.parametrize("compiled", PATHS)
@pytest.mark.parametrize("jump", [-0.5, -2 * DT])
def test_a_clock_that_jumps_back_pauses_the_reference_instead_of_replaying_its_plan(device, compiled, jump):
    """A jump back used to replay the plan from its start (far from the handle: a false stop)."""
    loop, plan = _moving(device, compiled)
    ref_loop, _ = _moving(device, compiled)  # the same move on a steady clock
    k_jump = plan.samples // 3  # mid-move
    t = 10.0
    for k in range(k_jump):
        loop.step(plan.q[k], t + k * DT)
        ref_loop.step(plan.q[k], t + k * DT)
    t_bad = t + (k_jump - 1) * DT + jump  # the clock jumps
    loop.step(plan.q[k_jump - 1], t_bad)
    assert loop.fault is not None and loop.fault.kind == "clock"
    for m in range(1, 40):  # after the jump the reference goes on from where it was, as on the steady clock
        k = k_jump - 1 + m
        loop.step(plan.q[k], t_bad + m * DT)
        ref_loop.step(plan.q[k], t + k * DT)
        np.testing.assert_allclose(loop.reference, ref_loop.reference, rtol=0, atol=1e-12)
    assert loop.stop is None and loop.status == "moving"


@pytest.mark.parametrize("bad", ["nan", "stall"])
def test_a_run_of_bad_readings_or_a_stall_mid_move_keeps_the_reference_in_real_time(device, bad):
    """The device moves on meanwhile (the drive holds its last current): a reference paused over the gap would lag
    the handle into a false stop (an independent review's runs: 5 NaN readings, a 6 ms stall)."""
    twin = SimulatedDevice(device, device.home(), held_until=math.inf)
    loop = PositionLoop(device)
    deployed = DeployedLoop(loop, twin.encoders, twin.drive)
    deployed.home(twin)
    twin.held_until = twin.t
    plan = loop.move_to(GOAL, space="joint")
    for _ in range(plan.samples // 3):
        deployed.cycle(twin)
    currents = twin.drive.currents(loop.command)
    for _ in range(6):  # six cycles without a usable reading (NaN counts) or without the loop (a stall)
        if bad == "nan":
            twin.read()
            loop.step(np.full(4, math.nan), twin.t)
        twin.write(currents)
    for _ in range(plan.samples):
        deployed.cycle(twin)
    assert loop.stop is None, loop.stop
    assert loop.watchdog.counts["clock" if bad == "stall" else "non_finite_encoder"] >= 1


def test_follow_refuses_another_devices_trajectory(device):
    knee = nhh_pin.load(nhh_pin.Design.load("docs/synthesis_knee.toml"))
    loop = PositionLoop(device)
    loop.start()
    s = loop.settings
    pose = (0.2, 0.1, 0.0, 0.28)
    theirs = joint_move(knee, knee.ik(*pose), knee.ik(0.25, 0.1, 0.0, 0.28), s.max_velocity, s.max_acceleration,
                        s.max_jerk, DT)
    with pytest.raises(ClosureViolation):
        loop.follow(theirs)  # another design's configurations do not close this one's loops
    ours = joint_move(device, device.home(), device.ik(*pose), s.max_velocity, s.max_acceleration, s.max_jerk, DT)
    for field, scale, match in (("gravity", 1.1, "gravity differs"), ("inertia", 0.9, "inertia differs")):
        with pytest.raises(InputError, match=match):  # another mass model's feed-forward
            loop.follow(dataclasses.replace(ours, **{field: np.asarray(getattr(ours, field)) * scale}))
    with pytest.raises(InputError, match="actuated joints"):
        loop.follow(dataclasses.replace(ours, q=np.asarray(ours.q) + 1e-6))
    loop.follow(ours)  # (its own: accepted)


def test_follow_refuses_a_jerk_beyond_the_stop_jerk(device):
    loop = PositionLoop(device)
    loop.start()
    s = loop.settings
    plan = joint_move(device, device.home(), device.ik(*GOAL), s.max_velocity, s.max_acceleration, s.max_jerk, DT)
    qdd = np.array(plan.qdd)
    k = plan.samples // 2
    qdd[k:, 2] += 1.5 * s.stop_jerk[2] * DT  # an acceleration step of 1.5 stop_jerk dt at sample k
    with pytest.raises(InputError, match=rf"theta3 \[rad/s\^3\] jerk .* at t = 0.{k - 1:03d}"):
        loop.follow(dataclasses.replace(plan, qdd=qdd))
    qdd = np.array(plan.qdd)
    qdd[:, 0] += 1.2 * s.stop_jerk[0] * DT  # smooth, but starts away from the held reference's zero acceleration
    with pytest.raises(InputError, match="starts at an acceleration"):
        loop.follow(dataclasses.replace(plan, qdd=qdd))
    coarse = dataclasses.replace(plan, dt=0.05, qdd=np.full_like(qdd, 0.0) + [25.0, 0, 0, 0])  # no jerk inside
    with pytest.raises(InputError, match="starts at an acceleration"):  # the step at its start is one cycle's
        loop.follow(coarse)
    loop.follow(plan)


def test_a_planned_move_meets_its_jerk_limit_as_the_check_measures_it(device):
    s = PositionSettings()
    plan = joint_move(device, device.home(), device.ik(*GOAL), s.max_velocity, s.max_acceleration, s.max_jerk, DT)
    plan.check(s.max_velocity, s.max_acceleration, s.max_jerk)  # ruckig's exact accelerations: within the limit
    jerk = np.abs(np.diff(plan.qdd, axis=0)).max(axis=0) / DT
    assert (jerk > 0.9 * np.array(s.max_jerk))[:3].any()  # (and the plan uses it)
    with pytest.raises(InputError, match="jerk"):
        plan.check(s.max_velocity, s.max_acceleration, 0.9 * np.array(s.max_jerk))


def test_motor_limits_above_the_peak_torque_are_refused(device):
    peak = device.transmission.peak
    assert np.array_equal(PositionLoop(device, limit=peak).limits, peak)
    for limit in (peak * [1, 1, 1.01, 1], [math.inf] * 4, [[0.4, 0.4], [0.4, 0.4]], ["0.5"] * 4, [0.5, 0.5, 0.5, 0]):
        with pytest.raises(InputError, match="limit"):
            PositionLoop(device, limit=limit)
    with pytest.raises(InputError, match="motor 2's limit .* above its peak torque"):
        HapticLoop(device, ConstantWrench(np.zeros(6)), renderer=WrenchRenderer(device, limit=peak * [1, 1.5, 1, 1]))
    assert np.array_equal(HapticLoop(device, ConstantWrench(np.zeros(6)), limit="peak").limits, peak)


def test_homing_is_the_explicit_recovery_from_a_jam_stop(device):
    """A jammed joint latches the stop; homing (the device at its home, the loop reset) releases it, on record."""
    twin = SimulatedDevice(device, device.home(), held_until=math.inf)  # held at its home for the homing ...
    loop = PositionLoop(device)
    deployed = DeployedLoop(loop, twin.encoders, twin.drive)
    deployed.home(twin)
    twin.held_until = twin.t  # ... and let go
    plan = loop.move_to(GOAL, space="joint")
    twin.jam(twin.t + 0.1, [1])  # theta2 blocked 0.1 s into the move
    for _ in range(plan.samples):
        deployed.cycle(twin)
    stop = loop.stop
    assert stop is not None and stop.kind == "tracking_error" and "theta2" in stop.message
    for call in (lambda: loop.move_to(GOAL), lambda: loop.move_to(GOAL, space="joint"), loop.hold,
                 lambda: loop.follow(plan)):  # the stop named first, whatever else is wrong with the call
        with pytest.raises(NhhError, match="tracking stop is latched"):
            call()
    freed = SimulatedDevice(device, device.home(), held_until=math.inf)  # the jam cleared, the device at its home
    deployed.home(freed)
    freed.held_until = freed.t
    assert loop.stop is None and loop.fault is None and stop in loop.events  # (the handle fell onto the end stop)
    for _ in range(50):
        deployed.cycle(freed)
    assert loop.stop is None and loop.fault is None and loop.status == "holding"
