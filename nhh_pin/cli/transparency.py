"""How little of itself does the nHH let the hand feel? Transparency in free space on the realistic twin.

For each design (the paper's and the synthesis knee unless --no-knee), the twin --seed is identified (the static
identification with a payload: gravity and torque constants; the dynamic identification: friction), then a firm hand
drags the handle at each --speeds along a lateral arc (handle x, then y) and along the shaft, under seven
compensations: the motors off, the CAD gravity, the identified gravity, plus 0.8 and 1.0 of the identified friction,
plus all of it and half the model's inertia, plus the twin's own friction (a reference). Reports the RMS force felt at
constant speed, the force opposing the motion and the apparent mass felt (nhh_pin.analysis.transparency). Writes to
--out a JSON of every pass, the figure of the force felt against the speed, and the force traces of the knee's lateral
pass at the slowest speed.
--quick: the knee only, one speed (0.1 m/s).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .._progress import progress
from ..analysis.identification_check import study_designs
from ..analysis.transparency import (
    STUDY_TILT,
    transparency_study,
)
from ._common import make_parser, nonnegative_int, positive_float, run_main, wrote

PROG = "nhh-transparency"
#: The issue's goal: the RMS force [N] felt at 0.1 m/s with compensation, on the knee design.
GOAL = 0.1


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    parser.add_argument("--seed", type=nonnegative_int, default=0, help="twin seed")
    parser.add_argument("--speeds", type=positive_float, nargs="+", default=[0.1, 0.2, 0.3], help="[m/s]")
    parser.add_argument("--no-knee", action="store_true", help="the paper's design only")
    parser.add_argument("--quick", action="store_true", help="the knee only, at 0.1 m/s")
    parser.add_argument("--workers", type=nonnegative_int, default=2, help="worker processes (0: here)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--out", type=Path, default=Path("out/transparency"), help="output directory")
    return parser


def _pyplot() -> Any:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _figure(path: Path, rows: list[dict[str, Any]], seed: int) -> Path:
    plt = _pyplot()
    designs = list(dict.fromkeys(r["design"] for r in rows))
    directions = list(dict.fromkeys(r["direction"] for r in rows))
    comps = list(dict.fromkeys(r["compensation"] for r in rows))
    fig, axes = plt.subplots(len(designs), len(directions), figsize=(4.6 * len(directions), 3.6 * len(designs) + 1.2),
                             squeeze=False, sharey=True)
    colours = plt.get_cmap("tab10")
    for i, design in enumerate(designs):
        for j, direction in enumerate(directions):
            ax = axes[i, j]
            for k, c in enumerate(comps):
                sel = [r for r in rows if r["design"] == design and r["direction"] == direction
                       and r["compensation"] == c and "rms_force" in r]
                if sel:
                    ax.plot([r["speed"] for r in sel], [r["rms_force"] for r in sel], marker="o", color=colours(k),
                            label=c, lw=1.4, ms=4, ls="--" if "reference" in c else "-")
            ax.axhline(GOAL, color="k", lw=0.8, ls=":")
            ax.set_yscale("log")
            ax.set_title(f"{design} design, {direction}", fontsize=10)
            ax.set_xlabel("hand speed [m/s]")
            if j == 0:
                ax.set_ylabel("RMS force felt [N]")
            ax.grid(True, which="both", alpha=0.3)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=8, frameon=False)
    fig.suptitle(f"Force felt moving the handle in free space (realistic twin seed {seed}; pass centred at tilt "
                 f"{math.degrees(STUDY_TILT):.1f} deg, mid-stroke; 1 kHz loop); dotted: the goal, {GOAL} N",
                 fontsize=10)
    fig.tight_layout(rect=(0, 0.1, 1, 0.95))
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def _traces(path: Path, rows: list[dict[str, Any]], name: str, seed: int, speed: float) -> Path:
    """The hand's force along the motion in the study's own passes (``trace`` of its rows) of design ``name``."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2), sharey=False)
    colours = plt.get_cmap("tab10")
    for ax, direction in zip(axes, ("lateral x", "axial"), strict=True):
        mine = [r for r in rows if r["design"] == name and r["direction"] == direction and "trace" in r]
        for k, r in enumerate(mine):  # the compensations in the study's order (the force figure's colours)
            t, along = np.asarray(r["trace"]["t"]), np.asarray(r["trace"]["along"])
            keep = t >= -0.1
            ax.plot(t[keep], along[keep], color=colours(k), lw=1.0, label=r["compensation"],
                    ls="--" if "reference" in r["compensation"] else "-")
        if mine:
            ax.axvspan(*mine[-1]["trace"]["window"], color="0.9", zorder=-1)
        ax.set_title(f"{name} design, {direction}, {speed:g} m/s (grey: the RMS window)", fontsize=10)
        ax.set_xlabel("time from the start of the motion [s]")
        ax.set_ylabel("hand's force along the motion [N]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"Force the hand applies to drag the handle (realistic twin seed {seed})", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)
    designs = study_designs()
    if args.quick:
        designs, args.speeds = {"knee": designs["knee"]}, [0.1]
    elif args.no_knee:
        designs = {"paper": designs["paper"]}
    args.out.mkdir(parents=True, exist_ok=True)
    show = not args.no_progress

    def bar(items: Iterable[Any], label: str, n: int) -> Iterable[Any]:
        return progress(items, show, label, n)

    start = time.perf_counter()
    models, rows = transparency_study(designs, args.seed, args.speeds, args.workers, progress=bar, traces=True)
    seconds = time.perf_counter() - start
    written = [_figure(args.out / "transparency_force.png", rows, args.seed)]
    focus = "knee" if "knee" in designs else next(iter(designs))
    written.append(_traces(args.out / "transparency_traces.png", rows, focus, args.seed, min(args.speeds)))
    for r in rows:
        r.pop("trace", None)
    with open(args.out / "transparency.json", "w") as f:
        json.dump({"seed": args.seed, "speeds": args.speeds, "seconds": round(seconds, 1), "rows": rows}, f, indent=1)
    written.append(args.out / "transparency.json")
    print(f"{len(rows)} passes on {len(designs)} design(s), identification included: {seconds:.1f} s")
    for r in rows:
        if "error" in r:
            print(f"  {r['design']}, {r['direction']}, {r['compensation']}, {r['speed']} m/s: {r['error']}")
            continue
        if r["speed"] == min(args.speeds):
            print(f"  {r['design']:5s} {r['direction']:9s} {r['compensation']:40s} {r['speed']:.2f} m/s: RMS "
                  f"{r['rms_force']:.3f} N, opposing {r['resistance']:+.3f} N, mass {r['apparent_mass']:.3f} kg "
                  f"(model {r['felt_mass']:.3f})")
    best = [r for r in rows if r["design"] == focus and r["compensation"] == "+ identified friction"
            and r["speed"] == min(args.speeds) and "rms_force" in r]
    if best:
        print(f"goal (<= {GOAL} N RMS at {min(args.speeds):g} m/s, {focus}, identified compensation): "
              + ", ".join(f"{r['direction']} {r['rms_force']:.3f} N {'met' if r['rms_force'] <= GOAL else 'NOT met'}"
                          for r in best))
    print(wrote(written))
    return 0


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)
