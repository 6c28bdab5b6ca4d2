"""Closed-loop haptic simulation: the nHH (constrained dynamics) held by a simulated hand
(spring-damper along a target path) pushing into a virtual wall while the haptic loop runs at
1 kHz. Writes a PNG and prints penetration, force error and whether any command hit a limit."""

import argparse
from pathlib import Path

import numpy as np

import nhh_pin
from nhh_pin import Design
from nhh_pin.figures import plot_wall_push
from nhh_pin.haptic_sim import simulate_wall_push


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--design", type=Path, help="design TOML file (SI units); default: the paper's optimum")
    parser.add_argument("--out", type=Path, default=Path("out/haptics"), help="output folder")
    parser.add_argument("--duration", type=float, default=2.0, help="simulated time [s]")
    parser.add_argument("--stiffness", type=float, default=2000.0, help="wall stiffness [N/m]")
    parser.add_argument("--depth", type=float, default=10.0, help="how far beyond the wall the hand aims [mm]")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    dev = nhh_pin.load(Design.load(args.design) if args.design else Design.paper())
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
    print(f"wrote {args.out}/wall_push.png")


if __name__ == "__main__":
    main()
