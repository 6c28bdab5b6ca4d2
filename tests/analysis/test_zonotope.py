"""The exact guaranteed force (zonotope facets) against brute-force LPs and qhull, on the Device path."""

import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, HalfspaceIntersection

import nhh_pin
from nhh_pin.analysis.chain_kinematics import chain_kinematics
from nhh_pin.analysis.performance import pose_metrics
from nhh_pin.analysis.zonotope import capability, zonotope_facets


def _lp_max_along(A, lb, ub, u):
    """max s such that the task wrench (s u, 0) needs motor torques A (s u, 0) within [lb, ub]
    (HiGHS; variables: s and the 4 motor torques, equality A_ub f = x)."""
    # variables z = (s, x1..x4): maximise s, x = A[:, :3] u s, lb <= x <= ub
    c = np.zeros(5)
    c[0] = -1.0
    A_eq = np.hstack([-(A[:, :3] @ u)[:, None], np.eye(4)])
    res = linprog(c, A_eq=A_eq, b_eq=np.zeros(4), bounds=[(0, None)] + list(zip(lb, ub)), method="highs")
    assert res.status == 0
    return -res.fun


def _torsion_lp(A, lb, ub, sign):
    """max m such that the pure torsion sign * m (zero force) fits the motor budget (HiGHS)."""
    c = np.array([-1.0, 0, 0, 0, 0])
    A_eq = np.hstack([-(sign * A[:, 3])[:, None], np.eye(4)])
    res = linprog(c, A_eq=A_eq, b_eq=np.zeros(4), bounds=[(0, None)] + list(zip(lb, ub)), method="highs")
    assert res.status == 0
    return -res.fun


def _device_terms(dev, q):
    """Motor torques per unit task wrench A (4 x 4) and the budget [lb, ub] after gravity, from the
    Pinocchio Device path (tau = Jt^T F, tau_m = tau / r)."""
    terms = dev.terms(q)
    Jt, tau_g = terms.Jt, terms.tau_g
    r = dev.transmission.ratios
    lim = dev.transmission.nominal
    g_m = tau_g / r
    return Jt.T / r[:, None], -lim - g_m, lim - g_m


@pytest.fixture(scope="module")
def device():
    return nhh_pin.load()


def test_guaranteed_force_equals_lp_and_qhull(device):
    rng = np.random.default_rng(3)
    d = device.design
    poses = np.array([device.random_pose(rng) for _ in range(12)])
    m = pose_metrics(d, *poses.T)
    checked = 0
    for k, p in enumerate(poses):
        q = device.ik(*p)
        A, lb, ub = _device_terms(device, q)
        if not ((lb < 0) & (ub > 0)).all():
            continue
        f = m.force[k]
        # qhull: the slice polytope {f : lb <= A[:, :3] f <= ub}, its facets' distances to the origin
        halfspaces = np.vstack([np.hstack([A[:, :3], -ub[:, None]]), np.hstack([-A[:, :3], lb[:, None]])])
        verts = HalfspaceIntersection(halfspaces, np.zeros(3)).intersections
        eq = ConvexHull(verts).equations  # n . x + off <= 0, |n| = 1
        assert f == pytest.approx(float(np.min(-eq[:, 3])), rel=1e-9)
        # LP along the direction where the ball touches the polytope: exactly f
        kin = chain_kinematics(d, *p)
        g = device.gravity_motor_torques(q)
        cap = capability(kin.Jt, device.transmission.ratios, device.transmission.nominal, g[None])
        assert _lp_max_along(A, lb, ub, cap.direction[0]) == pytest.approx(f, rel=1e-7)
        # LPs along random directions never below it (it is the guaranteed value), the smallest close
        dirs = rng.normal(size=(60, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        lp = np.array([_lp_max_along(A, lb, ub, u) for u in dirs])
        assert lp.min() >= f * (1 - 1e-9)
        # torsion: LP in both senses with zero force
        assert m.torsion[k] == pytest.approx(min(_torsion_lp(A, lb, ub, 1.0), _torsion_lp(A, lb, ub, -1.0)), rel=1e-7)
        checked += 1
    assert checked >= 10


def test_general_zonotope_facets_equal_parallelotope_closed_form():
    rng = np.random.default_rng(5)
    n = 50
    Jt = rng.normal(size=(n, 4, 4))
    ratios, lim = np.array([4.1, 4.1, 4.1, 226.7]), np.full(4, 0.8)
    g = rng.uniform(-0.3, 0.3, size=(n, 4))
    cap = capability(Jt, ratios, lim, g)
    JtinvT = np.linalg.inv(np.swapaxes(Jt, -1, -2))
    c = -np.einsum("nij,nj->ni", JtinvT, ratios * g)
    G = JtinvT * (ratios * lim)
    N, h = zonotope_facets(c, G)
    assert N.shape == (n, 8, 4)
    force = np.min(h / np.linalg.norm(N[:, :, :3], axis=-1), axis=1)
    torsion = np.min(h / np.abs(N[:, :, 3]), axis=1)
    np.testing.assert_allclose(cap.force, force, rtol=1e-9)
    np.testing.assert_allclose(cap.torsion, torsion, rtol=1e-9)


def test_zonotope_facets_describe_the_zonotope():
    rng = np.random.default_rng(11)
    c = rng.normal(size=(1, 3))
    G = rng.normal(size=(1, 3, 5))  # 5 generators in 3D: a true zonotope, not a parallelotope
    N, h = zonotope_facets(c, G)
    inside = c[0] + (G[0] @ rng.uniform(-1, 1, size=(5, 2000))).T
    assert (inside @ N[0].T <= h[0] + 1e-9).all()
    signs = np.array(np.meshgrid(*[[-1, 1]] * 5)).reshape(5, -1)
    verts = c[0] + (G[0] @ signs).T
    hull = ConvexHull(verts)
    # every hull facet is one of ours (same unit normal and offset)
    for eq in hull.equations:
        match = np.abs(N[0] - eq[:3]).max(axis=1) < 1e-8
        assert match.any() and h[0][match][0] == pytest.approx(-eq[3], abs=1e-9)


def test_gravity_beyond_the_rating_leaves_no_capability():
    Jt = np.eye(4)[None]
    cap = capability(Jt, np.ones(4), np.full(4, 0.8), np.array([[0.0, 0.9, 0.0, 0.0]]))
    assert not cap.inside[0] and cap.force[0] == 0.0 and cap.torsion[0] == 0.0
    cap = capability(Jt, np.ones(4), np.full(4, 0.8), np.array([[0.0, 0.3, 0.0, 0.0]]))
    assert cap.force[0] == pytest.approx(0.5) and cap.torsion[0] == pytest.approx(0.8)
