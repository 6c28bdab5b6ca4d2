"""The dynamic identification measured on realistic twins: per design and seed, how close, how honest, how predictive.

For each design (the paper's optimum, and the synthesis knee unless --no-knee) and each seed of --seeds
(hardware.TwinErrors' defaults drawn from the seed), identification.identification_run:

1. an excitation (five harmonics per joint at 0.2 Hz, two periods) optimised for the condition number of the
   dynamic base regressor within the workspace and the limits, and a held-out one (seed + 1000, one period);
2. both run under position control on the same twin, logged (encoders, commanded torques);
3. filtered (zero-phase Butterworth at 20 Hz, the same filter on the torques and the regressor), fitted by
   weighted least squares (intervals that carry the residual's correlation in time), combined with the stated
   prior (identification.ParameterPrior: the CAD's tolerances, the friction's order of magnitude; --no-prior: the
   least squares alone), and the physically consistent model (maximum a posteriori over consistent bodies);
4. compared with the twin's true base parameters (its own inertias and friction, by the same projection)
   and, on the held-out run, with the torques the true parameters predict from the same filtered data.

The twin's torque constants are given (the static payload experiment of nhh-identify identifies them).
--no-coulomb zeroes the twins' Coulomb friction (every other error kept): the pipeline where the regressor
describes the plant but for the noise, which the README compares with.
Prints the table the README quotes; writes identify_dynamic.json.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path

from ..hardware import TwinErrors
from ..identification.study import RunResult, identification_run
from ..model import Design, Device
from ._common import (
    add_design_pair_arguments,
    design_pair,
    in_parallel,
    make_parser,
    nonnegative_int,
    positive_int,
    run_main,
    wrote,
)

PROG = "nhh-identify-dynamic"


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    add_design_pair_arguments(parser)
    parser.add_argument("--seeds", type=positive_int, default=5, help="twins per design (seeds from --first-seed)")
    parser.add_argument("--first-seed", type=nonnegative_int, default=0, help="the first twin's seed")
    parser.add_argument("--no-prior", action="store_true", help="the least squares alone, no stated prior")
    parser.add_argument("--no-coulomb", action="store_true",
                        help="twins with their Coulomb friction zeroed (every other error kept): the pipeline where the "
                             "regressor describes the plant but for the noise")
    parser.add_argument("--workers", type=positive_int, default=2, help="processes")
    parser.add_argument("--out", type=Path, default=Path("out/identify_dynamic"), help="output folder")
    return parser


def _task(args: tuple[Design, int, bool, bool]) -> RunResult:
    design, seed, prior, no_coulomb = args
    errors = TwinErrors(motor_coulomb=(0.0, 0.0), passive_coulomb=(0.0, 0.0), slide_coulomb=(0.0, 0.0)) \
        if no_coulomb else TwinErrors()
    return identification_run(Device(design), seed, prior=prior, errors=errors)


def _row(name: str, r: RunResult) -> dict[str, object]:
    return {"design": name, "seed": r.seed, "least_squares_error": r.relative_error,
            "posterior_error": r.posterior_error, "consistent_error": r.consistent_error, "coverage": r.coverage,
            "normalised_squared_error": r.normalised_error,
            "held_out_rms_ratio": r.consistent_rms_ratio.tolist(), "least_squares_rms_ratio": r.rms_ratio.tolist(),
            "consistent": r.consistent, "cost_ratio": r.cost_ratio, "solver_converged": r.solver_converged,
            "simulated_s": r.simulated_time,
            "compute_s": r.compute_time}


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    designs = design_pair(args)
    tasks = [(name, (d, seed, not args.no_prior, args.no_coulomb)) for name, d in designs
             for seed in range(args.first_seed, args.first_seed + args.seeds)]
    results = in_parallel(_task, [t for _, t in tasks], args.workers, "twins", "run")
    rows = [_row(name, r) for (name, _), r in zip(tasks, results, strict=True)]
    print("| design | seed | LS error | posterior error | consistent model error | 95 % coverage | "
          "normalised sq. error | held-out RMS / truth's (theta1, theta2, theta3, T) | consistent | compute [s] |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for row in rows:
        ratio = ", ".join(f"{x:.2f}" for x in row["held_out_rms_ratio"])  # type: ignore[attr-defined]
        post = f"{row['posterior_error']:.2%}" if not args.no_prior else "(no prior)"
        print(f"| {row['design']} | {row['seed']} | {row['least_squares_error']:.1%} | {post} | "
              f"**{row['consistent_error']:.2%}** | {row['coverage']:.2f} | {row['normalised_squared_error']:.2f} | "
              f"{ratio} | {row['consistent']} | "
              f"{row['compute_s']:.0f} |")
    within = sum(1 for r in results if r.consistent_error <= 0.02)
    print(f"consistent model within 2 % of the true base parameters: {within} of {len(rows)}")
    stopped = sum(1 for r in results if not r.solver_converged)
    if stopped:
        print(f"the consistent fit's solver stopped at its evaluation budget in {stopped} of {len(rows)} runs "
              "(its tolerance not met; the README measures that a larger budget does not change the error)")
    path = args.out / "identify_dynamic.json"
    path.write_text(json.dumps({"prior": not args.no_prior, "coulomb": not args.no_coulomb, "runs": rows}, indent=1))
    print(wrote([path]))
    return 0


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
