"""Calibrate the realistic twin's encoder offsets, IMU bias and mounting alignment (and the 3-RRR's geometry).

For each design (the paper's, and the synthesis knee unless --no-knee) and seed: readings at --poses static
poses (--mode fixture: held in a fixture; position: homed, driven there and held by a PositionLoop),
--samples readings averaged per pose, then the calibration without and with the geometry; the errors
against the twin's truth. --offset-counts and --alignment-deg set the twin's errors (the defaults are the
twin's: 2 counts, 0.5 deg; at 2 counts an estimate of zero is already within 0.05 deg, so larger errors
test more). A run that fails is printed and counted, not hidden. Writes --out (JSON) when given.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis.calibration_study import calibration_run
from ..errors import NhhError
from ._common import add_design_pair_arguments, design_pair, make_parser, nonnegative_float, positive_int, run_main

PROG = "nhh-calibrate"


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    add_design_pair_arguments(parser)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4], help="twin seeds")
    parser.add_argument("--poses", type=positive_int, default=48, help="static poses")
    parser.add_argument("--samples", type=positive_int, default=300, help="readings averaged per pose")
    parser.add_argument("--mode", choices=("fixture", "position"), default="fixture", help="how the poses are held")
    parser.add_argument("--offset-counts", type=nonnegative_float, default=2.0, help="the twin's encoder offsets [counts]")
    parser.add_argument("--alignment-deg", type=nonnegative_float, default=0.5, help="the IMU's mounting error [deg]")
    parser.add_argument("--out", type=Path, default=None, help="write the rows as JSON there")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)
    designs = design_pair(args)
    rows: list[dict[str, object]] = []
    for name, design in designs:
        for seed in args.seeds:
            try:
                r = calibration_run(design, name, seed, args.poses, args.samples, args.mode, args.offset_counts,
                                    math.radians(args.alignment_deg))
            except NhhError as exc:  # a run that fails is counted, not hidden
                rows.append({"design": name, "seed": seed, "error": f"{type(exc).__name__}: {exc}"})
                print(f"{name:5s} seed {seed}: FAILED ({type(exc).__name__}: {exc})", flush=True)
                continue
            rows.append(r)
            a, g = r["offsets_imu"], r["with_geometry"]
            assert isinstance(a, dict) and isinstance(g, dict)
            print(f"{name:5s} seed {seed}: offset errors {np.round(a['offset_error_deg'], 4)} deg "
                  f"(95 % +-{np.round(a['offset_half_width_deg'], 4)}), IMU bias error {a['imu_bias_error_deg']:.4f} deg, "
                  f"alignment error {a['imu_alignment_error_deg']:.4f} deg, fit {a['compute_time_s']:.2f} s | with the "
                  f"geometry: max offset error {g['max_offset_error_deg']:.4f} deg (readings {r['collect_time_s']:.1f} s)",
                  flush=True)
    for name, _ in designs:
        failed = sum("error" in r for r in rows if r["design"] == name)
        for key in ("offsets_imu", "with_geometry"):
            sel: list[dict[str, Any]] = [r[key] for r in rows if r["design"] == name and "error" not in r]  # type: ignore[misc]
            if not sel:
                print(f"{name} {key}: every run failed")
                continue
            worst = max(float(s["max_offset_error_deg"]) for s in sel)
            print(f"{name} {key}: worst offset error {worst:.4f} deg over {len(sel)} seeds; IMU bias error max "
                  f"{max(float(s['imu_bias_error_deg']) for s in sel):.4f} deg; alignment error max "
                  f"{max(float(s['imu_alignment_error_deg']) for s in sel):.4f} deg; inside 95 %: "
                  f"{sum(bool(s['inside_95']) for s in sel)}/{len(sel)}; failed runs: {failed}")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"args": {k: str(v) for k, v in vars(args).items()}, "rows": rows}, indent=1))
        print(f"wrote {args.out}")
    return 0


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)
