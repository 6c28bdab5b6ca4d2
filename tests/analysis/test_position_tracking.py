"""Position control in closed loop on the realistic twin: the benchmark's tracking error, the jam stop."""

import math
from pathlib import Path

import numpy as np
import pytest
from helpers import MODULE_SCOPE

import nhh_pin
from nhh_pin.analysis.position_tracking import circle_path, simulate_tracking
from nhh_pin.control import PositionLoop, PositionSettings
from nhh_pin.hardware import DeployedLoop, Encoders, SimulatedDevice, TwinErrors

KNEE = Path(__file__).resolve().parents[2] / "docs" / "synthesis_knee.toml"
CENTRE, RADIUS = np.array([0.02, -0.01, 0.27]), 0.03
NORMAL = np.cross([0.0, 1.0, 0.0], [0.6, 0.0, 0.8])


@pytest.fixture(scope=MODULE_SCOPE)
def designs():
    devices = {"paper": nhh_pin.load(), "knee": nhh_pin.load(nhh_pin.Design.load(KNEE))}
    return {name: (dev, circle_path(dev)) for name, dev in devices.items()}


def _twin(dev, seed):
    return SimulatedDevice(dev, dev.home(), held_until=0.1, errors=TwinErrors(), seed=seed)


def test_the_benchmark_is_a_2_s_circle_at_0_1_m_per_s(designs):
    for dev, traj in designs.values():
        p = traj.handle_positions(dev)  # forward placement of the ik's configurations
        np.testing.assert_allclose(np.linalg.norm(p - CENTRE, axis=1), RADIUS, atol=1e-12)
        np.testing.assert_allclose((p - CENTRE) @ NORMAL, 0.0, atol=1e-12)
        speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / traj.dt
        assert traj.duration == pytest.approx(2.0, abs=1e-3)
        assert 0.0999 < speed.max() <= 0.1 * (1 + 1e-6)


@pytest.mark.parametrize("name", ["paper", "knee"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_tracking_on_the_realistic_twin_is_within_half_a_millimetre_rms(designs, name, seed):
    dev, traj = designs[name]
    res = simulate_tracking(dev, _twin(dev, seed), traj, PositionLoop(dev))
    assert res.stop_time is None and not res.events
    inside = res.t <= traj.duration + 1e-9
    assert inside.sum() == traj.samples
    # the summary is the arrays' (the true handle from the twin's configuration, the reference's by fk of the plan)
    err = np.linalg.norm(res.position - res.reference, axis=1)
    assert res.rms == pytest.approx(math.sqrt(np.mean(err[inside] ** 2)), rel=1e-12)
    assert res.max == pytest.approx(err[inside].max(), rel=1e-12)
    np.testing.assert_allclose(np.linalg.norm(res.reference - CENTRE, axis=1), RADIUS, atol=1e-12)
    assert 1e-6 < res.rms <= 5e-4  # the twin is not the model: an error there is, within the bound
    assert res.max < 1e-3
    assert (np.abs(res.motor) <= dev.transmission.nominal + 1e-12).all()


def test_the_integral_term_is_what_beats_the_unknown_friction(designs):
    dev, traj = designs["paper"]
    pid = simulate_tracking(dev, _twin(dev, 0), traj, PositionLoop(dev))
    pd = simulate_tracking(dev, _twin(dev, 0), traj, PositionLoop(dev, PositionSettings(ki=(0.0, 0.0, 0.0, 0.0))))
    assert pd.stop_time is None
    # the twin's motor Coulomb friction, 0.01-0.03 N m through the capstans, against the stiffness alone
    assert pd.rms > 2 * pid.rms


@pytest.mark.parametrize("speed", ["fastest", "moderate"])
@pytest.mark.parametrize("joint", [0, 1, 2, 3])
def test_a_jammed_joint_trips_the_tracking_stop_within_20_ms_motors_off(designs, joint, speed):
    dev, traj = designs["paper"]
    middle = slice(300, traj.samples - 300)
    rates = np.abs(traj.qd[middle, joint])
    if speed == "fastest":
        k = middle.start + int(np.argmax(rates))
    else:  # 0.4 rad/s or 0.04 m/s: the position bound alone (10 mrad, 1 mm) would take 25 ms
        k = middle.start + int(np.argmin(np.abs(rates - (0.04 if joint == 3 else 0.4))))
    at = k * traj.dt
    twin = _twin(dev, joint)
    loop = PositionLoop(dev)
    res = simulate_tracking(dev, twin, traj, loop, on_start=lambda t0: twin.jam(t0 + at, (joint,)),
                            after_stop=0.1)
    assert res.stop_time is not None and loop.status == "stopped"
    assert 0.0 <= res.stop_time - at <= 0.020
    assert loop.stop is res.events[-1] and loop.stop.kind == "tracking_error"
    assert "beyond the bound" in loop.stop.message and "motors off" in loop.stop.message
    # motors off: from the stop on, every command steps towards zero by at most the slew limit, then stays at 0
    after = res.motor[res.t >= res.stop_time - 1e-9]
    step = loop.settings.safety.max_torque_step
    previous = res.motor[res.t < res.stop_time - 1e-9][-1]
    for tau in after:
        np.testing.assert_allclose(tau, np.sign(previous) * np.maximum(np.abs(previous) - step, 0.0), atol=1e-15)
        previous = tau
    n_zero = int(math.ceil(np.abs(res.motor).max() / step)) + 1
    assert after.shape[0] > n_zero + 50 and not after[n_zero:].any()
    # the jam is the twin's: its joint holds its value from the jam on, while its reference moved on
    jammed = res.joints[res.t >= at + traj.dt, joint]
    assert np.ptp(jammed) < 1e-9 and np.abs(traj.qd[k, joint]) * 0.004 > 1e-4


def test_a_joint_space_move_ends_on_its_goal_to_the_encoders_offsets(designs):
    dev, _ = designs["paper"]
    goal = (0.8, 0.3, 0.2, 0.30)
    twin = _twin(dev, 4)
    loop = PositionLoop(dev)
    deployed = DeployedLoop(loop, Encoders.for_device(dev), twin.drive)
    deployed.home(twin)
    plan = loop.move_to(goal, space="joint")
    for _ in range(plan.samples + 1000):
        deployed.cycle(twin)
    assert loop.status == "holding" and loop.stop is None
    # the integral removes the static error: what is left is the twin's encoder offsets (<= 2 counts per motor
    # after homing), through the handle Jacobian at the goal
    q_goal = dev.ik(*goal)
    p_goal = dev.pose(q_goal).placement.translation
    error = np.linalg.norm(dev.pose(twin.q, check_closure=False).placement.translation - p_goal)
    resolution = Encoders.for_device(dev).resolution
    reach = np.abs(dev.handle_jacobian(q_goal)[:3]) @ (2.0 * resolution)
    assert error <= np.linalg.norm(reach) + 2e-5  # (+ a few um of friction's stick)
    assert (np.abs(twin.q[dev.actuated_idx] - dev.actuated(q_goal)) <= 3 * resolution).all()
