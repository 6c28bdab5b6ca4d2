"""The generic closed-chain machinery where the configuration is not a vector of angles: a four-bar
whose passive joints are continuous (Pinocchio's unbounded revolute, nq = 2 per joint, nv = 1), so
that sampling, assembly and integration must go through Pinocchio's Lie-group operations; and the
index maps of the chain against Pinocchio's joint models."""


import numpy as np
import pinocchio as pin
import pytest
from mechanisms import four_bar_joint_point, four_bar_urdf

from nhh_pin import ClosedChain, Closure, InputError
from nhh_pin.closed_chain import Assembler, ChainState


@pytest.fixture(scope="module")
def chain():
    model = pin.buildModelFromXML(four_bar_urdf(passive="continuous"))
    assert (model.nq, model.nv) == (5, 3)  # two unbounded revolutes (cos, sin) and the crank
    return ClosedChain(model, [Closure("loop", "point", "coupler_tip", "rocker_tip")], ["crank_joint"])


def test_structural_rows_and_index_maps_on_a_lie_group_configuration(chain):
    assert chain.rows.tolist() == [0, 1]  # the out-of-plane row is structurally zero, found on random q
    assert chain.passive_v.size == 2 and chain.n_actuated == 1
    model = chain.model
    for j in range(1, model.njoints):
        jm = model.joints[j]
        for iv in range(jm.idx_v, jm.idx_v + jm.nv):
            assert chain.joint_name_of_v(iv) == model.names[j]
        for iq in range(jm.idx_q, jm.idx_q + jm.nq):
            assert chain.joint_name_of_q(iq) == model.names[j]
    for bad in (-1, model.nv):
        with pytest.raises(InputError, match=f"velocity index {bad}: expected 0 <= iv < nv = 3"):
            chain.joint_name_of_v(bad)
    for bad in (-1, model.nq):
        with pytest.raises(InputError, match=f"configuration index {bad}: expected 0 <= iq < nq = 5"):
            chain.joint_name_of_q(bad)


def test_assembly_on_unit_complex_joints_matches_the_circle_intersection(chain):
    model, data = chain.model, chain.model.createData()
    fid = model.getFrameId("coupler_tip")
    assembler = Assembler(chain)
    q = pin.neutral(model)
    branches = set()
    for theta in np.linspace(0.2, 2.8, 14):  # continuation from one pose to the next along the branch
        q = assembler.assemble(np.array([theta]), q)
        for j in ("coupler_joint", "rocker_joint"):  # stays on the Lie group: unit (cos, sin) pairs
            jm = model.joints[model.getJointId(j)]
            assert np.hypot(q[jm.idx_q], q[jm.idx_q + 1]) == pytest.approx(1.0, abs=1e-12)
        assert ChainState(chain, q).residual_norm < 1e-11
        pin.forwardKinematics(model, data, q)
        p = pin.updateFramePlacement(model, data, fid).translation
        branch = 1.0 if np.allclose(p[:2], four_bar_joint_point(theta), atol=1e-8) else -1.0
        np.testing.assert_allclose(p[:2], four_bar_joint_point(theta, branch), atol=1e-10)
        branches.add(branch)
    assert len(branches) == 1  # never jumps to the other assembly mode


def test_velocity_map_integrates_along_the_closure(chain):
    """``q(t + h) = integrate(q, S qa_dot h)`` stays closed to second order: the map is tangent."""
    q = Assembler(chain).assemble(np.array([0.9]), pin.neutral(chain.model))
    S = ChainState(chain, q).velocity_map
    assert S.shape == (3, 1)
    np.testing.assert_allclose(ChainState(chain, q).full_closure_jacobian() @ S, 0.0, atol=1e-12)
    for h in (1e-3, 1e-4):
        q_next = pin.integrate(chain.model, q, S[:, 0] * h)
        assert ChainState(chain, q_next).residual_norm < 5 * h**2
    # and the crank's own rate is the identity
    assert S[chain.actuated_v[0], 0] == pytest.approx(1.0, abs=1e-15)


def test_a_tree_without_closures_is_a_chain_when_every_joint_is_actuated():
    """No closure, every joint actuated (a serial arm): no rows, no drift, the identity velocity map,
    and assembly is setting the joints."""
    model = pin.buildModelFromXML(four_bar_urdf())
    chain = ClosedChain(model, [], ["crank_joint", "coupler_joint", "rocker_joint"])
    assert chain.rows.size == 0 and chain.passive_v.size == 0
    q, v = np.array([0.3, 0.2, 0.1]), np.array([1.0, 0.5, 0.2])
    drift = chain.drift(model.createData(), q, v)
    assert drift.shape == (0,)
    state = ChainState(chain, q)
    assert state.residual_norm == 0.0
    np.testing.assert_array_equal(state.velocity_map, np.eye(3))  # qa_dot is the whole velocity
    np.testing.assert_array_equal(Assembler(chain).assemble(np.array([0.5, -0.1, 0.2]), q), [0.5, -0.1, 0.2])


def test_passive_joints_no_closure_determines_are_refused():
    model = pin.buildModelFromXML(four_bar_urdf())
    with pytest.raises(InputError, match=r"2 passive velocities but 0 closure rows .*\['crank_joint'\]"):
        ClosedChain(model, [], ["crank_joint"])
