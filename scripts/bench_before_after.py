"""Before/after benchmark of the design card's calls: two source trees, alternating blocks, one run.

A development tool. It makes a git worktree of ``--before`` (default: the commit before the change being
measured), then runs this file's harness (``--child``) in fresh processes, alternately on the old tree and
on this one (``A B A B ...``, ``--blocks`` of each), every process pinned to one CPU (``taskset -c
--cpu``), and prints the system load average before every block. Each harness process imports
``nhh_pin`` from its tree (checked: the module's path is printed) and times, call by call, only public
calls that both trees have, exactly as a user writes them:

* ``nhh_pin.torques_for_wrench(q, F)`` (the default device) and ``nhh_pin.torques_for_wrench(q, F, dev)``,
  for requests within the limits and for saturating ones;
* ``WrenchRenderer(dev).torques(q, F, check_closure=True)``, the same requests;
* ``dev.gravity_torques(q)`` (its closure check included);
* the quick-start loop ``q = dev.fk(qa, q_guess=q); tau = nhh_pin.torques_for_wrench(q, F, dev)`` along
  a 1 kHz trajectory (a rate in kHz).

The table gives, per call and tree, the median over all samples of all blocks, the p99, and the spread of
the block medians (min-max), so that drift during the run shows. ``python scripts/bench_before_after.py
--help``; the README's Speed section quotes its output.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CALLS = ("torques_for_wrench(q, F), within limits", "torques_for_wrench(q, F), saturated",
         "torques_for_wrench(q, F, dev), within limits", "torques_for_wrench(q, F, dev), saturated",
         "WrenchRenderer.torques(q, F, check_closure=True), within limits",
         "WrenchRenderer.torques(q, F, check_closure=True), saturated",
         "dev.gravity_torques(q)", "quick-start loop: dev.fk(qa, q_guess=q) + torques_for_wrench(q, F, dev)")


LOOP_CALLS = ("HapticLoop.step, the default box QP: every cycle", "HapticLoop.step, the default box QP: saturated cycles",
              "HapticLoop.step, the default box QP: cycles within the limits",
              "HapticLoop.step, OSQP Python API: every cycle", "HapticLoop.step, OSQP Python API: saturated cycles",
              "HapticLoop.step, ExactBoxQP: every cycle", "HapticLoop.step, ExactBoxQP: saturated cycles",
              "HapticLoop.step, compiled=False: every cycle")
#: nhh-bench-loop's wall: 5000 N/m, normal +x, through a point 15 mm along +x from the gesture's start
WALL = dict(offset=0.015, stiffness=5000.0, damping=5.0)


def loop_child(tree: Path, n: int) -> None:
    """Time ``HapticLoop.step`` on nhh-bench-loop's gesture and wall; one JSON line [s].

    The loops are built here from the public API both trees have (``ExactBoxQP`` from wherever the tree has
    it). The default box QP is each tree's own (OSQP's Python API before issue 25's part 2, its embedded
    code after, where built).
    """
    sys.path.insert(0, str(tree))
    import numpy as np

    import nhh_pin
    from nhh_pin.cli.bench_loop import gesture_stream
    from nhh_pin.control import BoxLeastSquares, HapticLoop, SafetySettings, VirtualWall, WrenchRenderer
    try:
        from nhh_pin.control.exact_qp import ExactBoxQP
    except ImportError:  # before issue 25 it was in the compiled kernel's module
        from nhh_pin.control.kernel import ExactBoxQP  # type: ignore[no-redef]

    if Path(nhh_pin.__file__).resolve().parent != (tree / "nhh_pin").resolve():
        raise SystemExit(f"imported {nhh_pin.__file__}, not the tree {tree}")
    dev = nhh_pin.load()
    t, poses, encoders = gesture_stream(dev, n)
    q0 = dev.ik(*poses[0])
    point = dev.pose(q0).placement.translation + np.array([WALL["offset"], 0.0, 0.0])
    clock = time.perf_counter
    out: dict[str, list[float]] = {}
    solvers = (("default", True, None), ("OSQP Python API", True, BoxLeastSquares), ("ExactBoxQP", True, ExactBoxQP),
               ("python", False, None))
    for name, compiled, solver in solvers:
        wall = VirtualWall(point=point, normal=np.array([1.0, 0.0, 0.0]), stiffness=WALL["stiffness"],
                           damping=WALL["damping"])
        renderer = WrenchRenderer(dev, qp=solver(4)) if solver is not None else None
        loop = HapticLoop(dev, wall, SafetySettings(max_force=200.0, ramp_time=0.01), profile=False,
                          compiled=compiled, renderer=renderer)
        loop.start(q0)
        times, saturated = [], []
        for k in range(n if compiled else min(n, 1000)):
            t0 = clock()
            loop.step(encoders[k], t[k])
            times.append(clock() - t0)
            saturated.append(loop.status == "qp")
        times_a, sat = np.asarray(times[50:]), np.asarray(saturated[50:])  # after the force ramp
        if name == "default":
            out[LOOP_CALLS[0]], out[LOOP_CALLS[1]] = times_a.tolist(), times_a[sat].tolist()
            out[LOOP_CALLS[2]] = times_a[~sat].tolist()
            out["saturated share"] = [float(sat.mean())]
        elif name == "OSQP Python API":
            out[LOOP_CALLS[3]], out[LOOP_CALLS[4]] = times_a.tolist(), times_a[sat].tolist()
        elif name == "ExactBoxQP":
            out[LOOP_CALLS[5]], out[LOOP_CALLS[6]] = times_a.tolist(), times_a[sat].tolist()
        else:
            out[LOOP_CALLS[7]] = times_a.tolist()
    print(json.dumps({"module": nhh_pin.__file__, "samples": out}))


def child(tree: Path, n: int, seed: int) -> None:
    """Time the calls with ``nhh_pin`` imported from ``tree``; print one JSON line of samples [s]."""
    sys.path.insert(0, str(tree))
    import numpy as np

    import nhh_pin

    if Path(nhh_pin.__file__).resolve().parent != (tree / "nhh_pin").resolve():
        raise SystemExit(f"imported {nhh_pin.__file__}, not the tree {tree}")
    dev = nhh_pin.load()
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3  # a 1 kHz gesture: circling tilt, oscillating self-rotation and translation
    poses = np.stack([2 * np.pi * 0.5 * t, np.radians(15 + 5 * np.sin(2 * np.pi * 0.3 * t)),
                      np.radians(20) * np.sin(2 * np.pi * 0.7 * t), 0.276 + 0.05 * np.sin(2 * np.pi * 0.4 * t)], axis=1)
    qs = [dev.ik(*p) for p in poses]
    small = [rng.normal(0, [3, 3, 3, 0.03, 0.03, 0.03]) for _ in qs]
    large = [rng.normal(0, [80, 80, 80, 1, 1, 1]) for _ in qs]
    renderer = nhh_pin.WrenchRenderer(dev)
    twfw = nhh_pin.torques_for_wrench
    twfw(qs[0], small[0])  # warm up what each tree builds lazily (numba caches, the default device)
    twfw(qs[0], large[0], dev)
    renderer.torques(qs[0], large[0], check_closure=True)
    dev.gravity_torques(qs[0])
    clock = time.perf_counter
    out: dict[str, list[float]] = {}

    def timed(name: str, fn, args) -> None:  # type: ignore[no-untyped-def]
        samples = []
        for a in args:
            t0 = clock()
            fn(*a)
            samples.append(clock() - t0)
        out[name] = samples

    m = min(n, 300)  # the default device's calls take milliseconds on the old tree
    timed(CALLS[0], twfw, list(zip(qs[:m], small[:m])))
    timed(CALLS[1], twfw, list(zip(qs[:m], large[:m])))
    timed(CALLS[2], lambda q, F: twfw(q, F, dev), list(zip(qs, small)))
    timed(CALLS[3], lambda q, F: twfw(q, F, dev), list(zip(qs, large)))
    timed(CALLS[4], lambda q, F: renderer.torques(q, F, check_closure=True), list(zip(qs, small)))
    timed(CALLS[5], lambda q, F: renderer.torques(q, F, check_closure=True), list(zip(qs, large)))
    timed(CALLS[6], dev.gravity_torques, [(q,) for q in qs])
    qas = [dev.actuated(q) for q in qs]
    q, loop = qs[0], []
    F = np.array([2.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    for qa in qas[1:]:
        t0 = clock()
        q = dev.fk(qa, q_guess=q)
        twfw(q, F, dev)
        loop.append(clock() - t0)
    out[CALLS[7]] = loop
    print(json.dumps({"module": nhh_pin.__file__, "samples": out}))


def _load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f}"


def main() -> int:
    """Parse the arguments; as the parent, run the alternating blocks and print the table."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--before", default="120510d", help="the git revision measured as 'before'")
    parser.add_argument("--blocks", type=int, default=4, help="blocks of each tree, alternating")
    parser.add_argument("--n", type=int, default=3000, help="calls per block and call")
    parser.add_argument("--cpu", type=int, default=1, help="the CPU every harness process is pinned to")
    parser.add_argument("--seed", type=int, default=0, help="seed of the requests")
    parser.add_argument("--loop", action="store_true",
                        help="time HapticLoop.step on nhh-bench-loop's gesture and wall instead of the design card's calls")
    parser.add_argument("--child", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child is not None:
        (loop_child(args.child, args.n) if args.loop else child(args.child, args.n, args.seed))
        return 0
    if args.blocks < 1 or args.n < 10:
        parser.error("--blocks >= 1 and --n >= 10")
    import numpy as np

    rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", args.before], check=True,
                         capture_output=True, text=True).stdout.strip()
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], check=True, capture_output=True,
                          text=True).stdout.strip()
    dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "nhh_pin"], check=True,
                           capture_output=True, text=True).stdout.strip()
    with tempfile.TemporaryDirectory(prefix="nhh-before-") as tmp:
        old = Path(tmp) / "tree"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(old), rev], check=True,
                       capture_output=True)
        try:
            trees = {f"before ({rev})": old, f"after ({head}{' + working tree' if dirty else ''})": ROOT}
            calls = LOOP_CALLS if args.loop else CALLS
            cmd = ["taskset", "-c", str(args.cpu), sys.executable, __file__, "--n", str(args.n), "--seed",
                   str(args.seed), *(["--loop"] if args.loop else []), "--child"]
            print(f"{_load()}; warming up both trees (numba caches) ...", flush=True)
            for tree in trees.values():
                subprocess.run([*cmd, str(tree), "--n", "200"], check=True, capture_output=True)
            samples: dict[str, dict[str, list[float]]] = {k: {c: [] for c in calls} for k in trees}
            blocks: dict[str, dict[str, list[float]]] = {k: {c: [] for c in calls} for k in trees}
            shares: dict[str, float] = {}
            for b in range(args.blocks):
                for label, tree in trees.items():
                    print(f"block {b + 1}/{args.blocks} {label}: {_load()}", flush=True)
                    res = json.loads(subprocess.run([*cmd, str(tree)], check=True, capture_output=True,
                                                    text=True).stdout.strip().splitlines()[-1])
                    for c in calls:
                        samples[label][c] += res["samples"][c]
                        blocks[label][c].append(float(np.median(res["samples"][c])))
                    shares.setdefault(label, res["samples"].get("saturated share", [float("nan")])[0])
            print(f"after the run: {_load()}; CPU {args.cpu}, {args.blocks} blocks of each tree, {args.n} calls per "
                  f"block ({'1000 for compiled=False' if args.loop else '300 for the default device'}'s calls)\n")
            print(f"{'call':<80} | {'tree':<28} | {'median':>9} | {'p99':>9} | block medians")
            for c in calls:
                for label in trees:
                    us = np.asarray(samples[label][c]) * 1e6
                    bm = np.asarray(blocks[label][c]) * 1e6
                    if c.startswith("quick-start"):
                        print(f"{c:<80} | {label:<28} | {1e3 / np.median(us):6.2f} kHz | {np.percentile(us, 99):6.0f} us"
                              f" | {1e3 / bm.max():.2f}-{1e3 / bm.min():.2f} kHz")
                    else:
                        print(f"{c:<80} | {label:<28} | {np.median(us):6.1f} us | {np.percentile(us, 99):6.0f} us | "
                              f"{bm.min():.1f}-{bm.max():.1f} us")
            if args.loop:
                print("saturated cycles (the default box QP's path): " + ", ".join(
                    f"{label} {100 * share:.0f} %" for label, share in shares.items()))
            after = list(trees)[1]
            for kind, i, j in (() if args.loop else (("within limits", 2, 4), ("saturated", 3, 5))):
                ratio = np.median(samples[after][CALLS[i]]) / np.median(samples[after][CALLS[j]])
                print(f"after: torques_for_wrench(q, F, dev) / WrenchRenderer.torques(q, F, check_closure=True), {kind}: "
                      f"{ratio:.2f}")
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)], capture_output=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
