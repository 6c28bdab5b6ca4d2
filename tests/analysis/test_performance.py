"""The vectorised analytic metrics against the Pinocchio Device path (to 1e-9)."""

import math

import numpy as np
import pytest

import nhh_pin
from nhh_pin.analysis.candidate import Candidate
from nhh_pin.analysis.chain_kinematics import chain_kinematics
from nhh_pin.analysis.dexterity import inverse_condition, pose_dexterity
from nhh_pin.analysis.mass_model import actuated_gravity, actuated_inertia, body_jacobians, mass_model
from nhh_pin.analysis.performance import WorkspaceGrid, dexterity_scan, evaluate, inverse_condition3, pose_metrics
from nhh_pin.analysis.report import DEXTERITY_GA_OPTIMUM_MM
from nhh_pin.analysis.synthesis import design_from_vector
from nhh_pin.analysis.verification import verify
from nhh_pin.kinematics import TREE_JOINTS
from nhh_pin.model import link_solids

GA_OPTIMUM = DEXTERITY_GA_OPTIMUM_MM / 1000


@pytest.fixture(scope="module", params=["paper", "ga"])
def case(request):
    design = nhh_pin.Design() if request.param == "paper" else design_from_vector(GA_OPTIMUM)
    dev = nhh_pin.load(design)
    rng = np.random.default_rng(7)
    poses = np.array([dev.random_pose(rng) for _ in range(25)])
    return dev, poses


def test_kinematics_mass_model_equal_device_path(case):
    dev, poses = case
    d = dev.design
    kin = chain_kinematics(d, *poses.T)
    assert kin.regular.all()
    model = mass_model(d)
    jac = body_jacobians(model, kin)
    g = actuated_gravity(model, jac, d.gravity)
    Ma = actuated_inertia(model, jac)
    v_of = [dev.model.joints[dev.model.getJointId(n)].idx_v for n in TREE_JOINTS]
    for k, p in enumerate(poses):
        q = dev.ik(*p)
        np.testing.assert_allclose(kin.S[k], dev.velocity_map(q)[v_of], atol=1e-9)
        np.testing.assert_allclose(kin.Jh[k], dev.handle_jacobian(q), atol=1e-9)
        terms = dev.terms(q)  # the HandleTerms of the real-time path
        np.testing.assert_allclose(kin.Jt[k], terms.Jt, atol=1e-9)
        np.testing.assert_allclose(kin.Jh[k], terms.J_h, atol=1e-9)
        np.testing.assert_allclose(g[k], dev.gravity_torques(q), atol=1e-9)
        np.testing.assert_allclose(g[k], terms.tau_g, atol=1e-9)
        np.testing.assert_allclose(Ma[k], dev.dynamics.actuated_inertia(q), atol=1e-9)


def test_pose_metrics_equal_device_path(case):
    dev, poses = case
    d = dev.design
    m = pose_metrics(d, *poses.T)
    rating = d.motor_nominal_torque
    for k, p in enumerate(poses):
        q = dev.ik(*p)
        g_m = dev.gravity_motor_torques(q)
        assert m.gravity_load[k] == pytest.approx(np.abs(g_m).max() / rating, abs=1e-9)
        lat = np.linalg.eigvalsh(dev.apparent_inertia(q)[:2, :2]).max()
        assert m.apparent_mass[k] == pytest.approx(lat, rel=1e-9)
        mu = pose_dexterity(d.geometry, p[0], p[1], p[2]).mu_p
        assert m.mu_p[k] == pytest.approx(float(mu), abs=1e-9)


def test_moving_mass_is_the_pinocchio_models_mass(case):
    dev, _ = case
    pin_mass = sum(dev.model.inertias[i].mass for i in range(1, dev.model.njoints))
    assert mass_model(dev.design).moving_mass == pytest.approx(pin_mass, rel=1e-12)


def test_mass_model_follows_the_one_bored_slider():
    """The slider is one part: its shell rides the platform, its sleeve the slide; the mass is counted once."""
    d = nhh_pin.Design()
    model = mass_model(d)
    solids = link_solids(d)
    bodies = {b.name: b for b in model.bodies}
    shell, sleeve = solids["slider"][0], solids["slider_seat"][0]
    assert shell.shape == sleeve.shape == "tube" and shell.size[1] == sleeve.size[0]  # the bore of one part
    assert bodies["slider"].mass == pytest.approx(shell.mass, rel=1e-12)
    assert bodies["slider_seat"].mass == pytest.approx(sleeve.mass, rel=1e-12)
    bored = d.density * np.pi * (d.slider_radius ** 2 - d.shaft_radius ** 2) * d.slider_length
    assert shell.mass + sleeve.mass == pytest.approx(bored, rel=1e-12)
    assert "platform_uy" in bodies["slider"].path and "slide" in bodies["slider_seat"].path


def test_candidate_reproduces_its_design():
    d = design_from_vector(GA_OPTIMUM)
    c = Candidate.from_vector(GA_OPTIMUM)
    assert c.stroke_range == d.stroke_range and c.translation_motor_offset == d.translation_motor_offset
    grid = WorkspaceGrid(6, 3, 3, 2)
    a, b = evaluate(d, grid=grid), evaluate(c, grid=grid)
    for name in ("force", "torsion", "gravity_load", "apparent_mass", "mu_p", "moving_mass", "footprint"):
        assert getattr(a, name) == pytest.approx(getattr(b, name), rel=1e-12)
    assert c.to_design() == d


def test_unreachable_poses_are_flagged_not_nan():
    c = Candidate.from_vector(np.array([30.0, 30.0, 40.0, 250.0, 150.0]) / 1000)  # legs far too short
    m = pose_metrics(c, *WorkspaceGrid(6, 3, 3, 2).poses(c))
    assert not m.reachable.any()
    for arr in (m.force, m.torsion, m.gravity_load, m.apparent_mass, m.mu_p, m.reach_violation):
        assert not np.isnan(arr).any()
    assert (m.force == 0).all() and np.isinf(m.apparent_mass).all() and (m.reach_violation > 0).all()
    p = evaluate(c, grid=WorkspaceGrid(6, 3, 3, 2))
    assert not p.reachable and p.n_unreachable == p.n_poses and p.reach_violation > 0


def test_dexterity_scan_matches_pose_metrics():
    c = Candidate.from_vector(GA_OPTIMUM)
    grid = WorkspaceGrid(12, 4, 5, 2)
    scan = dexterity_scan(c, grid)
    m = pose_metrics(c, *grid.poses(c))
    assert scan.mu_p == pytest.approx(m.mu_p.min(), abs=1e-12)
    assert scan.n_poses == grid.size // grid.n_T


def test_bad_input_raises_typed_errors():
    d = nhh_pin.Design()
    with pytest.raises(nhh_pin.InputError, match="theta"):
        pose_metrics(d, 0.0, math.radians(95), 0.0, 0.25)
    with pytest.raises(nhh_pin.InputError, match="finite"):
        pose_metrics(d, np.nan, 0.1, 0.0, 0.25)
    with pytest.raises(nhh_pin.InputError, match="limits"):
        pose_metrics(d, 0.0, 0.1, 0.0, 0.25, limits=[1, 1, 1])
    with pytest.raises(nhh_pin.InputError, match="5 positive"):
        Candidate.from_vector([0.1, 0.1, 0.1, 0.2])
    with pytest.raises(nhh_pin.InputError, match="grid"):
        WorkspaceGrid(0, 3, 3, 2)


def test_fast_inverse_condition_equals_the_svd():
    rng = np.random.default_rng(0)
    J = rng.normal(size=(2000, 3, 3))
    J[:500, 2] = J[:500, 0] + rng.normal(scale=1e-6, size=(500, 3))  # near singular
    J[500:600, :, 1] *= 1e-9
    J[600] = 0.0
    J[601, 0, 0] = np.inf
    J[602] = np.diag([1.0, 1.0, 1.0])
    got, ref = inverse_condition3(J), inverse_condition(J)
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-12)
    assert got[600] == 0.0 and got[601] == 0.0 and got[602] == pytest.approx(1.0, abs=1e-15)


def test_candidate_is_a_design_unchecked_for_reach():
    L = np.array([30.0, 30.0, 40.0, 250.0, 150.0]) / 1000  # cannot reach its workspace
    c = Candidate.from_vector(L)
    assert isinstance(c, nhh_pin.Design) and c.geometry.L1 == pytest.approx(0.030)
    assert c.stroke_offset >= c.min_stroke_offset
    with pytest.raises(nhh_pin.InvalidDesignError, match="not reachable"):
        c.to_design()
    with pytest.raises(nhh_pin.InvalidDesignError, match="L1"):
        Candidate.from_vector([3.0, 0.1, 0.05, 0.2, 0.1])  # metres, not millimetres: named
    assert Candidate.from_design(nhh_pin.Design()).to_design() == nhh_pin.Design()


def test_dense_grid_must_contain_the_optimisation_grid():
    assert WorkspaceGrid(144, 9, 17, 5).contains(WorkspaceGrid(36, 2, 5, 2))
    assert WorkspaceGrid(144, 9, 17, 5).contains(WorkspaceGrid(36, 3, 5, 2))
    assert not WorkspaceGrid(144, 9, 17, 5).contains(WorkspaceGrid(36, 4, 5, 2))
    with pytest.raises(nhh_pin.InputError, match="dense"):
        verify(nhh_pin.Design(), WorkspaceGrid(6, 2, 3, 2), dense=WorkspaceGrid(10, 3, 5, 3), n_random=0)
