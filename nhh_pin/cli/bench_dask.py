"""Dask speed-up of the synthesis (issue 17): serial evaluation against a LocalCluster of 1 and of 2 workers.

(a) With --designs pareto.json (from nhh-synthesize): the evaluation of that population (e.g. a Pareto set:
designs that pass the singularity scan and get every metric, the late-run workload) through pymoo's
DaskParallelization; (b) the same seeded NSGA-II run of a few generations (the early-run workload: mostly
infeasible designs that stop at the cheap scan). Prints wall times per design (ranges over --repeats: the
machine may be shared), the speed-ups, Dask's overhead per task, and checks that every setting gives the
same results. A benchmark: it asserts nothing about time.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
from pymoo.parallelization.dask import DaskParallelization

from ..analysis.multiobjective import DaskCluster, GuaranteeProblem, SynthesisSpec, run_nsga2
from ..errors import InputError
from ..model import Design
from ._common import make_parser, positive_int, run_main

PROG = "nhh-bench-dask"
SETTINGS = (0, 1, 2)  # serial, 1 worker, 2 workers


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    p = make_parser(__doc__, PROG)
    p.add_argument("--population", type=positive_int, default=100)
    p.add_argument("--generations", type=positive_int, default=5, help="generations of the NSGA-II run (b)")
    p.add_argument("--phi-max", type=float, default=35.0, help="self-rotation range [deg]")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--repeats", type=positive_int, default=2, help="runs of each setting (the machine is shared)")
    p.add_argument("--designs", type=Path, default=None, help="pareto.json of nhh-synthesize: the population of (a)")
    p.add_argument("--skip-run", action="store_true", help="only (a): no NSGA-II run")
    return p


def _label(workers: int) -> str:
    return "serial" if workers == 0 else f"{workers} worker(s)"


def _speedups(times: dict[int, list[float]], n: int, what: str) -> None:
    t0, t1, t2 = (times[w] for w in SETTINGS)
    print(f"{what} speed-up 2 workers vs 1: best to best {min(t1) / min(t2):.2f} (range {min(t1) / max(t2):.2f}-"
          f"{max(t1) / min(t2):.2f}); 2 workers vs serial: best to best {min(t0) / min(t2):.2f}")
    print(f"{what} Dask overhead per task (1 worker less serial, best to best): "
          f"{1e3 * (min(t1) - min(t0)) / n:.1f} ms against {1e3 * min(t0) / n:.1f} ms of work per design")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)
    spec = SynthesisSpec(base=replace(Design(), self_rotation_max=math.radians(args.phi_max)))
    if args.designs is not None:
        try:
            X = np.array(json.loads(Path(args.designs).read_text())["X_m"], dtype=float)
        except (OSError, ValueError, KeyError) as exc:
            raise InputError(f"designs: expected a pareto.json of nhh-synthesize with X_m, got {args.designs}: {exc}"
                             ) from None
        if X.ndim != 2 or X.shape[1] != 5 or len(X) == 0:
            raise InputError(f"designs: expected X_m of shape (n, 5) [m], got {X.shape}")
        times: dict[int, list[float]] = {}
        values = {}
        for workers in SETTINGS:
            with DaskCluster(workers) as client:
                kw = {} if client is None else {"elementwise_runner": DaskParallelization(client)}
                problem = GuaranteeProblem(spec, **kw)
                times[workers] = []
                for _ in range(args.repeats):
                    t0 = time.perf_counter()
                    values[workers] = problem.evaluate(X, return_values_of=["F"])
                    times[workers].append(time.perf_counter() - t0)
            t = times[workers]
            print(f"(a) {_label(workers):>12}: {len(X)} designs in {min(t):.2f}-{max(t):.2f} s "
                  f"({1e3 * min(t) / len(X):.1f}-{1e3 * max(t) / len(X):.1f} ms per design)", flush=True)
        _speedups(times, len(X), "(a)")
        print(f"(a) same objectives in every setting: {all(np.array_equal(values[0], values[w]) for w in SETTINGS)}")
    if args.skip_run:
        return 0
    run_times: dict[int, list[float]] = {}
    runs = {}
    for workers in SETTINGS:
        run_times[workers] = []
        for _ in range(args.repeats):
            with DaskCluster(workers) as client:
                t0 = time.perf_counter()
                runs[workers] = run_nsga2(spec, args.population, args.generations, args.seed, client=client)
                run_times[workers].append(time.perf_counter() - t0)
        t, r = run_times[workers], runs[workers]
        print(f"(b) {_label(workers):>12}: {min(t):.1f}-{max(t):.1f} s for {r.n_eval} evaluations "
              f"({1e3 * min(t) / r.n_eval:.1f}-{1e3 * max(t) / r.n_eval:.1f} ms per design)", flush=True)
    _speedups(run_times, runs[0].n_eval, "(b)")
    same = all(np.array_equal(runs[0].F, runs[w].F) and np.array_equal(runs[0].X, runs[w].X) for w in SETTINGS)
    print(f"(b) same Pareto set serial / 1 / 2 workers: {same}")
    return 0


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
