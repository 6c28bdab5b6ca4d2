"""Wrench rendering: exact where the motors can, optimal and within limits where they cannot."""

import math
import warnings

import numpy as np
import pytest
from helpers import MODULE_SCOPE, regular_configurations
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import nhh_pin
from nhh_pin import InputError
from nhh_pin.analysis.clamp import clamp_wrench
from nhh_pin.analysis.rendering import alternatives, reference_qp
from nhh_pin.control.qp import BoxLeastSquares, QPResult
from nhh_pin.control.wrench import WrenchRenderer, solve_wrench, torques_for_wrench, uniform_scaling

_regular = regular_configurations


@pytest.fixture(scope=MODULE_SCOPE)
def renderer(device):
    return WrenchRenderer(device)


def _task(device, q, wrench):
    terms = device.terms(q, gravity=False)
    return np.linalg.solve(terms.Jt.T, terms.J_h.T @ wrench)


def test_unsaturated_requests_are_rendered_exactly_on_a_clamped_handle(device, renderer, rng):
    """Apply the torques to the closed chain with the handle clamped: the clamp reads the wanted
    wrench in the rendered subspace (to 1e-6 relative), gravity compensation included."""
    worst = 0.0
    for q in _regular(device, rng, 25):
        F = rng.normal(0, [2, 2, 2, 0.02, 0.02, 0.02])
        res = renderer.solve(q, F)
        assert res.status == "exact"
        w, acc = clamp_wrench(device, q, res.joint_efforts)
        assert acc < 1e-8
        want, got = _task(device, q, F), _task(device, q, w)
        worst = max(worst, np.abs(got - want).max() / np.abs(want).max())
        np.testing.assert_allclose(res.rendered_task, want, rtol=1e-12, atol=1e-12)
    assert worst < 1e-6


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "python"])
def test_without_gravity_compensation(device, rng, compiled):
    renderer = WrenchRenderer(device, compiled=compiled)
    assert (renderer.compiled is not None) == compiled
    q = _regular(device, rng, 1)[0]
    F = np.array([1.0, 0.5, -0.2, 0.0, 0.0, 0.01])
    with_g = renderer.torques(q, F)
    without = renderer.torques(q, F, gravity=False)
    np.testing.assert_allclose(with_g - without, device.gravity_motor_torques(q), atol=1e-12)
    np.testing.assert_array_equal(renderer.solve(q, F).motor_torques, with_g)
    np.testing.assert_array_equal(renderer.solve(q, F, gravity=False).motor_torques, without)


def test_unrendered_directions_do_not_move_the_motors(device, renderer, rng):
    """Wrenches in the 2-D null space of J_h^T (a lateral force at the handle balanced by the
    moment about O it makes) are taken by the pivot: they change no motor torque."""
    q = _regular(device, rng, 1)[0]
    pure_force = np.array([0.0, 2.0, 0.0, 0.0, 0.0, 0.0])
    Jh = device.terms(q, gravity=False).J_h
    null = np.linalg.svd(Jh.T)[2][4:]
    assert np.abs(Jh.T @ null.T).max() < 1e-12
    a = renderer.torques(q, pure_force, gravity=False)
    c = renderer.torques(q, pure_force + 5.0 * null[0] - 3.0 * null[1], gravity=False)
    np.testing.assert_allclose(a, c, atol=1e-12)


def test_saturated_requests_beat_clipping_and_scaling(device, renderer):
    rng = np.random.default_rng(11)
    errs = {"qp": [], "clipping": [], "scaling": []}
    lim = renderer.limits
    for q in _regular(device, rng, 60):
        F = rng.normal(0, [80, 80, 80, 1, 1, 1])
        res = renderer.solve(q, F)
        assert res.status in ("exact", "qp")  # solved, never the fallback at a regular pose
        assert np.all(np.abs(res.motor_torques) <= lim + 1e-12)
        alt = alternatives(renderer, q, F)
        for k in errs:
            errs[k].append(alt[k])
        assert alt["qp"] <= alt["clipping"] * (1 + 1e-7) + 1e-9
        assert alt["qp"] <= alt["scaling"] * (1 + 1e-7) + 1e-9
    means = {k: float(np.mean(v)) for k, v in errs.items()}
    print(f"mean weighted error [N]: QP {means['qp']:.2f}, clipping {means['clipping']:.2f}, "
          f"scaling {means['scaling']:.2f}")
    assert means["qp"] < means["clipping"] and means["qp"] < means["scaling"]


def test_persistent_solver_agrees_with_qpsolvers(device, renderer, rng):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for q in _regular(device, rng, 10):
            F = rng.normal(0, [80, 80, 80, 1, 1, 1])
            np.testing.assert_allclose(renderer.torques(q, F), reference_qp(renderer, q, F),
                                       atol=1e-6)


def test_gravity_is_kept_when_saturated(device, renderer, rng):
    """Saturated: on the clamped handle the device applies exactly the reported rendered wrench,
    i.e. the gravity compensation is still fully served (it came first) and the wrench got the rest."""
    q = _regular(device, rng, 1)[0]
    res = renderer.solve(q, [1e4, 0, 0, 0, 0, 0])
    assert res.status == "qp" and res.saturated.any()
    np.testing.assert_allclose(res.gravity_motor, device.gravity_motor_torques(q), atol=1e-12)
    w, acc = clamp_wrench(device, q, res.joint_efforts)
    np.testing.assert_allclose(_task(device, q, w), res.rendered_task, rtol=1e-6, atol=1e-8)


def test_qp_matches_bounded_least_squares(device, renderer, rng):
    """The persistent OSQP solution against SciPy's BVLS on the same box-constrained problem."""
    from scipy.optimize import lsq_linear

    r = renderer
    for q in _regular(device, rng, 15):
        F = rng.normal(0, [80, 80, 80, 1, 1, 1])
        res = r.solve(q, F)
        assert res.status in ("exact", "qp")
        terms = r.terms(q)
        b = r.budget(terms, F)
        Jt_inv = np.linalg.inv(terms.Jt)
        A = (r.weights[:, None] * Jt_inv.T) * r.ratios
        ref = lsq_linear(A, r.weights * (Jt_inv.T @ b.tau_w), bounds=(b.lower, b.upper), method="bvls", tol=1e-14)
        np.testing.assert_allclose(res.motor_torques, b.gravity_motor + ref.x, atol=1e-9)


class FailingQP:
    """A QP solver that never succeeds (fault injection through the renderer's ``qp`` seam)."""

    def solve(self, A, b, lb, ub, ridge=0.0):
        return QPResult(np.full(4, np.nan), "failed", 0)


def test_fallback_is_uniform_scaling_within_limits(device, rng):
    q = _regular(device, rng, 1)[0]
    r = WrenchRenderer(device, qp=FailingQP())
    res = r.solve(q, [300, 0, 0, 0, 0, 0])
    assert res.status == "fallback"
    assert np.all(np.abs(res.motor_torques) <= r.limits + 1e-12)
    x = uniform_scaling(np.array([2.0, -1.0, 0.5, 0.0]), -np.ones(4), np.ones(4))
    np.testing.assert_allclose(x, [1.0, -0.5, 0.25, 0.0])


def _task_residual(device, renderer, q, F, tau_motor):
    """|W (Jt^-T (efforts - tau_g) - Jt^-T J_h^T F)|: the weighted task-space error of motor torques [N]."""
    t = device.terms(q)
    Jinv_T = np.linalg.inv(t.Jt).T
    return float(np.linalg.norm(renderer.weights * (Jinv_T @ (tau_motor * renderer.ratios - t.tau_g)
                                                     - Jinv_T @ (t.J_h.T @ F))))


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "python"])
def test_a_solver_stopped_early_gives_the_better_of_its_iterate_and_the_scaling(device, rng, compiled):
    """OSQP with one iteration does not converge: the torques are its clipped iterate or the uniform
    scaling of the wanted torques, whichever renders better, within the limits."""
    r = WrenchRenderer(device, qp=BoxLeastSquares(4, max_iter=1), compiled=compiled)
    for q in _regular(device, rng, 4):
        F = np.array([300.0, -200.0, 100.0, 0.0, 0.0, 2.0])
        res = r.solve(q, F)
        assert res.status == "fallback"
        assert np.all(np.abs(res.motor_torques) <= r.limits)
        t = device.terms(q)
        g = np.clip(t.tau_g / r.ratios, -r.limits, r.limits)
        x = (t.J_h.T @ F) / r.ratios
        scaled = g + uniform_scaling(x, -r.limits - g, r.limits - g)  # the scaling, computed here
        assert _task_residual(device, r, q, F, res.motor_torques) <= _task_residual(device, r, q, F, scaled) + 1e-9


def test_near_singular_pose_serves_clipped_gravity_only(device, renderer):
    """At the rim's parallel singularity gravity alone exceeds the motors: the renderer says so
    ("gravity_clipped") and returns the clipped compensation, whatever the request."""
    d = device.design
    psi = np.linspace(0.9, 1.05, 301)
    idx = [device.parallel_singularity_index(device.ik(p, d.cone_half_angle, 0.0, 0.28)) for p in psi]
    q = device.ik(psi[int(np.argmin(idx))], d.cone_half_angle, 0.0, 0.28)
    a = renderer.solve(q, [0.1, 0, 0, 0, 0, 0])
    b = renderer.solve(q, [-0.1, 0, 0, 0, 0, 0])
    assert a.status == b.status == "gravity_clipped"
    np.testing.assert_array_equal(a.motor_torques, b.motor_torques)  # tiny requests cannot flip motors
    assert np.all(np.abs(a.motor_torques) <= renderer.limits + 1e-12)


def test_bad_inputs(device, renderer):
    with pytest.raises(InputError, match="finite"):
        renderer.torques(device.q_home, [np.nan, 0, 0, 0, 0, 0])
    with pytest.raises(InputError, match="shape"):
        renderer.torques(device.q_home, [1, 0, 0])
    with pytest.raises(InputError):
        WrenchRenderer(device, limit="max")
    with pytest.raises(InputError):
        WrenchRenderer(device, limit=[0.8, 0.8, -1, 0.8])
    with pytest.raises(nhh_pin.ClosureViolation):
        bad = device.q_home.copy()
        bad[0] += 0.2
        renderer.solve(bad, np.zeros(6), check_closure=True)


def test_module_level_function_uses_the_paper_design(device, renderer):
    q = device.ik(0.3, 0.2, 0.1, 0.3)
    F = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    np.testing.assert_allclose(torques_for_wrench(q, F), renderer.torques(q, F), atol=1e-14)
    assert solve_wrench(q, F).status == "exact"


def test_peak_limit(device):
    r = WrenchRenderer(device, limit=[1.2, 1.2, 1.2, 1.0])
    q = device.ik(0.3, 0.2, 0.1, 0.3)
    assert np.abs(r.torques(q, [1e3, 1e3, 0, 0, 0, 0])).max() <= 1.2 + 1e-12


finite_or_not = st.one_of(st.floats(-1e9, 1e9), st.sampled_from([np.nan, np.inf, -np.inf, 1e12, -1e12, 0.0]))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(psi=st.floats(-math.pi, math.pi), cos_t=st.floats(math.cos(math.radians(26)), 1.0),
       phi=st.floats(-0.87, 0.87), T=st.floats(0.22, 0.332), F=st.lists(finite_or_not, min_size=6, max_size=6))
def test_property_torques_never_exceed_limits(device, renderer, psi, cos_t, phi, T, F):
    q = device.ik(psi, math.acos(cos_t), phi, T)
    try:
        tau = renderer.torques(q, F)
    except InputError:
        assert not np.all(np.isfinite(F))
        return
    assert np.all(np.isfinite(tau))
    assert np.all(np.abs(tau) <= renderer.limits + 1e-12)
