"""What the persistent box least squares is for: the warm start. A problem solved again from its own
solution ends at the first termination check; a failed solve forgets the iterates (primal and dual)."""

import numpy as np

from nhh_pin.control import BoxLeastSquares

A = np.array([[2.0, 0.3, 0.0, 0.1], [0.3, 1.5, 0.2, 0.0], [0.0, 0.2, 1.0, 0.4], [0.1, 0.0, 0.4, 0.8]])
B = np.array([3.0, -2.5, 1.0, 0.4])  # pushes two variables onto the box
LB, UB = -np.ones(4), np.ones(4)


def test_a_repeated_problem_warm_starts_to_the_first_termination_check():
    qp = BoxLeastSquares(4)
    cold = qp.solve(A, B, LB, UB)
    warm = qp.solve(A, B, LB, UB)
    assert cold.solved and warm.solved
    assert warm.iterations == 5 < cold.iterations  # termination is checked every 5 iterations
    np.testing.assert_allclose(warm.x, cold.x, atol=1e-9)
    assert (np.isclose(cold.x, LB) | np.isclose(cold.x, UB)).sum() == 2  # a problem with active bounds


def test_a_failure_zeroes_the_primal_and_the_dual_iterates():
    """After a failure the iterates are zero, which is the solution of ``b = 0``: that problem then
    ends at the first check, whereas from the previous solution (active bounds, non-zero duals) it
    does not."""
    qp = BoxLeastSquares(4)
    qp.solve(A, B, LB, UB)
    from_previous = qp.solve(A, np.zeros(4), LB, UB).iterations
    qp.solve(A, B, LB, UB)
    assert qp.solve_normal(np.full(10, np.nan), np.zeros(4), LB, UB).status == "failed"
    from_zero = qp.solve(A, np.zeros(4), LB, UB)
    assert from_zero.solved and from_zero.iterations == 5 < from_previous
    np.testing.assert_allclose(from_zero.x, 0.0, atol=1e-9)
    qp.solve(A, B, LB, UB)
    qp.reset()  # the same, asked for
    assert qp.solve(A, np.zeros(4), LB, UB).iterations == 5
