"""The renderer's uniform-scaling fallback against a bisection, on its own and where the renderer
takes it (a rate map it cannot invert), with requests so large that they are solved in units of
their size."""

import math

import numpy as np
import pytest

from nhh_pin.control import WrenchRenderer
from nhh_pin.control.wrench import uniform_scaling
from nhh_pin.model.handle import HandleTerms

POSE = (0.3, math.radians(10), 0.0, 0.28)


def _largest_scale(x, lb, ub, iterations=200):
    """The largest s in [0, 1] with lb <= s x <= ub, by bisection (the box contains 0)."""
    lo, hi = 0.0, 1.0
    if np.all((x >= lb) & (x <= ub)):
        return 1.0
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if np.all((mid * x >= lb) & (mid * x <= ub)) else (lo, mid)
    return lo


def test_uniform_scaling_is_the_largest_scale_that_fits(rng):
    for _ in range(200):
        x = rng.normal(size=4) * rng.choice([0.1, 1.0, 10.0])
        lb, ub = -rng.uniform(0.05, 2.0, 4), rng.uniform(0.05, 2.0, 4)
        y = uniform_scaling(x, lb, ub)
        s = _largest_scale(x, lb, ub)
        np.testing.assert_allclose(y, s * x, rtol=1e-12, atol=1e-15)
        assert np.all(y >= lb - 1e-15) and np.all(y <= ub + 1e-15)
    x = np.array([0.1, -0.2, 0.0, 0.05])  # inside: unchanged, never scaled up
    np.testing.assert_array_equal(uniform_scaling(x, -np.ones(4), np.ones(4)), x)
    np.testing.assert_array_equal(uniform_scaling(np.zeros(4), -np.ones(4), np.ones(4)), 0.0)
    # a box that excludes 0 (a caller breaking the precondition): nothing, never a negative scale
    np.testing.assert_array_equal(uniform_scaling(np.array([-1.0, 1.0]), np.array([0.5, -1.0]), np.ones(2)), 0.0)


@pytest.mark.parametrize("size", [50.0, 1e200])
def test_a_rate_map_that_cannot_be_inverted_falls_back_to_the_scaled_torques(device, size):
    """Without the rate map's inverse there is no QP: the wrench torques are scaled uniformly into
    what gravity compensation leaves of the motors; a request of 1e200 N is handled in its own units."""
    renderer = WrenchRenderer(device)
    t = renderer.terms(device.ik(*POSE))
    terms = HandleTerms(J_h=t.J_h, Jt=np.zeros((4, 4)), tau_g=t.tau_g, placement=t.placement,
                        singularity_index=t.singularity_index)
    direction = np.array([1.0, -0.5, 0.3, 0.0, 0.0, 0.2])
    cmd = renderer.command(terms, direction * size)
    assert cmd.status == "fallback"
    lim, ratios = renderer.limits, renderer.ratios
    g = np.clip(t.tau_g / ratios, -lim, lim)
    x = t.J_h.T @ direction / ratios  # the wrench torques per unit of the request
    # g + c x with c > 0: along the wanted torques, as far as the motors go (one of them at its limit)
    c = float(x @ (cmd.motor_torques - g) / (x @ x))
    assert c > 0.0
    np.testing.assert_allclose(cmd.motor_torques, g + c * x, rtol=1e-9, atol=1e-12)
    assert np.all(np.abs(cmd.motor_torques) <= lim)
    assert np.isclose(np.abs(cmd.motor_torques), lim).any()  # the scaling stopped at a limit


def test_the_report_of_a_huge_request_is_in_newtons_not_in_units_of_its_size(device):
    renderer = WrenchRenderer(device)
    q = device.ik(*POSE)
    F = np.array([1.0, -0.5, 0.3, 0.0, 0.0, 0.2]) * 1e200
    res = renderer.solve(q, F)
    t = renderer.terms(q)
    wanted = np.linalg.inv(t.Jt).T @ (t.J_h.T @ F)
    np.testing.assert_allclose(res.wanted_task, wanted, rtol=1e-9)
    assert np.isfinite(res.rendered_task).all() and np.all(np.abs(res.motor_torques) <= renderer.limits)
