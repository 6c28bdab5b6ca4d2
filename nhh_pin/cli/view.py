"""Show the nHH in meshcat.

The device, its task cone and the section by the 3-RRR plane, a sweep of the workspace, frames and a wrench
arrow. Prints the viewer's URL; --export writes a self-contained static HTML page and exits (no display
needed); --screenshot renders it to PNG with headless Chromium. The meshcat server started here is stopped on
exit.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..analysis.dexterity import pose_dexterity
from ..model import Design, Device
from ..viz import Viewer, screenshot
from ._common import load_design, make_parser, run_main

PROG = "nhh-view"


def sweep(design: Design, n: int = 120) -> np.ndarray:
    """Task poses of a sweep of the workspace: two turns of azimuth, a tilt up and down."""
    t = np.linspace(0, 1, n)
    return np.stack([2 * np.pi * 2 * t, design.cone_half_angle * 0.9 * np.sin(np.pi * t),
                     np.radians(20) * np.sin(2 * np.pi * t), 0.5 * sum(design.stroke_range) + 0.04 * np.sin(4 * np.pi * t)],
                    axis=1)


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    parser.add_argument("--design", type=Path, help="design TOML file (SI units); default: the paper's optimum")
    parser.add_argument("--export", type=Path, help="write a static HTML page of the scene and exit")
    parser.add_argument("--screenshot", type=Path, help="with --export: also render the page to this PNG")
    parser.add_argument("--loops", type=int, default=3, help="workspace sweeps to play before exiting (interactive)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)
    design = load_design(args.design)
    dev = Device(design)
    with Viewer(dev) as viewer:
        print(f"meshcat viewer: {viewer.url}")
        viewer.draw_workspace()
        # rim points of the section coloured by the 3-RRR dexterity at phi = 0
        psi = np.linspace(0, 2 * np.pi, 72, endpoint=False)
        theta = np.full_like(psi, design.cone_half_angle)
        mu = pose_dexterity(design.geometry, psi, theta, np.zeros_like(psi)).mu_p
        s = np.stack([np.sin(psi) * np.sin(theta), -np.cos(psi) * np.sin(theta), np.cos(theta)], axis=1)
        viewer.draw_points(design.H / s[:, 2:3] * s + [0, 0, 0.004], mu)
        q = viewer.show_pose(math.radians(40), math.radians(18), math.radians(10), design.stroke_range[1])
        viewer.draw_wrench([4.0, 0.0, 0.0, 0.0, 0.0, 0.0], q)
        viewer.show_frames(("cor", "handle"))
        if args.export:
            viewer.export(args.export)
            print(f"wrote {args.export}")
            if args.screenshot:
                print(f"wrote {screenshot(args.export, args.screenshot)}")
            return 0
        for _ in range(args.loops):
            viewer.animate_poses(sweep(design), dt=0.03)
        time.sleep(1.0)
    return 0


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
