"""Closed-loop haptic simulation.

The nHH (constrained dynamics) held by a simulated hand (spring-damper along a target path) pushing into a
virtual wall while the haptic loop runs at 1 kHz. Writes a PNG and prints penetration, force error and whether
any command hit a limit.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..analysis.figures import plot_wall_push
from ..analysis.wall_push import simulate_wall_push
from ..model import Device
from ._common import load_design, make_parser, run_main, wrote

PROG = "nhh-simulate-haptics"


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    parser.add_argument("--design", type=Path, help="design TOML file (SI units); default: the paper's optimum")
    parser.add_argument("--out", type=Path, default=Path("out/haptics"), help="output folder")
    parser.add_argument("--duration", type=float, default=2.0, help="simulated time [s]")
    parser.add_argument("--stiffness", type=float, default=2000.0, help="wall stiffness [N/m]")
    parser.add_argument("--depth", type=float, default=10.0, help="how far beyond the wall the hand aims [mm]")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    dev = Device(load_design(args.design))
    res = simulate_wall_push(dev, duration=args.duration, wall_stiffness=args.stiffness, depth=args.depth / 1000,
                             progress=True)
    plot_wall_push(res, args.out / "wall_push.png")
    steady = res.t > res.t[-1] - 0.3 * args.duration
    k = res.wall.stiffness
    pen = res.penetration[steady]
    err = np.abs(res.rendered[steady] - k * pen)
    ratio = np.abs(res.motor) / res.limits
    print(f"wall stiffness {k:.0f} N/m, hand 200 N/m aiming {args.depth:.1f} mm beyond the surface")
    print(f"steady penetration {pen.mean() * 1000:.3f} mm (expected {args.depth * 200 / (k + 200):.3f} mm), wall force "
          f"{res.rendered[steady].mean():.4f} N; |rendered - k x penetration| <= {err.max():.2e} N")
    print(f"largest motor command {ratio.max() * 100:.1f} % of its limit; any limit exceeded: "
          f"{bool(np.any(ratio > 1 + 1e-12))}; watchdog events: {len(res.events)}")
    print(wrote([args.out / "wall_push.png"]))
    return 0


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
