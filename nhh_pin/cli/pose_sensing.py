"""How sure the haptic loop is of where the handle is: assembly modes, the IMU, replays, frozen encoders.

1. Mode census over random task poses (the whole cone, the full stroke, |phi| <= 50 deg, a quarter of
   them in the last 2 deg of the cone): assembly modes the encoders allow, fk from the encoders alone
   (the only mode, or AmbiguousAssembly) and with the simulated IMU (right, wrong, refused).
2. Replays of clean encoder readings (and IMU measurements) into the haptic loop: a 20 s gesture
   over the whole workspace through every rim lobe, with and without the IMU, and full turns along
   the rim at several self-rotations and both ends of the stroke: normal-status cycles on a wrong
   configuration (the goal is none).
3. Frozen encoders: a spring pulls, the hand lets go and the encoders freeze; cycles until the
   watchdog trips, with the frozen-encoder detector, with the IMU alone, and with neither.
4. Friction stops on the realistic twin (the paper's and the knee design): a firm hand drags the handle
   along a lateral arc or the shaft at 0.2 and 0.3 m/s, then lets go or stops dead; runs that lose the
   pose to the frozen-encoder rule (the goal is none) and the fastest stop rates against its thresholds.

Writes pose_sensing.json and three PNGs; prints the figures the README quotes.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .._progress import progress
from ..analysis.friction_stops import friction_stop_census
from ..analysis.identification_check import study_designs
from ..analysis.pose_sensing import frozen_runaway, mode_census, replay, rim_path, sample_poses, workspace_path
from ..analysis.sensing_figures import plot_mode_census, plot_replay
from ..control import SafetySettings
from ..hardware import SimulatedIMU
from ..model import Device
from ._common import load_design, make_parser, nonnegative_int, positive_float, positive_int, run_main, wrote

PROG = "nhh-pose-sensing"


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    parser.add_argument("--design", type=Path, help="design TOML file (SI units); default: the paper's optimum")
    parser.add_argument("--out", type=Path, default=Path("out/pose_sensing"), help="output folder")
    parser.add_argument("--poses", type=positive_int, default=10_000, help="random task poses of the mode census")
    parser.add_argument("--replay-duration", type=positive_float, default=20.0,
                        help="duration of the whole-workspace replay [s] (1 kHz)")
    parser.add_argument("--rim-phis", type=positive_int, default=11,
                        help="self-rotations of the rim replays, evenly over [-50, 50] deg (each at both stroke ends)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the poses and of the IMU noise")
    parser.add_argument("--stop-seeds", type=nonnegative_int, default=5,
                        help="realistic twins (seeds 0..N-1) of the friction-stop census, 24 runs each (0: skip it)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    dev = Device(load_design(args.design))
    w = dev.design.workspace
    rng = np.random.default_rng(args.seed)
    report: dict[str, object] = {}

    census = mode_census(dev, sample_poses(dev, args.poses, rng), SimulatedIMU(seed=args.seed + 1),
                         show_progress=True)
    report["census"] = census.summary()
    n = census.poses
    several = n - census.modes.get(1, 0)
    print(f"mode census over {n} task poses ({census.rim_poses} in the last 2 deg of the cone):")
    print("  assembly modes: " + ", ".join(f"{k}: {v}" for k, v in sorted(census.modes.items()))
          + f"; {several} poses ({100 * several / n:.1f} %) have several; true mode missed: {census.missed}")
    print(f"  fk from the encoders alone: {census.unique_right} right, {census.refused} refused "
          f"(AmbiguousAssembly), 0 wrong by construction")
    print(f"  fk with the IMU: {census.imu_right} right, {census.imu_wrong} wrong, {census.imu_ambiguous} refused as "
          f"ambiguous ({100 * census.imu_ambiguous / n:.1f} %; {census.imu_ambiguous_rim} of them at the rim; "
          f"index <= {census.ambiguous_index_max:.1e}), {census.imu_inconsistent} inconsistent")
    times = report["census"]["imu_fk_ms"]  # type: ignore[index]
    print(f"  IMU-based fk: median {times['median']:.1f} ms, p99 {times['p99']:.1f} ms")
    plot_mode_census(census, w.cone_half_angle, args.out / "mode_census.png")

    replays: dict[str, object] = {}
    t, poses = workspace_path(dev, args.replay_duration)
    whole = {}
    for name, imu in (("with_imu", SimulatedIMU(seed=args.seed + 2)), ("without_imu", None)):
        res = replay(dev, t, poses, imu, show_progress=True)
        whole[name] = res
        replays[f"workspace_{name}"] = res.summary()
        print(f"whole-workspace replay {name.replace('_', ' ')} ({res.cycles} cycles): statuses {res.statuses}; "
              f"normal-status cycles on a wrong configuration: {res.wrong_normal}; faults {res.faults}")
    plot_replay(whole["with_imu"], f"Replay over the whole workspace with the IMU ({args.replay_duration:.0f} s, "
                "every rim lobe)", args.out / "replay_workspace.png")
    phis = np.linspace(-w.self_rotation_max, w.self_rotation_max, args.rim_phis) if args.rim_phis > 1 else [0.0]
    rim_wrong = rim_faults = rim_cycles = rim_uncertain = 0
    for phi in progress(list(phis), True, "rim replays"):
        for T in (w.stroke_offset, w.stroke_offset + w.stroke):
            t_r, p_r = rim_path(dev, float(phi), T)
            res = replay(dev, t_r, p_r, SimulatedIMU(seed=args.seed + 3))
            replays[f"rim_phi{math.degrees(phi):+.0f}_T{T * 1000:.0f}"] = res.summary()
            rim_wrong += res.wrong_normal
            rim_faults += sum(res.faults.values())
            rim_cycles += res.cycles
            rim_uncertain += res.statuses.get("uncertain", 0)
    print(f"rim replays ({2 * len(phis)} full turns, {rim_cycles} cycles, with the IMU): normal-status cycles on a "
          f"wrong configuration {rim_wrong}, faulted cycles {rim_faults}, uncertain {rim_uncertain}")
    report["replays"] = replays

    runaway = {name: frozen_runaway(dev, frozen_detector=det, with_imu=imu) for name, det, imu in
               (("detector", True, False), ("imu_only", False, True), ("neither", False, False))}
    report["frozen_runaway"] = {k: v.summary() for k, v in runaway.items()}
    for name, r in runaway.items():
        when = (f"tripped after {r.detected_after} cycles ({r.kind}; {r.speed_at_detection:.2f} m/s, "
                f"{r.travel_at_detection * 1000:.1f} mm)") if r.detected_after >= 0 else "never tripped"
        print(f"frozen encoders, {name.replace('_', ' ')}: {when}; over the run at most {r.max_speed:.2f} m/s, "
              f"{r.max_travel * 1000:.0f} mm")
    devices = {name: Device(d) for name, d in study_designs().items()}
    stops = friction_stop_census(devices, range(args.stop_seeds), show_progress=True) if args.stop_seeds else []
    report["friction_stops"] = [r.summary() for r in stops]
    if stops:
        s = SafetySettings()
        lost = [r for r in stops if r.lost]
        rev, tr = max(r.revolute_rate for r in stops), max(r.translation_rate for r in stops)
        margin_rev = f"{s.frozen_joint_rate / rev:.2f}x" if rev > 0 else "none stopped"
        margin_tr = f"{s.frozen_speed / tr:.2f}x" if tr > 0 else "none stopped"
        print(f"friction stops on the realistic twin ({len(stops)} runs, seeds 0-{args.stop_seeds - 1}): "
              f"{len(lost)} lost the pose; fastest stop kept {rev:.3f} rad/s (revolute, threshold "
              f"{s.frozen_joint_rate:g}, margin {margin_rev}), {tr:.4f} m/s (translation, {s.frozen_speed:g}, "
              f"margin {margin_tr})")
        for stop in lost:
            print(f"  lost: {stop.path} {stop.speed} m/s {stop.kind} seed {stop.seed}: {stop.lost}")
    (args.out / "pose_sensing.json").write_text(json.dumps(report, indent=1, default=float))
    print(wrote([args.out / "pose_sensing.json", args.out / "mode_census.png", args.out / "replay_workspace.png"]))
    return 0


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
