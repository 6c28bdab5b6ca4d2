"""Benchmark the haptic loop.

Median, p99 and max cycle time over a simulated encoder stream, per stage (fk, handle terms, environment,
rendering) and whole, against the floor of the compiled Pinocchio kernels the cycle calls (counted with the
chain's counters).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Sequence

import numpy as np
import pinocchio as pin

from ..control import STAGES, HapticLoop, SafetySettings, VirtualWall
from ..model import Device
from ._common import make_parser, positive_int, run_main

PROG = "nhh-bench-loop"


def row(name: str, samples: Sequence[float]) -> str:
    """One line of statistics of ``samples`` [s], in microseconds."""
    us = np.asarray(samples) * 1e6
    return (f"{name:>18}: median {np.median(us):7.1f} us  p99 {np.percentile(us, 99):7.1f} us  "
            f"max {us.max():8.1f} us")


def kernel_floor(device: Device, q: np.ndarray, repeats: int = 2000) -> dict[str, float]:
    """Median time [s] of each compiled Pinocchio kernel one cycle calls, without Python around it.

    ``kinematics``: joint placements and Jacobians plus frame placements; ``constraints``: the
    three constraint models' ``calc`` and ``getConstraintsJacobian``; ``gravity``:
    ``computeGeneralizedGravity``.
    """
    m, d = device.model, device.model.createData()
    chain = device.chain
    datas = chain.create_constraint_datas()
    models, items = list(chain.constraint_models), list(datas)
    pin.computeJointJacobians(m, d, q)

    def constraints() -> None:
        for cm, cd in zip(models, items, strict=True):
            cm.calc(m, d, cd)
        pin.getConstraintsJacobian(m, d, chain.constraint_models, datas)

    kernels: dict[str, Callable[[], object]] = {
        "kinematics": lambda: (pin.computeJointJacobians(m, d, q), pin.updateFramePlacements(m, d)),
        "constraints": constraints,
        "gravity": lambda: pin.computeGeneralizedGravity(m, d, q),
    }
    out = {}
    for name, fn in kernels.items():
        ts = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t0)
        out[name] = float(np.median(ts))
    return out


def gesture_stream(device: Device, cycles: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(t, poses, encoders)`` of a gesture-like motion at 1 kHz (tilt circling, self-rotation and stroke oscillating)."""
    t = np.arange(cycles) * 1e-3
    poses = np.stack([2 * np.pi * 0.3 * t, np.radians(12 + 6 * np.sin(2 * np.pi * 0.2 * t)),
                      np.radians(20) * np.sin(2 * np.pi * 0.5 * t), 0.276 + 0.04 * np.sin(2 * np.pi * 0.25 * t)], axis=1)
    encoders = np.array([device.actuated(device.ik(*p)) for p in poses])
    return t, poses, encoders


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    parser.add_argument("--cycles", type=positive_int, default=10000, help="number of 1 kHz cycles")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)
    dev = Device()
    t, poses, encoders = gesture_stream(dev, args.cycles)
    # a wall the handle crosses half of the time, stiff enough to saturate now and then
    p_mid = dev.pose(dev.ik(*poses[0])).placement.translation
    wall = VirtualWall(point=p_mid, normal=np.array([1.0, 0.0, 0.0]), stiffness=5000.0, damping=5.0)
    loop = HapticLoop(dev, wall, SafetySettings(max_force=200.0, ramp_time=0.01), profile=True)
    loop.start(dev.ik(*poses[0]))
    statuses: dict[str, int] = {}
    dev.chain.counters.reset()
    for k in range(args.cycles):
        loop.step(encoders[k], t[k])
        statuses[loop.status] = statuses.get(loop.status, 0) + 1
    passes = dev.chain.counters.kinematics / args.cycles
    floor = kernel_floor(dev, dev.ik(*poses[0]))
    per_cycle = passes * (floor["kinematics"] + floor["constraints"]) + floor["gravity"]
    print(f"{args.cycles} cycles, statuses {statuses}, watchdog events {len(loop.events)}")
    for name in STAGES:
        print(row(name, loop.stage_times[name]))
    total = float(np.median(loop.stage_times["total"]))
    print(f"Pinocchio kinematics passes per cycle: {passes:.2f}")
    print(f"compiled-kernel floor: {per_cycle * 1e6:.1f} us per cycle (kinematics {floor['kinematics'] * 1e6:.2f} us, "
          f"constraints {floor['constraints'] * 1e6:.2f} us, gravity {floor['gravity'] * 1e6:.2f} us)")
    print(f"whole cycle / kernel floor = {total / per_cycle:.0f}x  (=> {1 / total:.0f} Hz achievable at the median)")
    return 0


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
