"""Dimensional synthesis of the nHH by a real-coded genetic algorithm (paper §4, Eq. 32-35).

Problem (:class:`SynthesisProblem`): the design vector ``L = [L1, L2, L3, a, H]`` [m] within the
bounds of Table 1 (its UB/LB rows swapped: lower 10, 10, 20, 100, 100 mm; upper 100, 100, 70, 300,
250 mm); **maximise** ``M(L) = sigma mu_P_bar(L) + (1 - sigma) mu_S_bar(L)`` (the paper's
"minimise" is a typo) with ``sigma = 0.7``; subject to the workspace-existence constraint
``W_E(L) <= 0`` of Eq. 33-34 with ``L1 + L2 + L3 - delta`` and the safety margin ``delta``
(default 10 mm). The global indices are means over a grid of the task cone (``n_psi`` azimuths x
``n_theta`` tilts from 0 to the cone half-angle) at the self-rotations ``phis`` (default -20, 0,
20 deg, the paper's maps); a pose a leg cannot reach counts as dexterity 0, so no design yields a
NaN. ``mu_P`` is normalised by ``Lc = L3`` (:mod:`nhh_pin.dexterity`) unless ``char_length`` fixes
it; ``mu_S`` does not depend on
``L`` at all, so it only shifts ``M``. ``H`` enters through the section radius ``r = H tan(alpha)``
the 3-RRR must cover.

GA: pymoo's real-coded GA (SBX crossover, polynomial mutation, tournament selection), population
50 and 300 generations as in the paper, seeded; constraints by pymoo's feasibility-first rule.
"""

from __future__ import annotations

import math
import multiprocessing
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pymoo.algorithms.soo.nonconvex.ga import GA
from pymoo.core.callback import Callback
from pymoo.core.problem import ElementwiseProblem
from pymoo.operators.crossover.sbx import SBX
from pymoo.operators.mutation.pm import PM
from pymoo.optimize import minimize
from pymoo.parallelization import StarmapParallelization

from .._progress import progress_bar
from ..errors import InputError, InvalidDesignError
from ..kinematics import Geometry, TaskWorkspace
from ..model import Design
from .dexterity import pose_dexterity
from .paper import PAPER_OPTIMUM_MM, TABLE1_LOWER_MM, TABLE1_UPPER_MM
from .workspace import DEFAULT_SAFETY_MARGIN, cone_grid, reach_constraint

__all__ = ["Evaluation", "PAPER_OPTIMUM_MM", "SynthesisProblem", "SynthesisResult", "design_from_vector", "run_ga"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Evaluation:
    """The score of one design.

    ``M`` (to maximise), ``mu_p_bar``, ``mu_s_bar``, ``mu_p_min`` over the grid, the share of
    unreachable poses, ``W_E`` [m^2] (feasible when <= 0) and ``feasible``.
    """

    M: float
    mu_p_bar: float
    mu_s_bar: float
    mu_p_min: float
    unreachable: float
    W_E: float
    feasible: bool


@dataclass(frozen=True)
class SynthesisProblem:
    """Build-then-solve: the problem data; :meth:`evaluate` scores one design vector [m]."""

    sigma: float = 0.7
    delta: float = DEFAULT_SAFETY_MARGIN
    cone_half_angle: float = math.radians(26)
    phis: tuple = (math.radians(-20), 0.0, math.radians(20))
    n_psi: int = 12
    n_theta: int = 5
    char_length: float | None = None
    base: Geometry = field(default_factory=Geometry)

    def __post_init__(self) -> None:
        if not 0.0 < self.sigma < 1.0:
            raise InputError(f"sigma: expected a weight in (0, 1), got {self.sigma!r}")
        if not (math.isfinite(self.delta) and self.delta >= 0):
            raise InputError(f"delta: expected a margin >= 0 [m], got {self.delta!r}")
        if not 0.0 < self.cone_half_angle < math.radians(80):
            raise InputError(f"cone_half_angle: expected (0, 80 deg) [rad], got {self.cone_half_angle!r}")

    @property
    def workspace(self) -> TaskWorkspace:
        """The task workspace the indices cover (cone and the largest ``|phi|`` of :attr:`phis`)."""
        return TaskWorkspace(cone_half_angle=self.cone_half_angle, self_rotation_max=max(abs(p) for p in self.phis))

    @property
    def lower(self) -> Array:
        """Lower bounds [m] (Table 1, rows corrected)."""
        return TABLE1_LOWER_MM / 1000

    @property
    def upper(self) -> Array:
        """Upper bounds [m]."""
        return TABLE1_UPPER_MM / 1000

    def grid(self) -> tuple[Array, Array, Array]:
        """Task poses ``(psi, theta, phi)`` [rad] of the global indices (flattened)."""
        psi, theta = cone_grid(self.workspace, self.n_psi, self.n_theta)
        P, TH, PH = (np.broadcast_to(x, (len(self.phis),) + psi.shape).ravel()
                     for x in (psi[None], theta[None], np.array(self.phis)[:, None, None]))
        return P, TH, PH

    def evaluate(self, L: Any) -> Evaluation:
        """Score the design vector ``L = [L1, L2, L3, a, H]`` [m]."""
        L = np.asarray(L, dtype=float)
        if L.shape != (5,) or not np.all(np.isfinite(L)) or np.any(L <= 0):
            raise InputError(f"L: expected 5 positive lengths [m], got {L!r}")
        g = self.base.with_lengths(*L)
        psi, theta, phi = self.grid()
        dex = pose_dexterity(g, psi, theta, phi, self.char_length)
        mu_p, mu_s = dex.mu_p, dex.mu_s
        mu_p_bar, mu_s_bar = float(mu_p.mean()), float(mu_s.mean())
        W_E = reach_constraint(g, self.workspace, self.delta).W_E
        return Evaluation(M=self.sigma * mu_p_bar + (1 - self.sigma) * mu_s_bar, mu_p_bar=mu_p_bar,
                          mu_s_bar=mu_s_bar, mu_p_min=float(mu_p.min()), unreachable=float(1 - dex.reachable.mean()),
                          W_E=W_E, feasible=W_E <= 0)


class _GAProblem(ElementwiseProblem):
    """pymoo view of a :class:`SynthesisProblem`: minimise ``-M`` subject to ``W_E <= 0``."""

    def __init__(self, problem: SynthesisProblem, **kwargs: Any) -> None:
        super().__init__(n_var=5, n_obj=1, n_ieq_constr=1, xl=problem.lower, xu=problem.upper, **kwargs)
        self.problem = problem

    def _evaluate(self, x: Array, out: dict[str, Any], *args: Any, **kwargs: Any) -> None:
        ev = self.problem.evaluate(x)
        out["F"] = [-ev.M]
        out["G"] = [ev.W_E]


@dataclass(frozen=True)
class SynthesisResult:
    """The outcome of a GA run.

    Best design vector ``L`` [m] and its :class:`Evaluation`, the per-generation ``best`` and
    ``mean`` objective M (feasible individuals; NaN before any is feasible), the seed, the run time
    [s] and the number of evaluations.
    """

    L: Array
    evaluation: Evaluation
    best: Array
    mean: Array
    seed: int
    seconds: float
    evaluations: int


def run_ga(problem: SynthesisProblem, population: int = 50, generations: int = 300, seed: int = 1,
           workers: int = 1, progress: bool = False) -> SynthesisResult:
    """Solve ``problem`` with pymoo's GA (SBX eta 15 / prob 0.9, polynomial mutation eta 20)."""
    if population < 2 or generations < 1:
        raise InputError(f"population >= 2 and generations >= 1 expected, got {population}, {generations}")

    pool = None
    kwargs: dict[str, Any] = {}
    if workers > 1:

        pool = multiprocessing.get_context("fork").Pool(workers)
        kwargs["elementwise_runner"] = StarmapParallelization(pool.starmap)

    best: list[float] = []
    mean: list[float] = []
    bar = progress_bar(generations, progress, "GA")

    class _Log(Callback):
        def notify(self, algorithm: Any) -> None:
            pop = algorithm.pop
            feas = pop.get("CV").ravel() <= 0
            M = -pop.get("F").ravel()
            best.append(float(M[feas].max()) if feas.any() else float("nan"))
            mean.append(float(M[feas].mean()) if feas.any() else float("nan"))
            bar.update(1)

    algorithm = GA(pop_size=population, crossover=SBX(prob=0.9, eta=15), mutation=PM(eta=20),
                   eliminate_duplicates=True)
    t0 = time.perf_counter()
    try:
        res = minimize(_GAProblem(problem, **kwargs), algorithm, ("n_gen", generations), seed=seed, callback=_Log(),
                       verbose=False)
    finally:
        bar.close()
        if pool is not None:
            pool.close()
            pool.join()
    seconds = time.perf_counter() - t0
    if res.X is None:
        raise InputError("the GA found no feasible design (relax delta or the bounds)")
    L = np.asarray(res.X, dtype=float)
    return SynthesisResult(L=L, evaluation=problem.evaluate(L), best=np.array(best), mean=np.array(mean), seed=seed,
                           seconds=seconds, evaluations=int(res.algorithm.evaluator.n_eval))


def design_from_vector(L: Any, base: Design | None = None) -> Design:
    """A full :class:`Design` with the design vector ``L`` [m].

    The stroke is moved out to clear the slider if needed, and the self-rotation range narrowed
    (50 -> 20 -> 0 deg) until the workspace is reachable.

    Raises
    ------
    InvalidDesignError
        Even that fails.
    """
    base = base or Design()
    L1, L2, L3, a, H = (float(x) for x in L)
    clearance = H / math.cos(base.cone_half_angle) + 0.5 * (base.slider_length + base.handle_length)
    offset = max(base.stroke_offset, math.ceil(clearance * 1000) / 1000)
    last: InvalidDesignError | None = None
    for phi_max in (base.self_rotation_max, math.radians(20), 0.0):
        try:
            return replace(base, L1=L1, L2=L2, L3=L3, a=a, H=H, stroke_offset=offset, self_rotation_max=phi_max,
                           translation_motor_offset=min(base.translation_motor_offset, H / 2))
        except InvalidDesignError as exc:
            last = exc
    raise last if last is not None else InvalidDesignError(f"no design from L = {L!r}")
