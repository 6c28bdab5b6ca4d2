"""Compare the nHH with a spherical parallel manipulator along a surgical gesture.

At self-rotations 0, 50 and -10 deg (paper Figs. 19-22, Tables 3-5): PNG plots and tables side
by side with the paper.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path

from ..analysis.comparison import compare, load_trajectory
from ..analysis.figures import plot_comparison, plot_trajectory
from ..analysis.paper import SPM_TABLES
from ..analysis.spm import SPM
from ._common import float_in, load_design, make_parser, run_main, wrote

PROG = "nhh-compare-spm"


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    parser.add_argument("--out", type=Path, default=Path("out/spm"), help="output folder")
    parser.add_argument("--trajectory", type=Path, help="gesture CSV (time_s, psi_deg, theta_deg[, phi_deg, T_mm]); "
                        "default: the shipped synthetic gesture")
    parser.add_argument("--design", type=Path, help="nHH design TOML file; default: the paper's optimum")
    parser.add_argument("--phis", type=float_in(-179.0, 179.0), nargs="+", default=[0.0, 50.0, -10.0],
                        help="self-rotations held along the gesture [deg]")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    design = load_design(args.design)
    traj = load_trajectory(args.trajectory)
    spm = SPM()
    written = [plot_trajectory(traj, args.out / "gesture.png")]
    d = spm.design
    print(f"gesture: {traj.t.size} samples over {traj.t[-1]:.1f} s, tilt up to {math.degrees(traj.theta.max()):.1f} deg; "
          f"SPM alpha1 {math.degrees(d.alpha1):.2f}, alpha2 {math.degrees(d.alpha2):.2f}, beta {math.degrees(d.beta):.2f}, "
          f"gamma {math.degrees(d.gamma):.2f} deg; nHH L = "
          f"{[round(x * 1000) for x in design.design_vector]} mm")
    print(f"{'phi':>5} {'device':>6} | {'ours max':>8} {'min':>7} {'mean':>7} {'unreach.':>8} | "
          f"{'paper max':>9} {'min':>7} {'mean':>7}")
    for phi in args.phis:
        cmp = compare(design.geometry, spm, traj, math.radians(phi))
        paper = SPM_TABLES.get(float(phi))
        tag = f"{phi:+.0f}".replace("+", "p").replace("-", "m")
        written.append(plot_comparison(cmp, args.out / f"dexterity_phi{tag}.png", paper))
        for name, (mx, mn, me, unreach) in cmp.table().items():
            ref = paper[name] if paper else (float("nan"),) * 3
            print(f"{phi:5.0f} {name:>6} | {mx:8.4f} {mn:7.4f} {me:7.4f} {unreach:8d} | {ref[0]:9.4f} {ref[1]:7.4f} "
                  f"{ref[2]:7.4f}")
    print(wrote(written))
    return 0


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
