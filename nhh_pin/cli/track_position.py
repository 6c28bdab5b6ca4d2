"""Position control ("robotic mode") on the simulated device: tracking of a handle trajectory, RMS and max error.

The device (the realistic twin: TwinErrors' defaults drawn per seed; --exact: the controller's own model)
behind the driver protocol (counts in, currents out, 1 kHz) is homed, moved to the start of the
benchmark trajectory (a circle of the handle in a tilted plane, rest to rest at --speed for --duration), and
follows it under :class:`~nhh_pin.control.PositionLoop`. The error is the true handle position's distance to
the reference's. Prints one line per seed and writes a PNG (path, error, motor torques).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path

from ..analysis.position_figures import plot_tracking
from ..analysis.position_tracking import circle_path, simulate_tracking
from ..control import PositionLoop
from ..hardware import SimulatedDevice, TwinErrors
from ..model import Device
from ._common import load_design, make_parser, nonnegative_int, positive_float, run_main, wrote

PROG = "nhh-track-position"


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    parser.add_argument("--design", type=Path, help="design TOML file (SI units); default: the paper's optimum")
    parser.add_argument("--out", type=Path, default=Path("out/position"), help="output folder")
    parser.add_argument("--speed", type=positive_float, default=0.1, help="handle speed along the circle [m/s]")
    parser.add_argument("--duration", type=positive_float, default=2.0, help="duration of the trajectory [s]")
    parser.add_argument("--radius", type=positive_float, default=30.0, help="radius of the circle [mm]")
    parser.add_argument("--seeds", type=nonnegative_int, nargs="+", default=[0, 1, 2],
                        help="seeds of the realistic twin's draws (one run each)")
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
    print(f"worst RMS {worst * 1000:.4f} mm ({'within' if worst <= 5e-4 else 'beyond'} 0.5 mm)")
    title = (f"position control, {design}, {plant}: handle circle r = {args.radius:.0f} mm, {traj.duration:.2f} s at "
             f"{args.speed:.2f} m/s; seeds {', '.join(str(s) for s in args.seeds)}")
    png = plot_tracking(runs, args.out / "tracking.png", title)
    print(wrote([png]))
    return 0 if math.isfinite(worst) else 1


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
