"""Wrench rendering checks.

The paper's force-feedback validation (Table 2) on the clamped model, the QP against per-motor clipping and
uniform scaling, and the force capability of the device over its workspace (PNG map, CSV, comparison with
published haptic devices).
"""

from __future__ import annotations

import argparse
import csv
import math
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..analysis.capability import capability_map
from ..analysis.clamp import paper_table2
from ..analysis.figures import plot_polar_maps
from ..analysis.paper import PUBLISHED_DEVICES, TABLE2
from ..analysis.rendering import alternatives
from ..control import WrenchRenderer
from ..model import Device
from ._common import load_design, make_parser, nonnegative_int, positive_int, run_main, wrote

PROG = "nhh-wrench-rendering"


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    parser.add_argument("--design", type=Path, help="design TOML file (SI units); default: the paper's optimum")
    parser.add_argument("--out", type=Path, default=Path("out/wrench"), help="output folder")
    parser.add_argument("--grid", type=positive_int, nargs=2, default=(36, 7), metavar=("N_PSI", "N_THETA"),
                        help="cone grid of the capability map: azimuths, tilts (>= 2: the axis and the cone's edge)")
    parser.add_argument("--samples", type=positive_int, default=300,
                        help="random saturated requests for the QP comparison")
    parser.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the random requests")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.grid[1] < 2:
        parser.error(f"--grid: N_THETA must be >= 2 (the cone's axis and its edge), got {args.grid[1]}")
    args.out.mkdir(parents=True, exist_ok=True)
    design = load_design(args.design)
    dev = Device(design)
    renderer = WrenchRenderer(dev)

    print("Force-feedback validation (paper Table 2): wanted F_EF = 1 N along x at the handle, f = (z_E/z_p) F_EF,")
    print("tau = J_P^-T f (Eq. 36 with Eq. 27's J_P), applied to the closed chain with the handle clamped")
    print(f"{'':>4} | {'paper Nx, Ny [m]':>16} {'analytic':>8} {'simulated':>9} || {'our N [mm]':>16} {'tau [N m]':>26} "
          f"{'analytic':>8} {'clamp Fx':>10} {'Fz':>7}")
    for k, (paper, r) in enumerate(zip(TABLE2, paper_table2(dev), strict=True)):
        print(f"{k + 1:>4} | {paper[0]:7.3f} {paper[1]:7.3f}  {paper[2]:8.3f} {paper[3]:9.4f} || "
              f"{r.N[0] * 1000:7.1f} {r.N[1] * 1000:7.1f}  {np.array2string(r.tau, precision=4):>26} "
              f"{r.analytic:8.3f} {r.measured_x:10.6f} {r.measured[2]:7.3f}")

    rng = np.random.default_rng(args.seed)
    errs: dict[str, list[float]] = {"qp": [], "clipping": [], "scaling": []}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for _ in range(args.samples):
            q = dev.ik(*dev.random_pose(rng))
            alt = alternatives(renderer, q, rng.normal(0, [80, 80, 80, 1, 1, 1]))
            for key in errs:
                errs[key].append(float(alt[key]))
    print(f"\nsaturated requests ({args.samples} random poses, F ~ N(0, 80 N), M ~ N(0, 1 N m)): mean weighted error "
          f"QP {np.mean(errs['qp']):.2f} N, per-motor clipping {np.mean(errs['clipping']):.2f} N, uniform scaling "
          f"{np.mean(errs['scaling']):.2f} N")

    cm = capability_map(dev, args.grid[0], args.grid[1], show_progress=True)
    goal = 12.0  # [N] the continuous force of an omega.7 / sigma.7
    plot_polar_maps(cm.psi, cm.theta, {"guaranteed force, every direction": cm.guaranteed,
                                       "force in the best direction": cm.best, "torque about the shaft": cm.axial_torque},
                    ["force [N]", "force [N]", "torque [N m]"], args.out / "force_capability.png",
                    levels={"guaranteed force, every direction": [(goal, f"{goal:g} N (omega.7 continuous)")]},
                    title=f"Force capability at the handle, slice phi = 0 deg, T = {cm.T * 1000:.0f} mm; motors "
                          f"{design.motor_nominal_torque:g} N m, gravity compensation out of the budget")
    with open(args.out / "force_capability.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["psi_deg", "theta_deg", "phi_deg", "T_mm", "guaranteed_N", "best_N", "axial_torque_Nm"])
        for idx in np.ndindex(cm.psi.shape):
            w.writerow([f"{math.degrees(cm.psi[idx]):.2f}", f"{math.degrees(cm.theta[idx]):.2f}", "0.0",
                        f"{cm.T * 1000:.1f}", f"{cm.guaranteed[idx]:.4f}", f"{cm.best[idx]:.4f}",
                        f"{cm.axial_torque[idx]:.5f}"])
    g, b, t = cm.guaranteed, cm.best, cm.axial_torque
    print(f"\nforce capability over the cone (phi = 0, T = {cm.T * 1000:.0f} mm, motors {design.motor_nominal_torque} N m "
          "nominal, gravity compensation out of the budget):")
    print(f"  guaranteed force in every direction: min {g.min():.2f} N, median {np.median(g):.1f} N, max {g.max():.1f} N")
    print(f"  force in the best direction:         min {b.min():.1f} N, median {np.median(b):.1f} N, max {b.max():.1f} N")
    print(f"  axial torque (both senses):          min {t.min():.3f} N m, median {np.median(t):.2f} N m, "
          f"max {t.max():.2f} N m")
    print(f"  share of the cone guaranteeing {goal:g} N: {np.mean(g >= goal) * 100:.0f} %")
    print("\n  device                    | force            | torque")
    print(f"  nHH (this model, median)  | {np.median(g):.1f} N guaranteed | {np.median(t):.2f} N m")
    for name, f_, t_ in PUBLISHED_DEVICES:
        print(f"  {name:<25} | {f_:<16} | {t_}")
    print("\n" + wrote([args.out / "force_capability.png", args.out / "force_capability.csv"]))
    return 0


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
