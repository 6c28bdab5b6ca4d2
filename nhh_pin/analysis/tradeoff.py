"""Why a constraint set is infeasible: the best worst-case singularity margin (and guaranteed
force) a design within the bounds can reach, as a function of the self-rotation range
``|phi| <= phi_max``.

For each ``phi_max`` a real-coded GA (pymoo) maximises the worst-case ``mu_p`` of
:func:`~nhh_pin.analysis.performance.dexterity_scan` over the design vector, subject to every pose
being reachable. A GA gives a lower bound of the true optimum (the best design it found), not a
proof; it is seeded and reported as such.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from pymoo.core.problem import ElementwiseProblem

from .candidate import Candidate
from .multiobjective import SynthesisSpec
from .performance import WorkspaceGrid, dexterity_scan


@dataclass(frozen=True)
class MarginPoint:
    """Best worst-case ``mu_p`` [-] found for the self-rotation range ``phi_max`` [rad], with its
    design vector ``x`` [m]; ``feasible`` when every pose was reachable."""

    phi_max: float
    mu_p: float
    x: np.ndarray
    feasible: bool


class _MarginProblem(ElementwiseProblem):
    def __init__(self, spec: SynthesisSpec, grid: WorkspaceGrid):
        super().__init__(n_var=5, n_obj=1, n_ieq_constr=1, xl=spec.lower, xu=spec.upper)
        self.spec, self.grid = spec, grid

    def _evaluate(self, x, out, *args, **kwargs):
        s = dexterity_scan(Candidate.from_vector(x, self.spec.base), self.grid)
        out["F"] = [-s.mu_p]
        out["G"] = [1000 * s.reach_violation + 1e-3 * s.n_unreachable]


def best_margin(spec: SynthesisSpec, phi_max_values, population: int = 40, generations: int = 40, seed: int = 1,
                grid: WorkspaceGrid | None = None) -> list[MarginPoint]:
    """:class:`MarginPoint` for each ``phi_max`` [rad] of ``phi_max_values`` (the rest of ``spec``
    unchanged: bounds, minimum platform radius, base design)."""
    from pymoo.algorithms.soo.nonconvex.ga import GA
    from pymoo.optimize import minimize

    grid = grid or spec.mu_grid or WorkspaceGrid(36, 7, 17, 2)
    out = []
    for phi_max in phi_max_values:
        s = replace(spec, base=replace(spec.base, self_rotation_max=float(phi_max)))
        res = minimize(_MarginProblem(s, grid), GA(pop_size=population, eliminate_duplicates=True),
                       ("n_gen", generations), seed=seed, verbose=False)
        pop = res.pop if res.X is None else None
        if res.X is not None:
            out.append(MarginPoint(float(phi_max), float(-res.F[0]), np.asarray(res.X), True))
        else:
            k = int(np.argmin(pop.get("CV").ravel()))
            out.append(MarginPoint(float(phi_max), 0.0, pop.get("X")[k], False))
    return out


class _ForceProblem(ElementwiseProblem):
    def __init__(self, spec: SynthesisSpec):
        super().__init__(n_var=5, n_obj=1, n_ieq_constr=3, xl=spec.lower, xu=spec.upper)
        self.spec = spec

    def _evaluate(self, x, out, *args, **kwargs):
        F, G = self.spec.objectives_and_constraints(x)
        out["F"], out["G"] = [F[0]], G


def best_force(spec: SynthesisSpec, phi_max_values, population: int = 30, generations: int = 30,
               seed: int = 1) -> list[MarginPoint]:
    """The largest worst-case guaranteed force [N] a GA finds for each self-rotation range
    ``phi_max`` [rad], under ``spec``'s constraints (singularity margin, gravity, reach) and
    grids; returned as :class:`MarginPoint` with the force in place of ``mu_p`` (0 if no
    feasible design was found)."""
    from pymoo.algorithms.soo.nonconvex.ga import GA
    from pymoo.optimize import minimize

    out = []
    for phi_max in phi_max_values:
        s = replace(spec, base=replace(spec.base, self_rotation_max=float(phi_max)))
        res = minimize(_ForceProblem(s), GA(pop_size=population, eliminate_duplicates=True), ("n_gen", generations),
                       seed=seed, verbose=False)
        if res.X is not None:
            out.append(MarginPoint(float(phi_max), float(-res.F[0]), np.asarray(res.X), True))
        else:
            out.append(MarginPoint(float(phi_max), 0.0, res.pop.get("X")[0], False))
    return out


def degrees(values) -> list[float]:
    """Radians to degrees (for tables)."""
    return [math.degrees(v) for v in values]
