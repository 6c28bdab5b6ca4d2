"""Benchmark the haptic loop: the Python path, the compiled cycle with each box-QP solver, and the real-time runner.

Default: four paths of HapticLoop on the same gesture-like encoder stream at 1 kHz (the bench gesture:
:func:`gesture_stream`), with a 5000 N/m wall (normal +x) through a point 15 mm along +x from the gesture's start, which the
handle is inside more than half of the time (55 % of 10 000 cycles saturate a motor and go through the
box QP), in alternating blocks of cycles so that all see the same machine load: ``python``
(``compiled=False``), ``compiled, OSQP Python API`` (the persistent OSQP through its Python API,
:class:`~nhh_pin.control.qp.BoxLeastSquares`), ``compiled`` (the default: OSQP's embedded code,
:class:`~nhh_pin.control.osqp_embedded.EmbeddedBoxQP`, where it is built) and ``compiled, ExactBoxQP``
(the box QP solved exactly in compiled code, an option). Per stage (a loop with ``profile=True``) and whole
(``HapticLoop.step`` timed call by call on a second loop with ``profile=False``, as a user runs it, on the same
cycles): median, p99, p99.9 and max; the saturated cycles alone; the compiled-kernel floor (the Pinocchio
kernels one Python cycle calls, without Python around them) measured between the blocks of the same run, and each path's
ratio to it; then the saturated cycles' box QPs (recorded in a separate, untimed pass) through each solver,
timed call by call, and their accuracy against the exact solution.

--runner: the real-time runner (RealtimeRunner) drives the deployed loop for --duration seconds at each
--rate, on a replay of recorded encoder counts (or the simulated device), and reports the deadline
statistics; --histogram writes the cycle-time and jitter histograms as a PNG.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..analysis.figures import plot_runner_histograms
from ..control import STAGES, BoxLeastSquares, HapticLoop, SafetySettings, VirtualWall, WrenchRenderer
from ..control.exact_qp import ExactBoxQP, box_qp_exact
from ..control.osqp_embedded import EmbeddedBoxQP, SolverBuildError
from ..hardware import (
    DeployedLoop,
    Encoders,
    Hand,
    MotorDrive,
    RealtimeRunner,
    ReplayDriver,
    RunStats,
    SimulatedDevice,
    realtime_settings,
)
from ..hardware.recording import SessionRecorder
from ..model import Device
from ._common import make_parser, positive_float, positive_int, run_main

PROG = "nhh-bench-loop"


def row(name: str, samples: Sequence[float] | np.ndarray) -> str:
    """One line of statistics of ``samples`` [s], in microseconds: median, p99, p99.9, max."""
    us = np.asarray(samples) * 1e6
    if not us.size:
        return f"{name:>18}: no samples"
    return (f"{name:>18}: median {np.median(us):7.1f} us  p99 {np.percentile(us, 99):7.1f} us  "
            f"p99.9 {np.percentile(us, 99.9):7.1f} us  max {us.max():8.1f} us")


def kernel_floor(device: Device, q: np.ndarray, repeats: int = 2000) -> dict[str, float]:
    """Median time [s] of each compiled Pinocchio kernel one Python cycle calls, without Python around it.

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


def gesture_stream(device: Device, cycles: int, rate: float = 1000.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(t, poses, encoders)`` of a gesture-like motion at ``rate`` [Hz] (tilt circling, self-rotation, stroke).

    Periodic over 20 s (tilt azimuth 0.3 Hz, tilt 0.2 Hz, self-rotation 0.5 Hz, stroke 0.25 Hz).
    """
    t = np.arange(cycles) / rate
    poses = np.stack([2 * np.pi * 0.3 * t, np.radians(12 + 6 * np.sin(2 * np.pi * 0.2 * t)),
                      np.radians(20) * np.sin(2 * np.pi * 0.5 * t), 0.276 + 0.04 * np.sin(2 * np.pi * 0.25 * t)], axis=1)
    encoders = np.array([device.actuated(device.ik(*p)) for p in poses])
    return t, poses, encoders


#: The wall of the bench gesture: its point's offset from the gesture's start along its normal (+x) [m].
WALL_OFFSET = 0.015


def _wall_loop(device: Device, p_mid: np.ndarray, compiled: bool, profile: bool = True,
               qp: BoxLeastSquares | None = None) -> HapticLoop:
    """The bench loop: the 5000 N/m wall through ``p_mid``, the renderer's box QP ``qp`` (None: the default)."""
    wall = VirtualWall(point=p_mid, normal=np.array([1.0, 0.0, 0.0]), stiffness=5000.0, damping=5.0)
    renderer = WrenchRenderer(device, qp=qp) if qp is not None else None
    return HapticLoop(device, wall, SafetySettings(max_force=200.0, ramp_time=0.01), profile=profile,
                      compiled=compiled, renderer=renderer)


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    parser.add_argument("--cycles", type=positive_int, default=10000, help="1 kHz cycles per path")
    parser.add_argument("--block", type=positive_int, default=500, help="cycles per block (the paths alternate)")
    parser.add_argument("--runner", action="store_true", help="run the real-time runner instead")
    parser.add_argument("--recording", action="store_true",
                        help="the cost of a session recording instead: HapticLoop.step with and without a "
                             "SessionRecorder (alternating blocks, one run), and the recorder's cycle() call alone")
    parser.add_argument("--duration", type=positive_float, default=10.0, help="runner: seconds per rate")
    parser.add_argument("--rate", type=positive_float, nargs="+", default=[1000.0], help="runner: rates [Hz]")
    parser.add_argument("--driver", choices=["replay", "simulated"], default="replay",
                        help="runner: replayed encoder counts of the gesture, or the simulated device in the loop")
    parser.add_argument("--cpu", type=int, default=None, help="pin to this core")
    parser.add_argument("--fifo", type=int, default=None, help="SCHED_FIFO priority (1-99) where permitted")
    parser.add_argument("--spin", type=float, default=3e-4, help="runner: spin this long [s] before each due time")
    parser.add_argument("--histogram", type=Path, default=None, help="runner: write the histograms to this PNG")
    parser.add_argument("--note", default="", help="runner: conditions of the run, added to the figure's title")
    return parser


# ---------------------------------------------------------------------------- the two paths
def bench_paths(dev: Device, cycles: int, block: int) -> int:
    """Both paths on the same stream, alternating blocks; prints the table."""
    t, poses, encoders = gesture_stream(dev, cycles)
    q_start = dev.ik(*poses[0])
    p_mid = dev.pose(q_start).placement.translation + np.array([WALL_OFFSET, 0.0, 0.0])
    paths: dict[str, tuple[bool, BoxLeastSquares | None]] = {
        "python": (False, None), "compiled, OSQP Python API": (True, BoxLeastSquares(4)), "compiled": (True, None),
        "compiled, ExactBoxQP": (True, ExactBoxQP())}
    # per path, a loop with profile=True (the stage table) and one as a user runs it (the step call's times)
    loops = {k: _wall_loop(dev, p_mid, c, qp=qp) for k, (c, qp) in paths.items()}
    plain = {k: _wall_loop(dev, p_mid, c, profile=False, qp=None if qp is None else type(qp)(4))
             for k, (c, qp) in paths.items()}
    print(f"box QP of the default path: {type(loops['compiled'].renderer.qp).__name__}")
    whole: dict[str, np.ndarray] = {k: np.zeros(cycles) for k in loops}
    status: dict[str, list[str]] = {k: [] for k in loops}
    floors: list[dict[str, float]] = []
    pc = time.perf_counter
    for loop in (*loops.values(), *plain.values()):
        loop.start(q_start)
    for k0 in range(0, cycles, block):
        for name in loops:
            ks = range(k0, min(k0 + block, cycles))
            for k in ks:
                loops[name].step(encoders[k], t[k])
            loop, w, st = plain[name], whole[name], status[name]
            for k in ks:
                a = pc()
                loop.step(encoders[k], t[k])
                w[k] = pc() - a
                st.append(loop.status)
        floors.append(kernel_floor(dev, dev.ik(*poses[k0]), repeats=200))
    floor = {key: float(np.median([f[key] for f in floors])) for key in floors[0]}
    per_cycle = floor["kinematics"] + floor["constraints"] + floor["gravity"]
    counts = {s: status["python"].count(s) for s in sorted(set(status["python"]))}
    same = status["python"] == status["compiled"]
    events = " / ".join(str(len(loop.events)) for loop in loops.values())
    print(f"{cycles} cycles per path in blocks of {block}, statuses {counts} (the same on the compiled path: {same}), "
          f"watchdog events {events}")
    for name, loop in loops.items():
        print(f"--- {name} path (stages: profile=True; the step call: a loop with profile=False, as a user runs it)")
        for stage in STAGES:
            print(row(stage, loop.stage_times[stage]))
        sat = whole[name][np.array(status[name]) == "qp"]
        print(row("whole (step call)", whole[name]))
        print(row("saturated (qp)", sat))
        print(row("not saturated", whole[name][np.array(status[name]) != "qp"]))
    print(f"compiled-kernel floor: {per_cycle * 1e6:.1f} us per cycle (kinematics {floor['kinematics'] * 1e6:.2f} us, "
          f"constraints {floor['constraints'] * 1e6:.2f} us, gravity {floor['gravity'] * 1e6:.2f} us; median over "
          f"{len(floors)} measurements between the blocks)")
    for name in loops:
        med = float(np.median(whole[name]))
        print(f"{name}: whole cycle / kernel floor = {med / per_cycle:.1f}x  (=> {1 / med:.0f} Hz achievable at the "
              "median)")
    py, co = np.median(whole["python"]), np.median(whole["compiled"])
    print(f"speed-up of the median cycle: {py / co:.1f}x")
    problems = record_problems(dev, p_mid, q_start, encoders, t)
    if problems:
        qp_comparison(problems)
    return 0


def bench_recording(dev: Device, cycles: int, block: int) -> int:
    """HapticLoop.step (the default compiled path, the bench gesture and wall) with and without a recorder."""
    t, poses, encoders = gesture_stream(dev, cycles)
    q_start = dev.ik(*poses[0])
    p_mid = dev.pose(q_start).placement.translation + np.array([WALL_OFFSET, 0.0, 0.0])
    plain, recorded = _wall_loop(dev, p_mid, True, profile=False), _wall_loop(dev, p_mid, True, profile=False)
    plain.start(q_start)
    recorded.start(q_start)
    times = {"HapticLoop.step, no recorder": np.zeros(cycles), "HapticLoop.step, recorded": np.zeros(cycles),
             "SessionRecorder.cycle (in the step above)": np.zeros(cycles)}
    pc = time.perf_counter
    with tempfile.TemporaryDirectory() as tmp:
        recorder = SessionRecorder(Path(tmp) / "bench.mcap", queue_size=cycles + 1)
        recorder.attach(recorded)
        real = recorder.cycle
        inner = times["SessionRecorder.cycle (in the step above)"]
        k_now = [0]

        def timed(*a: object) -> None:
            b = pc()
            real(*a)  # type: ignore[arg-type]
            inner[k_now[0]] = pc() - b

        recorder.cycle = timed  # type: ignore[method-assign,assignment]
        for k0 in range(0, cycles, block):
            ks = range(k0, min(k0 + block, cycles))
            for name, loop in (("HapticLoop.step, no recorder", plain), ("HapticLoop.step, recorded", recorded)):
                w = times[name]
                for k in ks:
                    k_now[0] = k
                    a = pc()
                    loop.step(encoders[k], t[k])
                    w[k] = pc() - a
        recorder.close()
        size = (Path(tmp) / "bench.mcap").stat().st_size
    same = recorded.cycles == plain.cycles
    print(f"{cycles} cycles each in blocks of {block} (statuses the same: {same}); recorder: {recorder.written} "
          f"messages, {recorder.dropped} dropped, {size / 1e6:.2f} MB, events {recorder.events}")
    for name, w in times.items():
        print(row(name, w))
    extra = np.median(times["HapticLoop.step, recorded"]) - np.median(times["HapticLoop.step, no recorder"])
    print(f"recording overhead per cycle (difference of the medians): {extra * 1e6:.1f} us")
    return 0


def record_problems(dev: Device, p_mid: np.ndarray, q_start: np.ndarray, encoders: np.ndarray, t: np.ndarray
                    ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """The box QPs of the saturated cycles, from an untimed pass of the compiled loop over the same stream."""
    loop = _wall_loop(dev, p_mid, True, profile=False, qp=BoxLeastSquares(4))
    problems: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
    qp = loop.renderer.qp
    solve_normal = qp.solve_normal

    def recording(Px: np.ndarray, q: np.ndarray, lb: np.ndarray, ub: np.ndarray):  # type: ignore[no-untyped-def]
        problems.append((Px.copy(), q.copy(), lb.copy(), ub.copy()))
        return solve_normal(Px, q, lb, ub)

    qp.solve_normal = recording  # type: ignore[method-assign]
    loop.start(q_start)
    for k in range(len(t)):
        loop.step(encoders[k], t[k])
    return problems


def qp_comparison(problems: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]) -> None:
    """The recorded box QPs through each solver's ``solve_normal`` (fresh, the same warm-start sequence), timed.

    The accuracy of each against the exact solution (:func:`~nhh_pin.control.exact_qp.box_qp_exact`, called
    untimed), as the largest difference relative to the box's width, over the solves that succeeded; the
    ones that did not are counted.
    """
    solvers: dict[str, BoxLeastSquares] = {"OSQP Python API": BoxLeastSquares(4)}
    try:
        solvers["OSQP embedded"] = EmbeddedBoxQP(4)
        solvers["OSQP embedded, no polish"] = EmbeddedBoxQP(4, polish=False)
    except SolverBuildError as exc:
        print(f"(the embedded OSQP solver is not available: {exc})")
    solvers["ExactBoxQP"] = ExactBoxQP()
    times: dict[str, list[float]] = {k: [] for k in solvers}
    worst: dict[str, float] = {k: 0.0 for k in solvers}
    failed: dict[str, int] = {k: 0 for k in solvers}
    x = np.empty(4)
    pc = time.perf_counter
    for Px, q, lb, ub in problems:
        box_qp_exact(Px, q, lb, ub, x)
        width = float(np.max(ub - lb))
        for name, qp in solvers.items():
            a = pc()
            res = qp.solve_normal(Px, q, lb, ub)
            times[name].append(pc() - a)
            if res.solved:
                worst[name] = max(worst[name], float(np.abs(res.x - x).max()) / width)
            else:
                failed[name] += 1
    print(f"box QP of the {len(problems)} saturated cycles (4 variables), solve_normal per call:")
    for name, ts in times.items():
        print(f"{row(name, ts)}   largest error {worst[name]:.1e} of the box, {failed[name]} not solved")


# ---------------------------------------------------------------------------- the runner
def _replay_setup(dev: Device, rate: float) -> tuple[DeployedLoop, ReplayDriver]:
    """The deployed loop on a periodic 20 s replay of the gesture's encoder counts at ``rate``."""
    t_ref, poses, qa_ref = gesture_stream(dev, 20000)
    n = int(round(20.0 * rate))
    t = np.arange(n) / rate
    qa = np.stack([np.interp(t, t_ref, qa_ref[:, j], period=20.0) for j in range(4)], axis=1)
    q_start = dev.ik(*poses[0])
    enc = Encoders.for_device(dev).calibrated(np.zeros(4), dev.actuated(q_start))
    counts = np.array([enc.to_counts(x) for x in qa])
    loop = _wall_loop(dev, dev.pose(q_start).placement.translation, True, profile=False)
    loop.start(q_start)
    return DeployedLoop(loop, enc, MotorDrive()), ReplayDriver(counts)


def _simulated_setup(dev: Device, rate: float) -> tuple[DeployedLoop, SimulatedDevice]:
    """The deployed loop on the simulated device, a hand pushing the handle into the wall."""
    q_start = dev.ik(0.3, np.radians(12.0), 0.0, 0.28)
    p0 = dev.pose(q_start).placement.translation

    def target(t: float) -> np.ndarray:
        return p0 + np.array([0.01 * min(t, 1.0), 0.0, 0.0])

    sim = SimulatedDevice(dev, q_start, dt=1.0 / rate, hand=Hand(target))
    loop = _wall_loop(dev, p0 + np.array([0.003, 0.0, 0.0]), True, profile=False)
    loop.environment = VirtualWall(point=p0 + np.array([0.003, 0.0, 0.0]), normal=np.array([-1.0, 0.0, 0.0]),
                                   stiffness=2000.0)
    loop.start(q_start)
    return DeployedLoop(loop, sim.encoders, sim.drive), sim


def run_runner(dev: Device, args: argparse.Namespace) -> int:
    """The real-time runner at each rate; prints the deadline statistics, optionally the PNG."""
    runs: list[tuple[str, RunStats]] = []
    for rate in args.rate:
        deployed, driver = (_replay_setup if args.driver == "replay" else _simulated_setup)(dev, rate)
        runner = RealtimeRunner(deployed, driver, rate_hz=rate, spin=args.spin, cpu=args.cpu, fifo_priority=args.fifo)
        stats = runner.run(duration=args.duration)
        loop = deployed.loop
        print(stats.report())
        faults = {k: v for k, v in loop.watchdog.counts.items() if v}
        print(f"  loop: status {loop.status}, watchdog faults {faults or 'none'}")
        runs.append((f"{rate:g} Hz", stats))
    if args.histogram is not None:
        what = "replayed encoder counts" if args.driver == "replay" else "the simulated device"
        title = (f"Real-time runner, deployed haptic loop on {what}: {args.duration:g} s at "
                 f"{' and '.join(label for label, _ in runs)}" + (f"\n{args.note}" if args.note else ""))
        path = plot_runner_histograms(runs, args.histogram, title)
        print(f"wrote {path}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)
    dev = Device()
    if args.runner:
        return run_runner(dev, args)
    if args.recording:
        return bench_recording(dev, args.cycles, args.block)
    with realtime_settings(args.cpu, args.fifo) as notes:
        if notes:
            print("; ".join(notes))
        return bench_paths(dev, args.cycles, args.block)


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
