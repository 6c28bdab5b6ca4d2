"""Benchmark the public calls of the device model and the design card's rendering, as a user calls them.

Median and p99 per call over many calls; every label is the exact call timed, with its arguments
(``dev = nhh_pin.load()``, ``q`` an assembled configuration along a 1 kHz gesture, ``qa`` its actuated
values, ``F`` a wrench [N, N m]). Sections: kinematics (ik, warm and cold fk, the handle Jacobian),
dynamics (gravity), the Pinocchio kernels underneath, the rendering (``torques_for_wrench``, the
renderer, the same QP through qpsolvers), the quick-start loop (warm fk + ``torques_for_wrench``, as a
rate), a 200 x 200 dexterity map, and ``--threads`` (the convenience call from several threads: one
renderer per thread, as the cache does, against one shared renderer behind a lock). A benchmark, not
a test: nothing is asserted about the times.
"""

from __future__ import annotations

import argparse
import threading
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
from ..control import WrenchRenderer, torques_for_wrench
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
    clock = time.perf_counter
    for args in args_list:
        t = clock()
        fn(*args)
        out.append(clock() - t)
    return out


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    parser.add_argument("--n", type=positive_int, default=5000, help="samples of the 1 kHz trajectory (warm fk, ik)")
    parser.add_argument("--cold", type=positive_int, default=100, help="samples of cold fk")
    parser.add_argument("--maps", type=positive_int, default=20, help="repetitions of the 200 x 200 cone dexterity map")
    parser.add_argument("--threads", type=nonnegative_int, default=8,
                        help="threads of the multi-threaded comparison (0: skip it)")
    parser.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the random poses and wrenches")
    return parser


def gesture(n: int) -> list[tuple[float, float, float, float]]:
    """``n`` task poses of a 1 kHz gesture: circling tilt, oscillating self-rotation and translation."""
    t = np.arange(n) * 1e-3
    poses = np.stack([2 * np.pi * 0.5 * t, np.radians(15 + 5 * np.sin(2 * np.pi * 0.3 * t)),
                      np.radians(20) * np.sin(2 * np.pi * 0.7 * t), 0.276 + 0.05 * np.sin(2 * np.pi * 0.4 * t)], axis=1)
    return [(float(a), float(b), float(c), float(d)) for a, b, c, d in poses]


def thread_comparison(dev: Device, calls: list[tuple[np.ndarray, np.ndarray]], n_threads: int) -> list[str]:
    """Wall time of ``n_threads`` threads each making ``calls``: the cache's per-thread renderers, then a lock.

    Every thread makes one untimed call first (the cache builds its renderer then), waits at a
    barrier, and the wall time runs from the barrier to the last thread's end.
    """
    lines = []
    shared = WrenchRenderer(dev)
    lock = threading.Lock()

    def per_thread(q: np.ndarray, F: np.ndarray) -> None:
        torques_for_wrench(q, F, dev)

    def locked(q: np.ndarray, F: np.ndarray) -> None:
        with lock:
            shared.torques(q, F, check_closure=True)

    total = n_threads * len(calls)
    for name, call in (("per-thread renderers (the cache): torques_for_wrench(q, F, dev)", per_thread),
                       ("one renderer behind a threading.Lock: renderer.torques(q, F, check_closure=True)", locked)):
        barrier = threading.Barrier(n_threads + 1)
        ends: list[float] = []

        def work(call: Callable[[np.ndarray, np.ndarray], None] = call, barrier: threading.Barrier = barrier,
                 ends: list[float] = ends) -> None:
            call(*calls[0])
            barrier.wait()
            for q, F in calls:
                call(q, F)
            ends.append(time.perf_counter())

        threads = [threading.Thread(target=work) for _ in range(n_threads)]
        for th in threads:
            th.start()
        barrier.wait()
        t0 = time.perf_counter()
        for th in threads:
            th.join()
        wall = max(ends) - t0
        lines.append(f"{n_threads} threads x {len(calls)} calls, {name}: {wall * 1e3:8.1f} ms, "
                     f"{total / wall / 1e3:6.2f} k calls/s, {wall / total * 1e6:6.1f} us per call")
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)

    dev = Device()
    rng = np.random.default_rng(args.seed)
    poses = gesture(args.n)
    qs = [dev.ik(*p) for p in poses]
    rows: list[tuple[str, list[float]]] = []
    rows.append(("dev.ik(psi, theta, phi, T)", timed(dev.ik, poses)))
    qas = [dev.actuated(q) for q in qs]

    t_warm, q, err = [], qs[0], 0.0
    for qa, q_ref in zip(qas[1:], qs[1:]):
        t0 = time.perf_counter()
        q = dev.fk(qa, q_guess=q)
        t_warm.append(time.perf_counter() - t0)
        err = max(err, float(np.abs(q - q_ref).max()))
    rows.append((f"dev.fk(qa, q_guess=q_prev), 1 kHz gesture (max |q - q_ik| = {err:.1e})", t_warm))
    t_generic, q = [], qs[0]
    assembler = Assembler(dev.chain)
    for qa in qas[1:]:
        t0 = time.perf_counter()
        q = assembler.assemble(qa, q)
        t_generic.append(time.perf_counter() - t0)
    rows.append(("Assembler(dev.chain).assemble(qa, q_prev) (generic Newton on the closures)", t_generic))
    cold_q = [dev.ik(*dev.random_pose(rng)) for _ in range(args.cold)]
    rows.append(("dev.assembly_modes(qa) (cold: every assembly mode)", timed(dev.assembly_modes,
                                                                              [(dev.actuated(q),) for q in cold_q])))
    t_imu = []
    for q in cold_q:
        qa, R = dev.actuated(q), dev.kinematics.shaft_rotation(q)
        t0 = time.perf_counter()
        try:
            dev.fk(qa, shaft_orientation=R)
        except nhh_pin_errors.AmbiguousAssembly:
            pass
        t_imu.append(time.perf_counter() - t0)
    rows.append(("dev.fk(qa, shaft_orientation=R) (cold, with the IMU)", t_imu))
    rows.append(("dev.handle_jacobian(q)", timed(dev.handle_jacobian, [(q,) for q in qs[:2000]])))
    rows.append(("dev.handle_jacobian(q, check_closure=False)",
                 timed(lambda q: dev.handle_jacobian(q, check_closure=False), [(q,) for q in qs[:2000]])))
    rows.append(("dev.gravity_torques(q)", timed(dev.gravity_torques, [(q,) for q in qs])))
    rows.append(("dev.gravity_torques(q, check_closure=False)",
                 timed(lambda q: dev.gravity_torques(q, check_closure=False), [(q,) for q in qs])))
    m, d = dev.model, dev.model.createData()
    rows.append(("pin.forwardKinematics(model, data, q) + pin.updateFramePlacements(model, data)",
                 timed(lambda q: (pin.forwardKinematics(m, d, q), pin.updateFramePlacements(m, d)), [(q,) for q in qs])))
    rows.append(("pin.computeJointJacobians(model, data, q)", timed(lambda q: pin.computeJointJacobians(m, d, q),
                                                                     [(q,) for q in qs])))

    wr = np.random.default_rng(args.seed + 1)
    n_w = min(args.n, 3000)
    small = [(q, wr.normal(0, [3, 3, 3, 0.03, 0.03, 0.03])) for q in qs[:n_w]]
    large = [(q, wr.normal(0, [80, 80, 80, 1, 1, 1])) for q in qs[:n_w]]
    both = [x for pair in zip(small, large) for x in pair]
    renderer = WrenchRenderer(dev)
    torques_for_wrench(*small[0])  # the default device is built on the first call: not timed
    for what, req in (("within the limits", small), ("saturated", large), ("both kinds, alternating", both)):
        rows.append((f"nhh_pin.torques_for_wrench(q, F), {what}", timed(torques_for_wrench, req)))
        rows.append((f"nhh_pin.torques_for_wrench(q, F, dev), {what}",
                     timed(lambda q, F: torques_for_wrench(q, F, dev), req)))
        rows.append((f"renderer.torques(q, F, check_closure=True), {what}",
                     timed(lambda q, F: renderer.torques(q, F, check_closure=True), req)))
    rows.append(("renderer.torques(q, F) (no closure check), within the limits", timed(renderer.torques, small)))
    rows.append(("renderer.torques(q, F) (no closure check), saturated", timed(renderer.torques, large)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rows.append(("the saturated QP through qpsolvers.solve_qp(solver='osqp') (rebuilt per call)",
                     timed(lambda q, F: reference_qp(renderer, q, F), large[:500])))
    t_loop, q = [], qs[0]
    F_qs = np.array([2.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    for qa in qas[1:]:
        t0 = time.perf_counter()
        q = dev.fk(qa, q_guess=q)
        torques_for_wrench(q, F_qs, dev)
        t_loop.append(time.perf_counter() - t0)
    t_map = []
    for _ in range(args.maps):
        t0 = time.perf_counter()
        cone_map(dev.design.geometry, dev.design.workspace, 0.0, 200, 200)
        t_map.append(time.perf_counter() - t0)
    rows.append(("cone_map(geometry, workspace, 0.0, 200, 200) (mu_P and mu_S over psi, theta)", t_map))

    print(f"nhh_pin {__version__}, pinocchio {pin.__version__}")
    width = max(len(label) for label, _ in rows)
    for label, samples in rows:
        print(f"{label:<{width}}  {stats(samples)}")
    us = np.asarray(t_loop) * 1e6
    print(f"{'quick-start loop: q = dev.fk(qa, q_guess=q); tau = nhh_pin.torques_for_wrench(q, F, dev)':<{width}}  "
          f"median {np.median(us):9.1f} us   p99 {np.percentile(us, 99):9.1f} us   = {1e3 / np.median(us):.1f} kHz "
          f"at the median")
    if args.threads:
        for line in thread_comparison(dev, both[:500], args.threads):
            print(line)
    return 0


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
