"""Compare the nHH with a spherical parallel manipulator along a surgical gesture at self-rotations
0, 50 and -10 deg (paper Figs. 19-22, Tables 3-5): PNG plots and tables side by side with the paper."""

import argparse
import math
from pathlib import Path

from nhh_pin import Design
from nhh_pin.comparison import PAPER_TABLES, compare, load_trajectory
from nhh_pin.figures import plot_comparison, plot_trajectory
from nhh_pin.spm import SPM


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=Path("out/spm"), help="output folder")
    parser.add_argument("--trajectory", type=Path, help="gesture CSV (time_s, psi_deg, theta_deg[, phi_deg, T_mm]); "
                        "default: the shipped synthetic gesture")
    parser.add_argument("--design", type=Path, help="nHH design TOML file; default: the paper's optimum")
    parser.add_argument("--phis", type=float, nargs="+", default=[0.0, 50.0, -10.0], help="self-rotations [deg]")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    design = Design.load(args.design) if args.design else Design.paper()
    traj = load_trajectory(args.trajectory)
    spm = SPM()
    plot_trajectory(traj, args.out / "gesture.png")
    d = spm.design
    print(f"gesture: {traj.t.size} samples over {traj.t[-1]:.1f} s, tilt up to {math.degrees(traj.theta.max()):.1f} deg; "
          f"SPM alpha1 {math.degrees(d.alpha1):.2f}, alpha2 {math.degrees(d.alpha2):.2f}, beta {math.degrees(d.beta):.2f}, "
          f"gamma {math.degrees(d.gamma):.2f} deg; nHH L = "
          f"{[round(x * 1000) for x in design.design_vector]} mm")
    print(f"{'phi':>5} {'device':>6} | {'ours max':>8} {'min':>7} {'mean':>7} {'unreach.':>8} | "
          f"{'paper max':>9} {'min':>7} {'mean':>7}")
    for phi in args.phis:
        cmp = compare(design, spm, traj, math.radians(phi))
        paper = PAPER_TABLES.get(float(phi))
        tag = f"{phi:+.0f}".replace("+", "p").replace("-", "m")
        plot_comparison(cmp, args.out / f"dexterity_phi{tag}.png", paper)
        for name, (mx, mn, me, unreach) in cmp.table().items():
            ref = paper[name] if paper else (float("nan"),) * 3
            print(f"{phi:5.0f} {name:>6} | {mx:8.4f} {mn:7.4f} {me:7.4f} {unreach:8d} | {ref[0]:9.4f} {ref[1]:7.4f} "
                  f"{ref[2]:7.4f}")
    print(f"wrote {args.out}/gesture.png and dexterity_phi*.png")


if __name__ == "__main__":
    main()
