"""The vectorised analytic metrics against the Pinocchio Device path (to 1e-9)."""

import math

import numpy as np
import pytest

import nhh_pin
from nhh_pin.analysis.candidate import Candidate
from nhh_pin.analysis.chain_kinematics import chain_kinematics
from nhh_pin.analysis.dexterity import pose_dexterity
from nhh_pin.analysis.mass_model import actuated_gravity, actuated_inertia, body_jacobians, mass_model
from nhh_pin.analysis.performance import WorkspaceGrid, dexterity_scan, evaluate, pose_metrics
from nhh_pin.analysis.report import DEXTERITY_GA_OPTIMUM_MM
from nhh_pin.analysis.synthesis import design_from_vector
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
