"""The paper's analytic Jacobians against finite differences and against the Pinocchio closed chain."""

import numpy as np
import pinocchio as pin
from helpers import regular_poses

from nhh_pin.closed_chain import ChainState
from nhh_pin.kinematics import (
    leg_ik,
    parallel_jacobian,
    platform_from_rotation,
    rotation_tilt_torsion,
    rrr_jacobians,
    serial_jacobian,
    tree_solution,
)


def _platform_pose(design, pose):
    P, phi_p, _ = platform_from_rotation(design.H, rotation_tilt_torsion(*pose[:3]))
    return P, float(phi_p)


_regular_poses = regular_poses


def test_parallel_jacobian_matches_finite_differences(device, rng):
    d = device.design
    g = d.geometry
    h = 1e-7
    for pose in _regular_poses(device, rng, 30):
        P, phi_p = _platform_pose(d, pose)
        JP = parallel_jacobian(g, P, phi_p)
        fd = np.zeros((3, 3))
        x0 = np.r_[P, phi_p]
        for k in range(3):
            dx = np.zeros(3)
            dx[k] = h
            tp = leg_ik(g, (x0 + dx)[:2], (x0 + dx)[2]).theta
            tm = leg_ik(g, (x0 - dx)[:2], (x0 - dx)[2]).theta
            fd[:, k] = (tp - tm) / (2 * h)
        np.testing.assert_allclose(JP, fd, rtol=1e-6, atol=1e-6 * np.abs(JP).max())


def test_parallel_jacobian_matches_pinocchio(device, rng):
    """J_P maps platform velocities to actuated rates; the Pinocchio closed chain gives the
    inverse map (platform frame Jacobian times the velocity map): their product is I."""
    d = device.design
    g = d.geometry
    fid = device.model.getFrameId("platform")
    for pose in _regular_poses(device, rng, 30):
        q = device.ik(*pose)
        state = ChainState(device.chain, q)
        S = state.velocity_map
        Jf = state.frame_jacobian(fid)
        M = (Jf @ S)[[0, 1, 5]][:, :3]  # (vx, vy, wz) per (theta1, theta2, theta3)
        P, phi_p = _platform_pose(d, pose)
        JP = parallel_jacobian(g, P, phi_p)
        np.testing.assert_allclose(JP @ M, np.eye(3), atol=1e-6)
        # the platform moves in its plane, the translation does not move it
        np.testing.assert_allclose((Jf @ S)[[2, 3, 4]], 0, atol=1e-10)


def test_serial_jacobian_matches_pinocchio(device, rng):
    m = device.model
    fid = m.getFrameId("shaft")
    cols = [m.joints[m.getJointId(n)].idx_v for n in ("cor_x", "cor_y", "self_rotation")]
    for _ in range(20):
        pose = device.random_pose(rng)
        q = device.ik(*pose)
        data = m.createData()
        pin.computeJointJacobians(m, data, q)
        pin.updateFramePlacements(m, data)
        J = pin.getFrameJacobian(m, data, fid, pin.LOCAL_WORLD_ALIGNED)[3:, cols]
        np.testing.assert_allclose(serial_jacobian(pose[0], pose[1]), J, atol=1e-12)


def test_jacobians_agree_with_the_leg_solution(device, rng):
    """Jx and Jtheta come from differentiating |C - B|^2 = L2^2: moving along J_P keeps it."""
    d = device.design
    g = d.geometry
    pose = _regular_poses(device, rng, 1)[0]
    P, phi_p = _platform_pose(d, pose)
    Jx, Jt, legs = rrr_jacobians(g, P, phi_p)
    assert Jx.shape == (3, 3) and Jt.shape == (3,)
    assert np.all(legs.reachable)
    sol = tree_solution(g, *pose[:3])
    wrapped = [sol.joints[f"leg{i}_theta"] for i in (1, 2, 3)]
    np.testing.assert_allclose(np.remainder(legs.theta - wrapped + np.pi, 2 * np.pi) - np.pi, 0, atol=1e-12)
    # a step along J_P^-1 keeps every leg closed to second order
    dx = np.array([1e-7, -2e-7, 1e-6])
    JP = Jx / Jt[:, None]
    theta2 = leg_ik(g, P + dx[:2], phi_p + dx[2]).theta
    np.testing.assert_allclose(theta2 - legs.theta, JP @ dx, atol=1e-10)


def test_vectorised_shapes():
    from nhh_pin import Geometry

    g = Geometry()
    P = np.zeros((4, 5, 2))
    JP = parallel_jacobian(g, P, np.zeros((4, 5)))
    assert JP.shape == (4, 5, 3, 3)
    assert serial_jacobian(np.zeros(7), np.zeros(7)).shape == (7, 3, 3)
    np.testing.assert_allclose(serial_jacobian(0.3, 0.0), np.eye(3), atol=1e-15)
    assert np.all(np.isfinite(JP))
