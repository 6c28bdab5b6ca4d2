"""The kinematics package's small public helpers against independent formulas: ZXZ Euler angles from
elementary rotations, the platform's universal joint inverted and re-applied, the design vector swap,
and the joint-name configuration map against Pinocchio's own joint indices."""

import math

import numpy as np
import pytest
from pinocchio.utils import rotate

from nhh_pin import InputError
from nhh_pin.kinematics import (
    Geometry,
    platform_from_rotation,
    rotation_from_platform,
    rotation_tilt_torsion,
    rotation_zxz,
    serial_angles,
    tilt_torsion_from_rotation,
)


def test_rotation_zxz_is_the_product_of_the_elementary_rotations(rng):
    for _ in range(20):
        psi, theta, phi = rng.uniform(-math.pi, math.pi, 3)
        expected = rotate("z", psi) @ rotate("x", theta) @ rotate("z", phi)
        np.testing.assert_allclose(rotation_zxz(psi, theta, phi), expected, atol=1e-14)
    angles = rng.uniform(-math.pi, math.pi, (5, 3))  # vectorised
    stacked = rotation_zxz(angles[:, 0], angles[:, 1], angles[:, 2])
    assert stacked.shape == (5, 3, 3)
    for a, R in zip(angles, stacked, strict=True):
        np.testing.assert_allclose(R, rotate("z", a[0]) @ rotate("x", a[1]) @ rotate("z", a[2]), atol=1e-14)


def test_rotation_from_platform_inverts_platform_from_rotation(rng):
    """Any shaft orientation pointing to the plane is ``Rz(phi_p) Rx(u1) Ry(u2)``: the platform pose
    it defines (where the shaft meets z = H, and the U-joint's roll) gives the same rotation back."""
    H = 0.125
    for _ in range(200):
        theta = rng.uniform(0.0, math.radians(60))
        R = rotation_zxz(rng.uniform(-math.pi, math.pi), theta, rng.uniform(-math.pi, math.pi))
        P, phi_p, slide = platform_from_rotation(H, R)
        np.testing.assert_allclose(rotation_from_platform(H, P, float(phi_p)), R, atol=1e-12)
        # the shaft axis (third column) runs from O through the platform centre (P, H), at distance slide
        np.testing.assert_allclose(slide * R[:, 2], [P[0], P[1], H], atol=1e-12)
        assert slide == pytest.approx(H / math.cos(theta), rel=1e-12)
        # the U-joint's first axis lies along the platform's x axis: Rz(-phi_p) R has no (0, 1) entry
        c, s = math.cos(phi_p), math.sin(phi_p)
        assert (np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]]) @ R)[0, 1] == pytest.approx(0.0, abs=1e-12)


def test_a_shaft_that_misses_the_plane_gives_nan_not_a_mirror_pose():
    R = rotate("x", math.radians(120))  # the shaft points below the horizon
    P, _, slide = platform_from_rotation(0.125, R)
    assert np.isnan(P).all() and np.isnan(slide)


def test_serial_angles_rebuild_the_rotation(rng):
    for _ in range(50):
        R = rotation_zxz(*rng.uniform(-1.2, 1.2, 3))
        b1, b2, b3 = serial_angles(R)
        np.testing.assert_allclose(rotate("x", b1) @ rotate("y", b2) @ rotate("z", b3), R, atol=1e-12)


def test_with_lengths_replaces_the_design_vector_only():
    g = Geometry(base_convention="vertex", elbow_signs=(1, -1, 1))
    h = g.with_lengths(0.1, 0.09, 0.04, 0.2, 0.11)
    np.testing.assert_array_equal(h.design_vector, [0.1, 0.09, 0.04, 0.2, 0.11])
    assert all(type(x) is float for x in (h.L1, h.L2, h.L3, h.a, h.H))
    assert (h.base_convention, h.elbow_signs, h.base_angles, h.platform_angles) == (
        g.base_convention, g.elbow_signs, g.base_angles, g.platform_angles)
    np.testing.assert_array_equal(g.design_vector, Geometry(base_convention="vertex").design_vector)  # a copy


def test_q_from_joints_places_every_joint_at_its_pinocchio_index(device, rng):
    model = device.model
    q = rng.uniform(-1.0, 1.0, model.nq)
    joints = {model.names[j]: q[model.joints[j].idx_q] for j in range(1, model.njoints)}
    np.testing.assert_array_equal(device.kinematics.q_from_joints(joints), q)
    first = model.names[1]
    with pytest.raises(InputError, match=f"missing \\['{first}'\\]"):
        device.kinematics.q_from_joints({k: v for k, v in joints.items() if k != first})


def test_tilt_and_torsion_at_the_vertical_and_past_round_off():
    """At the vertical the azimuth is 0 by definition and the torsion keeps the whole rotation; a shaft
    axis a rounding error longer than 1 gives theta = 0 or pi, never NaN."""
    psi, theta, phi = tilt_torsion_from_rotation(rotation_tilt_torsion(0.7, 0.0, 0.3))
    assert (psi, theta) == (0.0, 0.0) and phi == pytest.approx(0.3, abs=1e-15)
    up = np.eye(3) * (1 + 1e-15)
    assert tilt_torsion_from_rotation(up)[1] == 0.0
    down = np.diag([1.0, -1.0, -1.0]) * (1 + 1e-15)
    assert tilt_torsion_from_rotation(down)[1] == pytest.approx(math.pi, abs=1e-15)


@pytest.mark.parametrize("azimuth", [math.pi / 2, 0.0, -2.0])
def test_the_azimuth_is_defined_just_above_the_tilt_threshold(azimuth):
    R = rotation_tilt_torsion(azimuth, 1e-6, 0.2)
    psi, theta, _ = tilt_torsion_from_rotation(R, tilt_eps=1e-9)
    assert psi == pytest.approx(azimuth, abs=1e-9) and theta == pytest.approx(1e-6, rel=1e-9)
    at_threshold = float(np.hypot(R[0, 2], R[1, 2]))  # a tilt equal to the threshold is not a tilt
    assert tilt_torsion_from_rotation(R, tilt_eps=at_threshold)[0] == 0.0


def test_joint_limits_hold_with_their_stated_tolerance(device):
    """``within_limits`` accepts a joint up to 1e-9 beyond its limit (round-off of an exact pose on
    the limit) and refuses anything further, joint by joint, at both ends."""
    fk, chain = device.kinematics, device.chain
    lower, upper = chain.lower, chain.upper
    inside = np.where(np.isfinite(lower) & np.isfinite(upper), 0.5 * (lower + upper), 0.0)
    assert fk.within_limits(inside)
    for i in range(len(inside)):
        for bound, sign in ((lower[i], -1.0), (upper[i], 1.0)):
            if not np.isfinite(bound):
                continue
            q = inside.copy()
            for offset, ok in ((0.0, True), (0.5e-9, True), (2e-9, False), (1e-3, False)):
                q[i] = bound + sign * offset
                assert fk.within_limits(q) is ok, (chain.joint_name_of_q(i), offset)
