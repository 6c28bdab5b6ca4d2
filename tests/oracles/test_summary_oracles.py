"""Summaries against the arrays they summarise (numpy on the arrays, not the code's own numbers)."""

import math

import numpy as np
import pytest
from helpers import MODULE_SCOPE
from oracles.helpers import cone_map_of, find_api

import nhh_pin

SINGULAR = 0.01  # README: "singular" means mu < 0.01

gravity_sweep = find_api("gravity_sweep", "nhh_pin.sweeps", "nhh_pin.analysis.sweeps", "nhh_pin.analysis")


@pytest.fixture(scope="module", params=[0.0, 70.0], ids=["phi0-singular-rim", "phi70-unreachable"])
def cmap(request):
    return cone_map_of(nhh_pin.Design(), math.radians(request.param), n_psi=40, n_theta=20)


def test_cone_map_summary_matches_its_arrays(cmap):
    d = cmap.dexterity
    r = np.asarray(d.reachable, dtype=bool)
    mu_p, mu_s = np.asarray(d.mu_p), np.asarray(d.mu_s)
    assert mu_p.shape == mu_s.shape == r.shape == cmap.psi.shape == cmap.theta.shape
    assert np.all(mu_p[~r] == 0.0) and np.all(np.isfinite(mu_p))
    s = cmap.summary()
    assert s["phi_deg"] == pytest.approx(math.degrees(cmap.phi))
    assert s["mu_p_min"] == pytest.approx(mu_p[r].min(), rel=1e-12)
    assert s["mu_p_mean"] == pytest.approx(mu_p[r].sum() / r.sum(), rel=1e-12)
    assert s["mu_p_max"] == pytest.approx(mu_p[r].max(), rel=1e-12)
    assert s["unreachable_share"] == pytest.approx(np.count_nonzero(~r) / r.size, abs=1e-15)
    assert s["singular_share"] == pytest.approx(np.count_nonzero(r & (mu_p < SINGULAR)) / r.size, abs=1e-15)
    # the fixture's two maps exercise both shares (else a wrong share formula could pass)
    assert s["unreachable_share"] > 0 or s["singular_share"] > 0


def test_cone_map_summary_mu_s_over_all_poses():
    """The serial chain's dexterity does not depend on the 3-RRR's reach: summarised over every pose
    of the map (a 70 deg self-rotation leaves part of the cone unreachable for the legs)."""
    cm = cone_map_of(nhh_pin.Design(), math.radians(70.0), n_psi=40, n_theta=20)
    r = np.asarray(cm.dexterity.reachable, dtype=bool)
    assert 0 < r.mean() < 1
    mu_s = np.asarray(cm.dexterity.mu_s)
    s = cm.summary()
    assert (s["mu_s_min"], s["mu_s_mean"], s["mu_s_max"]) == pytest.approx(
        (mu_s.min(), mu_s.mean(), mu_s.max()), rel=1e-12)


@pytest.fixture(scope=MODULE_SCOPE)
def sweep(device):
    return gravity_sweep(device, n_psi=8, n_theta=3, n_T=2, n_phi=2)


def test_gravity_sweep_arrays_are_the_compensation_at_their_poses(device, sweep):
    N = sweep.psi.size
    assert sweep.efforts.shape == sweep.motor.shape == (N, 4)
    np.testing.assert_allclose(sweep.motor * device.transmission.ratios, sweep.efforts, rtol=1e-13)
    for i in np.linspace(0, N - 1, 7).astype(int):
        q = device.ik(sweep.psi[i], sweep.theta[i], sweep.phi[i], sweep.T[i])
        np.testing.assert_allclose(sweep.efforts[i], device.gravity_torques(q), rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("nominal", [0.8, 0.5, "tie"])
def test_gravity_sweep_table_matches_its_arrays(sweep, nominal):
    if nominal == "tie":  # a rating equal to a sampled torque: "above the rating" is strict
        nominal = float(np.sort(np.abs(sweep.motor[:, 1]))[sweep.psi.size // 2])
    rows = sweep.table(nominal)
    assert [r["motor"] for r in rows] == [1, 2, 3, 4]
    for k, row in enumerate(rows):
        a = np.abs(sweep.motor[:, k])
        assert row["max"] == pytest.approx(a.max(), rel=1e-14)
        assert row["mean"] == pytest.approx(a.sum() / a.size, rel=1e-12)
        srt = np.sort(a)
        pos = 0.99 * (a.size - 1)  # linear interpolation between the order statistics around 99 %
        lo, hi = srt[int(math.floor(pos))], srt[int(math.ceil(pos))]
        assert lo - 1e-15 <= row["p99"] <= hi + 1e-15
        assert row["p99"] == pytest.approx(lo + (pos - math.floor(pos)) * (hi - lo), rel=1e-12)
        assert row["percent"] == pytest.approx(100.0 * a.max() / nominal, rel=1e-12)
        assert row["over_rating"] == pytest.approx(np.count_nonzero(a > nominal) / a.size, abs=1e-15)
        # the pose reported for the maximum is a pose where the maximum occurs
        at_max = np.flatnonzero(a == a.max())
        pose = np.array([row["psi_deg"], row["theta_deg"], row["phi_deg"], row["T_mm"]])
        cands = np.column_stack([np.degrees(sweep.psi), np.degrees(sweep.theta), np.degrees(sweep.phi),
                                 1000 * sweep.T])[at_max]
        assert np.any(np.all(np.abs(cands - pose) < 1e-9, axis=1)), (pose, cands)
    assert any(r["over_rating"] > 0 for r in rows)  # the share above the rating is exercised
