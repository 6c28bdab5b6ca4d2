"""Reproduce the paper's kinematic analysis.

Dexterity maps (Figs. 7, 9-11, 13), the task workspace (Figs. 14, 15), their CSV values, and a summary table
checked against the paper.
"""

from __future__ import annotations

import argparse
import csv
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .._progress import progress
from ..analysis.dexterity import SINGULAR_THRESHOLD, ConeMap, cone_map, global_index, plane_map
from ..analysis.figures import plot_cone_map, plot_plane_map, plot_task_workspace_plane, plot_workspace_3d
from ..analysis.workspace import DEFAULT_SAFETY_MARGIN, reach_constraint
from ..model import Device
from ._common import float_in, int_at_least, load_design, make_parser, nonnegative_float, positive_int, run_main, wrote

PROG = "nhh-dexterity-maps"


def write_cone_csv(path: Path, cmap: ConeMap) -> None:
    """The cone map's values, one row per pose."""
    d = cmap.dexterity
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["psi_deg", "theta_deg", "phi_deg", "mu_p", "mu_s", "reachable"])
        for ps, th, mp, ms, r in zip(np.degrees(cmap.psi.ravel()), np.degrees(cmap.theta.ravel()), d.mu_p.ravel(),
                                     d.mu_s.ravel(), d.reachable.ravel(), strict=True):
            w.writerow([f"{ps:.4f}", f"{th:.4f}", f"{math.degrees(cmap.phi):.1f}", f"{mp:.6f}", f"{ms:.6f}", int(r)])


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    parser.add_argument("--out", type=Path, default=Path("out/dexterity"), help="output folder")
    parser.add_argument("--design", type=Path, help="design TOML file (SI units); default: the paper's optimum")
    parser.add_argument("--n-psi", type=positive_int, default=200, help="azimuth samples of the cone maps (over 360 deg)")
    parser.add_argument("--n-theta", type=int_at_least(2), default=100,
                        help="tilt samples of the cone maps (from 0 to the cone's edge)")
    parser.add_argument("--phis", type=float_in(-180.0, 180.0), nargs="+", default=[-20.0, 0.0, 20.0],
                        help="self-rotations of the mu_P maps [deg] (0 is always added)")
    parser.add_argument("--delta", type=nonnegative_float, default=DEFAULT_SAFETY_MARGIN * 1000,
                        help="safety margin of Eq. 34 [mm]")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    design = load_design(args.design)
    dev = Device(design)
    g, ws = design.geometry, design.workspace

    written: list[Path] = []
    rows: list[dict[str, float]] = []
    maps = {}
    for phi in progress(sorted(set(args.phis) | {0.0}), True, "cone maps"):
        cm = cone_map(g, ws, math.radians(phi), args.n_psi, args.n_theta)
        maps[phi] = cm
        tag = f"{phi:+.0f}".replace("+", "p").replace("-", "m")
        written.append(plot_cone_map(cm, "mu_p", f"3-RRR dexterity mu_P over the cone, slice self-rotation phi = "
                                     f"{phi:.0f} deg\n(any T: the 3-RRR does not depend on the stroke)",
                                     args.out / f"mu_p_cone_phi{tag}.png"))
        write_cone_csv(args.out / f"dexterity_cone_phi{tag}.csv", cm)
        written.append(args.out / f"dexterity_cone_phi{tag}.csv")
        rows.append(cm.summary() | {"global_mu_p": global_index(cm.dexterity.mu_p, cm.dexterity.reachable),
                                    "global_mu_s": global_index(cm.dexterity.mu_s)})
    written.append(plot_cone_map(maps[0.0], "mu_s", "Serial-chain dexterity mu_S over the cone (Fig. 7)\n"
                                 "(any phi and T: mu_S depends on the tilt only)", args.out / "mu_s_cone.png"))
    X, Y, mu, reach = plane_map(g, ws, 0.0)
    written.append(plot_plane_map(design, X, Y, mu, reach, args.out / "mu_p_plane_phi0.png"))
    with open(args.out / "dexterity_plane_phi0.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["x_mm", "y_mm", "mu_p", "reachable"])
        for x, y, m, ok in zip(X.ravel() * 1000, Y.ravel() * 1000, mu.ravel(), reach.ravel(), strict=True):
            w.writerow([f"{x:.3f}", f"{y:.3f}", f"{m:.6f}", int(ok)])
    written.append(args.out / "dexterity_plane_phi0.csv")
    delta = args.delta / 1000
    Xw, Yw, _, reach_w = plane_map(g, ws, 0.0, half_width=0.2, n=241)
    written.append(plot_task_workspace_plane(design, delta, (Xw, Yw, reach_w), args.out / "task_workspace_plane.png"))
    written.append(plot_workspace_3d(dev, dev.ik(math.radians(30), math.radians(20), 0.0, sum(design.stroke_range) / 2),
                                     args.out / "task_workspace_3d.png"))

    print(f"design L = {np.round(design.design_vector * 1000, 1).tolist()} mm; mu_P normalised by Lc = L3 = "
          f"{design.L3 * 1000:.0f} mm; singular means mu < {SINGULAR_THRESHOLD}; grid {args.n_psi} x {args.n_theta}")
    print(f"{'phi':>5} | {'mu_P min':>8} {'mean':>6} {'max':>6} | {'mu_S min':>8} {'mean':>6} {'max':>6} | "
          f"{'singular':>8} {'unreach.':>8}")
    for r in rows:
        print(f"{r['phi_deg']:5.0f} | {r['mu_p_min']:8.4f} {r['mu_p_mean']:6.3f} {r['mu_p_max']:6.3f} | "
              f"{r['mu_s_min']:8.4f} {r['mu_s_mean']:6.3f} {r['mu_s_max']:6.3f} | "
              f"{r['singular_share'] * 100:7.1f}% {r['unreachable_share'] * 100:7.1f}%")
    chk = reach_constraint(g, ws, delta)
    mu_s_min = min(r["mu_s_min"] for r in rows)
    in_range = [r for r in rows if -20 <= r["phi_deg"] <= 20]
    singular = any(r["singular_share"] > 0 for r in in_range)
    print("\npaper's claim                                   | ours")
    print(f"mu_S > 0.5 over the whole cone                  | min mu_S = {mu_s_min:.4f}: "
          f"{'holds' if mu_s_min > 0.5 else 'fails'}")
    print(f"r = H tan(26 deg) = 61 mm                        | r = {design.section_radius * 1000:.2f} mm")
    print(f"workspace exists, W_E <= 0 (Eq. 33, delta {args.delta:.0f} mm) | W_E = {chk.W_E * 1e6:.0f} mm^2: "
          f"{'holds' if chk.satisfied else 'fails'} (every E_i within reach: {chk.all_inside})")
    print(f"no singularity inside for phi in [-20, 20] deg  | min mu_P = "
          f"{min(r['mu_p_min'] for r in in_range):.1e}: {'fails' if singular else 'holds'}")
    print("\n" + wrote(written))
    return 0


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
