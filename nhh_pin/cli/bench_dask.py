"""Dask speed-up of the synthesis (issue 17): serial evaluation against a LocalCluster of 1 and of 2 workers.

Each setting runs --repeats times, interleaved (the machine may be shared: ranges are printed): serial; 1 and 2 workers
with one Dask task per design (pymoo's DaskParallelization, as nhh-synthesize by default); 1 and 2 workers
with the population cut into --batches tasks (DaskBatches). (a) With --designs pareto.json (from
nhh-synthesize): the evaluation of that population (e.g. a Pareto set: designs that pass the singularity
scan and get every metric, the late-run workload); (b) the same seeded NSGA-II run of --generations
generations (the early-run workload: mostly infeasible designs that stop at the cheap scan). Prints wall
times per design, the speed-ups, Dask's overhead per task (1 worker less serial, per task), and checks that
every setting gives the same results; first, Dask's round trip of an empty task. A benchmark: it asserts
nothing about time.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from pymoo.parallelization.dask import DaskParallelization

from ..analysis.multiobjective import DaskBatches, DaskCluster, GuaranteeProblem, SynthesisSpec, run_nsga2
from ..errors import InputError
from ..model import Design
from ._common import float_in, make_parser, nonnegative_int, positive_int, run_main

PROG = "nhh-bench-dask"


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    p = make_parser(__doc__, PROG)
    p.add_argument("--population", type=positive_int, default=100, help="NSGA-II population of (b)")
    p.add_argument("--generations", type=positive_int, default=5, help="generations of the NSGA-II run (b)")
    p.add_argument("--phi-max", type=float_in(0.0, 180.0), default=35.0, help="self-rotation range [deg]")
    p.add_argument("--seed", type=nonnegative_int, default=1, help="seed of (b)")
    p.add_argument("--repeats", type=positive_int, default=3, help="runs of each setting (the machine may be shared)")
    p.add_argument("--batches", type=positive_int, default=8,
                   help="Dask tasks per population of the batched settings (nhh-synthesize's default)")
    p.add_argument("--designs", type=Path, default=None, help="pareto.json of nhh-synthesize: the population of (a)")
    p.add_argument("--skip-run", action="store_true", help="only (a): no NSGA-II run")
    return p


def _settings(batches: int) -> list[tuple[str, int, int]]:
    """``(label, workers, batches)``: serial, one task per design, batched."""
    return [("serial", 0, 0), ("1 worker, 1 task/design", 1, 0), ("2 workers, 1 task/design", 2, 0),
            (f"1 worker, {batches} tasks", 1, batches), (f"2 workers, {batches} tasks", 2, batches)]


def _time(settings: list[tuple[str, int, int]], repeats: int, work: Callable[[Any, int], Any],
          n_designs: Callable[[Any], int], tag: str, clients: dict[int, Any]) -> tuple[dict[str, list[float]],
                                                                                       dict[str, Any]]:
    """Time every setting ``repeats`` times, the settings interleaved (a change of the machine's load hits all)."""
    times: dict[str, list[float]] = {label: [] for label, _, _ in settings}
    results: dict[str, Any] = {}
    for _ in range(repeats):
        for label, workers, batches in settings:
            t0 = time.perf_counter()
            results[label] = work(clients[workers], batches)
            times[label].append(time.perf_counter() - t0)
    for label, _, _ in settings:
        t, n = times[label], n_designs(results[label])
        print(f"{tag} {label:>26}: {min(t):.2f}-{max(t):.2f} s for {n} designs "
              f"({1e3 * min(t) / n:.1f}-{1e3 * max(t) / n:.1f} ms per design)", flush=True)
    return times, results


def _round_trip(client: Any, n: int = 200) -> float:
    """Seconds per task of ``n`` empty tasks submitted at once (Dask's own cost per task)."""
    futures = [client.submit(abs, -k, pure=False) for k in range(n)]
    client.gather(futures)
    t0 = time.perf_counter()
    client.gather([client.submit(abs, -k, pure=False) for k in range(n)])
    return (time.perf_counter() - t0) / n


def _report(times: dict[str, list[float]], n: int, batches: int, tag: str, evaluations: int = 1) -> None:
    """Speed-ups and overhead per task; ``evaluations``: population evaluations (each ``batches`` tasks)."""
    b = {k: min(v) for k, v in times.items()}  # best of the repeats: the least disturbed
    s, one, two = b["serial"], b["1 worker, 1 task/design"], b["2 workers, 1 task/design"]
    one_b, two_b = b[f"1 worker, {batches} tasks"], b[f"2 workers, {batches} tasks"]
    print(f"{tag} speed-up 2 workers vs 1 (best of repeats): {one / two:.2f} one task per design, "
          f"{one_b / two_b:.2f} batched; 2 workers vs serial: {s / two:.2f}, {s / two_b:.2f} batched")
    n_batches = batches * evaluations
    print(f"{tag} Dask overhead per task (1 worker less serial): {1e3 * (one - s) / n:.2f} ms with one task per "
          f"design, {1e3 * (one_b - s) / n_batches:.1f} ms per batch ({1e3 * (one_b - s) / n:.2f} ms per design), "
          f"against {1e3 * s / n:.1f} ms of work per design")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)
    with DaskCluster(1) as one, DaskCluster(2) as two:
        print(f"load average {os.getloadavg()[0]:.1f} ({os.cpu_count()} cores); Dask round trip of an empty task "
              f"(200 at once): {1e3 * _round_trip(one):.2f} ms on 1 worker, {1e3 * _round_trip(two):.2f} ms on 2")
        _benchmarks(args, {0: None, 1: one, 2: two})
        print(f"load average at the end {os.getloadavg()[0]:.1f}")
    return 0


def _benchmarks(args: argparse.Namespace, clients: dict[int, Any]) -> None:
    spec = SynthesisSpec(base=replace(Design(), self_rotation_max=math.radians(args.phi_max)))
    settings = _settings(args.batches)
    if args.designs is not None:
        try:
            X = np.array(json.loads(Path(args.designs).read_text())["X_m"], dtype=float)
        except (OSError, ValueError, KeyError) as exc:
            raise InputError(f"designs: expected a pareto.json of nhh-synthesize with X_m, got {args.designs}: {exc}"
                             ) from None
        if X.ndim != 2 or X.shape[1] != 5 or len(X) == 0:
            raise InputError(f"designs: expected X_m of shape (n, 5) [m], got {X.shape}")

        def evaluate(client: Any, batches: int) -> Any:
            runner = None if client is None else (DaskBatches(client, batches) if batches else DaskParallelization(client))
            problem = GuaranteeProblem(spec, **({} if runner is None else {"elementwise_runner": runner}))
            return problem.evaluate(X, return_values_of=["F"])

        times, values = _time(settings, args.repeats, evaluate, lambda F: len(F), "(a)", clients)
        _report(times, len(X), args.batches, "(a)")
        same = all(np.array_equal(values["serial"], v) for v in values.values())
        print(f"(a) same objectives in every setting: {same}")
    if args.skip_run:
        return

    def optimise(client: Any, batches: int) -> Any:
        return run_nsga2(spec, args.population, args.generations, args.seed, client=client, batches=batches)

    run_times, runs = _time(settings, args.repeats, optimise, lambda r: r.n_eval, "(b)", clients)
    _report(run_times, runs["serial"].n_eval, args.batches, "(b)", evaluations=runs["serial"].n_gen)
    ref = runs["serial"]
    same = all(np.array_equal(ref.F, r.F) and np.array_equal(ref.X, r.X) for r in runs.values())
    print(f"(b) same Pareto set in every setting: {same}")


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
