"""Position control ("robotic mode") on the simulated device: tracking of a handle trajectory, RMS and max error.

The device (the realistic twin: TwinErrors' defaults drawn per seed; --exact: the controller's own model)
behind the driver protocol (counts in, currents out, 1 kHz) is homed, moved to the start of the
benchmark trajectory (a circle of the handle in a tilted plane, rest to rest at --speed for --duration), and
follows it under :class:`~nhh_pin.control.PositionLoop`. The error is the true handle position's distance to
the reference's. Prints one line per seed and writes a PNG (path, error, motor torques). Exits with status 1
when a run's RMS error exceeds --max-rms or a run tripped the tracking stop (a check for CI and for a lab's
acceptance run), 0 otherwise.

--census: the false-stop census instead (:mod:`~nhh_pin.analysis.position_census`): on each twin of --seeds
(default 0-4; with --exact, the exact twin only), --moves moves to random task poses, alternately along the
handle's path and in joint space, each held for 0.3 s; per move the largest position and rate errors over their
bounds (1 = a tracking stop). Prints a line per twin and the worst, writes census.png and census.json; exit status 1
if any move stopped.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from collections.abc import Sequence
from pathlib import Path

from ..analysis.position_census import position_census
from ..analysis.position_figures import plot_census, plot_tracking
from ..analysis.position_tracking import circle_path, simulate_tracking
from ..control import PositionLoop
from ..hardware import SimulatedDevice, TwinErrors
from ..model import Device
from ._common import load_design, make_parser, nonnegative_int, positive_float, positive_int, run_main, wrote

PROG = "nhh-track-position"


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    parser.add_argument("--design", type=Path, help="design TOML file (SI units); default: the paper's optimum")
    parser.add_argument("--out", type=Path, default=Path("out/position"), help="output folder")
    parser.add_argument("--speed", type=positive_float, default=0.1, help="handle speed along the circle [m/s]")
    parser.add_argument("--duration", type=positive_float, default=2.0, help="duration of the trajectory [s]")
    parser.add_argument("--radius", type=positive_float, default=30.0, help="radius of the circle [mm]")
    parser.add_argument("--seeds", type=nonnegative_int, nargs="+", default=None,
                        help="seeds of the realistic twin's draws (one run each; default 0 1 2, and 0-4 with --census)")
    parser.add_argument("--census", action="store_true", help="the false-stop census of random moves instead")
    parser.add_argument("--moves", type=positive_int, default=10, help="--census: moves per twin")
    parser.add_argument("--workers", type=positive_int, default=2, help="--census: processes")
    parser.add_argument("--max-rms", type=positive_float, default=0.5,
                        help="the RMS error [mm] a run may reach; beyond it (or on a tracking stop) the exit status is 1")
    parser.add_argument("--exact", action="store_true",
                        help="the exact twin (the plant is the controller's model) instead of the realistic one")
    return parser


def _twin(device: Device, seed: int, exact: bool) -> SimulatedDevice:
    """The simulated device of one run (the realistic twin drawn from ``seed``), held at the home for the homing."""
    if exact:
        return SimulatedDevice(device, device.home(), held_until=0.1)
    return SimulatedDevice(device, device.home(), held_until=0.1, errors=TwinErrors(), seed=seed)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.census:
        return census(args)
    args.seeds = args.seeds or [0, 1, 2]
    dev = Device(load_design(args.design))
    traj = circle_path(dev, speed=args.speed, duration=args.duration, radius=args.radius / 1000)
    design = "paper design" if args.design is None else args.design.stem
    plant = "exact twin" if args.exact else "realistic twin (TwinErrors() defaults)"
    print(f"{design}, {plant}: circle of {args.radius:.0f} mm, {traj.duration:.3f} s at {args.speed:.3f} m/s, "
          f"{traj.samples} samples")
    runs = []
    for seed in args.seeds:
        res = simulate_tracking(dev, _twin(dev, seed, args.exact), traj, PositionLoop(dev))
        stop = "none" if res.stop_time is None else f"at {res.stop_time * 1000:.0f} ms"
        print(f"seed {seed}: RMS {res.rms * 1000:.4f} mm, max {res.max * 1000:.4f} mm, tracking stop {stop}")
        runs.append((f"seed {seed}", res))
    worst = max(r.rms for _, r in runs)
    stopped = [name for name, r in runs if r.stop_time is not None]
    ok = worst <= args.max_rms / 1000 and not stopped
    print(f"worst RMS {worst * 1000:.4f} mm ({'within' if worst <= args.max_rms / 1000 else 'beyond'} "
          f"{args.max_rms:g} mm){'; tracking stop in ' + ', '.join(stopped) if stopped else ''}")
    title = (f"position control, {design}, {plant}: handle circle r = {args.radius:.0f} mm, {traj.duration:.2f} s at "
             f"{args.speed:.2f} m/s; seeds {', '.join(str(s) for s in args.seeds)}")
    png = plot_tracking(runs, args.out / "tracking.png", title)
    print(wrote([png]))
    return 0 if ok else 1


def census(args: argparse.Namespace) -> int:
    """The --census job."""
    design = load_design(args.design)
    name = "paper design" if args.design is None else args.design.stem
    seeds: list[int | None] = [None] if args.exact else (args.seeds or [0, 1, 2, 3, 4])
    twins = position_census(design, seeds, args.moves, workers=args.workers, show_progress=True)
    for t in twins:
        label = "exact twin" if t.seed is None else f"seed {t.seed}"
        worst_p = max([0.0] + [m.position_ratio for m in t.moves])
        worst_r = max([0.0] + [m.rate_ratio for m in t.moves])
        print(f"{label}: {len(t.moves)} moves ({t.refused} refused by the planner), {t.stops} tracking stops, "
              f"{t.faults} faults, largest "
              f"position error {worst_p:.3f} and rate error {worst_r:.3f} of their bounds"
              f"{'; ended: ' + t.failure if t.failure else ''}")
    moves = [m for t in twins for m in t.moves]
    worst = max([0.0] + [max(m.position_ratio, m.rate_ratio) for m in moves])
    stops = sum(t.stops for t in twins)
    print(f"{name}: {len(moves)} moves, {stops} false stops, worst {worst:.3f} of a bound (margin "
          f"{1 / worst if worst else math.inf:.2f}x)")
    plant = "exact twin" if args.exact else f"realistic twins, seeds {', '.join(str(s) for s in seeds)}"
    png = plot_census([(name, twins)], args.out / "census.png",
                      f"position control's false-stop census, {name}\n{plant}: {args.moves} random moves each")
    js = args.out / "census.json"
    js.write_text(json.dumps([{"seed": t.seed, "refused": t.refused, "failure": t.failure,
                               "moves": [dataclasses.asdict(m) for m in t.moves]} for t in twins], indent=1))
    print(wrote([png, js]))
    return 1 if stops or any(t.failure for t in twins) else 0  # a fault or an error ends a twin's census


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
