"""Why a constraint set is infeasible, and what a goal would cost.

The best worst-case singularity margin (and guaranteed force) a design within the bounds can
reach, as a function of the self-rotation range ``|phi| <= phi_max``; and the verified
guaranteed force of one design as a function of the motors' torque rating (:func:`force_vs_rating`).

For each ``phi_max`` a real-coded GA (pymoo) maximises the worst-case ``mu_p`` of
:func:`~nhh_pin.analysis.performance.dexterity_scan` over the design vector, subject to every pose
being reachable. A GA gives a lower bound of the true optimum (the best design it found), not a
proof; it is seeded and reported as such.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pymoo.algorithms.soo.nonconvex.ga import GA
from pymoo.core.problem import ElementwiseProblem
from pymoo.optimize import minimize

from .._progress import progress
from ..errors import InputError
from ..model import Design
from .candidate import Candidate
from .multiobjective import SynthesisSpec
from .performance import WorkspaceGrid, dexterity_scan
from .verification import verify

__all__ = ["MarginPoint", "best_force", "best_margin", "degrees", "force_vs_rating"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class MarginPoint:
    """The best value found for the self-rotation range ``phi_max`` [rad].

    ``value``: the best worst-case ``mu_p`` [-] (:func:`best_margin`) or guaranteed force [N]
    (:func:`best_force`), with its design vector ``x`` [m]; ``feasible`` when the design met
    every constraint (every pose reachable, for :func:`best_margin`).
    """

    phi_max: float
    value: float
    x: Array
    feasible: bool


class _MarginProblem(ElementwiseProblem):
    def __init__(self, spec: SynthesisSpec, grid: WorkspaceGrid) -> None:
        super().__init__(n_var=5, n_obj=1, n_ieq_constr=1, xl=spec.lower, xu=spec.upper)
        self.spec, self.grid = spec, grid

    def _evaluate(self, x: Array, out: dict[str, Any], *args: Any, **kwargs: Any) -> None:
        s = dexterity_scan(Candidate.from_vector(x, self.spec.base), self.grid)
        out["F"] = [-s.mu_p]
        out["G"] = [1000 * s.reach_violation + 1e-3 * s.n_unreachable]


def best_margin(spec: SynthesisSpec, phi_max_values: Iterable[float], population: int = 40, generations: int = 40,
                seed: int = 1, grid: WorkspaceGrid | None = None, show_progress: bool = False) -> list[MarginPoint]:
    """:class:`MarginPoint` (best worst-case ``mu_p``) for each ``phi_max`` [rad] of ``phi_max_values``.

    The rest of ``spec`` is unchanged: bounds, minimum platform radius, base design.
    """
    grid = grid or spec.mu_grid or WorkspaceGrid(36, 7, 17, 2)
    out = []
    for phi_max in progress(list(phi_max_values), show_progress, "mu_P trade-off"):
        s = replace(spec, base=replace(spec.base, self_rotation_max=float(phi_max)))
        res = minimize(_MarginProblem(s, grid), GA(pop_size=population, eliminate_duplicates=True),
                       ("n_gen", generations), seed=seed, verbose=False)
        if res.X is not None:
            out.append(MarginPoint(float(phi_max), float(-res.F[0]), np.asarray(res.X), True))
        else:
            k = int(np.argmin(res.pop.get("CV").ravel()))
            out.append(MarginPoint(float(phi_max), 0.0, res.pop.get("X")[k], False))
    return out


class _ForceProblem(ElementwiseProblem):
    def __init__(self, spec: SynthesisSpec) -> None:
        super().__init__(n_var=5, n_obj=1, n_ieq_constr=3, xl=spec.lower, xu=spec.upper)
        self.spec = spec

    def _evaluate(self, x: Array, out: dict[str, Any], *args: Any, **kwargs: Any) -> None:
        F, G = self.spec.objectives_and_constraints(x)
        out["F"], out["G"] = [F[0]], G


def best_force(spec: SynthesisSpec, phi_max_values: Iterable[float], population: int = 30, generations: int = 30,
               seed: int = 1, show_progress: bool = False) -> list[MarginPoint]:
    """The largest worst-case guaranteed force [N] a GA finds for each self-rotation range ``phi_max`` [rad].

    Under ``spec``'s constraints (singularity margin, gravity, reach) and grids; returned as
    :class:`MarginPoint` (value 0 N if no feasible design was found).
    """
    out = []
    for phi_max in progress(list(phi_max_values), show_progress, "force trade-off"):
        s = replace(spec, base=replace(spec.base, self_rotation_max=float(phi_max)))
        res = minimize(_ForceProblem(s), GA(pop_size=population, eliminate_duplicates=True), ("n_gen", generations),
                       seed=seed, verbose=False)
        if res.X is not None:
            out.append(MarginPoint(float(phi_max), float(-res.F[0]), np.asarray(res.X), True))
        else:
            k = int(np.argmin(res.pop.get("CV").ravel()))
            out.append(MarginPoint(float(phi_max), 0.0, res.pop.get("X")[k], False))
    return out


def degrees(values: Iterable[float]) -> list[float]:
    """Radians to degrees (for tables)."""
    return [math.degrees(v) for v in values]


def force_vs_rating(design: Design, ratings: Iterable[float], grid: WorkspaceGrid,
                    mu_grid: WorkspaceGrid | None = None, n_random: int = 2000, seed: int = 0,
                    show_progress: bool = False, dense: WorkspaceGrid | None = None) -> list[tuple[float, float]]:
    """Verified worst-case guaranteed force [N] of ``design`` with all four motors rated at each torque [N m].

    Each rating is a :func:`~nhh_pin.analysis.verification.verify` of ``design`` (optimisation
    ``grid`` and ``mu_grid``, refined 4x or the ``dense`` grid, ``n_random`` random poses, pattern search) with
    ``limits`` set to that torque; the gravity compensation is unchanged, so the force grows a
    little faster than the rating. Returns ``(rating [N m], force [N])`` pairs in the given order.

    Raises
    ------
    InputError
        A rating that is not a positive finite torque.
    """
    out = []
    for r in progress(list(ratings), show_progress, "motor ratings"):
        if not (math.isfinite(r) and r > 0):
            raise InputError(f"ratings: expected positive motor torques [N m], got {r!r}")
        v = verify(design, grid, mu_grid, n_random=n_random, seed=seed, limits=np.full(4, float(r)), dense=dense)
        out.append((float(r), v.verified.force))
    return out
