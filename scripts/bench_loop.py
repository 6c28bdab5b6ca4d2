"""Benchmark the haptic loop: median, p99 and max cycle time over a simulated encoder stream,
per stage (fk, gravity + Jacobian, environment, QP) and whole, against the floor of the compiled
Pinocchio kernels the cycle calls."""

import argparse

import numpy as np

import nhh_pin
from nhh_pin.environments import VirtualWall
from nhh_pin.haptics import STAGES, HapticLoop, SafetySettings, kernel_floor


def row(name, s):
    us = np.asarray(s) * 1e6
    return f"{name:>18}: median {np.median(us):7.1f} us  p99 {np.percentile(us, 99):7.1f} us  max {us.max():8.1f} us"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cycles", type=int, default=10000, help="number of 1 kHz cycles")
    args = parser.parse_args()
    dev = nhh_pin.load()
    # encoder stream: a gesture-like motion at 1 kHz (tilt circling, self-rotation and stroke oscillating)
    t = np.arange(args.cycles) * 1e-3
    poses = np.stack([2 * np.pi * 0.3 * t, np.radians(12 + 6 * np.sin(2 * np.pi * 0.2 * t)),
                      np.radians(20) * np.sin(2 * np.pi * 0.5 * t), 0.276 + 0.04 * np.sin(2 * np.pi * 0.25 * t)], axis=1)
    encoders = np.array([dev.actuated(dev.ik(*p)) for p in poses])
    # a wall the handle crosses half of the time, stiff enough to saturate now and then
    p_mid = dev.pose(dev.ik(*poses[0])).placement.translation
    wall = VirtualWall(point=p_mid, normal=[1.0, 0.0, 0.0], stiffness=5000.0, damping=5.0)
    loop = HapticLoop(dev, wall, SafetySettings(max_force=200.0, ramp_time=0.01), profile=True)
    chain = dev.chain
    counts = {"fk": 0, "jac": 0}
    kin, jac = chain._kinematics, chain._jacobian_now

    def counted_kin(q):
        counts["fk"] += 1
        return kin(q)

    def counted_jac(full=False):
        counts["jac"] += 1
        return jac(full)

    chain._kinematics, chain._jacobian_now = counted_kin, counted_jac  # instance-level counters for this run
    statuses = {}
    for k in range(args.cycles):
        loop.step(encoders[k], t[k])
        statuses[loop.status] = statuses.get(loop.status, 0) + 1
    chain._kinematics, chain._jacobian_now = kin, jac

    floor = kernel_floor(dev, dev.ik(*poses[0]))
    per_cycle = (counts["fk"] / args.cycles * floor["fk_kernel"] + counts["jac"] / args.cycles * floor["jacobian_kernel"]
                 + floor["gravity_kernel"])
    print(f"{args.cycles} cycles, statuses {statuses}, watchdog events {len(loop.events)}")
    for name in STAGES:
        print(row(name, loop.stage_times[name]))
    total = np.median(loop.stage_times["total"])
    print(f"compiled-kernel floor: {per_cycle * 1e6:.1f} us per cycle ({counts['fk'] / args.cycles:.2f} FK + "
          f"{counts['jac'] / args.cycles:.2f} joint-Jacobian evaluations + 1 gravity per cycle; FK "
          f"{floor['fk_kernel'] * 1e6:.2f} us, Jacobians {floor['jacobian_kernel'] * 1e6:.2f} us, gravity "
          f"{floor['gravity_kernel'] * 1e6:.2f} us)")
    print(f"whole cycle / kernel floor = {total / per_cycle:.0f}x  (=> {1 / total:.0f} Hz achievable at the median)")


if __name__ == "__main__":
    main()
