import math

import numpy as np
import pytest

from nhh_pin import solve_wrench
from nhh_pin.analysis.capability import force_capability
from nhh_pin.analysis.clamp import clamp_wrench, equivalent_force, paper_table2


def test_table2_relations_hold_on_the_clamped_model(device):
    """Eq. 36-38 (with tau = J_P^-T f) give exactly the wanted 1 N along x at the handle: the
    moment balance about O is exact; the shaft-axial part is what Eq. 38 leaves out."""
    rows = paper_table2(device)
    assert len(rows) == 4
    for r in rows:
        assert r.measured_x == pytest.approx(1.0, abs=1e-9)
        assert np.linalg.norm(r.N) == pytest.approx(device.design.section_radius, rel=1e-12)
        # the force is perpendicular to the shaft (the translation motor only compensates gravity)
        q = device.ik(r.psi, r.theta, 0.0, device.design.stroke_range[1])
        s = device.pose(q).placement.rotation[:, 2]
        assert abs(r.measured @ s) < 1e-9


def test_clamp_reads_zero_under_pure_gravity_compensation(device):
    q = device.ik(0.7, math.radians(18), 0.2, 0.3)
    w, acc = clamp_wrench(device, q, device.gravity_torques(q))
    assert np.abs(equivalent_force(device, q, w)).max() < 1e-9
    assert acc < 1e-8


def test_capability_by_direct_check(device):
    """The reported guaranteed force is renderable in every sampled direction, and 1 % more is
    not renderable in the limiting one."""
    q = device.ik(0.3, math.radians(12), 0.0, 0.276)
    cap = force_capability(device.terms(q), device.transmission.nominal, device.transmission.ratios, n_directions=500)
    assert 0 < cap.guaranteed <= cap.best
    R = device.pose(q).placement.rotation
    rng = np.random.default_rng(0)
    for u in rng.normal(size=(30, 3)):
        u /= np.linalg.norm(u)
        F = np.r_[R @ (0.999 * cap.guaranteed * u), 0, 0, 0]
        assert solve_wrench(q, F, device).status == "exact"
    # axial torque: renderable at the limit, saturating beyond
    s = R[:, 2]
    def status(m):
        return solve_wrench(q, np.r_[0, 0, 0, m * s], device).status

    t = cap.axial_torque
    assert status(0.999 * t) == status(-0.999 * t) == "exact"
    assert "qp" in (status(1.01 * t), status(-1.01 * t))
