"""Design synthesis with physical guarantees (issue 17).

NSGA-II on the worst-case guaranteed force, apparent mass and footprint over the whole task workspace
(cone, full stroke, |phi| <= --phi-max), the population evaluated through Dask; the knee design verified
on a 4x denser grid plus random poses and a local search; the Pareto set (CSV, JSON, figure), the knee as
TOML and URDF, the comparison table (paper L_op, dexterity GA optimum, knee; verified values) and the
knee's verified force against the motor rating. With --tradeoff: the best singularity margin (and, with
--force-tradeoff, force) a design can reach per self-rotation range, as a figure. With the issue's
|phi| <= 50 deg no design meets mu_P >= 0.05: the run says so and prints the least infeasible design.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis.candidate import Candidate
from ..analysis.figures import plot_pareto, plot_tradeoff
from ..analysis.multiobjective import BIG, DaskCluster, SynthesisSpec
from ..analysis.performance import WorkspaceGrid
from ..analysis.report import REFERENCE_DESIGNS, Column, comparison_table, synthesize_verified, write_pareto
from ..analysis.tradeoff import MarginPoint, best_force, best_margin, force_vs_rating
from ..analysis.verification import verify
from ..model import Design, write_urdf
from ._common import float_in, int_at_least, make_parser, nonnegative_int, positive_float, positive_int, run_main, wrote

PROG = "nhh-synthesize"


def _ints(n: int) -> Any:
    def parse(text: str) -> tuple[int, ...]:
        try:
            parts = tuple(int(v) for v in text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {n} comma-separated integers, got {text!r}") from None
        if len(parts) != n or min(parts) < 1:
            raise argparse.ArgumentTypeError(f"expected {n} comma-separated integers >= 1, got {text!r}")
        return parts
    return parse


def _floats(n: int | None) -> Any:
    def parse(text: str) -> tuple[float, ...]:
        try:
            parts = tuple(float(v) for v in text.split(",") if v.strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
        if (n is not None and len(parts) != n) or not all(math.isfinite(v) for v in parts):
            raise argparse.ArgumentTypeError(f"expected {n or 'some'} comma-separated finite numbers, got {text!r}")
        return parts
    return parse


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    p = make_parser(__doc__, PROG)
    p.add_argument("--population", type=int_at_least(2), default=100, help="NSGA-II population")
    p.add_argument("--max-generations", type=positive_int, default=200, help="cap; the run stops earlier on convergence")
    p.add_argument("--seed", type=nonnegative_int, default=1, help="seed of NSGA-II, the trade-off GAs and the random poses")
    p.add_argument("--phi-max", type=float_in(0.0, 180.0), default=50.0, help="self-rotation range |phi| <= this [deg]")
    p.add_argument("--min-platform", type=positive_float, default=40.0, help="minimum platform radius L3 [mm]")
    p.add_argument("--mu-min", type=float_in(0.0, 1.0), default=0.05, help="constraint: mu_P >= this everywhere [-]")
    p.add_argument("--max-gravity", type=positive_float, default=50.0, help="constraint: gravity load <= this [%% rating]")
    p.add_argument("--lower", type=_floats(5), default="10,10,20,100,100",
                   help="lower bounds of L1,L2,L3,a,H [mm] (Table 1, rows corrected)")
    p.add_argument("--upper", type=_floats(5), default="100,100,70,300,250",
                   help="upper bounds of L1,L2,L3,a,H [mm]")
    p.add_argument("--grid", type=_ints(4), default="36,2,5,2",
                   help="optimisation grid n_psi,n_theta,n_phi,n_T (dynamic metrics)")
    p.add_argument("--dense-grid", type=_ints(4), default="144,9,17,5",
                   help="verification grid of the dynamic metrics (must contain the optimisation grid's nodes)")
    p.add_argument("--mu-grid", type=_ints(3), default="36,7,17", help="singularity scan n_psi,n_theta,n_phi")
    p.add_argument("--gap", type=positive_float, default=5.0, help="refine the grid until the knee's gap is below this [%%]")
    p.add_argument("--max-refinements", type=nonnegative_int, default=1, help="at most this many refined re-runs")
    p.add_argument("--n-random", type=nonnegative_int, default=10_000, help="random poses of the verification")
    p.add_argument("--workers", type=nonnegative_int, default=2, help="Dask LocalCluster workers (0: serial evaluation)")
    p.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler (instead of a LocalCluster)")
    p.add_argument("--dask-batches", type=nonnegative_int, default=8,
                   help="Dask tasks per population (0: one task per design, pymoo's DaskParallelization; a task "
                        "costs a few ms, a rejected design about 3 ms)")
    p.add_argument("--ratings", type=_floats(None), default="0.8,1.6,2.4,3.2",
                   help="motor ratings [N m] of the knee's force-vs-rating study (empty: skip)")
    p.add_argument("--tradeoff", type=_floats(None), default="",
                   help="self-rotation ranges [deg] of the mu_P trade-off study, e.g. 20,30,40,50")
    p.add_argument("--force-tradeoff", type=_floats(None), default="",
                   help="self-rotation ranges [deg] of the guaranteed-force trade-off study (GA under the constraints)")
    p.add_argument("--tradeoff-only", action="store_true", help="run the trade-off study only (no synthesis)")
    p.add_argument("--out", type=Path, default=Path("out/synthesize"), help="output folder")
    return p


def _trade_rows(points: list[MarginPoint], what: str, unit: str) -> list[str]:
    return [f"  |phi| <= {math.degrees(p.phi_max):4.0f} deg: best worst-case {what} {p.value:.4g}{unit} at L = "
            f"{np.round(1000 * p.x, 1).tolist()} mm{'' if p.feasible else ' (no feasible design found)'}" for p in points]


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)
    try:  # SIGTERM closes the Dask cluster too (a KeyboardInterrupt unwinds the with-blocks)
        signal.signal(signal.SIGTERM, signal.default_int_handler)
    except ValueError:  # not the main thread
        pass
    args.out.mkdir(parents=True, exist_ok=True)
    base = replace(Design(), self_rotation_max=math.radians(args.phi_max)) if args.phi_max != 50.0 else Design()
    (n_psi, n_theta, n_phi), (m_psi, m_theta, m_phi) = args.grid[:3], args.mu_grid
    spec = SynthesisSpec(grid=WorkspaceGrid(n_psi, n_theta, n_phi, args.grid[3]),
                         mu_grid=WorkspaceGrid(m_psi, m_theta, m_phi, 2), dense_grid=WorkspaceGrid(*args.dense_grid),
                         min_platform_radius=args.min_platform / 1000, mu_p_min=args.mu_min,
                         max_gravity_load=args.max_gravity / 100, base=base, lower_mm=args.lower, upper_mm=args.upper)
    workspace = (f"cone {math.degrees(base.cone_half_angle):.0f} deg x full stroke {1000 * base.stroke:.0f} mm x "
                 f"|phi| <= {args.phi_max:g} deg")
    summary: dict[str, Any] = {"phi_max_deg": args.phi_max, "min_platform_mm": args.min_platform, "mu_min": args.mu_min,
                               "max_gravity_percent": args.max_gravity, "workspace": workspace}
    written = [args.out / "summary.json"]
    margin: list[MarginPoint] = []
    forces: list[MarginPoint] = []
    if args.tradeoff:
        t0 = time.perf_counter()
        margin = best_margin(spec, [math.radians(v) for v in args.tradeoff], seed=args.seed, show_progress=True)
        if args.force_tradeoff:
            forces = best_force(spec, [math.radians(v) for v in args.force_tradeoff], seed=args.seed,
                                show_progress=True)
        print(f"trade-off ({time.perf_counter() - t0:.0f} s), best worst case found per self-rotation range "
              "(a GA: a lower bound of the optimum)")
        print("\n".join(_trade_rows(margin, "mu_P", "") + _trade_rows(forces, "force", " N")))
        summary["tradeoff"] = [{"phi_max_deg": math.degrees(p.phi_max), "mu_p": p.value, "L_mm": (1000 * p.x).tolist(),
                                "feasible": p.feasible} for p in margin]
        summary["force_tradeoff"] = [{"phi_max_deg": math.degrees(p.phi_max), "force": p.value,
                                      "L_mm": (1000 * p.x).tolist(), "feasible": p.feasible} for p in forces]
    trade_title = (f"What the self-rotation range and the motors cost (cone {math.degrees(base.cone_half_angle):.0f} "
                   f"deg, full stroke, Table 1 bounds, L3 >= {args.min_platform:g} mm)")
    if args.tradeoff_only:
        if margin:
            written.append(plot_tradeoff(margin, args.out / "tradeoff.png", trade_title, force=forces,
                                         mu_min=args.mu_min))
        (args.out / "summary.json").write_text(json.dumps(summary, indent=1))
        print(wrote(written))
        return 0

    load0 = os.getloadavg()[0]
    with DaskCluster(args.workers, scheduler=args.scheduler) as client:
        t0 = time.perf_counter()
        res = synthesize_verified(spec, args.population, args.max_generations, args.seed, client=client, progress=True,
                                  gap_tol=args.gap / 100, max_refinements=args.max_refinements, n_random=args.n_random,
                                  batches=args.dask_batches)
        total = time.perf_counter() - t0
    load1 = os.getloadavg()[0]
    run = res.run
    per_design = run.seconds / max(run.n_eval, 1)
    mu_grid = res.spec.mu_grid
    n_scan = 0 if mu_grid is None else mu_grid.size // mu_grid.n_T
    workers = "scheduler " + args.scheduler if args.scheduler else f"{args.workers or 'serial, 1'} worker(s)"
    if args.workers or args.scheduler:
        workers += f", {args.dask_batches or run.population} Dask tasks per population"
    print(f"NSGA-II: population {args.population}, {run.n_gen} generations ({run.termination}), {run.n_eval} "
          f"evaluations in {run.seconds:.1f} s = {1e3 * per_design:.1f} ms per design (wall, {workers}), "
          f"grid {res.spec.grid.label()} ({res.spec.grid.size} poses) + singularity scan "
          f"{'none' if mu_grid is None else mu_grid.label()} ({n_scan} poses); machine load average "
          f"{load0:.1f} at the start, {load1:.1f} at the end ({os.cpu_count()} cores)")
    for label, gap, sec in res.attempts:
        verdict = f"knee's worst gap {100 * gap:.1f} %" if math.isfinite(gap) else "no feasible design to verify"
        print(f"  attempt on grid {label}: {sec:.0f} s, {verdict}")
    summary.update({"n_gen": run.n_gen, "n_eval": run.n_eval, "run_seconds": run.seconds, "total_seconds": total,
                    "termination": run.termination, "ms_per_design": 1e3 * per_design,
                    "poses_per_design": res.spec.grid.size + n_scan, "attempts": res.attempts,
                    "workers": args.workers, "dask_batches": args.dask_batches, "grid": res.spec.grid.label(),
                    "load_average": [load0, load1], "cpu_count": os.cpu_count()})
    if not run.feasible or res.knee_verification is None:
        x, F, G = run.least_infeasible
        scan_only = F[1] >= BIG  # the singularity scan failed: the dynamic metrics were not evaluated
        gravity = ("gravity not evaluated (the scan failed first)" if scan_only
                   else f"gravity load {100 * (G[1] + spec.max_gravity_load):.1f} % (constraint <= {args.max_gravity:g} %)")
        print(f"no feasible design over {workspace}: the least infeasible, L = {np.round(1000 * x, 1).tolist()} mm, "
              f"has worst-case mu_P {args.mu_min - G[0]:.4f} (constraint mu_P >= {args.mu_min:g}), {gravity}, reach "
              f"violation {G[2]:.3f} mm; see --tradeoff for what each self-rotation range allows")
        summary["least_infeasible"] = {"L_mm": (1000 * x).tolist(), "F": F.tolist(), "G": G.tolist()}
        if margin:
            written.append(plot_tradeoff(margin, args.out / "tradeoff.png", trade_title, force=forces,
                                         mu_min=args.mu_min))
        (args.out / "summary.json").write_text(json.dumps(summary, indent=1))
        print(wrote(written))
        return 0
    written += list(write_pareto(run, res.spec, args.out, res.knee))
    knee_x = run.X[res.knee]
    knee_design = Candidate.from_vector(knee_x, base).to_design()
    knee_design.save(args.out / "knee.toml")
    written += [args.out / "knee.toml", write_urdf(args.out / "knee.urdf", knee_design)]

    columns = {}
    for label, x in REFERENCE_DESIGNS.items():
        columns[label] = Column(x, verify(Candidate.from_vector(x, base), res.spec.grid, res.spec.mu_grid,
                                          n_random=args.n_random, seed=args.seed, dense=res.spec.dense_grid))
    columns["knee design"] = Column(knee_x, res.knee_verification)
    table = comparison_table(columns)
    print(f"\nworkspace: {workspace}; verified worst case (optimisation-grid claim in brackets)\n{table}")
    (args.out / "table.md").write_text(table + "\n")
    written.append(args.out / "table.md")
    gaps = ", ".join(f"{k} {100 * v:.1f} %" for k, v in res.knee_verification.gap.items())
    print(f"knee's gaps claimed vs verified: {gaps}")
    marks = {label: (c.verification.verified.force, c.verification.verified.apparent_mass,
                     f"mu_P min {c.verification.verified.mu_p:.2g}")
             for label, c in columns.items() if label != "knee design"}
    kv = res.knee_verification.verified
    written.append(plot_pareto(run.F, marks, args.out / "pareto.png", knee=res.knee,
                               knee_verified=(kv.force, kv.apparent_mass),
                               title=f"Pareto set ({len(run.X)} designs): worst cases over {workspace}\n"
                                     f"(optimisation grid {res.spec.grid.label()}; reference designs and knee "
                                     "verified)"))
    rating: list[tuple[float, float]] = []
    if args.ratings:
        rating = force_vs_rating(knee_design, args.ratings, res.spec.grid, res.spec.mu_grid,
                                 n_random=min(args.n_random, 2000), seed=args.seed, show_progress=True,
                                 dense=res.spec.dense_grid)
        print("knee's verified guaranteed force against the motor rating: "
              + ", ".join(f"{r:g} N m -> {f:.2f} N" for r, f in rating))
        summary["force_vs_rating"] = [{"rating_Nm": r, "force_N": f} for r, f in rating]
    if margin:
        written.append(plot_tradeoff(margin, args.out / "tradeoff.png", trade_title, force=forces, rating=rating,
                                     mu_min=args.mu_min, rated_torque=base.motor_nominal_torque,
                                     rating_label=f"knee design, |phi| <= {args.phi_max:g} deg (verified)",
                                     extra_force={f"NSGA-II knee, verified: {kv.force:.2f} N": (args.phi_max, kv.force)}))
    summary["knee"] = {"L_mm": (1000 * knee_x).tolist(), "verification": res.knee_verification.as_dict()}
    summary["references"] = {k: c.verification.as_dict() for k, c in columns.items()}
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    print(f"\n{wrote(written)} (total {total:.0f} s)")
    return 0


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
