"""Benchmarks of the slave controller: the ``qpsolvers`` backends on the same sequence of RCM QPs,
and the hand-written controller against the pink one (median / p99 over many cycles)."""

from __future__ import annotations

import time
import warnings

import numpy as np
import pinocchio as pin
import qpsolvers

from .pink_ik import PinkRcmController
from .rcm_ik import RcmIkController, RcmIkSettings
from .slave import SlaveRobot, minimal_rotation


def _target(slave, M0, t):
    p = M0.translation + np.array([0.02 * np.sin(2 * t), 0.02 * np.sin(3 * t), 0.01 * np.sin(t)])
    d = (p - slave.trocar) / np.linalg.norm(p - slave.trocar)
    return p, minimal_rotation(M0.rotation[:, 2], d) @ M0.rotation @ pin.exp3(np.array([0, 0, 0.3 * np.sin(t)]))


def record_problems(slave: SlaveRobot, cycles: int = 2000, dt: float = 1e-3) -> list:
    """The QPs ``(P, c, A, b, lb, ub)`` of ``cycles`` cycles tracking a moving tip target (daqp)."""
    ctl = RcmIkController(slave, dt)
    q = slave.q0.copy()
    M0 = slave.tip(q)
    out = []
    for k in range(cycles):
        p, R = _target(slave, M0, k * dt)
        qp, _, _ = ctl.build(q, p, R)
        ctl._prev_target = (p, R)
        out.append(qp)
        v = qpsolvers.solve_qp(*qp[:2], A=qp[2], b=qp[3], lb=qp[4], ub=qp[5], solver="daqp")
        q = q + v * dt
    return out


def bench_backends(problems: list, solvers=None, repeats: int = 1) -> dict:
    """solver -> dict(median, p99 [s], failures, max deviation from daqp's solution [rad/s],
    max RCM-row residual |A v - b| [m/s])."""
    solvers = solvers or [s for s in ("daqp", "proxqp", "osqp", "quadprog", "clarabel", "piqp", "highs")
                          if s in qpsolvers.available_solvers]
    ref = [qpsolvers.solve_qp(*p[:2], A=p[2], b=p[3], lb=p[4], ub=p[5], solver="daqp") for p in problems]
    out = {}
    for name in solvers:
        times, dev, res, fails = [], 0.0, 0.0, 0
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for _ in range(repeats):
                for p, r in zip(problems, ref):
                    t0 = time.perf_counter()
                    v = qpsolvers.solve_qp(*p[:2], A=p[2], b=p[3], lb=p[4], ub=p[5], solver=name)
                    times.append(time.perf_counter() - t0)
                    if v is None:
                        fails += 1
                        continue
                    dev = max(dev, float(np.abs(v - r).max()))
                    res = max(res, float(np.abs(p[2] @ v - p[3]).max()))
        out[name] = {"median": float(np.median(times)), "p99": float(np.percentile(times, 99)), "failures": fails,
                     "deviation": dev, "rcm_residual": res, "solves": len(times)}
    return out


def bench_controllers(slave: SlaveRobot, cycles: int = 3000, dt: float = 1e-3, solver: str = "daqp") -> dict:
    """name -> dict(step median, p99 [s], QP median [s], max RCM error [m], max tip error [m]) for the
    hand-written and the pink controller tracking the same moving target."""
    out = {}
    for name, cls in (("hand-written QP", RcmIkController), ("pink", PinkRcmController)):
        ctl = cls(slave, dt, RcmIkSettings(solver=solver))
        q = slave.q0.copy()
        M0 = slave.tip(q)
        steps, rcm, tip = [], 0.0, 0.0
        for k in range(cycles):
            p, R = _target(slave, M0, k * dt)
            t0 = time.perf_counter()
            st = ctl.step(q, p, R)
            steps.append(time.perf_counter() - t0)
            q = q + st.v * dt
            if k > 50:
                rcm = max(rcm, float(np.linalg.norm(slave.rcm_error(q))))
                tip = max(tip, float(np.linalg.norm(slave.tip(q).translation - _target(slave, M0, (k + 1) * dt)[0])))
        out[name] = {"median": float(np.median(steps)), "p99": float(np.percentile(steps, 99)),
                     "qp_median": float(np.median(ctl.solve_times)), "rcm_max": rcm, "tip_max": tip}
    return out
