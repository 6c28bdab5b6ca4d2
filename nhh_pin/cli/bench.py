"""Benchmark the device model.

Median and p99 per call of ik, cold fk, warm fk along a trajectory, the handle Jacobian, the Pinocchio kernels
they stand on, and a 200 x 200 dexterity map.
"""

from __future__ import annotations

import argparse
import time
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from .. import __version__
from .. import errors as nhh_pin_errors
from ..analysis.dexterity import cone_map
from ..analysis.rendering import reference_qp
from ..closed_chain import Assembler
from ..control import WrenchRenderer
from ..model import Device
from ._common import make_parser, nonnegative_int, positive_int, run_main

PROG = "nhh-bench"


def stats(samples_s: Sequence[float]) -> str:
    """Median and p99 of ``samples_s`` [s], in microseconds."""
    us = np.asarray(samples_s) * 1e6
    return f"median {np.median(us):9.1f} us   p99 {np.percentile(us, 99):9.1f} us   (n={us.size})"


def timed(fn: Callable[..., Any], args_list: Sequence[Sequence[Any]]) -> list[float]:
    """Time [s] of ``fn(*args)`` for each ``args``."""
    out = []
    for args in args_list:
        t = time.perf_counter()
        fn(*args)
        out.append(time.perf_counter() - t)
    return out


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    parser.add_argument("--n", type=positive_int, default=5000, help="samples of the 1 kHz trajectory (warm fk, ik)")
    parser.add_argument("--cold", type=positive_int, default=100, help="samples of cold fk")
    parser.add_argument("--maps", type=positive_int, default=20, help="repetitions of the 200 x 200 cone dexterity map")
    parser.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the random poses")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)

    dev = Device()
    rng = np.random.default_rng(args.seed)
    # a 1 kHz gesture-like trajectory: circling tilt, oscillating self-rotation and translation
    t = np.arange(args.n) * 1e-3
    poses = np.stack([2 * np.pi * 0.5 * t, np.radians(15 + 5 * np.sin(2 * np.pi * 0.3 * t)),
                      np.radians(20) * np.sin(2 * np.pi * 0.7 * t), 0.276 + 0.05 * np.sin(2 * np.pi * 0.4 * t)], axis=1)
    t_ik = timed(dev.ik, poses.tolist())
    qs = [dev.ik(*p) for p in poses]
    qas = [dev.actuated(q) for q in qs]

    t_warm, q, err = [], qs[0], 0.0
    for qa, q_ref in zip(qas[1:], qs[1:]):
        t0 = time.perf_counter()
        q = dev.fk(qa, q)
        t_warm.append(time.perf_counter() - t0)
        err = max(err, float(np.abs(q - q_ref).max()))

    t_generic, q = [], qs[0]
    assembler = Assembler(dev.chain)
    for qa in qas[1:]:
        t0 = time.perf_counter()
        q = assembler.assemble(qa, q)
        t_generic.append(time.perf_counter() - t0)

    cold_q = [dev.ik(*dev.random_pose(rng)) for _ in range(args.cold)]
    t_cold = timed(dev.assembly_modes, [(dev.actuated(q),) for q in cold_q])
    imu = [(dev.actuated(q), None, dev.kinematics.shaft_rotation(q)) for q in cold_q]
    t_imu = []
    for qa, _, R in imu:
        t0 = time.perf_counter()
        try:
            dev.fk(qa, shaft_orientation=R)
        except nhh_pin_errors.AmbiguousAssembly:
            pass
        t_imu.append(time.perf_counter() - t0)
    t_jac = timed(lambda q: dev.handle_jacobian(q, check_closure=False), [(q,) for q in qs[:2000]])
    t_grav = timed(lambda q: dev.gravity_torques(q, check_closure=False), [(q,) for q in qs])
    t_grav_checked = timed(dev.gravity_torques, [(q,) for q in qs[:2000]])

    m, d = dev.model, dev.model.createData()
    t_fk = timed(lambda q: (pin.forwardKinematics(m, d, q), pin.updateFramePlacements(m, d)), [(q,) for q in qs])
    t_jj = timed(lambda q: pin.computeJointJacobians(m, d, q), [(q,) for q in qs])

    renderer = WrenchRenderer(dev)
    wr = np.random.default_rng(args.seed + 1)
    small = [(q, wr.normal(0, [3, 3, 3, 0.03, 0.03, 0.03])) for q in qs[:3000]]
    large = [(q, wr.normal(0, [80, 80, 80, 1, 1, 1])) for q in qs[:3000]]
    t_w_exact = timed(renderer.torques, small)
    t_w_sat = timed(renderer.torques, large)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t_w_ref = timed(lambda q, F: reference_qp(renderer, q, F), large[:500])

    t_map = []
    for _ in range(args.maps):
        t0 = time.perf_counter()
        cone_map(dev.design.geometry, dev.design.workspace, 0.0, 200, 200)
        t_map.append(time.perf_counter() - t0)

    print(f"nhh_pin {__version__}, pinocchio {pin.__version__}")
    print(f"ik (analytic)              {stats(t_ik)}")
    print(f"fk warm, 1 kHz trajectory  {stats(t_warm)}   max |q - q_ik| = {err:.1e}")
    print(f"fk generic (Pinocchio closures) {stats(t_generic)}")
    print(f"fk cold (all modes)        {stats(t_cold)}")
    print(f"fk with the shaft orientation (IMU) {stats(t_imu)}")
    print(f"handle Jacobian (6x4)      {stats(t_jac)}")
    print(f"gravity_torques            {stats(t_grav)}")
    print(f"gravity_torques + closure check {stats(t_grav_checked)}")
    print(f"pinocchio FK + frames      {stats(t_fk)}")
    print(f"pinocchio joint Jacobians  {stats(t_jj)}")
    print(f"200 x 200 mu_P + mu_S map  {stats(t_map)}")
    print(f"torques_for_wrench, within limits (exact)       {stats(t_w_exact)}")
    print(f"torques_for_wrench, saturated (persistent OSQP) {stats(t_w_sat)}")
    print(f"torques_for_wrench, saturated, all together     {stats(t_w_exact + t_w_sat)}")
    print(f"same QP via qpsolvers.solve_qp(solver='osqp')   {stats(t_w_ref)}")
    return 0


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
