"""Multi-objective synthesis of the nHH for physical worst cases (pymoo NSGA-II, Dask evaluation).

Problem (:class:`GuaranteeProblem`): the design vector ``L = [L1, L2, L3, a, H]`` [m] within the
paper's Table 1 bounds (rows corrected: lower 10, 10, 20, 100, 100 mm; upper 100, 100, 70, 300,
250 mm), with ``L3 >= min_platform_radius`` (a designer's choice, default 40 mm). Each design is
a :class:`~nhh_pin.analysis.candidate.Candidate` (stroke moved out to clear the slider; the task
workspace, cone, full stroke and ``|phi| <= self_rotation_max`` of the base design, 50 deg by default,
never narrowed), scored on a
:class:`~nhh_pin.analysis.performance.WorkspaceGrid` by :func:`~nhh_pin.analysis.performance.evaluate`.

Objectives (pymoo minimises): ``-force`` (maximise the worst-case guaranteed force [N]),
``apparent_mass`` (worst case [kg]), ``footprint`` (base circumradius [m]).
Constraints (``G <= 0``): ``mu_p_min - mu_p`` (default ``mu_p >= 0.05`` everywhere),
``gravity_load - max_gravity_load`` (default 50 % of the rating), and the reach violation [mm]
(every pose reachable and regular).

Solver (:func:`run_nsga2`): pymoo's NSGA-II (SBX eta 15 / p 0.9, polynomial mutation eta 20,
constraint-domination), seeded, terminated by pymoo's ``DefaultMultiObjectiveTermination``
(design-space, constraint and objective-space tolerances, each over a sliding window) or the
generation cap, whichever first. The population is evaluated through an elementwise runner:
serial by default, or pymoo's ``DaskParallelization`` on a ``dask.distributed`` client.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.core.callback import Callback
from pymoo.core.problem import ElementwiseProblem
from pymoo.operators.crossover.sbx import SBX
from pymoo.operators.mutation.pm import PM
from pymoo.optimize import minimize
from pymoo.termination.default import DefaultMultiObjectiveTermination

from .._progress import progress_bar
from ..errors import InputError
from ..model import Design
from .candidate import Candidate
from .paper import TABLE1_LOWER_MM, TABLE1_UPPER_MM
from .performance import WorkspaceGrid, dexterity_scan, evaluate

__all__ = ["BIG", "DaskBatches", "DaskCluster", "GuaranteeProblem", "SynthesisRun", "SynthesisSpec", "design_table_value",
           "knee_index", "local_cluster", "run_nsga2"]

Array = NDArray[np.float64]
#: clip of objective / constraint values of hopeless designs (singular poses give inf)
BIG = 1e3


@dataclass(frozen=True)
class SynthesisSpec:
    """The synthesis problem's data.

    ``grid`` of poses of the dynamic metrics, ``mu_grid`` of the singularity and reach scan
    (``(psi, theta, phi)`` only; ``None``: ``grid`` alone), ``min_platform_radius`` [m],
    ``mu_p_min`` [-], ``max_gravity_load`` [-], bounds ``lower_mm``/``upper_mm`` and the ``base``
    design (angles, workspace, transmission, masses). ``dense_grid``: the verification's grid of
    the dynamic metrics (:func:`~nhh_pin.analysis.verification.verify`; ``None``: ``grid`` refined
    4x). The default optimisation grid takes the tilts 0 and the cone half-angle only (36 x 2 x 5
    x 2: every worst case found sits on the cone's rim) and the default dense grid is that of the
    earlier 36 x 3 x 5 x 2 grid refined 4x (144 x 9 x 17 x 5), which contains it: the
    verification did not get coarser when the optimisation did.
    """

    grid: WorkspaceGrid = field(default_factory=lambda: WorkspaceGrid(36, 2, 5, 2))
    mu_grid: WorkspaceGrid | None = field(default_factory=lambda: WorkspaceGrid(36, 7, 17, 2))
    dense_grid: WorkspaceGrid | None = field(default_factory=lambda: WorkspaceGrid(144, 9, 17, 5))
    min_platform_radius: float = 0.040
    mu_p_min: float = 0.05
    max_gravity_load: float = 0.5
    lower_mm: tuple[float, ...] = tuple(float(x) for x in TABLE1_LOWER_MM)
    upper_mm: tuple[float, ...] = tuple(float(x) for x in TABLE1_UPPER_MM)
    base: Design = field(default_factory=Design)

    def __post_init__(self) -> None:
        try:
            lo, hi = np.asarray(self.lower_mm, float), np.asarray(self.upper_mm, float)
        except (TypeError, ValueError):
            raise InputError(f"bounds: expected 5 numbers each [mm], got {self.lower_mm!r}, {self.upper_mm!r}") from None
        if (lo.shape != (5,) or hi.shape != (5,) or not np.all(np.isfinite(lo) & np.isfinite(hi))
                or not np.all(lo < hi) or not np.all(lo > 0)):
            raise InputError(f"bounds: expected 5 positive lower < upper [mm], got {self.lower_mm}, {self.upper_mm}")
        if not self.min_platform_radius * 1000 < hi[2]:
            raise InputError(f"min_platform_radius: expected below the L3 upper bound {hi[2]} mm, got "
                             f"{self.min_platform_radius * 1000:g} mm")
        if not 0 <= self.mu_p_min < 1:
            raise InputError(f"mu_p_min: expected [0, 1), got {self.mu_p_min!r}")
        if not self.max_gravity_load > 0:
            raise InputError(f"max_gravity_load: expected a positive share of the rating, got {self.max_gravity_load!r}")

    @property
    def lower(self) -> Array:
        """Lower bounds [m] (L3 raised to ``min_platform_radius``)."""
        lo = np.asarray(self.lower_mm, float) / 1000
        lo[2] = max(lo[2], self.min_platform_radius)
        return lo

    @property
    def upper(self) -> Array:
        """Upper bounds [m]."""
        return np.asarray(self.upper_mm, float) / 1000

    def objectives_and_constraints(self, x: Any) -> tuple[Array, Array]:
        """``(F, G)`` of the design vector ``x`` [m].

        ``F = (-force [N], apparent_mass [kg], footprint [m])``,
        ``G = (mu_p_min - mu_p, gravity_load - max, reach violation [mm])``. Lazy: when the
        singularity scan on ``mu_grid`` already fails (a pose unreachable or ``mu_p < mu_p_min``)
        the dynamic metrics are skipped: ``F = (0, BIG, footprint)`` and the gravity constraint 0.
        Under NSGA-II's constraint domination an infeasible design is ranked by its violation
        only, so its objectives are never used.
        """
        cand = Candidate.from_vector(x, self.base)
        s = None
        if self.mu_grid is not None:  # the cheap scan first: a design failing it is not worth the rest
            s = dexterity_scan(cand, self.mu_grid)
            if s.n_unreachable or s.mu_p < self.mu_p_min:
                return (np.array([0.0, BIG, cand.base_radius]),
                        np.array([self.mu_p_min - s.mu_p, 0.0, 1000 * s.reach_violation + 1e-3 * s.n_unreachable]))
        p = evaluate(cand, grid=self.grid, mu_grid=self.mu_grid, scan=s)
        F = np.array([-p.force, min(p.apparent_mass, BIG), p.footprint])
        G = np.array([self.mu_p_min - p.mu_p, min(p.gravity_load, BIG) - self.max_gravity_load,
                      1000 * p.reach_violation + 1e-3 * (p.n_unreachable + p.n_singular)])
        return F, G


class GuaranteeProblem(ElementwiseProblem):
    """pymoo view of a :class:`SynthesisSpec` (3 objectives, 3 inequality constraints)."""

    def __init__(self, spec: SynthesisSpec, **kwargs: Any) -> None:
        super().__init__(n_var=5, n_obj=3, n_ieq_constr=3, xl=spec.lower, xu=spec.upper, **kwargs)
        self.spec = spec

    def _evaluate(self, x: Array, out: dict[str, Any], *args: Any, **kwargs: Any) -> None:
        out["F"], out["G"] = self.spec.objectives_and_constraints(x)


@dataclass(frozen=True)
class SynthesisRun:
    """Result of :func:`run_nsga2`.

    The feasible Pareto set ``X`` (n, 5) [m] with objectives ``F``
    and constraints ``G`` (sorted by decreasing force), ``n_gen``, ``n_eval``, ``seconds``,
    ``termination`` (which criterion stopped the run), per-generation history (``history``: dicts
    with the generation, the number of feasible and non-dominated designs and the best force),
    ``seed``, ``population``, ``max_generations`` and the final population's ``least_infeasible``
    design ``(x, F, G)`` (the best design when none is feasible).
    """

    X: Array
    F: Array
    G: Array
    n_gen: int
    n_eval: int
    seconds: float
    termination: str
    history: list[dict[str, float]]
    seed: int
    population: int
    max_generations: int
    least_infeasible: tuple[Array, Array, Array]

    @property
    def feasible(self) -> bool:
        """Whether any feasible design was found."""
        return len(self.X) > 0


def _termination_reason(term: Any, n_gen: int, max_gen: int) -> str:
    names = ("design-space tolerance (xtol)", "constraint-violation tolerance (cvtol)",
             "objective-space tolerance (ftol)", "generation cap", "evaluation cap")
    hits = [name for name, c in zip(names, getattr(term, "criteria", [])) if c.has_terminated()]
    if not hits:
        return "unknown"
    if hits == ["generation cap"] or n_gen >= max_gen and len(hits) == 1:
        return f"generation cap ({max_gen}) reached before convergence"
    return ", ".join(h for h in hits if h != "generation cap") + f" met at generation {n_gen}"


def _evaluate_batch(f: Any, xs: list[Array]) -> list[Any]:
    return [f(x) for x in xs]


class DaskBatches:
    """A pymoo elementwise runner that evaluates a population in ``batches`` Dask tasks.

    pymoo's ``DaskParallelization`` submits one task per design, each hashed (``pure``) and
    scheduled on its own; here the population is cut into ``batches`` contiguous slices (at most
    one per design), each one task (``pure=False``: no hashing), and the results are returned in
    the population's order. The values are those of a serial evaluation.
    """

    def __init__(self, client: Any, batches: int) -> None:
        if batches < 1:
            raise InputError(f"batches: expected >= 1 Dask tasks per population, got {batches}")
        self.client, self.batches = client, int(batches)

    def __call__(self, f: Any, X: Any) -> list[Any]:
        """Evaluate ``f`` at every row of ``X`` through the client."""
        slices = [s for s in np.array_split(np.arange(len(X)), min(self.batches, len(X))) if s.size]
        futures = [self.client.submit(_evaluate_batch, f, [X[i] for i in s], pure=False) for s in slices]
        out: list[Any] = []
        for fut in futures:
            out.extend(fut.result())
        return out

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state.pop("client", None)  # never sent to the workers
        return state


def run_nsga2(spec: SynthesisSpec, population: int = 100, max_generations: int = 200, seed: int = 1,
              client: Any = None, progress: bool = False, ftol: float = 0.0025, period: int = 30,
              batches: int = 0) -> SynthesisRun:
    """Solve ``spec`` with NSGA-II.

    ``client``: a ``dask.distributed.Client`` to evaluate the population on, ``None`` for serial
    evaluation; ``batches``: 0 for one Dask task per design (pymoo's ``DaskParallelization``),
    else that many tasks per population (:class:`DaskBatches`). Terminates by
    ``DefaultMultiObjectiveTermination(ftol=ftol, period=period, n_max_gen=max_generations)``.

    Raises
    ------
    InputError
        ``population < 4``, ``max_generations < 1``, ``period < 1``, ``ftol <= 0`` or ``batches < 0``.
    """
    if population < 4 or max_generations < 1:
        raise InputError(f"population >= 4 and max_generations >= 1 expected, got {population}, {max_generations}")
    if period < 1 or not ftol > 0:
        raise InputError(f"period >= 1 and ftol > 0 expected, got {period}, {ftol}")
    if batches < 0:
        raise InputError(f"batches: expected >= 0 (0: one Dask task per design), got {batches}")
    kwargs: dict[str, Any] = {}
    if client is not None and batches:
        kwargs["elementwise_runner"] = DaskBatches(client, batches)
    elif client is not None:
        from pymoo.parallelization.dask import DaskParallelization  # noqa: PLC0415 - needs dask (optional)

        kwargs["elementwise_runner"] = DaskParallelization(client)
    problem = GuaranteeProblem(spec, **kwargs)
    history: list[dict[str, float]] = []
    bar = progress_bar(max_generations, progress, "NSGA-II")

    class _Log(Callback):
        def notify(self, algorithm: Any) -> None:
            pop = algorithm.pop
            feas = pop.get("CV").ravel() <= 0
            F = pop.get("F")
            opt = algorithm.opt
            n_nd = int(np.sum(opt.get("CV").ravel() <= 0)) if opt is not None else 0
            best = float(-F[feas, 0].min()) if feas.any() else float("nan")
            history.append({"generation": int(algorithm.n_gen), "feasible": int(feas.sum()), "pareto": n_nd,
                            "best_force": best})
            bar.update(1)
            if hasattr(bar, "set_postfix"):
                bar.set_postfix(feasible=int(feas.sum()), pareto=n_nd, best_force=f"{best:.2f} N")

    termination = DefaultMultiObjectiveTermination(ftol=ftol, period=period, n_max_gen=max_generations)
    algorithm = NSGA2(pop_size=population, crossover=SBX(prob=0.9, eta=15), mutation=PM(eta=20),
                      eliminate_duplicates=True)
    t0 = time.perf_counter()
    try:
        res = minimize(problem, algorithm, termination, seed=seed, callback=_Log(), verbose=False)
    finally:
        bar.close()
    seconds = time.perf_counter() - t0
    pop = res.algorithm.pop
    opt = res.opt if res.opt is not None else pop
    feas = opt.get("CV").ravel() <= 0
    X, F, G = opt.get("X")[feas], opt.get("F")[feas], opt.get("G")[feas]
    k = int(np.argmin(pop.get("CV").ravel()))
    least = (pop.get("X")[k], pop.get("F")[k], pop.get("G")[k])
    order = np.lexsort((F[:, 1], F[:, 0]))  # strongest force first
    n_gen = len(history)  # generations evaluated (pymoo's counter is one ahead after termination)
    return SynthesisRun(X=X[order], F=F[order], G=G[order], n_gen=n_gen, n_eval=int(res.algorithm.evaluator.n_eval),
                        seconds=seconds, termination=_termination_reason(res.algorithm.termination, n_gen, max_generations),
                        history=history, seed=seed, population=population, max_generations=max_generations,
                        least_infeasible=least)


def knee_index(F: Any) -> int:
    """The compromise ("knee") of a Pareto set ``F`` (n, k) of minimised objectives.

    The design nearest, in objectives normalised to [0, 1] over the set, to the ideal point
    (best of every objective).
    """
    F = np.asarray(F, dtype=float)
    if F.ndim != 2 or F.shape[0] == 0:
        raise InputError(f"F: expected a non-empty (n, k) array of objectives, got shape {F.shape}")
    lo, hi = F.min(axis=0), F.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    return int(np.argmin(np.linalg.norm((F - lo) / span, axis=1)))


def local_cluster(n_workers: int = 2, processes: bool = True) -> tuple[Any, Any]:
    """A ``dask.distributed`` ``(cluster, client)`` on this machine with ``n_workers`` single-threaded workers.

    With worker processes, the scheduler and the workers listen on 127.0.0.1 only.

    Close both when done (``client.close(); cluster.close()``), or use :class:`DaskCluster`.
    """
    from dask.distributed import Client, LocalCluster  # noqa: PLC0415 - optional dependency

    if n_workers < 1:
        raise InputError(f"n_workers: expected >= 1, got {n_workers}")
    # worker processes talk over the loopback interface only (threads in-process, without a network); the
    # diagnostics server on a free loopback port (several clusters may coexist)
    network = {"host": "127.0.0.1"} if processes else {}
    cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=processes,
                           dashboard_address="127.0.0.1:0", **network)
    return cluster, Client(cluster)


class DaskCluster:
    """A Dask client for the synthesis, closed on exit: ``with DaskCluster(2) as client: ...``.

    ``n_workers >= 1`` single-threaded workers of a ``LocalCluster`` on this machine (no
    dashboard), or, with ``scheduler``, a client of that existing scheduler (its address); with
    ``n_workers = 0`` and no scheduler the client is ``None`` (serial evaluation). On exit, also
    after an error, the client and the local cluster (its worker processes) are closed.
    """

    def __init__(self, n_workers: int = 2, processes: bool = True, scheduler: str | None = None) -> None:
        if n_workers < 0:
            raise InputError(f"workers: expected >= 0 Dask workers (0: serial), got {n_workers}")
        self.n_workers, self.processes, self.scheduler = n_workers, processes, scheduler
        self.cluster: Any = None
        self.client: Any = None

    def __enter__(self) -> Any:
        if self.scheduler:
            from dask.distributed import Client  # noqa: PLC0415 - optional dependency

            self.client = Client(self.scheduler)
        elif self.n_workers > 0:
            self.cluster, self.client = local_cluster(self.n_workers, self.processes)
        return self.client

    def __exit__(self, *exc: object) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()
        self.client = self.cluster = None


def design_table_value(name: str, value: float) -> str:
    """A metric formatted for the tables (mm, %, N, kg)."""
    if not math.isfinite(value):
        return "inf"
    if name == "gravity_load":
        return f"{100 * value:.1f} %"
    if name == "footprint":
        return f"{1000 * value:.1f} mm"
    return f"{value:.3g}" if name == "mu_p" else f"{value:.2f}"
