"""The persistent box least squares (OSQP) against an exact solver, and its failure paths."""

import numpy as np

from nhh_pin.control import BoxLeastSquares
from nhh_pin.control.exact_qp import ExactBoxQP


def _box_kkt_ok(A, b, lb, ub, x, ridge, tol=1e-6):
    """KKT of min |A x - b|^2 + ridge |x|^2 in [lb, ub]: zero gradient on free variables, outward on active ones."""
    g = 2.0 * (A.T @ (A @ x - b) + ridge * x)
    scale = 1.0 + np.abs(A.T @ b).max()
    at_lb, at_ub = x <= lb + 1e-7, x >= ub - 1e-7
    free = ~(at_lb | at_ub)
    return (np.all(np.abs(g[free]) <= tol * scale) and np.all(g[at_lb] >= -tol * scale)
            and np.all(g[at_ub] <= tol * scale))


def test_box_least_squares_solves_the_box_problem_with_and_without_a_ridge(rng):
    qp, exact = BoxLeastSquares(4), ExactBoxQP()
    for k in range(100):
        A = rng.normal(size=(4, 4))
        if k % 4 == 0:
            A[:, 3] = A[:, 2]  # rank-deficient: the ridge picks the smallest of the equally good solutions
        b = rng.normal(size=4) * 3
        lb, ub = -rng.uniform(0.1, 1.0, 4), rng.uniform(0.1, 1.0, 4)
        ridge = 0.0 if k % 2 else 0.05
        r = qp.solve(A, b, lb, ub, ridge)
        assert r.status == "solved" and r.iterations > 0 and r.x.shape == (4,) and r.x.dtype == np.float64
        assert np.all(r.x >= lb - 1e-9) and np.all(r.x <= ub + 1e-9)
        assert _box_kkt_ok(A, b, lb, ub, r.x, ridge), (k, ridge)
        if ridge > 0.0 or k % 4:
            np.testing.assert_allclose(r.x, exact.solve(A, b, lb, ub, ridge).x, atol=1e-5)
    # the default is no ridge: an unconstrained least squares in the box is solved exactly
    A = np.eye(4) * 2.0
    np.testing.assert_allclose(qp.solve(A, np.array([0.2, -0.2, 0.1, 0.0]), -np.ones(4), np.ones(4)).x,
                               [0.1, -0.1, 0.05, 0.0], atol=1e-7)
    assert qp.resets == 0  # solved problems keep the warm start


def test_a_failed_solve_says_so_and_resets_the_warm_start():
    qp = BoxLeastSquares(4)
    # non-finite or wrong-sized data (OSQP would iterate 4000 times on NaN, and take 9 entries for 10)
    for k, (Px, q) in enumerate([(np.full(10, np.nan), np.zeros(4)), (np.ones(9), np.zeros(4)),
                                 (np.ones(10), np.array([0.0, np.inf, 0.0, 0.0]))]):
        bad = qp.solve_normal(Px, q, -np.ones(4), np.ones(4))
        assert bad.status == "failed" and bad.iterations == 0 and bad.x.shape == (4,) and np.isnan(bad.x).all()
        assert qp.resets == k + 1
    ok = qp.solve(np.eye(4), np.ones(4) * 0.5, -np.ones(4), np.ones(4))  # and the next solve is sound
    assert ok.status == "solved" and np.allclose(ok.x, 0.5, atol=1e-7) and qp.resets == 3
    short = BoxLeastSquares(4, max_iter=1)  # not converged: reported, iterate finite, warm start forgotten
    A = np.array([[1.0, 0.999, 0, 0], [0.999, 1.0, 0, 0], [0, 0, 1e-3, 0], [0, 0, 0, 1e3]])
    r = short.solve(A, np.array([3.0, -2.0, 1.0, 5.0]), -np.ones(4), np.ones(4))
    assert r.status in ("max_iter", "inaccurate") and r.status != "solved" and np.isfinite(r.x).all()
    assert short.resets == 1


def test_the_exact_solver_solves_rank_deficient_problems_without_a_ridge(rng):
    """Two equal columns and no ridge: sub-problems with both columns free are singular, and are skipped;
    the enumeration goes on to the optimum (the KKT conditions hold, the objective is OSQP's)."""
    exact, qp = ExactBoxQP(), BoxLeastSquares(4)
    for _ in range(40):
        A = rng.normal(size=(4, 4))
        A[:, 3] = A[:, 2]
        b = rng.normal(size=4) * 3
        lb, ub = -rng.uniform(0.1, 1.0, 4), rng.uniform(0.1, 1.0, 4)
        r = exact.solve(A, b, lb, ub, 0.0)
        assert r.solved and np.all(r.x >= lb) and np.all(r.x <= ub)
        assert _box_kkt_ok(A, b, lb, ub, r.x, 0.0, tol=1e-9)
        ref = qp.solve(A, b, lb, ub, 0.0)
        best = np.sum((A @ ref.x - b) ** 2)
        assert np.sum((A @ r.x - b) ** 2) <= best + 1e-8 * (1.0 + best)


def test_the_exact_solver_refuses_bad_data_like_osqp():
    """Wrong-sized or non-finite data is a "failed" solve (the compiled code never reads past an array)."""
    exact = ExactBoxQP()
    for Px, q in [(np.full(10, np.nan), np.zeros(4)), (np.ones(9), np.zeros(4)),
                  (np.ones(10), np.array([0.0, np.inf, 0.0, 0.0])), (np.eye(4)[np.triu_indices(4)], np.zeros(3))]:
        bad = exact.solve_normal(Px, q, -np.ones(4), np.ones(4))
        assert bad.status == "failed" and bad.iterations == 0 and bad.x.shape == (4,) and np.isnan(bad.x).all()


def test_bounds_the_wrong_way_round_are_a_failed_solve_for_every_solver():
    """lb > ub: OSQP's Python API only prints a message (and solves the previous problem again): refused first."""
    Px = np.array([1.0, 0, 1, 0, 0, 1, 0, 0, 0, 1])
    for qp in (BoxLeastSquares(4), ExactBoxQP()):
        assert qp.solve_normal(Px, np.ones(4), -np.ones(4), np.ones(4)).solved
        lb = np.array([-1.0, 0.5, -1.0, -1.0])
        bad = qp.solve_normal(Px, np.ones(4), lb, np.array([1.0, 0.4, 1.0, 1.0]))
        assert bad.status == "failed" and np.isnan(bad.x).all(), type(qp).__name__
