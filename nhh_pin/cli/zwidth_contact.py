"""The stability of a held contact on the full twin, bisected, against the exact z-domain of its linearisation.

For each design (the paper's optimum, and the synthesis knee unless --no-knee), each of --poses random poses (drawn
from --pose-seed as the maps' generalisation test draws them), each of --rates, --directions (the wall's normal:
lateral x, lateral y, axial, or a stop about the shaft) and --grips (a light or a firm hand, massless), the
realistic twin --seed (its Coulomb friction zeroed unless --coulomb; every other error kept) behind the haptic loop
as deployed holds the handle pressed into an undamped wall (nhh_pin.analysis.zwidth.twin_contact): held for
--settle s at half the limit, then started off its equilibrium at each stiffness of a bisection between --low and
--high times the limit of the same twin linearised there (the exact z-domain analysis of the sampled loop, the plant
as the twin integrates it in --substeps sub-steps), --bisect steps. A run is unstable when the handle left the wall
in its second half, when its deviation's envelope grew from the second quarter to the last and is still above
20 % of the start's, or when the loop left a cycle unrendered. Prints a table (the bracket, and the zero-order
hold's exact limit and the 1-DoF reduction's in the same units, and the reduction's over the exact limit) and writes
zwidth_contact.json (each boundary's runs, the settle first) and a figure.

With --coulomb the bracket is geometric (the friction holds a contact still well above the linear limit): the
default --low 1 --high 16.
"""

from __future__ import annotations

import argparse
import json
import math
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis.zwidth.twin_contact import DIRECTIONS, GRIPS, SETTLE, contact_boundary
from ..errors import InputError, NhhError
from ..hardware.twin_errors import TwinErrors
from ..model import Design, Device
from ._common import (
    add_design_pair_arguments,
    design_pair,
    in_parallel,
    make_parser,
    nonnegative_int,
    positive_float,
    positive_int,
    random_poses,
    run_main,
    wrote,
)

PROG = "nhh-zwidth-contact"


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    add_design_pair_arguments(parser)
    parser.add_argument("--poses", type=positive_int, default=2, help="random poses per design")
    parser.add_argument("--pose-seed", type=nonnegative_int, default=2028, help="the poses' random seed")
    parser.add_argument("--seed", type=nonnegative_int, default=11, help="the twin's seed")
    parser.add_argument("--rates", type=positive_float, nargs="+", default=[1000.0], help="the loop's rates [Hz]")
    parser.add_argument("--directions", nargs="+", choices=list(DIRECTIONS), default=list(DIRECTIONS),
                        help="the walls' normals (handle frame; torsion: a stop about the shaft)")
    parser.add_argument("--grips", nargs="+", choices=list(GRIPS), default=list(GRIPS), help="the hand's grips")
    parser.add_argument("--coulomb", action="store_true", help="keep the twin's Coulomb friction (see above)")
    parser.add_argument("--low", type=positive_float, default=None, help="the bracket's low end, times the limit "
                        "(default 0.8; 1 with --coulomb)")
    parser.add_argument("--high", type=positive_float, default=None, help="the bracket's high end, times the limit "
                        "(default 1.25; 16 with --coulomb)")
    parser.add_argument("--bisect", type=nonnegative_int, default=4, metavar="N", help="bisection steps (at most 20)")
    parser.add_argument("--substeps", type=positive_int, default=16, help="the twin's integration sub-steps per cycle")
    parser.add_argument("--settle", type=positive_float, default=SETTLE, help="[s] the contact held before the runs")
    parser.add_argument("--workers", type=positive_int, default=2, help="processes")
    parser.add_argument("--out", type=Path, default=Path("out/zwidth_contact"), help="output folder")
    return parser


def _task(job: tuple[str, Design, int, np.ndarray, float, str, str, bool, float, float, int, int, float, int]
          ) -> dict[str, Any]:
    name, design, index, q, rate, direction, grip, coulomb, low, high, steps, substeps, settle, seed = job
    row: dict[str, Any] = {"design": name, "pose": index, "rate_hz": rate, "direction": direction, "grip": grip,
                           "unit": "N m/rad" if direction == "torsion" else "N/m"}
    errors = TwinErrors() if coulomb else TwinErrors().without_coulomb()
    try:
        b = contact_boundary(Device(design), q, direction, grip, rate, seed, errors, low=low, high=high,
                             steps=steps, substeps=substeps, settle=settle, geometric=coulomb)
    except NhhError as exc:
        row["error"] = f"{type(exc).__name__}: {exc}"
        return row
    row.update(low=b.low, high=b.high, bracketed=b.bracketed, boundary=b.boundary if b.bracketed else None,
               theory=b.theory, exact=b.exact, one_dof=b.one_dof,
               runs=[{"factor": f, "settled": r.settled, "rendered": r.rendered, "growth": r.growth,
                      "envelope_per_deviation": r.envelope / r.deviation, "separated": r.separated, "peak": r.peak_force,
                      "cycles_not_rendered": sum(v for k, v in r.statuses.items() if k != "normal")}
                     for f, r in b.runs])
    return row


def _figure(path: Path, rows: list[dict[str, Any]], title: str, log: bool) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ok = [r for r in rows if "error" not in r]
    designs = list(dict.fromkeys(str(r["design"]) for r in ok))
    groups = list(dict.fromkeys((r["direction"], r["grip"]) for r in ok))
    rates = sorted({float(r["rate_hz"]) for r in ok})
    fig, axes = plt.subplots(1, max(1, len(designs)), figsize=(6.4 * max(1, len(designs)), 5.4), squeeze=False,
                             sharey=True)
    colours, markers = plt.get_cmap("tab10"), "os^D"
    for ax, design in zip(axes[0], designs, strict=True):
        mine = [r for r in ok if r["design"] == design]
        poses = sorted({int(r["pose"]) for r in mine})
        for j, (direction, grip) in enumerate(groups):
            for i, rate in enumerate(rates):
                sel = [r for r in mine if (r["direction"], r["grip"]) == (direction, grip) and r["rate_hz"] == rate]
                x = np.array([poses.index(int(r["pose"])) * (len(groups) + 1) + j + 0.15 * i for r in sel])
                lo, hi = np.array([r["low"] for r in sel]), np.array([r["high"] for r in sel])
                mid = np.sqrt(lo * hi)
                br = np.array([bool(r["bracketed"]) for r in sel], dtype=bool)
                ax.errorbar(x[br], mid[br], yerr=np.vstack([mid - lo, hi - mid])[:, br], fmt=markers[i % 4],
                            color=colours(j), ms=5, capsize=2,
                            label=f"{direction}, {grip}" + (f", {rate / 1000:g} kHz" if len(rates) > 1 else ""))
                below = np.array([len(r["runs"]) > 1 and not r["runs"][1]["settled"] for r in sel], dtype=bool)
                ax.plot(x[~br & below], lo[~br & below], "v", color=colours(j), ms=7, mfc="none")
                ax.plot(x[~br & ~below], hi[~br & ~below], "^", color=colours(j), ms=7, mfc="none")
                ax.plot(x, [r["exact"] for r in sel], "_", color="k", ms=9, mew=1.5,
                        label="zero-order hold, exact" if j == 0 and i == 0 and design == designs[0] else None)
                ax.plot(x, [r["one_dof"] for r in sel], "x", color="tab:red", ms=5,
                        label="1-DoF reduction" if j == 0 and i == 0 and design == designs[0] else None)
        ax.axhline(1.0, color="k", lw=0.8, ls=":")
        ax.set_xticks([p * (len(groups) + 1) + 0.5 * (len(groups) - 1) for p in range(len(poses))],
                      [f"pose {p}" for p in poses])
        if log:
            ax.set_yscale("log")
        ax.set_title(f"{design} design", fontsize=10)
        ax.grid(True, alpha=0.3, which="both")
    axes[0, 0].set_ylabel("stiffness / the linearised twin's limit [-]")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=8, frameon=False)
    fig.suptitle("\n".join(textwrap.wrap(title, 150 if len(designs) > 1 else 90)), fontsize=9)
    fig.subplots_adjust(left=0.06 if len(designs) > 1 else 0.1, right=0.99, top=0.8, bottom=0.24, wspace=0.05)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)
    if args.bisect > 20:
        raise InputError(f"--bisect: expected at most 20 steps, got {args.bisect}")
    low = (1.0 if args.coulomb else 0.8) if args.low is None else args.low
    high = (16.0 if args.coulomb else 1.25) if args.high is None else args.high
    if not low < high:
        raise InputError(f"--low, --high: expected low < high, got {low:g}, {high:g}")
    args.out.mkdir(parents=True, exist_ok=True)
    jobs = [(name, d, i, q, rate, direction, grip, args.coulomb, low, high, args.bisect, args.substeps, args.settle,
             args.seed)
            for name, d in design_pair(args) for i, q in enumerate(random_poses(Device(d), args.poses, args.pose_seed))
            for rate in dict.fromkeys(args.rates) for direction in args.directions for grip in args.grips]
    rows = in_parallel(_task, jobs, args.workers, "boundaries", "boundary")
    print("| design | pose | rate [Hz] | direction | grip | limit [N/m or N m/rad] | boundary / limit | "
          "exact ZOH / limit | 1-DoF / limit | 1-DoF / exact ZOH |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        head = f"| {r['design']} | {r['pose']} | {r['rate_hz']:g} | {r['direction']} | {r['grip']} |"
        if "error" in r:
            print(f"{head} {r['error']} | | | | |")
            continue
        where = f"{r['low']:.3f}-{r['high']:.3f}" if r["bracketed"] else f"not in {r['low']:g}-{r['high']:g}"
        print(f"{head} {r['theory']:.1f} | {where} | {r['exact']:.3f} | {r['one_dof']:.3f} | "
              f"{r['one_dof'] / r['exact']:.3f} |")
    mids = np.array([math.sqrt(r["low"] * r["high"]) for r in rows if r.get("bracketed")])
    if mids.size:
        print(f"{mids.size} of {len(rows)} bracketed: boundary / limit {mids.min():.3f}-{mids.max():.3f} "
              f"(median {np.median(mids):.3f})")
    stem = "zwidth_contact_coulomb" if args.coulomb else "zwidth_contact"
    path = args.out / f"{stem}.json"
    path.write_text(json.dumps({"seed": args.seed, "pose_seed": args.pose_seed, "substeps": args.substeps,
                                "coulomb": args.coulomb, "settle_s": args.settle, "steps": args.bisect,
                                "boundaries": rows}, indent=1))
    friction = "with its Coulomb friction" if args.coulomb else "Coulomb friction zeroed"
    title = (f"Stability of a held contact (an undamped wall) on the full twin (seed {args.seed}, {friction}, "
             f"{args.substeps} sub-steps), by bisection ({args.bisect} steps). Markers: the bracket's middle; "
             "open triangles: settled at the bracket's top (up) or unstable at its bottom (down); ticks: the "
             "zero-order hold's exact limit; crosses: the 1-DoF reduction's (the other directions held); dotted: the "
             f"limit of the twin linearised where the contact rests, as it integrates it ({args.substeps} sub-steps)")
    print(wrote([path, _figure(args.out / f"{stem}.png", rows, title, args.coulomb)]))
    return 0


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
