"""Trajectories of position control: planned within their limits, through the kinematics, bad input refused."""

import math

import numpy as np
import pytest

import nhh_pin
from nhh_pin.control import JointTrajectory, handle_move, handle_trajectory, joint_move, task_poses, time_scaled_path
from nhh_pin.errors import ClosureViolation, InputError, JointLimitError, NhhError, UnreachablePose

V = np.array([2.0, 2.0, 2.0, 0.2])
A = np.array([20.0, 20.0, 20.0, 2.0])
J = np.array([400.0, 400.0, 400.0, 40.0])


def test_a_joint_move_meets_its_limits_and_its_ends(device):
    q0, q1 = device.home(), device.ik(0.4, 0.2, 0.15, 0.3)
    traj = joint_move(device, q0, q1, V, A, J)
    np.testing.assert_allclose(traj.q[0], device.actuated(q0), atol=1e-12)
    np.testing.assert_allclose(traj.q[-1], device.actuated(q1), atol=1e-12)
    np.testing.assert_allclose(traj.configurations[-1], q1, atol=1e-9)  # same assembly mode as the goal
    np.testing.assert_allclose(traj.qd[[0, -1]], 0.0, atol=1e-9)
    assert (np.abs(traj.qd) <= V * (1 + 1e-9)).all() and (np.abs(traj.qdd) <= A * (1 + 1e-9)).all()
    jerk = np.diff(traj.qdd, axis=0) / traj.dt  # finite differences of ruckig's accelerations
    assert (np.abs(jerk) <= J * 1.01).all()
    # ruckig's rates are the derivative of its positions (central differences, O(dt^2))
    fd = (traj.q[2:] - traj.q[:-2]) / (2 * traj.dt)
    np.testing.assert_allclose(traj.qd[1:-1], fd, atol=J.max() * traj.dt**2)
    # time-synchronised: at least one joint reaches a limit (time-optimal), all end together
    assert np.isclose(np.abs(traj.qd) / V, 1.0, atol=1e-6).any() or np.isclose(np.abs(traj.qdd) / A, 1.0,
                                                                                  atol=1e-6).any()
    # the configurations close the loops and carry the joints; the gravity is the device's at each
    for k in range(0, traj.samples, 97):
        assert device.closure_residual(traj.configurations[k]) < 1e-10
        np.testing.assert_allclose(device.actuated(traj.configurations[k]), traj.q[k], atol=1e-12)
        np.testing.assert_allclose(traj.gravity[k], device.gravity_motor_torques(traj.configurations[k]), atol=1e-14)


def test_the_circle_follows_its_path_at_its_speed(device):
    c, r = np.array([0.02, -0.01, 0.27]), 0.03
    e1, e2 = np.array([0.0, 1.0, 0.0]), np.array([0.6, 0.0, 0.8])

    def path(s):
        a = s / r
        return c + r * (np.cos(a)[:, None] * e1 + np.sin(a)[:, None] * e2), np.full(s.size, 0.1)

    traj = time_scaled_path(device, path, 0.15, 0.1, 1.0, 20.0)
    p = traj.handle_positions(device)  # forward placement of the ik's configurations
    np.testing.assert_allclose(np.linalg.norm(p - c, axis=1), r, atol=1e-12)
    np.testing.assert_allclose((p - c) @ np.cross(e1, e2), 0.0, atol=1e-12)
    phi = [device.pose(q).phi for q in traj.configurations[::50]]
    np.testing.assert_allclose(phi, 0.1, atol=1e-12)
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / traj.dt
    assert speed.max() <= 0.1 * (1 + 1e-6) and speed.max() > 0.0999
    arc = np.linalg.norm(np.diff(p, axis=0), axis=1).sum()
    assert arc == pytest.approx(0.15, rel=1e-4)
    assert traj.duration == pytest.approx(0.15 / 0.1 + 0.1 / 1.0 + 1.0 / 20.0, abs=2e-3)  # cruise + the ramps


def test_a_handle_move_ends_at_its_goal_within_the_cone(device):
    goal = (2.0, 0.4, -0.3, 0.24)
    traj = handle_move(device, device.ik(-1.0, 0.35, 0.2, 0.32), goal, 0.15, 1.0, 20.0, 1.0, 5.0, 100.0)
    end = device.pose(traj.configurations[-1])
    assert (end.psi, end.theta, end.phi, end.T) == pytest.approx(goal, abs=1e-9)
    p = traj.handle_positions(device)
    tilt = np.arctan2(np.hypot(p[:, 0], p[:, 1]), p[:, 2])
    assert tilt.max() <= device.design.workspace.cone_half_angle
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / traj.dt
    assert speed.max() <= 0.15 * 1.001
    twist = np.abs(np.diff([device.pose(q).phi for q in traj.configurations])) / traj.dt
    assert twist.max() <= 1.0 * 1.001


def test_a_handle_move_too_fast_for_a_joint_is_slowed_down_along_the_same_path(device, monkeypatch):
    """Near the reach theta2 turns fast for a slow handle: with the joint limits given, the move is the same path
    slowed down until every joint is within them (it was refused)."""
    from nhh_pin.control import trajectory

    q0, goal = device.home(), (-1.0, math.radians(24.0), 0.0, 0.25)
    limits = (0.1, 1.0, 20.0, 1.0, 5.0, 100.0)
    V, A = np.array([3.0, 3.0, 3.0, 0.3]), np.array([30.0, 30.0, 30.0, 3.0])
    fast = handle_move(device, q0, goal, *limits)
    with pytest.raises(InputError, match="theta2 .* rate .* exceeds the limit 3"):
        fast.check(V, A)
    slow = handle_move(device, q0, goal, *limits, joint_velocity=V, joint_acceleration=A)
    slow.check(V, A)
    assert np.abs(slow.qd[:, 1]).max() > 0.9 * 3.0  # as fast as the limit allows, not slower than it must
    assert slow.duration > 2 * fast.duration
    np.testing.assert_allclose(slow.configurations[-1], fast.configurations[-1], atol=1e-12)
    # the same path: every slowed handle position lies on the fast plan's polyline
    pf, ps = fast.handle_positions(device), slow.handle_positions(device)
    seg = pf[1:] - pf[:-1]
    for p in ps[::50]:
        u = np.clip(np.einsum("ij,ij->i", p - pf[:-1], seg) / np.maximum(np.einsum("ij,ij->i", seg, seg), 1e-30), 0, 1)
        assert np.linalg.norm(pf[:-1] + u[:, None] * seg - p, axis=1).min() < 1e-5
    # the claim it rests on: ruckig's profile with limits f, f^2, f^3 times is the same profile 1/f times slower
    f = 0.5
    half = handle_move(device, q0, goal, limits[0] * f, limits[1] * f**2, limits[2] * f**3, limits[3] * f,
                       limits[4] * f**2, limits[5] * f**3)
    assert half.duration == pytest.approx(fast.duration / f, abs=2 * fast.dt)
    with pytest.raises(InputError, match="give both"):
        handle_move(device, q0, goal, *limits, joint_velocity=V)
    monkeypatch.setattr(trajectory, "_SLOWDOWNS", 0)  # no slowing allowed: the error names the joint, as before
    with pytest.raises(InputError, match="theta2 .* exceeds the limit"):
        handle_move(device, q0, goal, *limits, joint_velocity=V, joint_acceleration=A)


def test_task_poses_invert_the_shaft_convention(device, rng):
    poses = np.array([device.random_pose(rng) for _ in range(20)])
    positions = np.array([device.pose(device.ik(*p)).placement.translation for p in poses])
    out = task_poses(device, positions, poses[:, 2])
    np.testing.assert_allclose(out[:, 1:], poses[:, 1:], atol=1e-12)
    np.testing.assert_allclose(np.angle(np.exp(1j * (out[:, 0] - poses[:, 0]))), 0.0, atol=1e-9)


def test_on_the_axis_psi_keeps_its_previous_value(device):
    positions = [[0.01, 0.0, 0.27], [0.0, 0.0, 0.27], [0.0, 0.0, 0.28]]
    out = task_poses(device, positions, [0.0, 0.0, 0.0])
    assert out[1, 0] == out[2, 0] == out[0, 0] == pytest.approx(math.atan2(0.01, 0.0))


@pytest.mark.parametrize("positions, phi, what", [
    ([[0.2, 0.0, 0.2]], [0.0], "tilt"),  # 45 deg of tilt: outside the 26 deg cone
    ([[0.0, 0.0, 0.2]], [0.0], "below the stroke"),
    ([[0.0, 0.0, 0.34]], [0.0], "beyond the stroke"),
    ([[0.0, 0.0, 0.3]], [1.2], "|phi|"),
])
def test_a_pose_outside_the_task_workspace_is_refused_with_what_is_out(device, positions, phi, what):
    with pytest.raises(UnreachablePose, match="outside the task workspace") as info:
        handle_trajectory(device, positions, phi)
    assert what in str(info.value) and "sample 0" in str(info.value)


@pytest.mark.parametrize("positions, phi, match", [
    ([[0.0, 0.0, 0.3], [0.0, math.nan, 0.3]], [0.0, 0.0], "positions: sample 1 is not finite"),
    ([[0.0, 0.0, 0.3]], [math.inf], "phi: sample 0 is not finite"),
    ([[0.0, 0.0, 0.3]], [0.0, 0.0], "expected shapes"),
    ([0.0, 0.0, 0.3], [0.0], "expected shapes"),
    ("abc", [0.0], "expected"),
])
def test_bad_handle_samples_are_input_errors(device, positions, phi, match):
    with pytest.raises(InputError, match=match):
        handle_trajectory(device, positions, phi)


def test_limits_are_checked_naming_the_joint_the_time_and_the_limit(device):
    traj = joint_move(device, device.home(), device.ik(0.4, 0.2, 0.15, 0.3), V, A, J)
    traj.check(V, A)
    k, j = np.unravel_index(np.argmax(np.abs(traj.qd) / V), traj.qd.shape)
    slow = V.copy()
    slow[j] = 0.5 * np.abs(traj.qd[:, j]).max()
    with pytest.raises(InputError, match=r"joint .* rate .* exceeds the limit") as info:
        traj.check(slow, A)
    assert f"{slow[j]:.6g}" in str(info.value)
    with pytest.raises(InputError, match="acceleration"):
        traj.check(V, A * 0.1)
    for bad in ([1.0, 1.0, 1.0], [1.0, -1.0, 1.0, 1.0], [1.0, math.nan, 1.0, 1.0], "x"):
        with pytest.raises(InputError, match="max_velocity"):
            traj.check(bad, A)


def test_bad_configurations_and_limits_are_refused(device):
    q = device.home()
    with pytest.raises(InputError, match="expected an"):
        JointTrajectory.from_configurations(device, q, 1e-3)  # one configuration, not (n, nq)
    with pytest.raises(InputError, match="dt"):
        JointTrajectory.from_configurations(device, q[None], -1e-3)
    bad = np.tile(q, (3, 1))
    bad[1, 0] = math.nan
    with pytest.raises(InputError, match="sample 1"):
        JointTrajectory.from_configurations(device, bad, 1e-3)
    beyond = np.tile(q, (2, 1))
    beyond[1, device.actuated_idx[3]] = device.upper[device.actuated_idx[3]] + 0.01
    with pytest.raises(JointLimitError, match=r"sample 1 .*translation"):
        JointTrajectory.from_configurations(device, beyond, 1e-3)
    broken = np.tile(q, (2, 1))
    broken[1, device.actuated_idx[0]] += 0.05  # an actuated joint moved alone: the loops no longer close
    with pytest.raises(ClosureViolation):
        JointTrajectory.from_configurations(device, broken, 1e-3)
    with pytest.raises(InputError, match="max_jerk"):
        joint_move(device, q, device.ik(0.4, 0.2, 0.15, 0.3), V, A, [0.0, 1.0, 1.0, 1.0])
    with pytest.raises(InputError, match="speed"):
        handle_move(device, q, (0.0, 0.1, 0.0, 0.3), -0.1, 1.0, 20.0, 1.0, 5.0, 100.0)
    with pytest.raises(UnreachablePose, match="tilt"):
        handle_move(device, q, (0.0, 0.6, 0.0, 0.3), 0.1, 1.0, 20.0, 1.0, 5.0, 100.0)
    with pytest.raises(InputError, match="goal"):
        handle_move(device, q, (0.0, 0.1, 0.0), 0.1, 1.0, 20.0, 1.0, 5.0, 100.0)
    with pytest.raises(InputError, match="path"):
        time_scaled_path(device, lambda s: 1 / 0, 0.1, 0.1, 1.0, 20.0)


def test_every_refusal_is_an_nhh_error(device):
    for call in (lambda: handle_trajectory(device, [[0.2, 0.0, 0.2]], [0.0]),
                 lambda: handle_trajectory(device, [[math.nan] * 3], [0.0]),
                 lambda: joint_move(device, device.home(), device.home(), V, A, -J)):
        with pytest.raises(NhhError):
            call()


def test_the_knee_design_plans_through_its_own_kinematics():
    from pathlib import Path

    knee = nhh_pin.load(nhh_pin.Design.load(Path(__file__).resolve().parents[2] / "docs" / "synthesis_knee.toml"))
    goal = (0.5, 0.3, 0.1, 0.3)
    traj = handle_move(knee, knee.home(), goal, 0.15, 1.0, 20.0, 1.0, 5.0, 100.0)
    end = knee.pose(traj.configurations[-1])
    assert (end.psi, end.theta, end.phi, end.T) == pytest.approx(goal, abs=1e-9)
    np.testing.assert_allclose(traj.gravity[-1], knee.gravity_motor_torques(knee.ik(*goal)), atol=1e-14)


def test_a_handle_move_whose_path_wraps_a_joint_past_its_range_is_a_typed_error(device):
    """theta3 turns past the end of its branch on this path: the ik's angle jumps by 2 pi between two samples, which no
    slowing down can follow (review: it was slowed 1000x, then refused as 1157 s long, the joint unnamed)."""
    q0 = device.ik(0.535095, 0.148186, -0.050074, 0.306607)
    goal = (1.3004, 0.446729, -0.219486, 0.230176)
    with pytest.raises(InputError, match=r"theta3 .* jumps by 6.28 between samples .* crosses the end of its range"):
        handle_move(device, q0, goal, 0.15, 1.0, 20.0, 1.0, 5.0, 100.0,
                    joint_velocity=[3.0, 3.0, 3.0, 0.3], joint_acceleration=[30.0, 30.0, 30.0, 3.0])
