"""Verified worst cases: nested grids, the gap, and no pose below the verified claim."""

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import nhh_pin
from nhh_pin.analysis.candidate import Candidate
from nhh_pin.analysis.capability import force_capability
from nhh_pin.analysis.multiobjective import SynthesisSpec
from nhh_pin.analysis.performance import METRIC_SENSE, WorkspaceGrid, pose_metrics, random_poses
from nhh_pin.analysis.verification import relative_gap, verify

#: a design that reaches |phi| <= 35 deg with mu_P > 0.05 (found by the synthesis)
KNEE_LIKE = np.array([99.9, 91.5, 40.1, 199.8, 100.1]) / 1000


@pytest.fixture(scope="module")
def verified():
    base = replace(nhh_pin.Design(), self_rotation_max=math.radians(35))
    c = Candidate.from_vector(KNEE_LIKE, base)
    v = verify(c, WorkspaceGrid(12, 3, 5, 2), WorkspaceGrid(12, 4, 7, 2), n_random=2000, seed=1)
    return c, v


def test_refined_grid_contains_the_grid():
    d = nhh_pin.Design()
    g = WorkspaceGrid(6, 3, 4, 2)
    fine = g.refined(4)
    assert (fine.n_psi, fine.n_theta, fine.n_phi, fine.n_T) == (24, 9, 13, 5)
    coarse = np.stack(g.poses(d), axis=-1)
    dense = np.stack(fine.poses(d), axis=-1)
    for p in coarse:
        assert np.min(np.abs(dense - p).max(axis=1)) < 1e-12


def test_verified_is_never_better_than_claimed(verified):
    _, v = verified
    for name, sense in METRIC_SENSE.items():
        c, w = getattr(v.claimed, name), getattr(v.verified, name)
        assert sense * (c - w) >= -1e-12
        assert v.gap[name] == pytest.approx(relative_gap(name, c, w))
        assert v.gap[name] >= 0
    assert v.verified.n_poses > 16 * v.claimed.n_poses


def test_no_fresh_pose_below_the_verified_worst_case(verified):
    c, v = verified
    m = pose_metrics(c, *random_poses(c, 20_000, np.random.default_rng(2024)))
    assert m.reachable.all()
    tol = 1e-9
    assert m.force.min() >= v.verified.force - tol
    assert m.torsion.min() >= v.verified.torsion - tol
    assert m.mu_p.min() >= v.verified.mu_p - tol
    assert m.gravity_load.max() <= v.verified.gravity_load + tol
    assert m.apparent_mass.max() <= v.verified.apparent_mass + tol


def test_verified_worst_force_on_the_device_path(verified):
    c, v = verified
    design = c.to_design()
    dev = nhh_pin.load(design)
    pose = v.verified.worst_pose["force"]
    tr = dev.transmission
    sampled = force_capability(dev.terms(dev.ik(*pose)), tr.nominal, tr.ratios, 4000).guaranteed
    # the sampled estimate bounds the exact value from above, within a fraction of a percent
    assert v.verified.force <= sampled + 1e-9
    assert sampled <= v.verified.force * 1.01


def test_bad_arguments():
    with pytest.raises(nhh_pin.InputError):
        verify(nhh_pin.Design(), WorkspaceGrid(), n_random=-1)
    with pytest.raises(nhh_pin.InputError):
        WorkspaceGrid().refined(0)


def test_committed_knee_is_the_documented_one():
    """docs/synthesis_knee.toml + .urdf (the knee of docs/synthesis_guarantees.md) agree with the code."""
    docs = Path(__file__).resolve().parents[2] / "docs"
    knee = nhh_pin.Design.load(docs / "synthesis_knee.toml")
    assert (docs / "synthesis_knee.urdf").read_text() == nhh_pin.generate_urdf(knee)
    spec = SynthesisSpec(base=knee)
    v = verify(knee, spec.grid, spec.mu_grid, n_random=2000, seed=1, dense=spec.dense_grid)
    assert v.verified.force == pytest.approx(3.48, abs=0.005)  # the table of the doc
    assert v.verified.mu_p >= 0.05 and v.verified.gravity_load <= 0.5 and v.verified.reachable
    assert v.worst_gap < 0.05
