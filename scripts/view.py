"""Show the nHH in meshcat: the device, its task cone and the section by the 3-RRR plane, a sweep
of the workspace, frames and a wrench arrow. Prints the viewer's URL; --export writes a
self-contained static HTML page and exits (no display needed); --screenshot renders it to PNG
with headless Chromium. The meshcat server started here is stopped on exit."""

import argparse
import math
import time
from pathlib import Path

import numpy as np

import nhh_pin
from nhh_pin import Design
from nhh_pin.dexterity import pose_dexterity
from nhh_pin.viz import Viewer, screenshot


def sweep(design, n: int = 120):
    t = np.linspace(0, 1, n)
    return np.stack([2 * np.pi * 2 * t, design.cone_half_angle * 0.9 * np.sin(np.pi * t),
                     np.radians(20) * np.sin(2 * np.pi * t), 0.5 * sum(design.stroke_range) + 0.04 * np.sin(4 * np.pi * t)],
                    axis=1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--design", type=Path, help="design TOML file (SI units); default: the paper's optimum")
    parser.add_argument("--export", type=Path, help="write a static HTML page of the scene and exit")
    parser.add_argument("--screenshot", type=Path, help="with --export: also render the page to this PNG")
    parser.add_argument("--loops", type=int, default=3, help="workspace sweeps to play before exiting (interactive)")
    args = parser.parse_args()
    design = Design.load(args.design) if args.design else Design.paper()
    dev = nhh_pin.load(design)
    with Viewer(dev) as viewer:
        print(f"meshcat viewer: {viewer.url}")
        viewer.draw_workspace()
        # rim points of the section coloured by the 3-RRR dexterity at phi = 0
        psi = np.linspace(0, 2 * np.pi, 72, endpoint=False)
        theta = np.full_like(psi, design.cone_half_angle)
        mu = pose_dexterity(design, psi, theta, np.zeros_like(psi)).mu_p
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
            return
        for _ in range(args.loops):
            viewer.animate_poses(sweep(design), dt=0.03)
        time.sleep(1.0)


if __name__ == "__main__":
    main()
