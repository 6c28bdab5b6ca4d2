"""A chain state asked for every closure row (``rows_full``) carries the structurally zero rows too,
equal to the full Jacobian and residual; by default only the structural ones."""

import numpy as np
import pinocchio as pin
from mechanisms import four_bar_configuration, four_bar_urdf

from nhh_pin import ClosedChain, Closure
from nhh_pin.closed_chain import ChainState


def test_rows_full_keeps_every_row_of_the_closures():
    model = pin.buildModelFromXML(four_bar_urdf())
    chain = ClosedChain(model, [Closure("loop", "point", "coupler_tip", "rocker_tip")], ["crank_joint"])
    q = four_bar_configuration(model, 0.7)
    assert ChainState(chain, q).residual_norm < 1e-12
    q_off = pin.integrate(model, q, np.array([0.0, 0.01, -0.02]))  # off the closure: a residual
    structural, full = ChainState(chain, q_off), ChainState(chain, q_off, rows_full=True)
    assert structural.closure_jacobian.shape == (2, 3) and full.closure_jacobian.shape == (3, 3)
    np.testing.assert_array_equal(full.closure_jacobian, structural.full_closure_jacobian())
    np.testing.assert_array_equal(full.closure_jacobian[chain.rows], structural.closure_jacobian)
    assert full.closure_residual.shape == (3,) and structural.closure_residual.shape == (2,)
    np.testing.assert_array_equal(full.closure_residual[chain.rows], structural.closure_residual)
    assert full.closure_residual[2] == 0.0 and structural.residual_norm > 1e-4  # the out-of-plane row
