"""The one 3-RRR closure kernel: its Jacobian, its fk paths, and the assembly-mode enumeration."""

import math

import numpy as np
import pytest
from helpers import central_differences, regular_poses

from nhh_pin.kinematics import leg_ik, rrr_assembly_modes, tree_solution, wrap_angle
from nhh_pin.kinematics.rrr import legs23_closure, rrr_constants, solve_reduced


def _reduced_solution(device, pose):
    g = device.design.geometry
    sol = tree_solution(g, *pose[:3])
    theta = np.array([float(sol.joints[f"leg{i}_theta"]) for i in (1, 2, 3)])
    beta1 = float(sol.legs.beta[0])
    return g, theta, beta1, float(sol.phi_p)


def test_kernel_vanishes_on_ik_poses_and_its_jacobian_is_the_derivative(device, rng):
    for pose in regular_poses(device, rng, 10):
        g, theta, beta1, phi = _reduced_solution(device, pose)
        k = rrr_constants(g)
        B = k.elbows(theta)
        f2, f3, j2b, j2p, j3b, j3p = legs23_closure(k, B, beta1, phi)
        assert abs(f2) < 1e-15 and abs(f3) < 1e-15  # m^2
        x0 = np.array([beta1 + 0.01, phi - 0.02])  # also away from the solution
        J_fd = central_differences(lambda x, k=k, B=B: np.array(legs23_closure(k, B, x[0], x[1])[:2]), x0, 1e-7)
        J = np.array(legs23_closure(k, B, *x0)[2:]).reshape(2, 2)
        np.testing.assert_allclose(J, J_fd, atol=1e-9)


def test_kernel_is_the_same_on_floats_and_arrays(device, rng):
    g, theta, beta1, phi = _reduced_solution(device, regular_poses(device, rng, 1)[0])
    k = rrr_constants(g)
    betas, phis = beta1 + rng.normal(0, 0.1, 20), phi + rng.normal(0, 0.1, 20)
    vec = np.array(legs23_closure(k, k.elbows(theta, np), betas, phis, np))
    for i in range(20):
        np.testing.assert_allclose(vec[:, i], legs23_closure(k, k.elbows(theta), float(betas[i]), float(phis[i])),
                                   rtol=1e-13, atol=1e-18)


def test_reduced_newton_recovers_the_pose_and_refuses_far_starts(device, rng):
    for pose in regular_poses(device, rng, 10):
        g, theta, beta1, phi = _reduced_solution(device, pose)
        k = rrr_constants(g)
        sol = solve_reduced(k, theta, beta1 + 0.01, phi - 0.01)
        assert sol is not None
        assert abs(sol[0] - beta1) < 1e-12 and abs(sol[1] - phi) < 1e-12
        # the step bound: a start 1 rad away is refused rather than followed anywhere
        assert solve_reduced(k, theta, beta1 + 1.0, phi + 1.0, max_step=0.3) is None


def test_assembly_modes_contain_the_ik_mode_and_close_every_leg(device, rng):
    found = 0
    for pose in regular_poses(device, rng, 30):
        g, theta, _, phi = _reduced_solution(device, pose)
        modes = rrr_assembly_modes(g, theta)
        for P, phi_p, _ in modes:
            legs = leg_ik(g, P, phi_p)
            assert np.all(legs.reachable)
        found += any(abs(wrap_angle(phi_p - phi)) < 1e-8 for _, phi_p, _ in modes)
        assert len(modes) <= 6  # a planar 3-RRR has at most 6 assembly modes
    assert found == 30


def test_every_mode_reproduces_the_actuated_angles(device, rng):
    """Each enumerated mode, closed by the analytic leg ik in some working mode, gives back theta."""
    g, theta, _, _ = _reduced_solution(device, regular_poses(device, rng, 1)[0])
    for P, phi_p, _ in rrr_assembly_modes(g, theta):
        C = P + g.L3 * np.stack([np.cos(phi_p + np.array(g.platform_angles)), np.sin(phi_p + np.array(g.platform_angles))],
                                axis=-1)
        A = g.base_points()
        B = A + g.L1 * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
        np.testing.assert_allclose(np.linalg.norm(C - B, axis=-1), g.L2, atol=1e-12)


@pytest.mark.parametrize("tilt", [0.0, math.radians(20)])
def test_warm_fk_reproduces_ik(device, tilt):
    q = device.ik(0.4, tilt, 0.1, 0.3)
    near = device.ik(0.41, tilt + 0.002, 0.105, 0.3)
    np.testing.assert_allclose(device.kinematics.warm(device.actuated(q), near), q, atol=1e-12)


# Two task poses 1 ms apart where the teleoperation gesture passes close to a parallel singularity
# (estimated index 4e-5; from the bilateral simulation at 3.346 and 3.347 s), and one at 3.599 s
# where leg 2 is at the end of its reach (the two branches of its closure meet there).
NEAR_SINGULAR = ((-0.4510222782707481, 0.37783388140001356, 0.0830891465594501, 0.3078779745986594),
                 (-0.45073422214580194, 0.3779302619794919, 0.08387747518735456, 0.30781638996201804))
LEG2_AT_REACH = (-0.40016312979262697, 0.3764917630562131, 0.11724852637695005, 0.3048788431988932)


def test_reduced_newton_converges_near_a_parallel_singularity(device):
    """Near a singularity Newton converges linearly first and its steps stay at round-off / det
    (~1e-14 rad) while the loops close: accepted on the residual, the result is the ik's pose."""
    q0, q1 = (device.ik(*p) for p in NEAR_SINGULAR)
    assert device.parallel_singularity_index(q1) < 1e-4
    kin = device.kinematics
    k = rrr_constants(device.design.geometry)
    theta = device.actuated(q1)[:3]
    sol = solve_reduced(k, theta, *kin.reduced(q0))
    assert sol is not None
    beta1, phi = kin.reduced(q1)
    assert abs(sol[0] - beta1) < 1e-9 and abs(wrap_angle(sol[1] - phi)) < 1e-9
    f2, f3, *_ = legs23_closure(k, k.elbows(theta), *sol)
    assert abs(f2) < 1e-16 and abs(f3) < 1e-16  # m^2: closed to round-off
    res = kin.warm_checked(device.actuated(q1), q0, 0.1)  # the pose tracker's warm step
    assert res.status == "ok" and np.abs(res.q - q1).max() < 1e-9


def test_assembly_modes_find_a_mode_with_leg2_at_the_end_of_its_reach(device):
    q = device.ik(*LEG2_AT_REACH)
    modes = device.assembly_modes(device.actuated(q))
    assert min(np.abs(m - q).max() for m in modes) < 1e-9
    theta = device.actuated(q)[:3]
    _, phi = device.kinematics.reduced(q)
    assert any(abs(wrap_angle(p - phi)) < 1e-9 for _, p, _ in rrr_assembly_modes(device.design.geometry, theta))
