"""The wrench renderer's outputs against independent checks: brute force, virtual work, the right device."""

import numpy as np
import pytest
from helpers import MODULE_SCOPE

import nhh_pin
from nhh_pin.control import BoxLeastSquares, WrenchRenderer
from nhh_pin.control.exact_qp import ExactBoxQP
from nhh_pin.control.qp import QPResult
from nhh_pin.control.wrench import solve_wrench, torques_for_wrench, uniform_scaling
from nhh_pin.errors import ClosureViolation, InputError


def _largest_scale(x, lb, ub, n=200001):
    """The largest s on a grid of [0, 1] with lb <= s x <= ub (brute force)."""
    s = np.linspace(0.0, 1.0, n)
    ok = np.all((np.outer(s, x) >= lb - 1e-15) & (np.outer(s, x) <= ub + 1e-15), axis=1)
    return s[ok].max()


def test_uniform_scaling_is_the_largest_feasible_scale(rng):
    for _ in range(200):
        x = rng.normal(size=4) * rng.choice([0.1, 1.0, 10.0])
        x[rng.random(4) < 0.25] = 0.0  # zero entries: no bound from them (and no 0/0 warning, warnings are errors)
        lb, ub = -rng.uniform(0.0, 1.0, 4), rng.uniform(0.0, 1.0, 4)
        lb[rng.random(4) < 0.1] = 0.0
        ub[rng.random(4) < 0.1] = 0.0
        y = uniform_scaling(x, lb, ub)
        assert np.all(y >= lb - 1e-15) and np.all(y <= ub + 1e-15)
        nz = np.flatnonzero(x)
        s = float(y[nz[0]] / x[nz[0]]) if nz.size else 1.0
        np.testing.assert_allclose(y, s * x, rtol=1e-12, atol=1e-300)  # a scaling of x, direction kept
        assert _largest_scale(x, lb, ub) - 1e-5 <= s <= 1.0
    tiny = np.array([1e-320, -1e-320, 0.0, 0.5])  # ub / x overflows: still no warning, s = 1 where feasible
    np.testing.assert_array_equal(uniform_scaling(tiny, -np.ones(4), np.ones(4)), tiny)
    np.testing.assert_allclose(uniform_scaling(np.array([2.0, 0.5, 0, 0]), -np.ones(4), np.ones(4)), [1.0, 0.25, 0, 0])


@pytest.fixture(scope=MODULE_SCOPE)
def renderer(device):
    return WrenchRenderer(device)


@pytest.mark.parametrize("F", [[1.0, -0.5, 0.3, 0.0, 0.0, 0.01], [40.0, -60.0, 25.0, 0.0, 0.0, 0.4]],
                         ids=["within limits", "saturated"])
def test_the_rendered_wrench_does_the_work_of_the_applied_efforts(device, renderer, F):
    """Virtual work: J_h^T rendered = efforts - gravity; rendered - F is in the range of J_h (the least change)."""
    q = device.ik(0.3, np.radians(12.0), 0.2, 0.28)
    res = renderer.solve(q, F)
    terms = renderer.terms(q)
    J_h = terms.J_h
    applied = res.joint_efforts - terms.tau_g
    np.testing.assert_allclose(J_h.T @ res.rendered, applied, atol=1e-9 * (1 + np.abs(applied).max()))
    d = res.rendered - np.asarray(F)
    np.testing.assert_allclose(d - J_h @ np.linalg.lstsq(J_h, d, rcond=None)[0], 0.0, atol=1e-9)
    np.testing.assert_allclose(res.joint_efforts, res.motor_torques * renderer.ratios, rtol=1e-15)
    np.testing.assert_allclose(terms.Jt.T @ res.rendered_task, applied, atol=1e-9 * (1 + np.abs(applied).max()))
    np.testing.assert_allclose(terms.Jt.T @ res.wanted_task, J_h.T @ np.asarray(F), rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(res.saturated, np.abs(res.motor_torques) >= renderer.limits * (1 - 1e-9))
    if res.status == "exact":
        np.testing.assert_allclose(res.rendered_task, res.wanted_task, atol=1e-9)
        assert res.residual < 1e-9 and not res.saturated.any()
    else:
        assert res.status == "qp" and res.saturated.any() and res.residual > 1e-3


def test_the_functions_use_the_device_they_are_given(device):
    heavy = nhh_pin.load(nhh_pin.Design(handle_mass=0.5))
    q = device.ik(0.3, np.radians(12.0), 0.2, 0.28)
    F = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    own = torques_for_wrench(q, F, device=heavy)
    np.testing.assert_allclose(own, WrenchRenderer(heavy).torques(q, F), rtol=1e-12)
    assert np.abs(own - torques_for_wrench(q, F)).max() > 1e-4  # not the default paper design
    np.testing.assert_allclose(solve_wrench(q, F, device=heavy).motor_torques, own, rtol=1e-12)
    # the convenience functions compensate gravity and check the closures by default
    np.testing.assert_allclose(torques_for_wrench(q, np.zeros(6), device=heavy), heavy.gravity_motor_torques(q),
                               atol=1e-12)
    res = solve_wrench(q, np.zeros(6), device=heavy)
    np.testing.assert_allclose(res.gravity_motor, heavy.gravity_motor_torques(q), atol=1e-12)
    broken = q.copy()
    broken[1] += 0.05  # no longer closes the loops
    for call in (torques_for_wrench, solve_wrench):
        with pytest.raises(ClosureViolation):
            call(broken, F, device=heavy)
    # the renderer's per-cycle calls do not check (the loop gives assembled configurations)
    r = WrenchRenderer(heavy)
    assert np.isfinite(r.torques(broken, F)).all() and np.isfinite(r.solve(broken, F).motor_torques).all()
    assert r.terms(broken) is not None


@pytest.mark.parametrize("call", ["torques", "solve", "result"])
def test_a_bad_wrench_is_named_in_the_error(device, renderer, call):
    q = device.ik(0.3, np.radians(12.0), 0.2, 0.28)
    args = {"torques": (q,), "solve": (q,), "result": (renderer.terms(q),)}[call]
    with pytest.raises(InputError, match=r"^F: expected shape \(6,\), got shape \(2,\)$"):
        getattr(renderer, call)(*args, [1.0, 2.0])


class _Stopped(BoxLeastSquares):
    """A QP that stops early and returns a given iterate (in the solver's units: the renderer's exact solution)."""

    def __init__(self, iterate):
        super().__init__(4)
        self.inner, self.iterate = ExactBoxQP(), iterate

    def solve(self, A, b, lb, ub, ridge=0.0):
        exact = self.inner.solve(A, b, lb, ub, ridge).x
        x = {"good": exact, "zero": np.zeros(4), "nan": np.full(4, np.nan)}[self.iterate]
        return QPResult(np.array(x, dtype=float), "max_iter", 4000)


def test_a_qp_that_stops_early_falls_back_to_the_better_of_its_iterate_and_the_scaling(device):
    """Saturated request; the QP reports max_iter: its iterate is kept if it does better than the uniform scaling."""
    q = device.ik(0.3, np.radians(12.0), 0.2, 0.28)
    F = np.array([40.0, -60.0, 25.0, 0.0, 0.0, 0.4])
    exact = WrenchRenderer(device, qp=ExactBoxQP()).solve(q, F)
    assert exact.status == "qp"
    out = {}
    for kind in ("good", "zero", "nan"):
        r = WrenchRenderer(device, qp=_Stopped(kind))
        res = r.solve(q, F)
        assert res.status == "fallback" and np.all(np.abs(res.motor_torques) <= r.limits * (1 + 1e-12))
        out[kind] = res
    np.testing.assert_allclose(out["good"].motor_torques, exact.motor_torques, atol=1e-9)  # the iterate was better
    np.testing.assert_allclose(out["zero"].motor_torques, out["nan"].motor_torques, atol=1e-12)  # the scaling was
    assert out["good"].residual < out["zero"].residual
    # the scaling fallback is the unconstrained solution scaled into the box: along the gravity-free direction
    grav = out["nan"].gravity_motor
    d, d_exact = out["nan"].motor_torques - grav, WrenchRenderer(device, qp=ExactBoxQP()).solve(q, F * 1e-3)
    assert np.linalg.norm(d) > 0
    unc = (d_exact.motor_torques - grav) * 1e3  # the unconstrained solution (a small request is not saturated)
    cos = d @ unc / (np.linalg.norm(d) * np.linalg.norm(unc))
    assert cos == pytest.approx(1.0, abs=1e-9)
