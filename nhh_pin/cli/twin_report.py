"""What the realistic twin changes: the CAD model's gravity compensation and force rendering on a plant that differs.

For each design (the paper's optimum, and the synthesis knee unless --no-knee) and each of --seeds twins
(hardware.TwinErrors' defaults: masses +-15 %, centres of mass +-5 mm, inertias +-20 %, torque constants
+-5 %, capstan and joint friction, encoder offsets, current noise and quantum, one cycle of delay), at
--poses random poses (the same for every seed), with the exact twin (the plant is the model) as control:

1. the released-handle drift after --duration under the CAD gravity compensation, the twin's Coulomb
   friction zero (stiction would hide the model's errors);
2. per motor, the holding-torque error of the CAD model (delivered minus needed, at the sensed pose);
3. the force read on a stiff fixture (holding the handle's position and self-rotation) for a 2 N request
   along x, y and z at the first --fixture-poses poses, with the twin's Coulomb friction zero and with its
   full friction.

Writes twin_report.json and twin_report.png; prints the figures the README quotes.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path

from ..analysis.twin_study import plot_twin_study, twin_study
from ._common import (
    add_design_pair_arguments,
    design_pair,
    make_parser,
    nonnegative_int,
    positive_float,
    positive_int,
    run_main,
    wrote,
)

PROG = "nhh-twin-report"


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    add_design_pair_arguments(parser)
    parser.add_argument("--seeds", type=positive_int, default=5, help="twins per design (seeds 0, 1, ...)")
    parser.add_argument("--poses", type=positive_int, default=20, help="random poses per twin")
    parser.add_argument("--fixture-poses", type=nonnegative_int, default=3, help="poses of the fixture test")
    parser.add_argument("--duration", type=positive_float, default=0.5, help="released-handle time [s]")
    parser.add_argument("--workers", type=positive_int, default=2, help="processes")
    parser.add_argument("--out", type=Path, default=Path("out/twin"), help="output folder")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    designs = design_pair(args, "paper design", "knee design")
    studies = [twin_study(d, name, range(args.seeds), args.poses, min(args.fixture_poses, args.poses), args.duration,
                          workers=args.workers, show_progress=True) for name, d in designs]
    report = [s.summary() for s in studies]
    for s in report:
        print(f"{s['design']}: {s['seeds']} twins x {s['poses']} poses, {s['failures']} failed runs")
        print(f"  released drift after {s['duration_s']:g} s (Coulomb zero): median {s['drift_mm_median']:.2f} mm, "
              f"90 % {s['drift_mm_p90']:.2f} mm, max {s['drift_mm_max']:.2f} mm; exact twin max "
              f"{s['drift_exact_mm_max']:.3f} mm")
        rms = ", ".join(f"{x:.2f}" for x in s["holding_error_rms_mNm"])  # type: ignore[attr-defined]
        mx = ", ".join(f"{x:.2f}" for x in s["holding_error_max_mNm"])  # type: ignore[attr-defined]
        rel = ", ".join(f"{x:.1f}" for x in s["holding_error_relative_rms_pct"])  # type: ignore[attr-defined]
        print(f"  holding-torque error per motor: RMS [{rms}] mN m, max [{mx}] mN m, RMS relative to the holding "
              f"torque [{rel}] %")
        print(f"  2 N into a fixture: exact twin error max {s['fixture_exact_error_N_max']:.4f} N; twin with Coulomb "
              f"zero error mean {s['fixture_viscous_error_N_mean']:.3f} N, max {s['fixture_viscous_error_N_max']:.3f} N "
              f"(torque up to {s['fixture_viscous_torque_mNm_max']:.1f} mN m); "
              f"full friction: {s['fixture_friction_along_N_mean']:.2f} N reaches the fixture on average "
              f"({s['fixture_friction_along_N_min']:.2f} to {s['fixture_friction_along_N_max']:.2f} N)")
    failures = [f for s in studies for f in s.failures]
    (args.out / "twin_report.json").write_text(json.dumps({"studies": report, "failures": failures}, indent=1))
    plot_twin_study(studies, args.out / "twin_report.png")
    print(wrote([args.out / "twin_report.json", args.out / "twin_report.png"]))
    return 0


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
