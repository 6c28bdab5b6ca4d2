"""Closed-loop haptic simulation, as deployed.

The nHH (constrained dynamics) behind the driver protocol: quantised encoder counts and a simulated IMU
in, motor currents out, the haptic loop at 1 kHz. The run homes the device first (held in its fixture
at the mechanical home while the encoder offsets are calibrated), then a simulated hand brings the
handle to the start pose and pushes into a virtual wall. Writes a PNG and prints penetration, force
error, statuses and whether any command hit a limit.
"""

from __future__ import annotations

import argparse
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..analysis.figures import plot_wall_push
from ..analysis.wall_push import simulate_wall_push
from ..control import SafetySettings
from ..model import Device
from ._common import load_design, make_parser, positive_float, run_main, wrote

PROG = "nhh-simulate-haptics"

#: The simulated hand's stiffness [N/m].
HAND_STIFFNESS = 200.0


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    parser.add_argument("--design", type=Path, help="design TOML file (SI units); default: the paper's optimum")
    parser.add_argument("--out", type=Path, default=Path("out/haptics"), help="output folder")
    parser.add_argument("--duration", type=positive_float, default=3.0, help="simulated time after homing [s]")
    parser.add_argument("--stiffness", type=positive_float, default=2000.0, help="wall stiffness [N/m]")
    parser.add_argument("--depth", type=positive_float, default=10.0,
                        help="how far beyond the wall surface the hand aims [mm]")
    parser.add_argument("--no-imu", action="store_true", help="a device without the IMU on the shaft")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    dev = Device(load_design(args.design))
    res = simulate_wall_push(dev, duration=args.duration, wall_stiffness=args.stiffness, depth=args.depth / 1000,
                             hand_stiffness=HAND_STIFFNESS, imu=not args.no_imu, progress=True)
    plot_wall_push(res, args.out / "wall_push.png")
    steady = res.t > res.t[-1] - 0.3 * args.duration
    k = res.wall.stiffness
    cap = SafetySettings().max_force
    d = args.depth / 1000
    # equilibrium of the hand spring and the wall (whose force the safety layer caps)
    expected = d * HAND_STIFFNESS / (k + HAND_STIFFNESS)
    if k * expected > cap:
        expected = d - cap / HAND_STIFFNESS
    pen = res.penetration[steady]
    ratio = np.abs(res.motor) / res.limits
    statuses = ", ".join(f"{s} {n}" for s, n in Counter(res.status).most_common())
    print(f"homing: {res.homing_time * 1000:.0f} ms in the fixture, encoder offsets calibrated; then {statuses} cycles")
    print(f"wall stiffness {k:.0f} N/m, hand {HAND_STIFFNESS:.0f} N/m aiming {args.depth:.1f} mm beyond the surface")
    print(f"steady penetration {pen.mean() * 1000:.3f} mm (expected {expected * 1000:.3f} mm, force cap {cap:.0f} N), "
          f"wall force {res.rendered[steady].mean():.3f} N; |rendered - wanted| <= "
          f"{np.abs(res.rendered - res.wanted).max():.1e} N")
    print(f"handle from the encoders vs true: <= {np.nanmax(np.abs(res.measured - res.position)) * 1e6:.0f} um "
          f"(encoder quantisation); largest current {np.abs(res.currents).max():.3f} A")
    print(f"largest motor command {ratio.max() * 100:.1f} % of its limit; any limit exceeded: "
          f"{bool(np.any(ratio > 1 + 1e-12))}; watchdog events: {len(res.events)}")
    print(wrote([args.out / "wall_push.png"]))
    return 0


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
