"""Dask speed-up of the synthesis (issue 17), serial against a LocalCluster of 1 and of 2 workers:
(a) with ``--designs pareto.json``, the evaluation of that population (e.g. a Pareto set: designs
that pass the singularity scan and get every metric, the late-run workload) through pymoo's
``DaskParallelization``; (b) the same seeded NSGA-II run of a few generations (early-run workload:
mostly infeasible designs that stop at the cheap scan); prints wall times per design and checks
that the three settings give the same results."""

import argparse
import json
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from pymoo.parallelization.dask import DaskParallelization

from nhh_pin import Design
from nhh_pin.analysis.multiobjective import GuaranteeProblem, SynthesisSpec, local_cluster, run_nsga2


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--population", type=int, default=100)
    ap.add_argument("--generations", type=int, default=5)
    ap.add_argument("--phi-max", type=float, default=35.0, help="self-rotation range [deg]")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=2, help="runs of each setting (the machine is shared: ranges)")
    ap.add_argument("--designs", type=Path, default=None, help="pareto.json of scripts/synthesize.py: population (a)")
    args = ap.parse_args()
    spec = SynthesisSpec(base=replace(Design(), self_rotation_max=math.radians(args.phi_max)))
    if args.designs is not None:
        X = np.array(json.loads(args.designs.read_text())["X_m"])
        ref = {}
        for workers in (0, 1, 2):
            times = []
            cluster = client = None
            if workers:
                cluster, client = local_cluster(workers)
            try:
                kw = {} if client is None else {"elementwise_runner": DaskParallelization(client)}
                problem = GuaranteeProblem(spec, **kw)
                for _ in range(args.repeats):
                    t0 = time.perf_counter()
                    F = problem.evaluate(X, return_values_of=["F"])
                    times.append(time.perf_counter() - t0)
            finally:
                if client is not None:
                    client.close()
                    cluster.close()
            ref[workers] = (times, F)
            label = "serial" if workers == 0 else f"{workers} worker(s)"
            print(f"(a) {label:>12}: {len(X)} designs in {min(times):.2f}-{max(times):.2f} s "
                  f"({1e3 * min(times) / len(X):.1f}-{1e3 * max(times) / len(X):.1f} ms per design)", flush=True)
        t1, t2 = ref[1][0], ref[2][0]
        print(f"(a) speed-up 2 workers vs 1: {min(t1) / max(t2):.2f}-{max(t1) / min(t2):.2f}; vs serial: "
              f"{min(ref[0][0]) / max(t2):.2f}-{max(ref[0][0]) / min(t2):.2f}; same objectives: "
              f"{all(np.array_equal(ref[0][1], ref[w][1]) for w in (1, 2))}")
    results = {}
    for workers in (0, 1, 2):
        times, run = [], None
        for _ in range(args.repeats):
            cluster = client = None
            if workers:
                cluster, client = local_cluster(workers)
            try:
                t0 = time.perf_counter()
                run = run_nsga2(spec, args.population, args.generations, args.seed, client=client)
                times.append(time.perf_counter() - t0)
            finally:
                if client is not None:
                    client.close()
                    cluster.close()
        results[workers] = (times, run)
        label = "serial" if workers == 0 else f"{workers} worker(s)"
        print(f"(b) {label:>12}: {min(times):.1f}-{max(times):.1f} s for {run.n_eval} evaluations "
              f"({1e3 * min(times) / run.n_eval:.1f}-{1e3 * max(times) / run.n_eval:.1f} ms per design)", flush=True)
    t1, t2 = results[1][0], results[2][0]
    print(f"(b) speed-up 2 workers vs 1: {min(t1) / max(t2):.2f}-{max(t1) / min(t2):.2f} (best-to-best "
          f"{min(t1) / min(t2):.2f})")
    same = all(np.array_equal(results[0][1].F, results[w][1].F) for w in (1, 2))
    print(f"(b) same Pareto set serial / 1 / 2 workers: {same}")


if __name__ == "__main__":
    main()
