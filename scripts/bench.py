"""Benchmark the device model: median and p99 per call of ik, cold fk, warm fk along a trajectory,
the handle Jacobian, the Pinocchio kernels they stand on, and a 200 x 200 dexterity map."""

import argparse
import time
import warnings

import numpy as np
import pinocchio as pin

import nhh_pin
from nhh_pin.dexterity import cone_map


def stats(samples_s) -> str:
    us = np.asarray(samples_s) * 1e6
    return f"median {np.median(us):9.1f} us   p99 {np.percentile(us, 99):9.1f} us   (n={us.size})"


def timed(fn, args_list):
    out = []
    for args in args_list:
        t = time.perf_counter()
        fn(*args)
        out.append(time.perf_counter() - t)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--n", type=int, default=5000, help="samples of the 1 kHz trajectory (warm fk, ik)")
    parser.add_argument("--cold", type=int, default=100, help="samples of cold fk")
    parser.add_argument("--maps", type=int, default=20, help="repetitions of the 200 x 200 cone dexterity map")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    dev = nhh_pin.load()
    rng = np.random.default_rng(args.seed)
    # a 1 kHz gesture-like trajectory: circling tilt, oscillating self-rotation and translation
    t = np.arange(args.n) * 1e-3
    poses = np.stack([2 * np.pi * 0.5 * t, np.radians(15 + 5 * np.sin(2 * np.pi * 0.3 * t)),
                      np.radians(20) * np.sin(2 * np.pi * 0.7 * t), 0.276 + 0.05 * np.sin(2 * np.pi * 0.4 * t)], axis=1)
    t_ik = timed(dev.ik, poses)
    qs = [dev.ik(*p) for p in poses]
    qas = [dev.actuated(q) for q in qs]

    t_warm, q, err = [], qs[0], 0.0
    for qa, q_ref in zip(qas[1:], qs[1:]):
        t0 = time.perf_counter()
        q = dev.fk(qa, q)
        t_warm.append(time.perf_counter() - t0)
        err = max(err, float(np.abs(q - q_ref).max()))

    t_generic, q = [], qs[0]
    for qa in qas[1:]:
        t0 = time.perf_counter()
        q = dev.chain.assemble(qa, q)
        t_generic.append(time.perf_counter() - t0)

    cold_qa = [(dev.actuated(dev.ik(*dev.random_pose(rng))),) for _ in range(args.cold)]
    t_cold = timed(dev.fk, cold_qa)
    t_jac = timed(lambda q: dev.handle_jacobian(q, check_closure=False), [(q,) for q in qs[:2000]])
    t_grav = timed(lambda q: dev.gravity_torques(q, check_closure=False), [(q,) for q in qs])
    t_grav_checked = timed(dev.gravity_torques, [(q,) for q in qs[:2000]])

    m, d = dev.model, dev.model.createData()
    t_fk = timed(lambda q: (pin.forwardKinematics(m, d, q), pin.updateFramePlacements(m, d)), [(q,) for q in qs])
    t_jj = timed(lambda q: pin.computeJointJacobians(m, d, q), [(q,) for q in qs])

    renderer = dev.wrench_renderer
    wr = np.random.default_rng(args.seed + 1)
    small = [(q, wr.normal(0, [3, 3, 3, 0.03, 0.03, 0.03])) for q in qs[:3000]]
    large = [(q, wr.normal(0, [80, 80, 80, 1, 1, 1])) for q in qs[:3000]]
    t_w_exact = timed(renderer, small)
    t_w_sat = timed(renderer, large)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t_w_ref = timed(renderer.reference_qp, large[:500])

    t_map = []
    for _ in range(args.maps):
        t0 = time.perf_counter()
        cone_map(dev.design, 0.0, 200, 200)
        t_map.append(time.perf_counter() - t0)

    print(f"nhh_pin {nhh_pin.__version__}, pinocchio {pin.__version__}")
    print(f"ik (analytic)              {stats(t_ik)}")
    print(f"fk warm, 1 kHz trajectory  {stats(t_warm)}   max |q - q_ik| = {err:.1e}")
    print(f"fk generic (Pinocchio closures) {stats(t_generic)}")
    print(f"fk cold (all modes)        {stats(t_cold)}")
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


if __name__ == "__main__":
    main()
