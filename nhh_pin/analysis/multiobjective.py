"""Multi-objective synthesis of the nHH for physical worst cases (pymoo NSGA-II, Dask evaluation).

Problem (:class:`GuaranteeProblem`): the design vector ``L = [L1, L2, L3, a, H]`` [m] within the
paper's Table 1 bounds (rows corrected: lower 10, 10, 20, 100, 100 mm; upper 100, 100, 70, 300,
250 mm), with ``L3 >= min_platform_radius`` (a designer's choice, default 40 mm). Each design is
a :class:`~nhh_pin.analysis.candidate.Candidate` (stroke moved out to clear the slider; the task
workspace, cone, full stroke and ``|phi| <= 50 deg``, never narrowed), scored on a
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

import numpy as np
from pymoo.core.problem import ElementwiseProblem

from ..design import Design
from ..errors import InputError
from .candidate import Candidate
from .performance import WorkspaceGrid, dexterity_scan, evaluate

LOWER_MM = np.array([10.0, 10.0, 20.0, 100.0, 100.0])
UPPER_MM = np.array([100.0, 100.0, 70.0, 300.0, 250.0])
#: clip of objective / constraint values of hopeless designs (singular poses give inf)
BIG = 1e3


@dataclass(frozen=True)
class SynthesisSpec:
    """The synthesis problem's data: ``grid`` of poses of the dynamic metrics, ``mu_grid`` of the
    singularity and reach scan (``(psi, theta, phi)`` only; ``None``: ``grid`` alone),
    ``min_platform_radius`` [m],
    ``mu_p_min`` [-], ``max_gravity_load`` [-], bounds ``lower_mm``/``upper_mm`` and the ``base``
    design (angles, workspace, transmission, masses)."""

    grid: WorkspaceGrid = field(default_factory=lambda: WorkspaceGrid(36, 3, 5, 2))
    mu_grid: WorkspaceGrid | None = field(default_factory=lambda: WorkspaceGrid(36, 7, 17, 2))
    min_platform_radius: float = 0.040
    mu_p_min: float = 0.05
    max_gravity_load: float = 0.5
    lower_mm: tuple = tuple(LOWER_MM)
    upper_mm: tuple = tuple(UPPER_MM)
    base: Design = field(default_factory=Design)

    def __post_init__(self):
        lo, hi = np.asarray(self.lower_mm, float), np.asarray(self.upper_mm, float)
        if lo.shape != (5,) or hi.shape != (5,) or not np.all(lo < hi) or not np.all(lo > 0):
            raise InputError(f"bounds: expected 5 positive lower < upper [mm], got {self.lower_mm}, {self.upper_mm}")
        if not self.min_platform_radius * 1000 < hi[2]:
            raise InputError(f"min_platform_radius: expected below the L3 upper bound {hi[2]} mm, got "
                             f"{self.min_platform_radius * 1000:g} mm")
        if not 0 <= self.mu_p_min < 1:
            raise InputError(f"mu_p_min: expected [0, 1), got {self.mu_p_min!r}")
        if not self.max_gravity_load > 0:
            raise InputError(f"max_gravity_load: expected a positive share of the rating, got {self.max_gravity_load!r}")

    @property
    def lower(self) -> np.ndarray:
        """Lower bounds [m] (L3 raised to ``min_platform_radius``)."""
        lo = np.asarray(self.lower_mm, float) / 1000
        lo[2] = max(lo[2], self.min_platform_radius)
        return lo

    @property
    def upper(self) -> np.ndarray:
        """Upper bounds [m]."""
        return np.asarray(self.upper_mm, float) / 1000

    def objectives_and_constraints(self, x) -> tuple[np.ndarray, np.ndarray]:
        """``(F, G)`` of design vector ``x`` [m]: ``F = (-force [N], apparent_mass [kg],
        footprint [m])``, ``G = (mu_p_min - mu_p, gravity_load - max, reach violation [mm])``.

        Lazy: when the singularity scan on ``mu_grid`` already fails (a pose unreachable or
        ``mu_p < mu_p_min``) the dynamic metrics are skipped: ``F = (0, BIG, footprint)`` and the
        gravity constraint 0. Under NSGA-II's constraint domination an infeasible design is
        ranked by its violation only, so its objectives are never used."""
        cand = Candidate.from_vector(x, self.base)
        if self.mu_grid is not None:  # the cheap scan first: a design failing it is not worth the rest
            s = dexterity_scan(cand, self.mu_grid)
            if s.n_unreachable or s.mu_p < self.mu_p_min:
                return (np.array([0.0, BIG, cand.base_radius]),
                        np.array([self.mu_p_min - s.mu_p, 0.0, 1000 * s.reach_violation + 1e-3 * s.n_unreachable]))
        p = evaluate(cand, grid=self.grid, mu_grid=self.mu_grid)
        F = np.array([-p.force, min(p.apparent_mass, BIG), p.footprint])
        G = np.array([self.mu_p_min - p.mu_p, min(p.gravity_load, BIG) - self.max_gravity_load,
                      1000 * p.reach_violation + 1e-3 * (p.n_unreachable + p.n_singular)])
        return F, G


class GuaranteeProblem(ElementwiseProblem):
    """pymoo view of a :class:`SynthesisSpec` (3 objectives, 3 inequality constraints)."""

    def __init__(self, spec: SynthesisSpec, **kwargs):
        super().__init__(n_var=5, n_obj=3, n_ieq_constr=3, xl=spec.lower, xu=spec.upper, **kwargs)
        self.spec = spec

    def _evaluate(self, x, out, *args, **kwargs):
        out["F"], out["G"] = self.spec.objectives_and_constraints(x)


@dataclass(frozen=True)
class SynthesisRun:
    """Result of :func:`run_nsga2`: the feasible Pareto set ``X`` (n, 5) [m] with objectives ``F``
    and constraints ``G`` (sorted by decreasing force), ``n_gen``, ``n_eval``, ``seconds``,
    ``termination`` (which criterion stopped the run), per-generation history (``history``: dicts
    with the generation, the number of feasible and non-dominated designs and the best force),
    ``seed``, ``population``, ``max_generations`` and the final population's ``least_infeasible``
    design ``(x, F, G)`` (the best design when none is feasible)."""

    X: np.ndarray
    F: np.ndarray
    G: np.ndarray
    n_gen: int
    n_eval: int
    seconds: float
    termination: str
    history: list
    seed: int
    population: int
    max_generations: int
    least_infeasible: tuple = ()

    @property
    def feasible(self) -> bool:
        """Whether any feasible design was found."""
        return len(self.X) > 0


def _termination_reason(term, n_gen: int, max_gen: int) -> str:
    names = ("design-space tolerance (xtol)", "constraint-violation tolerance (cvtol)",
             "objective-space tolerance (ftol)", "generation cap", "evaluation cap")
    hits = [name for name, c in zip(names, getattr(term, "criteria", [])) if c.has_terminated()]
    if not hits:
        return "unknown"
    if hits == ["generation cap"] or n_gen >= max_gen and len(hits) == 1:
        return f"generation cap ({max_gen}) reached before convergence"
    return ", ".join(h for h in hits if h != "generation cap") + f" met at generation {n_gen}"


def run_nsga2(spec: SynthesisSpec, population: int = 100, max_generations: int = 200, seed: int = 1,
              client=None, progress: bool = False, ftol: float = 0.0025, period: int = 30) -> SynthesisRun:
    """Solve ``spec`` with NSGA-II. ``client``: a ``dask.distributed.Client`` to evaluate the
    population on (pymoo's ``DaskParallelization``), ``None`` for serial evaluation. Terminates
    by ``DefaultMultiObjectiveTermination(ftol=ftol, period=period, n_max_gen=max_generations)``."""
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.core.callback import Callback
    from pymoo.operators.crossover.sbx import SBX
    from pymoo.operators.mutation.pm import PM
    from pymoo.optimize import minimize
    from pymoo.termination.default import DefaultMultiObjectiveTermination
    from tqdm import tqdm

    if population < 4 or max_generations < 1:
        raise InputError(f"population >= 4 and max_generations >= 1 expected, got {population}, {max_generations}")
    kwargs = {}
    if client is not None:
        from pymoo.parallelization.dask import DaskParallelization

        kwargs["elementwise_runner"] = DaskParallelization(client)
    problem = GuaranteeProblem(spec, **kwargs)
    history: list = []
    bar = tqdm(total=max_generations, desc="NSGA-II", unit="gen", disable=not progress, leave=False)

    class _Log(Callback):
        def notify(self, algorithm):
            pop = algorithm.pop
            feas = pop.get("CV").ravel() <= 0
            F = pop.get("F")
            opt = algorithm.opt
            n_nd = int(np.sum(opt.get("CV").ravel() <= 0)) if opt is not None else 0
            best = float(-F[feas, 0].min()) if feas.any() else float("nan")
            history.append({"generation": int(algorithm.n_gen), "feasible": int(feas.sum()), "pareto": n_nd,
                            "best_force": best})
            bar.update(1)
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


def knee_index(F: np.ndarray) -> int:
    """The compromise ("knee") of a Pareto set: the design nearest, in objectives normalised to
    [0, 1] over the set, to the ideal point (best of every objective). ``F`` (n, k) minimised."""
    F = np.asarray(F, dtype=float)
    if F.ndim != 2 or F.shape[0] == 0:
        raise InputError(f"F: expected a non-empty (n, k) array of objectives, got shape {F.shape}")
    lo, hi = F.min(axis=0), F.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    return int(np.argmin(np.linalg.norm((F - lo) / span, axis=1)))


def local_cluster(n_workers: int = 2, processes: bool = True):
    """A ``dask.distributed`` ``(cluster, client)`` on this machine with ``n_workers`` single-threaded
    workers (close both when done: ``client.close(); cluster.close()``)."""
    from dask.distributed import Client, LocalCluster

    if n_workers < 1:
        raise InputError(f"n_workers: expected >= 1, got {n_workers}")
    cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=processes, dashboard_address=None)
    return cluster, Client(cluster)


def design_table_value(name: str, value: float) -> str:
    """A metric formatted for the tables (mm, %, N, kg)."""
    if not math.isfinite(value):
        return "inf"
    if name == "gravity_load":
        return f"{100 * value:.1f} %"
    if name == "footprint":
        return f"{1000 * value:.1f} mm"
    return f"{value:.3g}" if name == "mu_p" else f"{value:.2f}"
