import math

import numpy as np
import pytest

from nhh_pin import InvalidDesignError
from nhh_pin.analysis.spm import SPM, SPMDesign
from nhh_pin.kinematics import rotation_tilt_torsion, rotation_zxz


@pytest.fixture(scope="module")
def spm():
    return SPM()


def _rot(axis, angle):
    import pinocchio as pin

    return pin.exp3(np.asarray(axis, float) * angle)


def test_ik_closes_every_leg(spm, rng):
    for _ in range(50):
        R = rotation_tilt_torsion(rng.uniform(-np.pi, np.pi), rng.uniform(0, 0.45), rng.uniform(-0.3, 0.9))
        theta, reach = spm.ik(R)
        assert reach.all()
        w = spm.intermediate_axes(theta)
        v = spm.platform_axes(R)
        np.testing.assert_allclose(np.einsum("ik,ik->i", w, v), math.cos(spm.design.alpha2), atol=1e-12)
        np.testing.assert_allclose(np.einsum("ik,ik->i", w, spm.u), math.cos(spm.design.alpha1), atol=1e-12)


def test_jacobian_matches_finite_differences_of_ik(spm, rng):
    """J = A^-1 B maps actuated rates to omega: its inverse is d theta / d omega of the ik."""
    h = 1e-7
    for _ in range(20):
        R = rotation_tilt_torsion(rng.uniform(-np.pi, np.pi), rng.uniform(0, 0.45), rng.uniform(-0.3, 0.9))
        A, Bd = spm.jacobian(R)
        J = np.linalg.solve(A, np.diag(Bd))
        fd = np.zeros((3, 3))
        for k in range(3):
            e = np.zeros(3)
            e[k] = 1.0
            tp = spm.ik(_rot(e, h) @ R)[0]
            tm = spm.ik(_rot(e, -h) @ R)[0]
            fd[:, k] = (tp - tm) / (2 * h)
        np.testing.assert_allclose(J @ fd, np.eye(3), atol=1e-6)


LIMITED = SPMDesign(alpha1=math.radians(45), alpha2=math.radians(60), beta=math.radians(45), gamma=math.radians(45))


def test_serial_singularity_at_the_reach_boundary():
    """Tilting a short-legged SPM until a leg stretches out: (u x v) . w -> 0 and the dexterity -> 0."""
    spm = SPM(LIMITED)
    lo, hi = 0.0, math.radians(89)
    assert not spm.dexterity(rotation_tilt_torsion(0.0, hi, 0.0))[1]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if spm.dexterity(rotation_tilt_torsion(0.0, mid, 0.0))[1]:
            lo = mid
        else:
            hi = mid
    mu, reach = spm.dexterity(rotation_tilt_torsion(0.0, lo, 0.0))
    assert reach and mu < 1e-3
    assert spm.dexterity(np.eye(3))[0] > 0.1


def test_half_turn_self_rotation_is_singular(spm):
    """The default SPM turned by 180 deg about its axis: the three distal links line up with the
    platform axes' plane (det A = 0) and the dexterity vanishes, growing away from it."""
    eps = (0.1, 0.01, 0.001, 1e-6)
    near = [float(spm.dexterity(rotation_tilt_torsion(0.0, 0.0, math.pi - e))[0]) for e in eps]
    assert near[0] > near[1] > near[2] > near[3]
    assert near[3] < 1e-6
    A = spm.jacobian(rotation_tilt_torsion(0.0, 0.0, math.pi - 1e-6))[0]
    assert abs(np.linalg.det(A)) < 1e-5
    assert spm.dexterity(np.eye(3))[0] == pytest.approx(0.5)


def test_unreachable_is_flagged_not_nan():
    spm = SPM(LIMITED)
    mu, reach = spm.dexterity(rotation_tilt_torsion(np.zeros(3), np.radians([0, 10, 88]), np.zeros(3)))
    assert np.all(np.isfinite(mu)) and reach[0] and not reach[-1] and mu[-1] == 0


def test_zxz_helper():
    R = rotation_zxz(0.3, 0.4, 0.5)
    c, s = math.cos, math.sin
    Rz = lambda a: np.array([[c(a), -s(a), 0], [s(a), c(a), 0], [0, 0, 1]])  # noqa: E731
    Rx = lambda a: np.array([[1, 0, 0], [0, c(a), -s(a)], [0, s(a), c(a)]])  # noqa: E731
    np.testing.assert_allclose(R, Rz(0.3) @ Rx(0.4) @ Rz(0.5), atol=1e-15)


def test_design_validation():
    with pytest.raises(InvalidDesignError):
        SPMDesign(alpha1=-0.1)
    with pytest.raises(InvalidDesignError):
        SPMDesign(working_mode=(1, 0, 1))
