"""The assembler's Newton as a solver: its predictor and Jacobian reuse (counted in Newton
iterations), its iteration budget, and the joint-limit verdict with the joints it names."""


import numpy as np
import pinocchio as pin
import pytest
from mechanisms import four_bar_configuration, four_bar_urdf

from nhh_pin import AssemblyError, ClosedChain, Closure
from nhh_pin.closed_chain import Assembler, ChainState


def _chain(urdf=None):
    model = pin.buildModelFromXML(urdf or four_bar_urdf())
    return ClosedChain(model, [Closure("loop", "point", "coupler_tip", "rocker_tip")], ["crank_joint"])


def _assembled(chain, theta):
    q = four_bar_configuration(chain.model, theta)
    assert ChainState(chain, q).residual_norm < 1e-12
    return q


def _iterations(chain, assembler, qa, q):
    chain.counters.reset()
    sol = assembler.assemble(np.array([qa]), q)
    return sol, chain.counters.newton_iterations


def test_the_predictor_saves_newton_iterations_on_small_steps():
    """From an assembled pose, a 0.01 rad crank step: a fresh assembler needs a few Newton steps; one
    that has just solved nearby predicts along the velocity map and needs fewer; both land on the
    closed-form solution."""
    chain = _chain()
    q0 = _assembled(chain, 0.7)
    cold, n_cold = _iterations(chain, Assembler(chain), 0.71, q0)
    warm_assembler = Assembler(chain)
    q_near, _ = _iterations(chain, warm_assembler, 0.7 + 1e-4, q0)  # fills the cache at this pose
    warm, n_warm = _iterations(chain, warm_assembler, 0.71, q_near)
    for sol in (cold, warm):
        np.testing.assert_allclose(sol, _assembled(chain, 0.71), atol=1e-10)
    assert n_cold >= 3 and n_warm < n_cold, (n_cold, n_warm)
    # beyond the reuse distance the cache is not used: as many iterations as cold
    far = Assembler(chain, jacobian_reuse=1e-9)
    q_near2, _ = _iterations(chain, far, 0.7 + 1e-4, q0)
    assert _iterations(chain, far, 0.71, q_near2)[1] >= n_cold - 1


def test_the_iteration_budget_is_honoured():
    chain = _chain()
    q0 = _assembled(chain, 0.7)
    assembler = Assembler(chain)
    chain.counters.reset()
    with pytest.raises(AssemblyError, match="after continuation"):
        assembler.assemble(np.array([0.75]), q0, max_iter=1, max_depth=0)
    assert chain.counters.newton_iterations == 2  # one step in the direct solve, one in the first continuation step


def test_a_solution_outside_the_joint_limits_is_refused_with_the_joints_named():
    """The rocker limited to [-6.3, 1.0] rad: at a crank angle where the closed-form rocker angle is
    beyond 1.0, the closures are met but the verdict is another mode or out of range, naming it."""
    model = pin.buildModelFromXML(four_bar_urdf())
    jid = model.getJointId("rocker_joint")
    model.upperPositionLimit[model.joints[jid].idx_q] = 1.0
    chain = ClosedChain(model, [Closure("loop", "point", "coupler_tip", "rocker_tip")], ["crank_joint"])
    theta = 1.6
    q_exact = _assembled(chain, theta)
    assert q_exact[model.joints[jid].idx_q] > 1.0
    with pytest.raises(AssemblyError, match=r"leaves the joint limits of \['rocker_joint'\]") as err:
        Assembler(chain).assemble(np.array([theta]), q_exact)
    assert err.value.residual < 1e-11  # the closures hold: it is the limits that refuse it
    sol = Assembler(chain).assemble(np.array([theta]), q_exact, limit_tol=np.inf)  # the check can be disabled
    np.testing.assert_allclose(sol, q_exact, atol=1e-12)
