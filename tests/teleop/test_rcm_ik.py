"""The slave's RCM differential IK: its linearisation, tracking, limits, fallback, and pink."""

import numpy as np
import pinocchio as pin
import pytest
import qpsolvers

import nhh_pin
from nhh_pin.teleop import rcm_ik
from nhh_pin.teleop.bench import DIRECT, bench_backends, bench_cycle, record_problems
from nhh_pin.teleop.pink_ik import PinkRcmController
from nhh_pin.teleop.rcm_ik import RcmIkController, RcmIkSettings
from nhh_pin.teleop.slave import SlaveRobot, minimal_rotation


@pytest.fixture(scope="module")
def panda():
    return SlaveRobot("panda")


def _target(s, M0, t):
    """A tip target moving through the trocar (its rotation aligned with trocar -> tip, rolling)."""
    p = M0.translation + np.array([0.02 * np.sin(2 * t), 0.02 * np.sin(3 * t), 0.01 * np.sin(t)])
    d = (p - s.trocar) / np.linalg.norm(p - s.trocar)
    return p, minimal_rotation(M0.rotation[:, 2], d) @ M0.rotation @ pin.exp3(np.array([0, 0, 0.3 * np.sin(t)]))


def test_rcm_row_matches_finite_differences(panda, rng):
    """The RCM equality's matrix is the derivative of the perpendicular error (finite differences)."""
    ctl = RcmIkController(panda)
    for _ in range(5):
        q = panda.q0 + rng.normal(0, 0.05, panda.model.nq)
        M = panda.tip(q)
        (P, c, A, b, lb, ub), rcm, _ = ctl.build(q, M.translation, M.rotation)
        v = rng.normal(0, 1, panda.model.nq)
        h = 1e-7
        e_plus = panda.rcm_error(q + h * v)
        e_minus = panda.rcm_error(q - h * v)
        b0, z = panda.shaft(q)
        N = pin.SE3(panda.tip(q)).rotation[:, :2].T
        de = N @ (e_plus - e_minus) / (2 * h)
        assert np.allclose(A @ v, -de, atol=1e-6 * (1 + np.abs(de).max()))


def test_tracking_keeps_the_rcm_and_matches_pink(panda):
    """2 s of a moving target: RCM below 1 um, tip within 10 um (hand-written QP) and the pink
    formulation (another QP build) following the same path."""
    paths, rcms = {}, {}
    for name, cls in (("qp", RcmIkController), ("pink", PinkRcmController)):
        ctl = cls(panda, settings=RcmIkSettings(solver="daqp"))
        q = panda.q0.copy()
        M0 = panda.tip(q)
        tips, errs = [], []
        for k in range(2000):
            p, R = _target(panda, M0, k * 1e-3)
            st = ctl.step(q, p, R)
            assert st.status == "ok"
            q = q + st.v * 1e-3
            tips.append(panda.tip(q).translation)
            errs.append(np.linalg.norm(panda.rcm_error(q)))
        paths[name], rcms[name] = np.array(tips), max(errs)
        # with feed-forward the step lands on the next cycle's target (the target's motion is predicted)
        final = np.linalg.norm(paths[name][-1] - _target(panda, M0, 2000e-3)[0])
        assert final < (1e-5 if name == "qp" else 3e-4)
    assert rcms["qp"] < 1e-6 and rcms["pink"] < 1e-6
    assert np.abs(paths["qp"] - paths["pink"]).max() < 5e-4


def test_limits_hold_for_an_unreachable_target(panda):
    ctl = RcmIkController(panda)
    q = panda.q0.copy()
    M0 = panda.tip(q)
    far = M0.translation + np.array([0.0, 0.0, -0.5])  # half a metre deeper: beyond the arm's reach
    for _ in range(1500):
        st = ctl.step(q, far, M0.rotation)
        assert np.all(np.abs(st.v) <= ctl.v_max + 1e-12)
        q = q + st.v * 1e-3
        assert panda.within_limits(q)
    assert np.linalg.norm(panda.rcm_error(q)) < 1e-4


def test_solver_failure_holds_the_joints(panda, monkeypatch):
    ctl = RcmIkController(panda)  # daqp, called directly
    M0 = panda.tip(panda.q0)

    def broken(*args, **kwargs):
        raise RuntimeError("backend crashed")

    monkeypatch.setattr(rcm_ik.daqp, "solve", broken)
    st = ctl.step(panda.q0, M0.translation + 0.01, M0.rotation)
    assert st.status == "hold" and not st.v.any() and ctl.holds == 1
    monkeypatch.setattr(rcm_ik.daqp, "solve", lambda *a, **k: (np.zeros(panda.model.nv), 0.0, -1, {}))
    st = ctl.step(panda.q0, M0.translation + 0.01, M0.rotation)  # daqp reports no optimum
    assert st.status == "hold" and not st.v.any()
    monkeypatch.setattr(rcm_ik.daqp, "solve", lambda *a, **k: (np.full(panda.model.nv, 1e3), 0.0, 1, {}))
    st = ctl.step(panda.q0, M0.translation, M0.rotation)  # a "solution" violating the bounds
    assert st.status == "hold" and not st.v.any()
    st = ctl.step(panda.q0, np.full(3, np.nan), M0.rotation)
    assert st.status == "hold" and not st.v.any()
    # any other backend goes through qpsolvers, with the same checks
    other = RcmIkController(panda, settings=RcmIkSettings(solver="proxqp"))
    monkeypatch.setattr(rcm_ik.qpsolvers, "solve_qp", broken)
    assert other.step(panda.q0, M0.translation, M0.rotation).status == "hold"
    monkeypatch.setattr(rcm_ik.qpsolvers, "solve_qp", lambda *a, **k: np.full(panda.model.nv, np.nan))
    assert other.step(panda.q0, M0.translation, M0.rotation).status == "hold" and other.holds == 2


def test_direct_daqp_is_the_qpsolvers_solution(panda):
    """The direct daqp call solves the same problem as qpsolvers' daqp, and (no bound active) the
    KKT system of the equality-constrained QP solved by numpy, on the QPs of a moving target."""
    ctl = RcmIkController(panda)
    nv = panda.model.nv
    for qp in record_problems(panda, 200)[::10]:
        v = ctl.solve(qp)
        ref = qpsolvers.solve_qp(qp.P, qp.c, A=qp.A, b=qp.b, lb=qp.lb, ub=qp.ub, solver="daqp")
        assert v is not None and np.abs(v - ref).max() < 1e-12
        assert np.abs(qp.A @ v - qp.b).max() < 1e-9 and np.all(v >= qp.lb - 1e-12) and np.all(v <= qp.ub + 1e-12)
        assert np.all(v > qp.lb + 1e-6) and np.all(v < qp.ub - 1e-6)  # a moving target well within the bounds
        K = np.block([[qp.P, qp.A.T], [qp.A, np.zeros((2, 2))]])
        kkt = np.linalg.solve(K, np.r_[-qp.c, qp.b])[:nv]
        assert np.abs(v - kkt).max() < 1e-8 * (1 + np.abs(kkt).max())


def test_settings_are_checked():
    with pytest.raises(nhh_pin.InputError, match="not available"):
        RcmIkSettings(solver="no_such_solver")
    with pytest.raises(nhh_pin.InputError, match="rcm_gain"):
        RcmIkSettings(rcm_gain=0.0)


def test_backend_benchmark_runs_small(panda):
    res = bench_backends(panda, record_problems(panda, 50), solvers=["daqp", "proxqp"])
    assert list(res) == [DIRECT, "daqp", "proxqp"]
    assert res[DIRECT]["deviation"] < 1e-12 and res["daqp"]["deviation"] == 0.0
    assert all(r["failures"] == 0 and r["solves"] == 50 and r["median"] > 0 for r in res.values())
    assert res[DIRECT]["rcm_residual"] < 1e-9


def test_cycle_benchmark_replays_the_run_exactly(master, short_run):
    """The benchmark replays the master's readings through a fresh cycle: the same computation as the run."""
    b = bench_cycle(master, short_run)
    assert b["cycles"] == short_run.log["t"].size
    assert b["torque_error"] == 0.0
    assert 0 < b["qp"] < b["slave"] and 0 < b["loop"] < b["median"]
