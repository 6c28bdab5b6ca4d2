"""What wall can the nHH render here? Z-width maps over the task workspace, and the safety layer's stiffness caps.

The device is reduced to its rendered directions (lateral x and y, axial, torsion) at every pose of a grid over
the task workspace (--grid: psi x theta x phi x T), on --workers Dask workers; with the friction of twin --seed
(the device the maps are for), the passivity limit of a sampled wall (B = 0, --delay cycles) at each --rates, and
the exact z-domain stability limit of the lateral contact held by no hand, a light and a firm grip at the first
rate (nhh_pin.analysis.zwidth.maps). Writes to --out the figures (slice phi = 0, mid-stroke) and a CSV of every
pose. The safety layer's StiffnessCap evaluates the same condition at the handle's pose.
--quick: a coarse grid (8 x 3 x 1 x 1), under a minute.
"""

from __future__ import annotations

import argparse
import csv
import math
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .._progress import progress
from ..analysis.figures import plot_polar_maps
from ..analysis.multiobjective import DaskCluster
from ..analysis.zwidth.maps import MapGrid, ZWidthMap, zwidth_map
from ..analysis.zwidth.one_dof import Grip
from ..analysis.zwidth.reduction import DIRECTIONS
from ..hardware import TwinErrors
from ..model import Device
from ._common import load_design, make_parser, nonnegative_int, positive_float, positive_int, run_main, wrote

PROG = "nhh-zwidth-maps"
#: The threshold drawn on the translational maps [N/m]: the default stiffness of a VirtualWall.
WALL = 2000.0
QUICK_GRID = (8, 3, 1, 1)


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    parser.add_argument("--design", type=Path, default=None, help="design TOML (default: the paper's optimum)")
    parser.add_argument("--seed", type=nonnegative_int, default=0, help="twin seed of the friction")
    parser.add_argument("--rates", type=positive_float, nargs="+", default=[1000.0, 2000.0, 4000.0], help="[Hz]")
    parser.add_argument("--delay", type=nonnegative_int, default=1, help="cycles from the reading to the command")
    parser.add_argument("--grid", type=positive_int, nargs=4, default=[24, 6, 3, 3],
                        metavar=("N_PSI", "N_THETA", "N_PHI", "N_T"), help="poses per axis (odd phi and T counts "
                        "hold the figures' slice)")
    parser.add_argument("--quick", action="store_true", help=f"the grid {' x '.join(map(str, QUICK_GRID))}")
    parser.add_argument("--workers", type=nonnegative_int, default=2, help="Dask workers (0: here, serially)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--out", type=Path, default=Path("out/zwidth_maps"), help="output directory")
    return parser


def _slice(zmap: ZWidthMap) -> tuple[int, int]:
    """The grid indices of phi nearest 0 and T nearest mid-stroke."""
    g = zmap.grid
    return int(np.argmin(np.abs(g.phi))), int(np.argmin(np.abs(g.T - zmap.design.workspace.mid_stroke)))


#: the figures' panel titles of the rendered directions
PANEL_TITLES = {"lateral": "lateral x", "lateral_y": "lateral y"}


def _polar(zmap: ZWidthMap) -> tuple[np.ndarray, np.ndarray]:
    g = zmap.grid
    TH, PSI = np.meshgrid(g.theta, g.psi, indexing="ij")
    return PSI, TH


def _figures(out: Path, zmap: ZWidthMap, caps: dict[float, np.ndarray], trans: dict[float, np.ndarray],
             stab: dict[str, np.ndarray], rates: Sequence[float], delay: int, seed: int) -> list[Path]:
    a, b = _slice(zmap)
    g = zmap.grid
    where = f"slice phi = {math.degrees(g.phi[a]):.0f} deg, T = {g.T[b] * 1000:.0f} mm"
    PSI, TH = _polar(zmap)
    first = caps[rates[0]]
    title = {d: PANEL_TITLES.get(d, d.replace("_", " ")) for d in DIRECTIONS}
    written = [plot_polar_maps(
        PSI, TH, {title[d]: first[DIRECTIONS[d], a, b] for d in DIRECTIONS},
        ["K [N/m]"] * 3 + ["K [N m/rad]"], out / "zwidth_caps.png", log=True,
        levels={title[d]: [(WALL, f"{WALL:g} N/m")] for d in ("lateral", "lateral_y", "axial")},
        title=f"Passivity cap of a sampled wall per direction at {rates[0]:g} Hz, {delay} cycle(s) of delay, B = 0; "
              f"friction of twin seed {seed}; {where}")]
    written.append(plot_polar_maps(
        PSI, TH, {f"{r:g} Hz": trans[r][a, b] for r in rates}, "K [N/m]",
        out / "zwidth_translation_cap.png", log=True,
        levels={f"{r:g} Hz": [(WALL, f"{WALL:g} N/m")] for r in rates},
        title=f"Stiffness cap of a wall with any normal (the least damped direction), {delay} cycle(s) of delay, "
              f"B = 0; friction of twin seed {seed}; {where}"))
    written.append(plot_polar_maps(
        PSI, TH, {f"grip: {name}": v[a, b] for name, v in stab.items()}, "K [N/m]",
        out / "zwidth_stability_lateral.png", log=True, shared_scale=True,
        title=f"Stability limit of the lateral contact (linear, z-domain) held by each grip at {rates[0]:g} Hz, "
              f"{delay} cycle(s) of delay; {where}"))
    return written


def _csv(path: Path, zmap: ZWidthMap, caps: dict[float, np.ndarray], trans: dict[float, np.ndarray],
         friction: Any) -> Path:
    names = list(DIRECTIONS)
    b, c, least = zmap.viscous(friction), zmap.coulomb(friction), zmap.least_viscous(friction)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["psi_deg", "theta_deg", "phi_deg", "T_mm"] + [f"mass_{d}" for d in names]
                   + [f"viscous_{d}" for d in names] + [f"least_viscous_{d}" for d in names]
                   + [f"coulomb_{d}" for d in names]
                   + [f"cap_{d}_{r:g}Hz" for r in caps for d in names] + [f"cap_translation_{r:g}Hz" for r in caps])
        for (psi, theta, phi, T), idx in zip(zmap.grid.poses(), np.ndindex(zmap.grid.shape), strict=True):
            w.writerow([f"{math.degrees(psi):.2f}", f"{math.degrees(theta):.2f}", f"{math.degrees(phi):.2f}",
                        f"{T * 1000:.1f}"] + [f"{zmap.mass[(i, *idx)]:.5g}" for i in range(4)]
                       + [f"{b[(i, *idx)]:.5g}" for i in range(4)] + [f"{least[(i, *idx)]:.5g}" for i in range(4)]
                       + [f"{c[(i, *idx)]:.5g}" for i in range(4)]
                       + [f"{v[(i, *idx)]:.5g}" for v in caps.values() for i in range(4)]
                       + [f"{v[idx]:.5g}" for v in trans.values()])
    return path


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)
    device = Device(load_design(args.design))
    grid = MapGrid.over(device, *(QUICK_GRID if args.quick else args.grid))
    draw = TwinErrors().draw(device, seed=args.seed)
    args.out.mkdir(parents=True, exist_ok=True)
    show = not args.no_progress
    n = int(np.prod(grid.shape))
    start = time.perf_counter()
    with DaskCluster(args.workers) as client:
        def bar(tasks: Iterable[Any], label: str = f"reductions ({n} poses)") -> Iterable[Any]:
            return progress(tasks, show, label, grid.phi.size * grid.T.size)

        zmap = zwidth_map(device, grid, client, bar)
        reduced = time.perf_counter()
        grips = Grip.range()
        stab = {name: zmap.stability_limits(draw, args.rates[0], grip, "lateral", args.delay, client)
                for name, grip in progress(list(grips.items()), show, "stability maps", len(grips))}
    seconds = time.perf_counter() - start
    caps = {r: zmap.passivity_caps(draw, r, args.delay) for r in args.rates}
    trans = {r: zmap.translation_caps(draw, r, args.delay) for r in args.rates}
    written = _figures(args.out, zmap, caps, trans, stab, args.rates, args.delay, args.seed)
    written.append(_csv(args.out / "zwidth_maps.csv", zmap, caps, trans, draw))
    print(f"{n} poses ({' x '.join(map(str, grid.shape[::-1]))}: psi x theta x T x phi), {args.workers or 'no'} Dask "
          f"workers: reductions {reduced - start:.1f} s, stability maps {seconds - (reduced - start):.1f} s, "
          f"total {seconds:.1f} s")
    for r in args.rates:
        t = trans[r]
        print(f"{r:g} Hz, {args.delay} cycle(s) of delay: cap of a wall with any normal {t.min():.0f} / "
              f"{np.median(t):.0f} / {t.max():.0f} N/m (min / median / max over the poses), the {WALL:g} N/m wall "
              f"within it at {100 * np.mean(t >= WALL):.0f} % of them; torsion {caps[r][3].min():.3g} / "
              f"{np.median(caps[r][3]):.3g} N m/rad (min / median)")
    lateral = caps[args.rates[0]][DIRECTIONS["lateral"]]
    for name, v in stab.items():
        print(f"lateral stability with grip {name!r} at {args.rates[0]:g} Hz: {v.min():.0f} / {np.median(v):.0f} N/m "
              f"(min / median), at least {np.min(v / lateral):.3f} x the passivity cap")
    print(wrote(written))
    return 0


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)
