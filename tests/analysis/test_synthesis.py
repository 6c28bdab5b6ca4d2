import math

import numpy as np
import pytest

import nhh_pin
from nhh_pin import InputError
from nhh_pin.analysis.dexterity import inverse_condition
from nhh_pin.analysis.synthesis import PAPER_OPTIMUM_MM, SynthesisProblem, design_from_vector, run_ga


def test_objective_of_the_paper_design_matches_the_pinocchio_model(device):
    """Recompute mu_P and mu_S of every grid pose from the Pinocchio closed chain (the platform
    frame Jacobian through the velocity map, the shaft's angular Jacobian) and average them."""
    problem = SynthesisProblem(n_psi=6, n_theta=3)
    ev = problem.evaluate(PAPER_OPTIMUM_MM / 1000)
    m = device.model
    fp, fs = m.getFrameId("platform"), m.getFrameId("shaft")
    cols = [m.joints[m.getJointId(n)].idx_v for n in ("cor_x", "cor_y", "self_rotation")]
    mu_p, mu_s = [], []
    for psi, theta, phi in zip(*problem.grid(), strict=True):
        q = device.ik(psi, theta, phi, 0.28)
        state = device.state(q)
        S = state.velocity_map
        Jp = state.frame_jacobian(fp)
        M3 = (Jp @ S)[[0, 1, 5]][:, :3]  # platform (vx, vy, wz) per actuated rate
        JP = np.linalg.inv(M3) * np.array([1, 1, 1 / device.design.L3])
        mu_p.append(inverse_condition(JP))
        Js = state.frame_jacobian(fs)[3:, cols]
        mu_s.append(inverse_condition(Js))
    assert ev.mu_p_bar == pytest.approx(np.mean(mu_p), abs=1e-9)
    assert ev.mu_s_bar == pytest.approx(np.mean(mu_s), abs=1e-12)
    assert ev.M == pytest.approx(0.7 * np.mean(mu_p) + 0.3 * np.mean(mu_s), abs=1e-9)


def test_infeasible_and_extreme_designs_give_finite_scores():
    p = SynthesisProblem()
    rng = np.random.default_rng(0)
    for L in [p.lower, p.upper, np.array([0.01, 0.01, 0.07, 0.3, 0.25])] + list(rng.uniform(p.lower, p.upper, (30, 5))):
        ev = p.evaluate(L)
        assert all(math.isfinite(x) for x in (ev.M, ev.mu_p_bar, ev.mu_s_bar, ev.mu_p_min, ev.W_E))
    tiny = p.evaluate(np.array([0.01, 0.01, 0.02, 0.3, 0.25]))
    assert not tiny.feasible and tiny.unreachable == 1.0 and tiny.mu_p_bar == 0.0
    with pytest.raises(InputError):
        p.evaluate([0.08, 0.08, 0.07, 0.215])
    with pytest.raises(InputError):
        SynthesisProblem(sigma=1.5)


@pytest.fixture(scope="module")
def short_runs():
    p = SynthesisProblem(n_psi=8, n_theta=3)
    return p, run_ga(p, 20, 12, seed=3), run_ga(p, 20, 12, seed=3), run_ga(p, 20, 12, seed=4)


def test_ga_is_reproducible_and_respects_bounds_and_constraint(short_runs):
    p, a, b, c = short_runs
    np.testing.assert_array_equal(a.L, b.L)
    np.testing.assert_array_equal(a.best, b.best)
    for r in (a, c):
        assert np.all(r.L >= p.lower - 1e-12) and np.all(r.L <= p.upper + 1e-12)
        assert r.evaluation.feasible and r.evaluation.W_E <= 0
        assert r.evaluations == 20 * 12


def test_short_ga_improves_on_its_initial_population(short_runs):
    _, a, _, c = short_runs
    for r in (a, c):
        assert r.best[-1] > r.best[0]
        assert np.all(np.diff(r.best) >= -1e-12)  # elitist: the best never gets worse
        assert r.evaluation.M == pytest.approx(r.best[-1])


def test_optimum_becomes_a_full_design_and_urdf():
    d = design_from_vector(np.array([0.1, 0.1, 0.02, 0.259, 0.1]))
    dev = nhh_pin.load(d)
    assert dev.mobility(dev.q_home) == 4
    assert d.stroke_offset >= d.min_stroke_offset


def test_parallel_evaluation_gives_the_same_result():
    p = SynthesisProblem(n_psi=6, n_theta=3)
    a = run_ga(p, 12, 4, seed=5)
    b = run_ga(p, 12, 4, seed=5, workers=2)
    np.testing.assert_array_equal(a.L, b.L)
