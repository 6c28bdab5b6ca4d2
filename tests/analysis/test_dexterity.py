import math

import numpy as np
import pytest

from nhh_pin import Design, Geometry, TaskWorkspace
from nhh_pin.analysis.dexterity import (
    SINGULAR_THRESHOLD,
    cone_map,
    global_index,
    inverse_condition,
    plane_map,
    platform_dexterity,
    pose_dexterity,
)
from nhh_pin.kinematics import platform_from_rotation, rotation_tilt_torsion, rrr_jacobians

WS = TaskWorkspace()


def test_inverse_condition_known_matrices():
    assert inverse_condition(np.eye(3)) == pytest.approx(1.0)
    assert inverse_condition(np.diag([1.0, 2.0, 4.0])) == pytest.approx(0.25)
    assert inverse_condition(np.diag([1.0, 1.0, 0.0])) == 0.0
    assert inverse_condition(np.array([[1.0, np.inf], [0.0, 1.0]])) == 0.0


def test_dexterity_is_unit_invariant(rng):
    """The same design in millimetres gives the same mu_P (the rotational column is normalised)."""
    d = Geometry()
    d_mm = d.with_lengths(*(d.design_vector * 1000))
    psi = rng.uniform(0, 2 * math.pi, 200)
    theta = rng.uniform(0, WS.cone_half_angle, 200)
    phi = rng.uniform(-0.5, 0.5, 200)
    a = pose_dexterity(d, psi, theta, phi)
    b = pose_dexterity(d_mm, psi, theta, phi)
    np.testing.assert_allclose(a.mu_p, b.mu_p, rtol=1e-9, atol=1e-12)
    # without normalisation (Lc = 1 in each unit system) the index changes with the units
    c = pose_dexterity(d, psi, theta, phi, char_length=1.0)
    e = pose_dexterity(d_mm, psi, theta, phi, char_length=1.0)
    assert np.abs(c.mu_p - e.mu_p).max() > 0.05


def test_folded_leg_gives_zero_dexterity():
    """With L1 = L2 a leg folds when C_1 reaches A_1: Jtheta_11 -> 0 and mu_P -> 0 with the distance."""
    d = Geometry()
    A1 = d.base_points()[0]
    alpha1 = d.platform_angles[0]
    P_fold = A1 - d.L3 * np.array([math.cos(alpha1), math.sin(alpha1)])
    mus = [platform_dexterity(d, P_fold + np.array([eps, 0.0]), 0.0)[0] for eps in (1e-3, 1e-5, 1e-7)]
    assert mus[0] > mus[1] > mus[2]
    assert mus[2] < 1e-5


def test_parallel_singularity_gives_zero_dexterity(device):
    """Where det(Jx) changes sign along the cone's rim the platform is uncontrollable: mu_P -> 0
    there, and the Pinocchio closed chain loses rank at the same pose."""
    d = device.design.geometry
    psi = np.linspace(0.5, 1.5, 201)
    th = np.full_like(psi, device.design.cone_half_angle)

    def det(p):
        P, pp, _ = platform_from_rotation(d.H, rotation_tilt_torsion(p, th[0] * np.ones_like(p), np.zeros_like(p)))
        return np.linalg.det(rrr_jacobians(d, P, pp)[0])

    dd = det(psi)
    k = np.flatnonzero(np.sign(dd[:-1]) != np.sign(dd[1:]))[0]
    lo, hi = psi[k], psi[k + 1]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if np.sign(det(np.array([mid])))[0] == np.sign(dd[k]):
            lo = mid
        else:
            hi = mid
    root = 0.5 * (lo + hi)
    mu = pose_dexterity(d, root, th[0], 0.0).mu_p
    assert mu < 1e-6
    away = pose_dexterity(d, root, th[0] / 2, 0.0).mu_p
    assert away > 100 * mu
    assert device.parallel_singularity_index(device.ik(root, th[0], 0.0, 0.28)) < 1e-6


def test_serial_dexterity_over_the_cone_does_not_depend_on_the_design():
    a = cone_map(Geometry(), WS, 0.0, 60, 30)
    b = cone_map(Design(L1=0.085, L2=0.085, H=0.13).geometry, WS, 0.0, 60, 30)
    np.testing.assert_array_equal(a.dexterity.mu_s, b.dexterity.mu_s)
    # the paper's claim: mu_S > 0.5 over the whole cone (min 0.62 at the rim)
    assert a.dexterity.mu_s.min() > 0.5
    assert a.dexterity.mu_s.min() == pytest.approx(0.6249, abs=1e-3)
    assert a.dexterity.mu_s[0].min() == pytest.approx(1.0)  # theta = 0: Js = I


def test_unreachable_poses_are_flagged_not_nan():
    d = Geometry()
    P = np.array([[0.0, 0.0], [0.3, 0.0], [np.nan, 0.0]])
    mu, reachable = platform_dexterity(d, np.nan_to_num(P, nan=1.0), np.zeros(3))
    assert reachable.tolist() == [True, False, False]
    assert np.all(np.isfinite(mu)) and mu[1] == 0 and mu[2] == 0
    # a tilt at which the shaft misses the plane is unreachable, not NaN
    dex = pose_dexterity(d, 0.0, math.radians(100), 0.0)
    assert not dex.reachable and dex.mu_p == 0 and np.isfinite(dex.mu_s)
    X, Y, mu, r = plane_map(d, WS, n=41)
    assert np.all(np.isfinite(mu)) and 0 < r.mean() < 1 and np.all(mu[~r] == 0)


def test_maps_and_global_index():
    m = cone_map(Geometry(), WS, math.radians(20), 50, 20)
    s = m.summary()
    assert s["unreachable_share"] == 0
    assert 0 <= s["mu_p_min"] <= s["mu_p_mean"] <= s["mu_p_max"] <= 1
    assert global_index(m.dexterity.mu_p, m.dexterity.reachable) == pytest.approx(np.mean(m.dexterity.mu_p))
    assert global_index(np.array([0.5, 0.5]), np.array([True, False])) == 0.25
    assert 0 <= s["singular_share"] <= 1 and SINGULAR_THRESHOLD == 0.01
