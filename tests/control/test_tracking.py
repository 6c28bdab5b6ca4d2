"""Pose tracking: never a normal status on a wrong configuration, through singular lobes, glitches, mode changes."""

import math

import numpy as np
import pinocchio as pin
import pytest
from helpers import still_environment

from nhh_pin.analysis.pose_sensing import replay, rim_path, workspace_path
from nhh_pin.control import NORMAL_STATUSES, HapticLoop
from nhh_pin.hardware import SimulatedIMU

DT = 1e-3



def test_replay_through_every_rim_lobe_with_the_imu_is_never_wrong_in_normal_status(device):
    t, poses = workspace_path(device, duration=8.0)
    res = replay(device, t, poses, SimulatedIMU(seed=3))
    assert res.min_index < 2e-4  # the gesture does cross singular zones
    assert res.statuses.get("uncertain", 0) > 0  # ... and the loop knew it
    assert res.wrong_normal == 0 and res.worst_normal_error < 1e-9
    assert not res.faults  # and the IMU re-established the mode every time: no fault, no unhomed cycle
    assert sum(v for s, v in res.statuses.items() if s in NORMAL_STATUSES) > 0.9 * res.cycles
    # the traces agree with the counts
    assert np.isfinite(res.error).all() and (res.error[[s in NORMAL_STATUSES for s in res.status]] < 1e-9).all()


@pytest.mark.parametrize("phi_deg, T", [(-50, 0.22), (0, 0.332), (40, 0.22)])
def test_rim_turns_with_the_imu_are_never_wrong_in_normal_status(device, phi_deg, T):
    t, poses = rim_path(device, math.radians(phi_deg), T, duration=4.0)
    res = replay(device, t, poses, SimulatedIMU(seed=5))
    assert res.wrong_normal == 0 and not res.faults


def test_without_the_imu_the_pose_is_lost_not_guessed(device):
    t, poses = workspace_path(device, duration=4.0)
    res = replay(device, t, poses, None)
    assert res.wrong_normal == 0
    assert res.faults.get("pose_lost", 0) >= 1  # the singular stretch cannot be followed blind
    assert res.statuses.get("unhomed", 0) > 0  # and it stays unhomed: no wrench until homed again


def test_a_one_cycle_encoder_glitch_never_leaves_the_loop_on_a_wrong_mode(device, rng):
    """72 trials of a 1 rad glitch on one base joint, at random poses with several modes."""
    imu = SimulatedIMU(seed=8)
    wrong = 0
    for trial in range(72):
        while True:
            q = device.ik(*device.random_pose(rng))
            if (len(device.assembly_modes(device.actuated(q))) >= 2
                    and device.parallel_singularity_index(q, check_closure=False) > 1e-3):
                break
        loop = HapticLoop(device, still_environment())
        loop.start(q)
        qa = device.actuated(q)
        R = device.kinematics.shaft_rotation(q)
        glitch = qa.copy()
        glitch[trial % 3] += 1.0 if trial % 2 else -1.0
        k = 0
        for reading in [qa] * 3 + [glitch] + [qa] * 80:
            loop.step(reading, k * DT, imu.measure(R))
            k += 1
            if loop.status in NORMAL_STATUSES and np.abs(loop.q - q).max() > 1e-6:
                wrong += 1
        assert loop.status in NORMAL_STATUSES, (trial, loop.status, loop.fault)  # the pose was kept through it
        assert np.abs(loop.q - q).max() < 1e-9
        assert loop.watchdog.counts["encoder_jump"] == 1 and loop.watchdog.counts["pose_lost"] == 0
    assert wrong == 0


def test_an_imu_disagreement_loses_the_pose(device):
    q = device.ik(0.3, math.radians(10), 0.0, 0.28)
    loop = HapticLoop(device, still_environment())
    loop.start(q)
    qa = device.actuated(q)
    R = device.kinematics.shaft_rotation(q)
    loop.step(qa, 0.0, R)
    assert loop.status == "exact"
    far = pin.exp3(np.array([0.0, 1.0, 0.0]) * math.radians(20)) @ R  # the IMU says 20 deg elsewhere
    tau = loop.step(qa, DT, far)
    assert loop.status == "fault" and loop.fault.kind == "pose_lost"
    assert "cannot re-establish it" in loop.fault.message  # an attempt was due, and the IMU matched no mode
    assert loop.q is None and loop.tracker.status == "unhomed" and np.abs(tau).max() <= 0.08 + 1e-12
    for k in range(2, 80):  # the IMU agrees again: re-established from it (an attempt every 50 ms), then rendering
        loop.step(qa, k * DT, R)
    assert loop.status == "exact" and np.abs(loop.q - q).max() < 1e-9


def test_an_unhomed_loop_is_established_from_the_imu_where_it_can_tell(device, rng):
    imu = SimulatedIMU(seed=1)
    established = held = 0
    for _ in range(12):
        q = device.ik(*device.random_pose(rng))
        qa = device.actuated(q)
        R = device.kinematics.shaft_rotation(q)
        loop = HapticLoop(device, still_environment())
        tau = loop.step(qa, 0.0)  # no IMU yet: unhomed, nothing rendered
        assert loop.status == "unhomed" and np.all(tau == 0.0)
        for k in range(1, 30):
            loop.step(qa, k * DT, imu.measure(R))
        if loop.status in NORMAL_STATUSES:
            established += 1
            assert np.abs(loop.q - q).max() < 1e-9  # established on the true mode, never another
        else:
            held += 1
            assert loop.status == "unhomed" and np.all(loop.step(qa, 30 * DT, imu.measure(R)) == 0.0)
    assert established >= 8  # most poses: the IMU tells the modes apart


def test_an_imu_that_sees_the_twin_mode_moves_the_tracked_pose_to_it(device):
    """While tracking, the IMU reports the orientation of the other assembly mode of the same readings:
    the loop re-establishes the pose there (one attempt, allowed) and keeps rendering, on the twin; a second
    disagreement within the attempt period loses the pose instead of guessing."""
    q = device.ik(math.pi / 2, math.radians(25), 0.0, 0.28)
    qa = device.actuated(q)
    twins = [m for m in device.assembly_modes(qa) if np.abs(m - q).max() > 1e-6]
    assert len(twins) == 1
    twin = twins[0]
    R, R_twin = device.kinematics.shaft_rotation(q), device.kinematics.shaft_rotation(twin)
    loop = HapticLoop(device, still_environment())
    loop.start(q)
    loop.step(qa, 0.0, R)
    assert loop.status == "exact" and np.abs(loop.q - q).max() < 1e-12
    loop.step(qa, DT, R_twin)  # the IMU is right, the tracked mode was not
    assert loop.status in NORMAL_STATUSES and loop.fault is None
    assert np.abs(loop.q - twin).max() < 1e-9
    np.testing.assert_allclose(loop.state.rotation @ np.array([0.0, 0.0, 1.0]),
                               R_twin @ np.array([0.0, 0.0, 1.0]), atol=1e-9)
    loop.step(qa, 2 * DT, R)  # and back at once: no attempt is due yet, the pose is lost, not guessed
    assert loop.status == "fault" and loop.fault.kind == "pose_lost"
    assert "disagrees with the tracked pose" in loop.fault.message and "cannot re-establish" not in loop.fault.message


def test_a_reading_the_warm_step_refuses_with_an_imu_that_sees_neither_pose_loses_it_at_that_cycle(device):
    """Right after an IMU attempt (none due), a reading the warm step cannot follow and an IMU that does not see
    the tracked pose: the pose is lost, and the event carries the cycle's time and both reasons."""
    q = device.ik(math.pi / 2, math.radians(25), 0.0, 0.28)
    qa = device.actuated(q)
    twin = next(m for m in device.assembly_modes(qa) if np.abs(m - q).max() > 1e-6)
    R, R_twin = device.kinematics.shaft_rotation(q), device.kinematics.shaft_rotation(twin)
    loop = HapticLoop(device, still_environment())
    loop.start(q)
    loop.step(qa, 0.0, R)
    loop.step(qa, DT, R_twin)  # an attempt: the pose moves to the twin
    assert np.abs(loop.q - twin).max() < 1e-9
    loop.step(qa + np.array([0.6, 0.0, 0.0, 0.0]), 2 * DT, R)  # 0.6 rad in 1 ms, and the IMU back on q
    assert loop.status == "fault" and loop.fault.kind == "pose_lost"
    assert loop.fault.t == 2 * DT
    assert loop.fault.message.endswith("the IMU does not see the tracked pose")


def test_an_unhomed_loop_whose_imu_matches_no_mode_stays_unhomed(device):
    q = device.ik(0.3, math.radians(10), 0.0, 0.28)
    qa = device.actuated(q)
    far = pin.exp3(np.array([1.0, 0.0, 0.0]) * math.radians(40)) @ device.kinematics.shaft_rotation(q)
    loop = HapticLoop(device, still_environment())
    for k in range(5):
        tau = loop.step(qa, k * DT, far)
        assert loop.status == "unhomed" and loop.fault is None and loop.q is None
        assert np.all(np.abs(tau) <= loop.limits)
    assert loop.tracker.status == "unhomed"
