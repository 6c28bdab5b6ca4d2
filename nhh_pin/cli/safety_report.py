"""Checks of the haptic loop's safety layer: a wall at a rim singularity, kicks, a fuzz.

1. The README's wall (point (100, 0, 300) mm, normal -x, 2000 N/m) with the handle tilting towards +x
   at T = 300 mm into it and back, replayed at 1 kHz on clean time stamps, with and without the IMU:
   faults by kind, the force rendered inside the wall.
2. Kicks: a fault-free replay over the whole workspace (every rim lobe) against walls of
   2e3 to 1e6 N/m: the largest change of a motor command from one cycle to the next, with the
   per-cycle slew limit and with it lifted (what the fade, the blended gravity compensation and the
   renderer's tie-break leave to it). The goal: no step above 0.1 N m per 1 ms cycle.
3. Fuzz: random poses and garbage requests to the renderer, garbage streams (encoders, clock, IMU,
   environment) to the loop: commands beyond the limits, non-finite commands, untyped exceptions.

Writes safety_report.json and two PNGs; prints the figures the README quotes.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path

from ..analysis.safety_checks import fuzz, kick_replay, wall_scenario
from ..analysis.sensing_figures import plot_kicks, plot_wall_scenario
from ..control import SafetySettings
from ..model import Device
from ._common import load_design, make_parser, positive_float, positive_int, run_main, wrote

PROG = "nhh-safety-report"

#: The issue's goal for the largest motor-command step in normal operation [N m per 1 ms cycle].
KICK_GOAL = 0.1


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    parser.add_argument("--design", type=Path, help="design TOML file (SI units); default: the paper's optimum")
    parser.add_argument("--out", type=Path, default=Path("out/safety"), help="output folder")
    parser.add_argument("--fuzz-calls", type=positive_int, default=1_000_000,
                        help="fuzzed calls in all, half to the renderer, half to the loop")
    parser.add_argument("--kick-duration", type=positive_float, default=20.0,
                        help="duration of each whole-workspace replay [s] (1 kHz)")
    parser.add_argument("--stiffnesses", type=positive_float, nargs="+", default=[2e3, 2e4, 2e5, 1e6],
                        help="wall stiffnesses of the kick replays [N/m]")
    parser.add_argument("--seed", type=int, default=0, help="seed of the fuzz")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    dev = Device(load_design(args.design))
    report: dict[str, object] = {}

    walls = {name: wall_scenario(dev, with_imu=imu) for name, imu in (("with_imu", True), ("without_imu", False))}
    report["wall"] = {k: v.summary() for k, v in walls.items()}
    for name, res in walls.items():
        s = res.summary()
        print(f"wall scenario {name.replace('_', ' ')}: statuses {s['statuses']}; faults {s['faults']}; "
              f"{s['cycles_inside']} cycles inside, up to {s['max_depth_mm']:.1f} mm, rendered/wanted median "
              f"{s['rendered_over_wanted_inside_median']:.2f}, largest force {s['max_rendered']:.2f} N")
    plot_wall_scenario(walls["with_imu"], walls["without_imu"], args.out / "wall_scenario.png")

    kicks = kick_replay(dev, tuple(args.stiffnesses), args.kick_duration, show_progress=True)
    report["kicks"] = [k.summary() for k in kicks]
    slew = SafetySettings().max_torque_step
    for k in kicks:
        print(f"kicks, wall {k.stiffness:.0e} N/m: largest motor step {k.largest_step:.3f} N m "
              f"({k.limited_cycles} cycles at the {slew:.2f} N m slew limit); with the slew limit lifted "
              f"{k.largest_step_unlimited:.3f} N m, {k.largest_step_unlimited_away:.3f} N m away from singularities "
              f"(index > {SafetySettings().singularity_full:.0e}); faults {k.faults}; normal cycles "
              f"{100 * k.normal_share:.1f} %")
    worst = max(k.largest_step for k in kicks)
    print(f"largest motor step in the fault-free replays: {worst:.3f} N m (goal <= {KICK_GOAL} N m)")
    plot_kicks(kicks, KICK_GOAL, slew, args.out / "kicks.png")

    half = args.fuzz_calls // 2
    fz = fuzz(dev, renderer_calls=args.fuzz_calls - half, loop_calls=half, seed=args.seed, show_progress=True)
    report["fuzz"] = fz.summary()
    print(f"fuzz: {fz.renderer_calls + fz.loop_calls} calls ({fz.renderer_calls} renderer, {fz.loop_calls} loop): "
          f"commands beyond limits {fz.beyond_limits}, non-finite {fz.non_finite}, untyped errors {fz.untyped_errors}, "
          f"steps beyond the slew limit {fz.steps_beyond_slew}; {fz.typed_errors} requests refused with InputError")
    (args.out / "safety_report.json").write_text(json.dumps(report, indent=1, default=float))
    print(wrote([args.out / "safety_report.json", args.out / "wall_scenario.png", args.out / "kicks.png"]))
    return 0


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
