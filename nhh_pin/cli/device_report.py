"""Print what the nHH model is.

Design, masses, joint limits, mobility, an ik/fk round trip and where the task workspace comes close to
parallel singularities.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .._progress import progress
from ..kinematics import ACTUATED_JOINTS, task_grid
from ..model import Device
from ._common import load_design, make_parser, positive_int, run_main

PROG = "nhh-device-report"


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    parser.add_argument("--design", type=Path, help="design TOML file (SI units); default: the paper's optimum")
    parser.add_argument("--grid", type=positive_int, nargs=3, default=(36, 7, 5), metavar=("N_PSI", "N_THETA", "N_PHI"),
                        help="task-workspace grid for the singularity scan: azimuths, tilts (>= 2: the axis and the "
                             "cone's edge), self-rotations")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.grid[1] < 2:
        parser.error(f"--grid: N_THETA must be >= 2 (the cone's axis and its edge), got {args.grid[1]}")
    design = load_design(args.design)
    dev = Device(design)
    m = dev.model

    L = design.design_vector * 1000
    print(f"nHH design L = [L1, L2, L3, a, H] = {np.round(L, 1).tolist()} mm "
          f"(a read as the base {design.base_convention}, base circumradius {design.base_radius * 1000:.1f} mm)")
    print(f"task cone {math.degrees(design.cone_half_angle):.0f} deg, section radius r = H tan(alpha) = "
          f"{design.section_radius * 1000:.1f} mm, stroke T in [{design.stroke_range[0] * 1000:.0f}, "
          f"{design.stroke_range[1] * 1000:.0f}] mm, "
          f"self-rotation |phi| <= {math.degrees(design.self_rotation_max):.0f} deg")
    print(f"tree: nq = nv = {m.nq}, {len(dev.chain.closures)} closures, {dev.chain.rows.size} independent closure rows")
    print(f"mobility at home: {dev.mobility(dev.q_home)}")

    print("\nbody masses [g]:")
    for j in range(1, m.njoints):
        print(f"  {m.names[j]:>14s} -> {m.inertias[j].mass * 1000:7.1f}")
    print(f"  total moving mass {sum(i.mass for i in m.inertias[1:]) * 1000:.0f} g")

    print("\njoint limits (revolute deg, prismatic mm):")
    for j in range(1, m.njoints):
        iq = m.joints[j].idx_q
        lo, hi = m.lowerPositionLimit[iq], m.upperPositionLimit[iq]
        scale, unit = (1000, "mm") if m.joints[j].shortname().startswith("JointModelP") else (180 / math.pi, "deg")
        act = "  actuated" if m.names[j] in ACTUATED_JOINTS else ""
        print(f"  {m.names[j]:>14s} [{lo * scale:8.1f}, {hi * scale:8.1f}] {unit}{act}")

    pose = (math.radians(30), math.radians(20), math.radians(10), 0.28)
    q = dev.ik(*pose)
    q_fk = dev.fk(dev.actuated(q), q)
    p = dev.pose(q_fk)
    print(f"\nik -> fk at psi, theta, phi, T = 30 deg, 20 deg, 10 deg, 280 mm: recovered "
          f"{math.degrees(p.psi):.6f}, {math.degrees(p.theta):.6f}, {math.degrees(p.phi):.6f} deg, {p.T * 1000:.6f} mm;"
          f" closure residual {dev.closure_residual(q_fk):.1e}")

    psi, theta, phi = task_grid(design.workspace, *args.grid)
    index = np.array([dev.parallel_singularity_index(dev.ik(a, b, c, design.workspace.mid_stroke), check_closure=False)
                      for a, b, c in progress(zip(psi.ravel(), theta.ravel(), phi.ravel()), True, "singularity scan",
                                              total=psi.size)]).reshape(psi.shape)
    print(f"\nparallel-singularity index over the task workspace ({psi.size} poses): min {index.min():.1e}, "
          f"median {np.median(index):.1e}")
    for k in range(theta.shape[1]):
        row = index[:, k, :]
        print(f"  tilt {math.degrees(theta[0, k, 0]):5.1f} deg: min {row.min():.1e}, "
              f"share below 1e-3 {np.mean(row < 1e-3) * 100:5.1f} %")
    return 0


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
