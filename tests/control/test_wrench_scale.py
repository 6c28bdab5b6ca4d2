"""Requests far beyond the motors. The box QP is checked against an exact active-set solver of the
same problem in newtons, and, for requests so large that only their direction matters, against the
closed-form answer: the budget's vertex most aligned with the request (each motor at the bound its
column of the task map points towards). A request of 1e200 N got the opposite torque on three motors
before the target was capped (the box, divided by the request's size, fell below OSQP's tolerance)."""

import math

import numpy as np
import pytest

from nhh_pin.control import WrenchRenderer
from nhh_pin.control.exact_qp import ExactBoxQP

POSE = (0.3, math.radians(10), 0.0, 0.28)
DIRECTIONS = [[1.0, -0.5, 0.3, 0.0, 0.0, 0.2], [0.0, 0.0, -1.0, 0.0, 0.0, 0.0], [0.2, 0.9, 0.0, 0.0, 0.0, -0.05]]


def _problem(renderer, terms, F):
    """The box QP in natural units, built from the public pieces: A, the wanted task wrench, the budget."""
    Jt_inv_T = np.linalg.inv(terms.Jt).T
    A = renderer.weights[:, None] * Jt_inv_T * renderer.ratios
    target = renderer.weights * (Jt_inv_T @ (terms.J_h.T @ F))
    lim = renderer.limits
    g = np.clip(terms.tau_g / renderer.ratios, -lim, lim)
    return A, target, g, -lim - g, lim - g


@pytest.mark.parametrize("direction", DIRECTIONS)
def test_saturated_torques_match_an_exact_solver_up_to_large_requests(device, direction):
    renderer = WrenchRenderer(device)
    q = device.ik(*POSE)
    terms = renderer.terms(q)
    exact = ExactBoxQP()
    for size in (3e2, 1e3, 1e4, 1e5):
        F = np.asarray(direction) * size
        A, target, g, lo, hi = _problem(renderer, terms, F)
        x = exact.solve(A, target, lo, hi, 0.0).x
        cmd = renderer.command(terms, F)
        assert cmd.status == "qp", size
        np.testing.assert_allclose(cmd.motor_torques, g + x, atol=2e-5, err_msg=f"{size} N")


@pytest.mark.parametrize("direction", DIRECTIONS)
def test_a_request_beyond_reach_gets_the_vertex_most_aligned_with_it(device, direction):
    renderer = WrenchRenderer(device)
    q = device.ik(*POSE)
    terms = renderer.terms(q)
    d = np.asarray(direction)
    A, target, g, lo, hi = _problem(renderer, terms, d)
    pull = A.T @ (target / np.abs(target).max())  # d|A x - c target|^2/dx = -2c A^T target + O(1): its sign decides
    assert np.abs(pull).min() > 1e-3  # no motor indifferent to this direction
    vertex = g + np.where(pull > 0, hi, lo)
    for size in (1e8, 1e12, 1e100, 1e149, 1e151, 1e200, 1e300):
        res = renderer.solve(q, d * size)
        assert res.status == "qp" and res.saturated.all(), size
        np.testing.assert_allclose(res.motor_torques, vertex, atol=1e-9, err_msg=f"{size:.0e} N")
        assert np.isfinite(res.rendered_task).all() and np.isfinite(res.wanted_task).all()


def test_a_capped_request_does_not_warm_start_the_next(device):
    """The capped target's duals are of its own size: the solver's warm start is reset after it, so a
    modest request that follows starts from zero (the fuzz found a 40 N request left unsolved after a
    1e308 N one)."""
    renderer = WrenchRenderer(device)
    q = device.ik(*POSE)
    d = np.asarray(DIRECTIONS[0])
    renderer.solve(q, d * 1e3)
    resets = renderer.qp.resets
    renderer.solve(q, d * 1e200)
    assert renderer.qp.resets == resets + 1
    res = renderer.solve(q, d * 40.0)
    assert res.status == "qp" and renderer.qp.resets == resets + 1
