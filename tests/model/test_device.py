import math

import numpy as np
import pinocchio as pin
import pytest

import nhh_pin
from nhh_pin import (
    AssemblyError,
    ClosureViolation,
    InputError,
    JointLimitError,
    UnknownFrameError,
    UnreachablePose,
)
from nhh_pin.closed_chain import Assembler
from nhh_pin.kinematics import rotation_tilt_torsion, tilt_torsion_from_rotation


def _pose_error(dev, q, pose):
    """Rotation error [rad] + translation error [m] between the handle at q and the task pose."""
    M = dev.pose(q).placement
    R = rotation_tilt_torsion(*pose[:3])
    s = R[:, 2]
    return float(np.linalg.norm(pin.log3(R.T @ M.rotation)) + np.linalg.norm(M.translation - pose[3] * s))


def test_ik_satisfies_the_closures_and_reaches_the_pose(device, rng):
    for _ in range(200):
        pose = device.random_pose(rng)
        q = device.ik(*pose)
        assert device.closure_residual(q) < 1e-10
        assert _pose_error(device, q, pose) < 1e-12
        p = device.pose(q)
        assert p.theta == pytest.approx(pose[1], abs=1e-12)
        assert math.remainder(p.phi - pose[2], 2 * math.pi) == pytest.approx(0, abs=1e-10)
        assert p.T == pytest.approx(pose[3], abs=1e-12)


def test_analytic_platform_and_handle_positions(device, rng):
    """Pinocchio's frames agree with the geometry: P on the plane z = H along the shaft, handle at T s."""
    for _ in range(20):
        psi, theta, phi, T = device.random_pose(rng)
        q = device.ik(psi, theta, phi, T)
        s = rotation_tilt_torsion(psi, theta, phi)[:, 2]
        P = device.frame_placement(q, "platform").translation
        np.testing.assert_allclose(P, device.design.H * s / s[2], atol=1e-12)
        np.testing.assert_allclose(device.frame_placement(q, "handle").translation, T * s, atol=1e-12)
        np.testing.assert_allclose(device.frame_placement(q, "cor").translation, 0, atol=1e-15)


def test_ik_fk_round_trip_1000_poses(device):
    """fk warm-started from a nearby configuration (a pose 0.1 deg / 0.1 mm away, as the previous
    haptic cycle would give) recovers the pose to 1e-9 over 1000 random task poses. Poses within
    1e-3 of a parallel singularity (two assembly modes closer than the step) are counted apart:
    there the actuated values do not determine the pose (see README)."""
    rng = np.random.default_rng(7)
    worst, worst_res, near_singular = 0.0, 0.0, 0
    for _ in range(1000):
        pose = device.random_pose(rng)
        q = device.ik(*pose)
        near = np.array(pose) + np.r_[rng.normal(0, math.radians(0.1), 3), rng.normal(0, 1e-4)]
        near[1] = abs(near[1])
        near[3] = np.clip(near[3], *device.design.stroke_range)
        q_fk = device.fk(device.actuated(q), q_guess=device.ik(*near))
        worst_res = max(worst_res, device.closure_residual(q_fk))
        if device.parallel_singularity_index(q) < 1e-3:
            near_singular += 1
            continue
        worst = max(worst, _pose_error(device, q_fk, pose))
    print(f"round trip: worst pose error {worst:.2e}, residual {worst_res:.2e}, {near_singular}/1000 near-singular")
    assert worst < 1e-9
    assert worst_res < 1e-10
    assert near_singular < 60


def test_cold_fk_finds_the_assembly_of_ik(device):
    """Without a guess the 3-RRR direct kinematics lists the assembly modes; the ik's mode is
    among them for nearly all poses (misses are pairs of modes closer than the sampling, at a
    parallel singularity)."""
    rng = np.random.default_rng(3)
    found = 0
    n = 150
    for _ in range(n):
        q = device.ik(*device.random_pose(rng))
        modes = device.assembly_modes(device.actuated(q))
        found += any(np.abs(m - q).max() < 1e-8 for m in modes)
        for m in modes:
            assert device.closure_residual(m) < 1e-10
    assert found >= 0.97 * n
    q_home = device.fk(device.actuated(device.q_home))
    np.testing.assert_allclose(q_home, device.q_home, atol=1e-9)


def test_warm_fk_follows_a_continuous_motion(device):
    """Along a 1 kHz trajectory clear of parallel singularities (index > 5e-3), warm-started fk
    reproduces ik at every sample: it never jumps to another assembly mode."""
    t = np.arange(0.0, 1.0, 0.001)
    poses = np.stack([2 * np.pi * t, np.radians(15) * np.ones_like(t), np.radians(20) * np.sin(2 * np.pi * t),
                      0.276 + 0.05 * np.sin(4 * np.pi * t)], axis=1)
    q = device.ik(*poses[0])
    lowest = 1.0
    for k, pose in enumerate(poses[1:]):
        q_ik = device.ik(*pose)
        q = device.fk(device.actuated(q_ik), q)
        assert np.abs(q - q_ik).max() < 1e-8
        if k % 50 == 0:
            lowest = min(lowest, device.parallel_singularity_index(q))
    assert lowest > 5e-3


def test_mobility_is_four(device, rng):
    for _ in range(20):
        q = device.ik(*device.random_pose(rng))
        assert device.mobility(q) == 4


def test_handle_jacobian_matches_finite_differences(device, rng):
    h = 1e-5
    assembler = Assembler(device.chain)
    checked = 0
    while checked < 10:
        q = device.ik(*device.random_pose(rng))
        if device.parallel_singularity_index(q) < 1e-3:
            continue  # finite differences through fk are ill-conditioned there
        checked += 1
        J = device.handle_jacobian(q)
        qa = device.actuated(q)
        J_fd = np.zeros((6, 4))
        for k in range(4):
            dq = np.zeros(4)
            dq[k] = h
            Mp = device.pose(assembler.assemble(qa + dq, q, tol=1e-14)).placement
            Mm = device.pose(assembler.assemble(qa - dq, q, tol=1e-14)).placement
            J_fd[:3, k] = (Mp.translation - Mm.translation) / (2 * h)
            # world-aligned angular velocity: log3(R+ R-^T) / 2h
            J_fd[3:, k] = pin.log3(Mp.rotation @ Mm.rotation.T) / (2 * h)
        scale = np.abs(J).max(axis=0)
        assert np.abs(J - J_fd).max(axis=0) / scale == pytest.approx(0, abs=1e-6)


def test_tilt_torsion_round_trip(rng):
    psi = rng.uniform(-math.pi, math.pi, 500)
    theta = rng.uniform(1e-6, 1.2, 500)
    phi = rng.uniform(-math.pi, math.pi, 500)
    p2, t2, f2 = tilt_torsion_from_rotation(rotation_tilt_torsion(psi, theta, phi))
    np.testing.assert_allclose(np.remainder(p2 - psi + np.pi, 2 * np.pi) - np.pi, 0, atol=1e-9)
    np.testing.assert_allclose(t2, theta, atol=1e-9)
    np.testing.assert_allclose(np.remainder(f2 - phi + np.pi, 2 * np.pi) - np.pi, 0, atol=1e-9)
    # at theta = 0 the torsion stays defined
    _, t0, f0 = tilt_torsion_from_rotation(rotation_tilt_torsion(0.7, 0.0, 0.3))
    assert t0 == 0 and f0 == pytest.approx(0.3)


# ---------------------------------------------------------------- bad inputs
@pytest.mark.parametrize(
    "pose, match",
    [
        ((0.0, 0.0, 0.0, 0.5), "outside the stroke"),
        ((0.0, math.radians(95), 0.0, 0.25), "must point to the 3-RRR plane"),
        ((0.0, math.radians(80), 0.0, 0.25), "cannot close"),
        ((0.0, 0.0, math.radians(170), 0.25), "cannot close|joint limits"),
    ],
)
def test_unreachable_poses(device, pose, match):
    with pytest.raises(UnreachablePose, match=match):
        device.ik(*pose)


def test_non_finite_and_wrong_shapes(device):
    with pytest.raises(InputError, match="finite"):
        device.ik(float("nan"), 0, 0, 0.25)
    with pytest.raises(InputError, match="scalar"):
        device.ik([0.1, 0.2], 0, 0, 0.25)
    qa = device.actuated(device.q_home)
    with pytest.raises(InputError, match=r"shape \(4,\)"):
        device.fk(qa[:3])
    with pytest.raises(InputError, match="finite"):
        device.fk(np.r_[qa[:3], np.inf])
    with pytest.raises(InputError, match=r"shape \(14,\)"):
        device.pose(device.q_home[:5])
    with pytest.raises(InputError, match="number"):
        device.fk("abcd")


def test_q_that_breaks_the_closures(device):
    q = device.q_home.copy()
    q[device.joint_names.index("leg2_elbow")] += 0.1
    with pytest.raises(ClosureViolation) as err:
        device.pose(q)
    assert err.value.residual > 1e-3
    with pytest.raises(ClosureViolation):
        device.handle_jacobian(q)


def test_actuated_values_outside_limits(device):
    qa = device.actuated(device.q_home)
    qa[3] = 1.0
    with pytest.raises(JointLimitError, match="translation"):
        device.fk(qa)


def test_unassemblable_actuated_values(device):
    qa = device.actuated(device.q_home)
    qa[0] += math.radians(120)  # leg 1 swung far: the platform cannot follow within the limits
    with pytest.raises(AssemblyError) as err:
        device.fk(qa)
    assert "assembl" in str(err.value)


def test_unknown_frame(device):
    with pytest.raises(UnknownFrameError, match="unknown frame 'gripper'"):
        device.frame_placement(device.q_home, "gripper")


def test_errors_share_one_root():
    for exc in (AssemblyError, ClosureViolation, InputError, JointLimitError, UnknownFrameError, UnreachablePose,
                nhh_pin.InvalidDesignError, nhh_pin.SingularConfigurationError):
        assert issubclass(exc, nhh_pin.NhhError)


def test_reduced_fk_agrees_with_newton_on_the_pinocchio_closures(device, rng):
    """The fast warm path (two closure equations in reduced coordinates) and the generic Newton
    on the Pinocchio closure residual give the same configuration, closed to round-off."""
    for _ in range(100):
        pose = device.random_pose(rng)
        q = device.ik(*pose)
        if device.parallel_singularity_index(q) < 1e-3:
            continue
        near = device.ik(*(np.array(pose) + np.r_[0.002, 0.002, 0.002, 0.0]).tolist())
        qa = device.actuated(q)
        fast = device.fk(qa, near)
        generic = Assembler(device.chain).assemble(qa, near, tol=1e-13)
        np.testing.assert_allclose(fast, generic, atol=1e-9)
        assert device.closure_residual(fast) < 1e-12


def test_reduced_fk_refuses_large_jumps(device):
    """A guess far from the solution makes the reduced Newton step exceed 0.3 rad: it hands over
    to the continuation of the generic path instead of jumping to another assembly mode."""
    q0 = device.ik(0.0, 0.0, 0.0, 0.276)
    q1 = device.ik(2.5, math.radians(24), math.radians(40), 0.3)
    assert device.kinematics.warm(device.actuated(q1), q0) is None
    np.testing.assert_allclose(device.fk(device.actuated(q1), q0), q1, atol=1e-8)


def test_q_by_joint_name_round_trips(device):
    named = device.q_as_dict(device.q_home)
    assert set(named) == set(nhh_pin.TREE_JOINTS)
    np.testing.assert_array_equal(device.q_from(named), device.q_home)
    with pytest.raises(InputError, match="missing"):
        device.q_from({k: v for k, v in named.items() if k != "slide"})
    with pytest.raises(InputError, match="unknown"):
        device.q_from(named | {"wheel": 0.0})


def test_repr_says_what_the_device_is(device):
    text = repr(device)
    assert "80.0, 80.0, 70.0, 215.0, 125.0" in text and "0x" not in text


def test_the_transmission_maps_motor_torques_both_ways_and_names_bad_input():
    from nhh_pin.model.transmission import Transmission

    tr = Transmission.from_design(nhh_pin.Design())
    tau = np.array([0.1, -0.2, 0.3, 0.05])
    efforts = tr.joint_efforts(tau)
    np.testing.assert_allclose(efforts, tau * tr.ratios)
    np.testing.assert_allclose(tr.motor_torques(efforts), tau, rtol=1e-15)
    np.testing.assert_allclose(tr.peak_joint_efforts, tr.ratios * tr.peak)
    with pytest.raises(nhh_pin.InputError, match=r"^motor_torques: expected shape \(4,\)"):
        tr.joint_efforts([1.0, 2.0])
    with pytest.raises(nhh_pin.InputError, match=r"^joint_efforts: expected finite values"):
        tr.motor_torques([1.0, np.nan, 0.0, 0.0])
