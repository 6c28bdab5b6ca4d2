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
from ._common import load_design, make_parser, positive_int, run_main, wrote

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
    parser.add_argument("--loops", type=positive_int, default=3,
                        help="workspace sweeps to play before exiting (interactive)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)
    design = load_design(args.design)
    dev = Device(design)
    psi0, theta0, phi0 = math.radians(40), math.radians(18), math.radians(10)
    lift = 0.004  # [m] rim points and section drawn this far above the 3-RRR plane (the platform disc lies in it)
    with Viewer(dev) as viewer:
        print(f"meshcat viewer: {viewer.url}")
        viewer.draw_workspace(section_lift=lift)
        # rim points of the section coloured by the 3-RRR dexterity at phi = 0
        psi = np.linspace(0, 2 * np.pi, 72, endpoint=False)
        theta = np.full_like(psi, design.cone_half_angle)
        mu = pose_dexterity(design.geometry, psi, theta, np.zeros_like(psi)).mu_p
        s = np.stack([np.sin(psi) * np.sin(theta), -np.cos(psi) * np.sin(theta), np.cos(theta)], axis=1)
        viewer.draw_points(design.H / s[:, 2:3] * s + [0, 0, lift], mu, size=0.008)
        q = viewer.show_pose(psi0, theta0, phi0, design.stroke_range[1])
        viewer.draw_wrench([4.0, 0.0, 0.0, 0.0, 0.0, 0.0], q)
        viewer.show_frames(("cor", "platform", "handle"), length=0.08)
        viewer.set_opacity("platform_link_0", 0.4)  # the section and its rim points show through the platform
        # the camera looks across the plane of the tilt (azimuth psi0 + 90 deg), from 40 deg above the horizon
        across = np.array([math.cos(psi0), math.sin(psi0)])
        target = np.array([0.0, 0.0, 0.19])
        elevation = math.radians(40)
        eye = target + 0.40 * np.array([*(math.cos(elevation) * across), math.sin(elevation)])
        viewer.set_camera(position=eye.tolist(), target=target.tolist())
        if args.export:
            written = [viewer.export(args.export)]
            if args.screenshot:  # the picture without meshcat's control panel
                page = viewer.export(args.screenshot.with_suffix(".html"), controls=False)
                written.append(screenshot(page, args.screenshot, size=(900, 760)))
                page.unlink()
            print(wrote(written))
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
