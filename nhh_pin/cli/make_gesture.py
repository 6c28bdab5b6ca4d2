"""Write the representative surgical gesture shipped as nhh_pin/data/gesture.csv.

The recorded trajectory of the paper (Fig. 19) is not public. This one is synthetic and says so:
20 s at 50 Hz of smooth, gesture-like motion of the instrument inside the 26 deg cone — the tip
of the tilt vector (theta cos psi, theta sin psi) follows a sum of three incommensurate slow
oscillations (0.07-0.31 Hz) around an offset working point, scaled so that the tilt peaks at 24 deg,
plus a slow insertion (T) and a small self-rotation. It covers the cone's interior and part of its
rim as a suturing/dissection gesture does, and is reproducible (no randomness).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ._common import make_parser, run_main

PROG = "nhh-make-gesture"


def gesture(duration: float = 20.0, rate: float = 50.0, max_tilt_deg: float = 24.0
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(t [s], psi [deg], theta [deg], phi [deg], T [mm])`` of the synthetic gesture."""
    t = np.arange(0.0, duration, 1.0 / rate)
    x = 6 + 9 * np.sin(2 * np.pi * 0.11 * t) + 5 * np.sin(2 * np.pi * 0.31 * t + 0.7) + 3 * np.sin(2 * np.pi * 0.07 * t)
    y = -3 + 8 * np.cos(2 * np.pi * 0.13 * t + 0.3) + 4 * np.sin(2 * np.pi * 0.23 * t + 1.9)
    scale = max_tilt_deg / np.hypot(x, y).max()
    x, y = x * scale, y * scale
    theta = np.hypot(x, y)
    psi = np.degrees(np.unwrap(np.arctan2(y, x)))
    phi = 8 * np.sin(2 * np.pi * 0.09 * t)
    T = 276 + 40 * np.sin(2 * np.pi * 0.05 * t)
    return t, psi, theta, phi, T


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    parser.add_argument("--out", type=Path, default=Path("out/gesture.csv"),
                        help="output CSV (the shipped nhh_pin/data/gesture.csv is this output)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)
    t, psi, theta, phi, T = gesture()
    lines = ["# synthetic surgical gesture made by scripts/make_gesture.py (see its docstring); not the paper's recording",
             "time_s,psi_deg,theta_deg,phi_deg,T_mm"]
    lines += [",".join(f"{v:.5f}" for v in row) for row in np.c_[t, psi, theta, phi, T]]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out} ({t.size} samples, tilt up to {theta.max():.1f} deg)")
    return 0


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
