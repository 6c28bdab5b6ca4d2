"""Dimensional synthesis of the nHH by a real-coded GA (paper §4).

Prints the best design and its objective, writes the result (JSON and design TOML), a convergence plot, the
URDF of the optimum, and a side-by-side evaluation against the paper's L_op = [80, 80, 70, 215, 125] mm.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..analysis.figures import plot_convergence
from ..analysis.synthesis import PAPER_OPTIMUM_MM, SynthesisProblem, design_from_vector, run_ga
from ..model import write_urdf
from ._common import (
    float_in,
    int_at_least,
    make_parser,
    nonnegative_float,
    nonnegative_int,
    positive_float,
    positive_int,
    run_main,
    wrote,
)

PROG = "nhh-optimize-design"


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    parser.add_argument("--population", type=int_at_least(2), default=50, help="individuals per generation")
    parser.add_argument("--generations", type=positive_int, default=300, help="generations of the GA")
    parser.add_argument("--seed", type=nonnegative_int, default=1, help="seed of the GA (the same seed, the same design)")
    parser.add_argument("--sigma", type=float_in(0.0, 1.0), default=0.7, help="weight of the parallel chain in M [-]")
    parser.add_argument("--delta", type=nonnegative_float, default=10.0, help="safety margin of Eq. 34 [mm]")
    parser.add_argument("--cone-angle", type=float_in(1.0, 60.0), default=26.0, help="task cone half-angle [deg]")
    parser.add_argument("--char-length", type=positive_float, default=None,
                        help="fixed characteristic length of mu_P [mm] (default: L3 of each design)")
    parser.add_argument("--workers", type=positive_int, default=1, help="processes for the population's evaluation")
    parser.add_argument("--out", type=Path, default=Path("out/synthesis"), help="output folder")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    problem = SynthesisProblem(sigma=args.sigma, delta=args.delta / 1000, cone_half_angle=math.radians(args.cone_angle),
                               char_length=None if args.char_length is None else args.char_length / 1000)
    res = run_ga(problem, args.population, args.generations, args.seed, args.workers, progress=True)
    paper = problem.evaluate(PAPER_OPTIMUM_MM / 1000)
    ev = res.evaluation
    L_mm = res.L * 1000
    print(f"GA: population {args.population}, {args.generations} generations, seed {args.seed}: "
          f"{res.evaluations} evaluations in {res.seconds:.1f} s")
    print(f"best design L = [L1, L2, L3, a, H] = {np.round(L_mm, 1).tolist()} mm, M = {ev.M:.4f}")
    print(f"\n{'':>22} | {'GA optimum':>12} | {'paper L_op':>12}")
    rows = [("L [mm]", np.round(L_mm, 1).tolist(), PAPER_OPTIMUM_MM.tolist()), ("M", ev.M, paper.M),
            ("mu_P bar", ev.mu_p_bar, paper.mu_p_bar), ("mu_S bar", ev.mu_s_bar, paper.mu_s_bar),
            ("min mu_P", ev.mu_p_min, paper.mu_p_min), ("unreachable share", ev.unreachable, paper.unreachable),
            ("W_E [mm^2]", ev.W_E * 1e6, paper.W_E * 1e6), ("feasible", ev.feasible, paper.feasible)]
    for name, a, b in rows:
        if isinstance(a, list) and isinstance(b, list):
            print(f"{name:>22} | {str([round(x) for x in a]):>12} | {str([round(x) for x in b]):>12}")
        elif isinstance(a, bool):
            print(f"{name:>22} | {str(a):>12} | {str(b):>12}")
        else:
            print(f"{name:>22} | {a:12.4f} | {b:12.4f}")
    plot_convergence(res.best, res.mean, args.out / "convergence.png",
                     title=f"GA convergence (feasible individuals): population {args.population}, seed {args.seed}, "
                           f"sigma {args.sigma:g}, delta {args.delta:g} mm, cone {args.cone_angle:g} deg",
                     reference=(paper.M, "the paper's L_op"))
    result = {"L_mm": L_mm.tolist(), "M": ev.M, "mu_p_bar": ev.mu_p_bar, "mu_s_bar": ev.mu_s_bar, "mu_p_min": ev.mu_p_min,
              "W_E_m2": ev.W_E, "feasible": ev.feasible, "seed": args.seed, "population": args.population,
              "generations": args.generations, "sigma": args.sigma, "delta_mm": args.delta, "cone_deg": args.cone_angle,
              "seconds": res.seconds, "evaluations": res.evaluations, "best_per_generation": res.best.tolist(),
              "paper": {"L_mm": PAPER_OPTIMUM_MM.tolist(), "M": paper.M, "mu_p_bar": paper.mu_p_bar,
                        "mu_p_min": paper.mu_p_min, "feasible": paper.feasible}}
    (args.out / "result.json").write_text(json.dumps(result, indent=2))
    design = design_from_vector(res.L)
    design.save(args.out / "optimum.toml")
    write_urdf(args.out / "optimum.urdf", design)
    print(f"\n{wrote([args.out / n for n in ('result.json', 'optimum.toml', 'optimum.urdf', 'convergence.png')])} "
          f"(the URDF's self-rotation range +-{math.degrees(design.self_rotation_max):.0f} deg)")
    return 0


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
