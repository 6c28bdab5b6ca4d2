"""Dask speed-up of the synthesis (issue 17): the same seeded NSGA-II run (population x a few
generations) evaluated serially, on a LocalCluster of 1 worker and of 2 workers; prints the wall
time per generation and per design of each and checks that the three give the same Pareto set."""

import argparse
import math
import time
from dataclasses import replace

import numpy as np

from nhh_pin import Design
from nhh_pin.analysis.multiobjective import SynthesisSpec, local_cluster, run_nsga2


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--population", type=int, default=100)
    ap.add_argument("--generations", type=int, default=5)
    ap.add_argument("--phi-max", type=float, default=35.0, help="self-rotation range [deg]")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=2, help="runs of each setting (the machine is shared: ranges)")
    args = ap.parse_args()
    spec = SynthesisSpec(base=replace(Design(), self_rotation_max=math.radians(args.phi_max)))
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
        print(f"{label:>12}: {min(times):.1f}-{max(times):.1f} s for {run.n_eval} evaluations "
              f"({1e3 * min(times) / run.n_eval:.1f}-{1e3 * max(times) / run.n_eval:.1f} ms per design)", flush=True)
    t1, t2 = results[1][0], results[2][0]
    print(f"speed-up 2 workers vs 1: {min(t1) / max(t2):.2f}-{max(t1) / min(t2):.2f} (best-to-best "
          f"{min(t1) / min(t2):.2f})")
    same = all(np.array_equal(results[0][1].F, results[w][1].F) for w in (1, 2))
    print(f"same Pareto set serial / 1 / 2 workers: {same}")


if __name__ == "__main__":
    main()
