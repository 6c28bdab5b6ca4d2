"""The generic closed-chain machinery on a mechanism it was not written for: a planar four-bar."""

import math

import numpy as np
import pinocchio as pin
import pytest
from helpers import central_differences
from mechanisms import A, D, four_bar_joint_point, four_bar_urdf

from nhh_pin import AssemblyError, ClosedChain, Closure, InputError, UnknownFrameError
from nhh_pin.closed_chain import Assembler, ChainState

FOUR_BAR = four_bar_urdf()


@pytest.fixture(scope="module")
def fourbar():
    model = pin.buildModelFromXML(FOUR_BAR)
    return ClosedChain(model, [Closure("loop", "point", "coupler_tip", "rocker_tip")], ["crank_joint"])


def _guess(chain, theta):
    q = np.zeros(chain.model.nq)
    Cp = four_bar_joint_point(theta)
    ic = chain.model.joints[chain.model.getJointId("coupler_joint")].idx_q
    ir = chain.model.joints[chain.model.getJointId("rocker_joint")].idx_q
    ia = chain.model.joints[chain.model.getJointId("crank_joint")].idx_q
    q[ia] = theta
    Bp = np.array([A * math.cos(theta), A * math.sin(theta)])
    q[ic] = math.atan2(*(Cp - Bp)[::-1]) - theta + 0.05  # deliberately off
    q[ir] = math.atan2(Cp[1], Cp[0] - D) - 0.05
    return q


def test_out_of_plane_rows_are_dropped(fourbar):
    assert fourbar.rows.tolist() == [0, 1]
    assert fourbar.passive_v.size == 2


def test_assembly_matches_circle_intersection(fourbar):
    model, data = fourbar.model, fourbar.model.createData()
    fid = model.getFrameId("coupler_tip")
    assembler = Assembler(fourbar)
    for theta in np.linspace(-math.pi, math.pi, 25):
        q = assembler.assemble(np.array([theta]), _guess(fourbar, theta))
        assert ChainState(fourbar, q).residual_norm < 1e-11
        pin.forwardKinematics(model, data, q)
        p = pin.updateFramePlacement(model, data, fid).translation
        np.testing.assert_allclose(p[:2], four_bar_joint_point(theta), atol=1e-10)


def test_mobility_and_velocity_map(fourbar):
    theta = 0.7
    q = Assembler(fourbar).assemble(np.array([theta]), _guess(fourbar, theta))
    state = ChainState(fourbar, q)
    J = state.full_closure_jacobian()
    assert model_mobility(fourbar, J) == 1
    S = state.velocity_map
    np.testing.assert_allclose(J @ S, 0, atol=1e-12)
    # finite differences of the analytic rocker angle
    h = 1e-6
    rocker = [math.atan2(*(four_bar_joint_point(t) - [D, 0])[::-1]) for t in (theta - h, theta + h)]
    ir = fourbar.model.joints[fourbar.model.getJointId("rocker_joint")].idx_v
    assert S[ir, 0] == pytest.approx((rocker[1] - rocker[0]) / (2 * h), rel=1e-6)


def model_mobility(chain, J):
    return chain.model.nv - np.linalg.matrix_rank(J, tol=1e-9)


def test_continuation_stays_on_the_branch(fourbar):
    # a large actuated change from a guess is followed by continuation, not a jump
    assembler = Assembler(fourbar)
    q0 = assembler.assemble(np.array([0.0]), _guess(fourbar, 0.0))
    q1 = assembler.assemble(np.array([2.5]), q0)
    data = fourbar.model.createData()
    pin.forwardKinematics(fourbar.model, data, q1)
    p = pin.updateFramePlacement(fourbar.model, data, fourbar.model.getFrameId("coupler_tip")).translation
    np.testing.assert_allclose(p[:2], four_bar_joint_point(2.5), atol=1e-10)


def test_unassemblable_raises_with_residual():
    # a ground too long: the loop can never close
    model = pin.buildModelFromXML(FOUR_BAR.replace(f'origin xyz="{D} 0 0"', 'origin xyz="0.5 0 0"'))
    chain = ClosedChain(model, [Closure("loop", "point", "coupler_tip", "rocker_tip")], ["crank_joint"])
    with pytest.raises(AssemblyError) as err:
        Assembler(chain).assemble(np.array([0.3]), np.zeros(model.nq))
    assert err.value.residual > 0.1


def test_declaration_errors():
    model = pin.buildModelFromXML(FOUR_BAR)
    with pytest.raises(InputError, match="kind"):
        Closure("x", "hinge", "coupler_tip", "rocker_tip")
    with pytest.raises(UnknownFrameError, match="unknown frame 'nowhere'"):
        ClosedChain(model, [Closure("x", "point", "nowhere", "rocker_tip")], ["crank_joint"])
    with pytest.raises(UnknownFrameError, match="unknown joint"):
        ClosedChain(model, [Closure("x", "point", "coupler_tip", "rocker_tip")], ["motor"])


def test_rows_agree_with_pinocchio_constraint_dynamics(device, rng):
    """The closure Jacobian (structural rows) spans the rows of the Jacobian that Pinocchio's
    constrained dynamics builds from the same constraint models, and the assembled ik closes them."""
    m, d = device.model, device.model.createData()
    cms = device.chain.new_constraint_models()
    cds = pin.StdVec_RigidConstraintData()
    for c in cms:
        cds.append(c.createData())
    pin.initConstraintDynamics(m, d, cms, cds)
    for _ in range(5):
        q = device.ik(*device.random_pose(rng))
        pin.constraintDynamics(m, d, q, np.zeros(m.nv), np.zeros(m.nv), cms, cds, pin.ProximalSettings(1e-12, 1e-8, 20))
        J_pin = pin.getConstraintsJacobian(m, d, cms, cds)
        J = ChainState(device.chain, q).full_closure_jacobian()
        r = np.linalg.matrix_rank(J, tol=1e-9)
        assert r == m.nv - 4
        assert np.linalg.matrix_rank(np.vstack([J, J_pin]), tol=1e-9) == r
        assert max(np.abs(cd.contact_placement_error.vector).max() for cd in cds) < 1e-12


def test_residual_is_the_derivative_source_of_the_jacobian(device, rng):
    """The closure residual read from the constraint placements has the closure Jacobian as its
    derivative (central differences), also away from closure where both are nonzero."""
    chain = device.chain
    state = ChainState(chain)
    for _ in range(3):
        q = device.ik(*device.random_pose(rng))
        for offset in (0.0, 1e-3):
            q0 = q + offset * rng.normal(size=q.size)
            J = state.update(q0).closure_jacobian.copy()
            J_fd = central_differences(lambda x: ChainState(chain, x).closure_residual, q0, 1e-7)
            tol = 1e-6 if offset == 0 else 5e-3  # away from closure the frames' rotation adds O(residual) terms
            assert np.abs(J - J_fd).max() < tol * max(1.0, np.abs(J).max())


def test_state_counts_one_kinematics_pass_per_update(device):
    chain = device.chain
    chain.counters.reset()
    state = ChainState(chain, device.q_home)
    _ = state.velocity_map, state.actuated_gravity, state.singularity_index, state.closure_residual
    assert chain.counters.kinematics == 1
    assert chain.counters.factorizations == 1
    assert "computeGeneralizedGravity" in state.computed
    state.update(device.q_home)
    assert chain.counters.kinematics == 2
    assert state.q.flags.writeable is False


@pytest.mark.parametrize("pose", [(-0.307631751031062, 0.4233448032288796, 0.726642138986628, 0.30965461104684305),
                                  (-2.212171091737661, 0.36965442045651803, 0.29325904960521143, 0.3087096941554801)])
def test_continuation_from_home_keeps_the_working_mode_of_the_nhh(device, pose):
    """From the home configuration to a far pose: the continuation follows the branch; one jump does not.

    (Found by search: a direct Newton from home lands on another assembly mode 0.79 rad away, or fails.)
    """
    q = device.ik(*pose)
    qa = device.actuated(q)
    home = device.home()
    np.testing.assert_allclose(device.kinematics.generic(qa, home), q, atol=1e-9)
    assembler = Assembler(device.chain)
    np.testing.assert_allclose(assembler.assemble(qa, home), q, atol=1e-9)
    try:
        jumped = assembler.assemble(qa, home, max_actuated_step=100.0)
    except AssemblyError:
        return
    assert np.abs(jumped - q).max() > 0.1


def test_the_failed_assembly_names_the_target_and_its_residual():
    model = pin.buildModelFromXML(FOUR_BAR.replace(f'origin xyz="{D} 0 0"', 'origin xyz="0.5 0 0"'))
    chain = ClosedChain(model, [Closure("loop", "point", "coupler_tip", "rocker_tip")], ["crank_joint"])
    for depth in (0, 3):
        with pytest.raises(AssemblyError, match=r"^closed chain does not assemble at qa = \[0\.123457\]: closure "
                                                r"residual \d\.\d{3}e[+-]\d\d after continuation") as err:
            Assembler(chain).assemble(np.array([0.1234567]), np.zeros(model.nq), max_depth=depth)
        assert err.value.residual > 0.1


def test_the_full_closure_jacobian_keeps_the_structural_rows(device, rng):
    """Every closure row (3 + 3 + 6 = 12 for the nHH), the structurally zero ones included, vs the reduced 10."""
    q = device.ik(0.3, 0.2, 0.1, 0.3)
    state = ChainState(device.chain, q)
    full, reduced = state.full_closure_jacobian(), state.closure_jacobian
    assert full.shape == (device.chain.n_rows_full, device.model.nv) and reduced.shape[0] == device.chain.rows.size
    assert device.chain.rows.size < device.chain.n_rows_full
    np.testing.assert_array_equal(full[device.chain.rows], reduced)
    dropped = np.setdiff1d(np.arange(device.chain.n_rows_full), device.chain.rows)
    assert np.abs(full[dropped]).max() < 1e-12  # structurally zero
