"""Design synthesis with physical guarantees (issue 17): NSGA-II on the worst-case guaranteed force,
apparent mass and footprint, the population evaluated through Dask, the knee design verified on a
4x denser grid plus random poses, the Pareto set (CSV, JSON, figure), the knee as TOML and URDF,
and the comparison table (paper L_op, dexterity GA optimum, knee), verified values."""

import argparse
import json
import math
import signal
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from nhh_pin import Design
from nhh_pin.analysis.candidate import Candidate
from nhh_pin.analysis.multiobjective import SynthesisSpec, local_cluster
from nhh_pin.analysis.performance import WorkspaceGrid
from nhh_pin.analysis.plots import plot_margin_tradeoff, plot_pareto
from nhh_pin.analysis.report import REFERENCE_DESIGNS, Column, comparison_table, synthesize_verified, write_pareto
from nhh_pin.analysis.tradeoff import best_force, best_margin
from nhh_pin.analysis.verification import verify
from nhh_pin.urdf import write_urdf


def _grid(text: str, n: int) -> tuple:
    parts = [int(v) for v in text.split(",")]
    if len(parts) != n:
        raise argparse.ArgumentTypeError(f"expected {n} comma-separated integers, got {text!r}")
    return tuple(parts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--population", type=int, default=100)
    ap.add_argument("--max-generations", type=int, default=200, help="cap; the run stops earlier on convergence")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--phi-max", type=float, default=50.0, help="self-rotation range |phi| <= this [deg]")
    ap.add_argument("--min-platform", type=float, default=40.0, help="minimum platform radius L3 [mm]")
    ap.add_argument("--mu-min", type=float, default=0.05, help="constraint: mu_P >= this everywhere")
    ap.add_argument("--max-gravity", type=float, default=50.0, help="constraint: gravity load <= this [%% rating]")
    ap.add_argument("--lower", default="10,10,20,100,100", help="lower bounds of L1,L2,L3,a,H [mm] (Table 1, corrected)")
    ap.add_argument("--upper", default="100,100,70,300,250", help="upper bounds of L1,L2,L3,a,H [mm]")
    ap.add_argument("--grid", default="36,3,5,2", help="optimisation grid n_psi,n_theta,n_phi,n_T (dynamic metrics)")
    ap.add_argument("--mu-grid", default="36,7,17", help="singularity scan n_psi,n_theta,n_phi")
    ap.add_argument("--gap", type=float, default=5.0, help="refine the grid until the knee's gap is below this [%%]")
    ap.add_argument("--max-refinements", type=int, default=1)
    ap.add_argument("--n-random", type=int, default=10_000, help="random poses of the verification")
    ap.add_argument("--workers", type=int, default=2, help="Dask LocalCluster workers (0: serial evaluation)")
    ap.add_argument("--scheduler", default=None,
                    help="address of an existing Dask scheduler (instead of a LocalCluster)")
    ap.add_argument("--tradeoff", default="",
                    help="self-rotation ranges [deg] of the mu_P trade-off study, e.g. 20,30,40,50")
    ap.add_argument("--force-tradeoff", default="",
                    help="self-rotation ranges [deg] of the guaranteed-force trade-off study (GA under the constraints)")
    ap.add_argument("--tradeoff-only", action="store_true", help="run the trade-off study only (no synthesis)")
    ap.add_argument("--out", type=Path, default=Path("out/synthesize"), help="output folder")
    args = ap.parse_args()
    signal.signal(signal.SIGTERM, signal.default_int_handler)  # SIGTERM closes the Dask cluster too
    args.out.mkdir(parents=True, exist_ok=True)
    base = replace(Design(), self_rotation_max=math.radians(args.phi_max)) if args.phi_max != 50.0 else Design()
    g = _grid(args.grid, 4)
    mg = _grid(args.mu_grid, 3)
    spec = SynthesisSpec(grid=WorkspaceGrid(*g), mu_grid=WorkspaceGrid(*mg, 2),
                         min_platform_radius=args.min_platform / 1000, mu_p_min=args.mu_min,
                         max_gravity_load=args.max_gravity / 100, base=base,
                         lower_mm=tuple(float(v) for v in args.lower.split(",")),
                         upper_mm=tuple(float(v) for v in args.upper.split(",")))
    summary = {"phi_max_deg": args.phi_max, "min_platform_mm": args.min_platform, "mu_min": args.mu_min,
               "max_gravity_percent": args.max_gravity}

    if args.tradeoff:
        phis = [math.radians(float(v)) for v in args.tradeoff.split(",")]
        t0 = time.perf_counter()
        pts = best_margin(spec, phis, seed=args.seed)
        fpts = None
        if args.force_tradeoff:
            fpts = best_force(spec, [math.radians(float(v)) for v in args.force_tradeoff.split(",")], seed=args.seed)
            for p in fpts:
                print(f"  |phi| <= {math.degrees(p.phi_max):4.0f} deg: best worst-case force {p.mu_p:.2f} N at L = "
                      f"{np.round(1000 * p.x, 1).tolist()} mm{'' if p.feasible else ' (no feasible design found)'}")
            summary["force_tradeoff"] = [{"phi_max_deg": math.degrees(p.phi_max), "force": p.mu_p,
                                          "L_mm": (1000 * p.x).tolist(), "feasible": p.feasible} for p in fpts]
        print(f"mu_P trade-off ({time.perf_counter() - t0:.0f} s): best worst-case mu_P found per self-rotation range")
        for p in pts:
            print(f"  |phi| <= {math.degrees(p.phi_max):4.0f} deg: mu_P = {p.mu_p:.4f}  at L = "
                  f"{np.round(1000 * p.x, 1).tolist()} mm{'' if p.feasible else ' (no design reaches the workspace)'}")
        plot_margin_tradeoff(pts, args.out / "mu_tradeoff.png", args.mu_min, 0.1, force_points=fpts,
                             title=f"What the self-rotation range costs (cone 26 deg, full stroke, Table 1 bounds, "
                                   f"L3 >= {args.min_platform:g} mm)")
        summary["tradeoff"] = [{"phi_max_deg": math.degrees(p.phi_max), "mu_p": p.mu_p, "L_mm": (1000 * p.x).tolist()}
                               for p in pts]
        if args.tradeoff_only:
            (args.out / "tradeoff.json").write_text(json.dumps(summary, indent=1))
            return

    cluster = client = None
    if args.scheduler:
        from dask.distributed import Client

        client = Client(args.scheduler)
    elif args.workers > 0:
        cluster, client = local_cluster(args.workers)
    try:
        t0 = time.perf_counter()
        res = synthesize_verified(spec, args.population, args.max_generations, args.seed, client=client, progress=True,
                                  gap_tol=args.gap / 100, max_refinements=args.max_refinements, n_random=args.n_random)
        total = time.perf_counter() - t0
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    run = res.run
    per_design = run.seconds / max(run.n_eval, 1)
    n_pose = res.spec.grid.size + res.spec.mu_grid.size // res.spec.mu_grid.n_T
    print(f"NSGA-II: population {args.population}, {run.n_gen} generations ({run.termination}), {run.n_eval} "
          f"evaluations in {run.seconds:.1f} s = {1e3 * per_design:.1f} ms per design (wall, {args.workers or 1} "
          f"worker(s)), grid {res.spec.grid.label()} + singularity scan {res.spec.mu_grid.label()}")
    for label, gap, sec in res.attempts:
        print(f"  attempt on grid {label}: {sec:.0f} s, knee's worst gap {100 * gap:.1f} %")
    summary.update({"n_gen": run.n_gen, "n_eval": run.n_eval, "run_seconds": run.seconds, "total_seconds": total,
                    "termination": run.termination, "ms_per_design": 1e3 * per_design, "poses_per_design": n_pose,
                    "attempts": res.attempts, "workers": args.workers, "grid": res.spec.grid.label()})
    if not run.feasible:
        x, F, G = run.least_infeasible
        print(f"no feasible design: least infeasible L = {np.round(1000 * x, 1).tolist()} mm, force {-F[0]:.2f} N, "
              f"mu_P margin {-G[0]:+.4f}, gravity margin {-G[1]:+.3f}, reach violation {G[2]:.3f} mm")
        summary["least_infeasible"] = {"L_mm": (1000 * x).tolist(), "F": F.tolist(), "G": G.tolist()}
        (args.out / "summary.json").write_text(json.dumps(summary, indent=1))
        return
    write_pareto(run, res.spec, args.out, res.knee)
    knee_x = run.X[res.knee]
    knee_design = Candidate.from_vector(knee_x, base).to_design()
    knee_design.save(args.out / "knee.toml")
    write_urdf(args.out / "knee.urdf", knee_design)

    columns = {}
    for label, x in REFERENCE_DESIGNS.items():
        columns[label] = Column(x, verify(Candidate.from_vector(x, base), res.spec.grid, res.spec.mu_grid,
                                          n_random=args.n_random, seed=args.seed))
    columns["knee design"] = Column(knee_x, res.knee_verification)
    table = comparison_table(columns)
    print(f"\nworkspace: cone 26 deg, full stroke, |phi| <= {args.phi_max:g} deg; verified worst case "
          f"(optimisation-grid claim in brackets)\n{table}")
    (args.out / "table.md").write_text(table + "\n")
    marks = {label: (c.verification.verified.force, c.verification.verified.apparent_mass,
                     f"mu_P min {c.verification.verified.mu_p:.2g}")
             for label, c in columns.items() if label != "knee design"}
    kv = res.knee_verification.verified
    plot_pareto(run.F, marks, args.out / "pareto.png", knee=res.knee, knee_verified=(kv.force, kv.apparent_mass),
                title=f"Pareto set ({len(run.X)} designs), worst cases over cone 26 deg x full stroke x |phi| <= "
                      f"{args.phi_max:g} deg\n(grid {res.spec.grid.label()}; reference designs verified)")
    summary["knee"] = {"L_mm": (1000 * knee_x).tolist(), "verification": res.knee_verification.as_dict()}
    summary["references"] = {k: c.verification.as_dict() for k, c in columns.items()}
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    print(f"\nwrote {args.out}/pareto.csv, pareto.json, pareto.png, knee.toml, knee.urdf, table.md, summary.json "
          f"(total {total:.0f} s)")


if __name__ == "__main__":
    main()
