"""A second physics engine: the nHH in MuJoCo (``mujoco_model.build``: the URDF tree + the closures as
equality constraints) against the Pinocchio model at random assembled configurations.

* tree quantities, no constraint involved, to round-off: the joint-space inertia (``mj_fullM``, with
  the armature), the bias forces (``qfrc_bias`` vs ``rnea(q, v, 0)``) and the unconstrained
  accelerations (``qacc_smooth`` vs ``aba``);
* the closures: MuJoCo's equality residual vanishes at Pinocchio's assembled ``q`` and its constraint
  Jacobian annihilates Pinocchio's velocity map ``S`` (same frames, same tangent space, rank nv - 4);
* constrained accelerations (``Device.dynamics.forward``): MuJoCo's equalities are soft. Three checks
  separate the softness from model error:
  (1) Kane's equations ``S^T (M a + b - tau) = 0`` hold for MuJoCo's accelerations to round-off (the
      constraint forces do no work along ``S`` whatever their size: softness-free);
  (2) MuJoCo's accelerations projected (M-orthogonally) onto its own hard constraint ``J a = aref``
      equal Pinocchio's to ~1e-9 (aref carries ``-Jdot v``);
  (3) unprojected, they differ by no more than the softness predicts: with the regulariser ``R``
      (``efc_R``) and ``A = J M^-1 J^T``, ``|a_mj - a| <= |A^+ R| |a - a_smooth|`` in the M-norm
      (first-order perturbation of the soft solution ``(A + R)^-1`` about the hard ``A^+``; measured
      ratio <= 0.74 of that bound over 100 states, kappa = |A^+ R| in 0.003 .. 0.02, so the second-order
      term is below 2 %: the test allows 25 %);
* a 0.1 s release from rest in both engines: the handle positions differ by the order of MuJoCo's
  closure drift.
"""

import math

import numpy as np
import pinocchio as pin
import pytest

mujoco = pytest.importorskip("mujoco", reason="MuJoCo (PyPI 'mujoco', in the test extra) is not installed")

from engines.mujoco_model import build  # noqa: E402

import nhh_pin  # noqa: E402

DESIGNS = {"paper": nhh_pin.Design(), "tilted-gravity": nhh_pin.Design(gravity=(1.5, -2.0, -9.0),
                                                                        motor_rotor_inertia=3e-5)}


@pytest.fixture(scope="module", params=list(DESIGNS), ids=list(DESIGNS))
def engines(request):
    dev = nhh_pin.load(DESIGNS[request.param])
    return dev, build(dev)


def _states(dev, rng, n):
    out = []
    while len(out) < n:
        q = dev.ik(*dev.random_pose(rng))
        if dev.parallel_singularity_index(q) > 1e-3:
            v = dev.velocity_map(q) @ rng.normal(0.0, [1.0, 1.0, 1.0, 0.2])
            tau = np.zeros(dev.model.nv)
            tau[[dev.model.joints[dev.model.getJointId(n)].idx_v for n in nhh_pin.ACTUATED_JOINTS]] = \
                rng.normal(0.0, [0.3, 0.3, 0.3, 3.0])
            out.append((q, v, tau))
    return out


def _m_norm(M, x):
    return math.sqrt(float(x @ M @ x))


def test_tree_inertia_bias_and_free_accelerations_agree(engines, rng):
    dev, mj = engines
    data = dev.model.createData()
    for q, v, tau in _states(dev, rng, 8):
        v_any = v + rng.normal(0.0, 0.5, v.size)  # tree quantities: any velocity, not only closure-consistent
        mj.set_state(q, v_any, tau)
        M = dev.dynamics.mass_matrix(q)
        np.testing.assert_allclose(mj.mass_matrix(), M, rtol=0, atol=1e-13 * np.abs(M).max())
        b = pin.rnea(dev.model, data, q, v_any, np.zeros(dev.model.nv))
        np.testing.assert_allclose(mj.to_pin(mj.data.qfrc_bias), b, rtol=0, atol=1e-12 * max(1.0, np.abs(b).max()))
        a = pin.aba(dev.model, data, q, v_any, tau)
        np.testing.assert_allclose(mj.to_pin(mj.data.qacc_smooth), a, rtol=0, atol=1e-11 * np.abs(a).max())


def test_equality_constraints_are_the_closures(engines, rng):
    dev, mj = engines
    for q, v, tau in _states(dev, rng, 6):
        mj.set_state(q, v, tau)
        J, _, _ = mj.constraint()
        assert J.shape[0] == 12  # 3 + 3 + 6 rows
        assert np.abs(mj.data.efc_pos[: mj.data.nefc]).max() < 1e-12  # Pinocchio's assembly closes MuJoCo's loops
        S = dev.velocity_map(q)
        assert np.abs(J @ S).max() < 1e-12 * np.abs(J).max() * np.abs(S).max()
        assert np.linalg.matrix_rank(J, tol=1e-9 * np.abs(J).max()) == dev.model.nv - 4  # mobility 4


def test_constrained_accelerations_agree(engines, rng):
    dev, mj = engines
    data = dev.model.createData()
    for q, v, tau in _states(dev, rng, 8):
        a_pin = dev.dynamics.forward(q, v, tau[[dev.model.joints[dev.model.getJointId(n)].idx_v
                                                for n in nhh_pin.ACTUATED_JOINTS]])
        mj.set_state(q, v, tau)
        a_mj = mj.to_pin(mj.data.qacc)
        M = dev.dynamics.mass_matrix(q)
        b = pin.rnea(dev.model, data, q, v, np.zeros(dev.model.nv))
        S = dev.velocity_map(q)
        # (1) Kane's equations, softness-free
        kane = S.T @ (M @ a_mj + b - tau)
        assert np.abs(kane).max() < 1e-10 * max(1.0, np.abs(S.T @ (M @ a_pin)).max())
        # (2) projected on MuJoCo's hard constraint J a = aref
        J, R, aref = mj.constraint()
        Minv_JT = np.linalg.solve(M, J.T)
        A = J @ Minv_JT
        Ap = np.linalg.pinv(A, rcond=1e-12)
        a_hard = a_mj - Minv_JT @ (Ap @ (J @ a_mj - aref))
        np.testing.assert_allclose(a_hard, a_pin, rtol=0, atol=1e-9 * np.abs(a_pin).max())
        # (3) unprojected: within the softness bound
        kappa = np.linalg.norm(Ap @ np.diag(R), 2)
        assert 1e-5 < kappa < 1e-1  # R ~ 1e-4 diag(A): the constraints are stiff but not rigid
        a_free = mj.to_pin(mj.data.qacc_smooth)
        assert _m_norm(M, a_mj - a_pin) <= 1.25 * kappa * _m_norm(M, a_pin - a_free)


def test_a_release_from_rest_agrees_over_100_ms():
    """Unactuated fall of the handle (about 12 mm in 0.1 s): MuJoCo (RK4, 1 ms, soft closures) against
    the Pinocchio simulator (RK4, 1 ms, projected on the closures)."""
    dev = nhh_pin.load()
    mj = build(dev)
    mj.model.opt.timestep = 1e-3
    mj.model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    q0 = dev.ik(0.4, math.radians(10), 0.0, 0.28)
    mj.set_state(q0, np.zeros(dev.model.nv))
    sim = dev.simulate(q0, np.zeros(dev.model.nv), lambda t, q, v: np.zeros(4), dt=1e-3, duration=0.1)
    drift = 0.0
    for _ in range(1, sim.t.size):
        mujoco.mj_step(mj.model, mj.data)
        q_mj = mj.to_pin(mj.data.qpos)
        drift = max(drift, dev.closure_residual(q_mj))
    p0 = dev.pose(q0).placement.translation
    p_pin = dev.pose(sim.q[-1], check_closure=False).placement.translation
    p_mj = dev.frame_placement(q_mj, "handle", check_closure=False).translation
    fall = np.linalg.norm(p_pin - p0)
    assert fall > 5e-3 and p_mj[2] < p0[2]
    assert drift < 2e-6  # MuJoCo's closure drift [m]: soft constraints, Baumgarte time constant 20 ms
    assert np.linalg.norm(p_mj - p_pin) < 5 * drift
