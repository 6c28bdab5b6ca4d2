"""Benchmarks of the teleoperation cycle and of the slave controller (median and p99 [s] over many cycles).

* :func:`bench_cycle`: the whole cycle (:class:`~nhh_pin.teleop.bilateral.TeleopCycle`: master
  loop, mapping, delayed channels, slave QP, servo, tissue) replayed on the master's recorded
  readings, with nothing else running between cycles (no dynamics simulation, no logging);
* :func:`bench_backends`: the ``qpsolvers`` backends on the same RCM QPs;
* :func:`bench_controllers`: the hand-written controller against pink.

Wall clock (``time.perf_counter``) and the thread's CPU time (``time.thread_time``); the Panda
tracking a moving tip target through the trocar (slave world frame, SI units).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin
import qpsolvers
from numpy.typing import NDArray

from ..hardware import SimulatedIMU
from ..model import Device
from .bilateral import TeleopCycle, TeleopResult
from .clutch import ClutchSchedule
from .pink_ik import PinkRcmController
from .rcm_ik import SOLVERS, QPProblem, RcmIkController, RcmIkSettings
from .slave import SlaveRobot, minimal_rotation

__all__ = ["DIRECT", "bench_backends", "bench_controllers", "bench_cycle", "moving_target", "record_problems"]

Vector = NDArray[np.float64]


def moving_target(slave: SlaveRobot, M0: pin.SE3, t: float) -> tuple[Vector, Vector]:
    """A tip target (position [m], rotation (3, 3)) at ``t`` [s] moving through the trocar, rolling."""
    p = M0.translation + np.array([0.02 * np.sin(2 * t), 0.02 * np.sin(3 * t), 0.01 * np.sin(t)])
    d = (p - slave.trocar) / np.linalg.norm(p - slave.trocar)
    R = minimal_rotation(M0.rotation[:, 2], d) @ M0.rotation @ pin.exp3(np.array([0, 0, 0.3 * np.sin(t)]))
    return p, R


def _solve(p: QPProblem, solver: str) -> Vector | None:
    v = qpsolvers.solve_qp(p.P, p.c, A=p.A, b=p.b, lb=p.lb, ub=p.ub, solver=solver)
    return None if v is None else np.asarray(v, dtype=float)


def record_problems(slave: SlaveRobot, cycles: int = 2000, dt: float = 1e-3) -> list[QPProblem]:
    """The QPs of ``cycles`` cycles [of ``dt`` s] tracking :func:`moving_target` (solved by daqp)."""
    ctl = RcmIkController(slave, dt)
    q = slave.q0.copy()
    M0 = slave.tip(q)
    out = []
    for k in range(cycles):
        p, R = moving_target(slave, M0, k * dt)
        qp, _, _ = ctl.build(q, p, R)
        ctl.remember(p, R)
        out.append(qp)
        v = _solve(qp, "daqp")
        if v is not None:
            q = q + v * dt
    return out


#: The name of the direct daqp call (:meth:`RcmIkController.solve`, the controller's default path) in the results.
DIRECT = "daqp (direct)"


def bench_backends(slave: SlaveRobot, problems: Sequence[QPProblem], solvers: Sequence[str] | None = None,
                   repeats: int = 1) -> dict[str, dict[str, Any]]:
    """Each backend on the same problems: the controller's direct daqp call, then each through ``qpsolvers``.

    Returns solver -> ``median``, ``p99`` [s], ``failures``, ``deviation`` (max deviation from
    daqp's solution [rad/s]), ``rcm_residual`` (max |A v - b| [m/s]), ``solves``.
    """
    names = list(solvers) if solvers is not None else [s for s in SOLVERS if s in qpsolvers.available_solvers]
    ref = [_solve(p, "daqp") for p in problems]
    direct = RcmIkController(slave)
    out: dict[str, dict[str, Any]] = {}
    for name in [DIRECT, *names]:
        times: list[float] = []
        dev, res, fails = 0.0, 0.0, 0
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for _ in range(repeats):
                for p, r in zip(problems, ref, strict=True):
                    t0 = time.perf_counter()
                    v = direct.solve(p) if name == DIRECT else _solve(p, name)
                    times.append(time.perf_counter() - t0)
                    if v is None or r is None:
                        fails += v is None
                        continue
                    dev = max(dev, float(np.abs(v - r).max()))
                    res = max(res, float(np.abs(p.A @ v - p.b).max()))
        out[name] = {"median": float(np.median(times)), "p99": float(np.percentile(times, 99)), "failures": fails,
                     "deviation": dev, "rcm_residual": res, "solves": len(times)}
    return out


def bench_controllers(slave: SlaveRobot, cycles: int = 3000, dt: float = 1e-3, solver: str = "daqp"
                      ) -> dict[str, dict[str, float]]:
    """The hand-written and the pink controller tracking the same moving target.

    Returns name -> ``median``, ``p99`` of the step [s], ``qp_median`` [s], ``rcm_max`` and
    ``tip_max`` [m] (after the first 50 cycles).
    """
    out = {}
    controllers: tuple[tuple[str, type[RcmIkController] | type[PinkRcmController]], ...] = (
        ("hand-written QP", RcmIkController), ("pink", PinkRcmController))
    for name, cls in controllers:
        ctl = cls(slave, dt, RcmIkSettings(solver=solver))
        q = slave.q0.copy()
        M0 = slave.tip(q)
        steps: list[float] = []
        rcm, tip = 0.0, 0.0
        for k in range(cycles):
            p, R = moving_target(slave, M0, k * dt)
            t0 = time.perf_counter()
            st = ctl.step(q, p, R)
            steps.append(time.perf_counter() - t0)
            q = q + st.v * dt
            if k > 50:
                rcm = max(rcm, float(np.linalg.norm(slave.rcm_error(q))))
                nxt = moving_target(slave, M0, (k + 1) * dt)[0]
                tip = max(tip, float(np.linalg.norm(slave.tip(q).translation - nxt)))
        out[name] = {"median": float(np.median(steps)), "p99": float(np.percentile(steps, 99)),
                     "qp_median": float(np.median(ctl.solve_times)), "rcm_max": rcm, "tip_max": tip}
    return out


def bench_cycle(device: Device, result: TeleopResult) -> dict[str, Any]:
    """Replay the master's recorded readings of ``result`` through a fresh teleoperation cycle, timing each cycle.

    The encoders and the IMU measurements (same seed: the same sequence) are computed beforehand,
    so the timed loop runs the cycle alone, back to back. The replay is the same computation as
    the run: ``torque_error`` [N m] is its largest deviation from the run's motor torques.

    Returns ``cycles``, ``median``, ``p99`` [s] (wall), ``cpu_median``, ``cpu_p99`` [s], the stage
    medians ``loop``, ``map``, ``slave``, ``qp`` [s] and ``torque_error``.
    """
    cfg, L = result.config, result.log
    act = device.actuated_idx
    kin = device.kinematics
    qs = L["q_master"]
    imu = SimulatedIMU(output="quaternion", seed=cfg.imu_seed) if cfg.imu else None
    readings = [(q[act].copy(), imu.measure(kin.shaft_rotation(q)) if imu is not None else None) for q in qs]
    cycle = TeleopCycle(device, cfg, result.slave, result.tissue, ClutchSchedule(result.scenario.clutch), qs[0])
    n = len(readings)
    wall, cpu = np.zeros(n), np.zeros(n)
    stages = np.zeros((n, 4))
    tau = np.zeros((n, 4))
    for k, ((enc, shaft), t) in enumerate(zip(readings, L["t"], strict=True)):
        u0 = time.thread_time()
        c0 = time.perf_counter()
        tau[k] = cycle.step(enc, float(t), shaft)
        c1 = time.perf_counter()
        u1 = time.thread_time()
        wall[k], cpu[k] = c1 - c0, u1 - u0
        stages[k] = (cycle.loop_time, cycle.map_time, cycle.slave_time, cycle.ik_step.solve_time)
    med = np.median(stages, axis=0)
    return {"cycles": n, "median": float(np.median(wall)), "p99": float(np.percentile(wall, 99)),
            "cpu_median": float(np.median(cpu)), "cpu_p99": float(np.percentile(cpu, 99)),
            "loop": float(med[0]), "map": float(med[1]), "slave": float(med[2]), "qp": float(med[3]),
            "torque_error": float(np.abs(tau - L["motor"]).max())}
