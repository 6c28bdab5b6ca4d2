"""The verified synthesis end to end and its outputs.

The refine-until-verified loop, the Pareto set files and the comparison table (paper L_op, the
dexterity GA's optimum, the knee design).
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from .candidate import Candidate
from .multiobjective import SynthesisRun, SynthesisSpec, knee_index, run_nsga2
from .paper import PAPER_OPTIMUM_MM
from .performance import WorkspaceGrid
from .verification import Verification, verify

__all__ = ["DEXTERITY_GA_OPTIMUM_MM", "REFERENCE_DESIGNS", "TABLE_METRICS", "Column", "VerifiedSynthesis",
           "comparison_table", "refine", "synthesize_verified", "write_pareto"]

Array = NDArray[np.float64]
#: The optimum of ``nhh-optimize-design`` (the paper's dexterity GA, README "Synthesis") [mm].
DEXTERITY_GA_OPTIMUM_MM = np.array([100.0, 100.0, 20.0, 259.2, 100.0])
#: the paper's L_op and the dexterity GA's optimum [m]
REFERENCE_DESIGNS = {"paper L_op": PAPER_OPTIMUM_MM / 1000, "dexterity GA optimum": DEXTERITY_GA_OPTIMUM_MM / 1000}
TABLE_METRICS = (("force", "guaranteed force [N]", 1.0), ("torsion", "torsion capability [N m]", 1.0),
                 ("gravity_load", "gravity load [% rating]", 100.0), ("apparent_mass", "apparent mass [kg]", 1.0),
                 ("mu_p", "mu_P min [-]", 1.0), ("footprint", "footprint (base radius) [mm]", 1000.0),
                 ("moving_mass", "moving mass [kg]", 1.0))


@dataclass(frozen=True)
class VerifiedSynthesis:
    """The outcome of :func:`synthesize_verified`.

    The last :class:`SynthesisRun`, its spec, the knee's index in the Pareto set (-1 without a
    feasible design) and its :class:`Verification`, and every attempt's ``(grid label, worst gap,
    seconds)``.
    """

    run: SynthesisRun
    spec: SynthesisSpec
    knee: int
    knee_verification: Verification | None
    attempts: list[tuple[str, float, float]]


def refine(grid: WorkspaceGrid) -> WorkspaceGrid:
    """The next optimisation grid: azimuth and self-rotation spacings halved.

    The worst cases sit on the cone's rim at the ends of the stroke, where these two axes decide.
    """
    return WorkspaceGrid(2 * grid.n_psi, grid.n_theta, 2 * (grid.n_phi - 1) + 1, grid.n_T)


def synthesize_verified(spec: SynthesisSpec, population: int = 100, max_generations: int = 200, seed: int = 1,
                        client: Any = None, progress: bool = False, gap_tol: float = 0.05, max_refinements: int = 1,
                        n_random: int = 10_000, batches: int = 0) -> VerifiedSynthesis:
    """NSGA-II on ``spec``, then :func:`verify` the knee, refining the grid while the knee's gap is too large.

    While the knee's worst gap exceeds ``gap_tol`` (and at most ``max_refinements`` times) the
    optimisation grid is refined (:func:`refine`) and NSGA-II runs again. ``client`` and
    ``batches`` as in :func:`~nhh_pin.analysis.multiobjective.run_nsga2`.

    Raises
    ------
    InputError
        ``gap_tol`` not in (0, 1) or ``max_refinements < 0``.
    """
    if not 0 < gap_tol < 1:
        raise InputError(f"gap_tol: expected a share in (0, 1), got {gap_tol!r}")
    if max_refinements < 0:
        raise InputError(f"max_refinements: expected >= 0, got {max_refinements}")
    attempts: list[tuple[str, float, float]] = []
    for attempt in range(max_refinements + 1):
        run = run_nsga2(spec, population, max_generations, seed, client=client, progress=progress, batches=batches)
        if not run.feasible:
            attempts.append((spec.grid.label(), math.nan, run.seconds))
            return VerifiedSynthesis(run, spec, -1, None, attempts)
        k = knee_index(run.F)
        v = verify(Candidate.from_vector(run.X[k], spec.base), spec.grid, spec.mu_grid, n_random=n_random, seed=seed,
                   dense=spec.dense_grid)
        attempts.append((spec.grid.label(), v.worst_gap, run.seconds))
        if v.worst_gap <= gap_tol or attempt == max_refinements:
            return VerifiedSynthesis(run, spec, k, v, attempts)
        spec = replace(spec, grid=refine(spec.grid))
    raise AssertionError("unreachable")  # pragma: no cover


def write_pareto(run: SynthesisRun, spec: SynthesisSpec, out: Path, knee: int) -> tuple[Path, Path]:
    """Write ``pareto.csv`` (one row per design, mm / N / kg) and ``pareto.json`` (SI, settings, history) in ``out``."""
    out = Path(out)
    csv_path, json_path = out / "pareto.csv", out / "pareto.json"
    with csv_path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["L1_mm", "L2_mm", "L3_mm", "a_mm", "H_mm", "force_N", "apparent_mass_kg", "footprint_mm",
                    "mu_p_margin", "gravity_load_margin", "reach_violation_mm", "knee"])
        for i, (x, f, g) in enumerate(zip(run.X, run.F, run.G)):
            w.writerow([*(np.round(1000 * x, 4)), round(-f[0], 6), round(f[1], 6), round(1000 * f[2], 4),
                        round(-g[0], 6), round(-g[1], 6), round(g[2], 6), int(i == knee)])
    data = {"objectives": ["-force [N]", "apparent_mass [kg]", "footprint [m]"],
            "constraints": [f"{spec.mu_p_min} - mu_p", f"gravity_load - {spec.max_gravity_load}", "reach violation [mm]"],
            "X_m": run.X.tolist(), "F": run.F.tolist(), "G": run.G.tolist(), "knee": knee,
            "grid": spec.grid.label(), "mu_grid": None if spec.mu_grid is None else spec.mu_grid.label(),
            "min_platform_radius_m": spec.min_platform_radius, "self_rotation_max_rad": spec.base.self_rotation_max,
            "n_gen": run.n_gen, "n_eval": run.n_eval, "seconds": run.seconds, "termination": run.termination,
            "seed": run.seed, "population": run.population, "max_generations": run.max_generations,
            "history": run.history}
    json_path.write_text(json.dumps(data, indent=1))
    return csv_path, json_path


def comparison_table(verifications: dict[str, Column]) -> str:
    """Markdown table: one column per design (label -> :class:`Column`).

    Each metric's verified worst case with the optimisation-grid claim in brackets.
    """
    labels = list(verifications)
    lines = ["| metric | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    lines.append("| L = [L1, L2, L3, a, H] [mm] | " + " | ".join(
        str(np.round(1000 * verifications[k].design_vector, 1).tolist()) for k in labels) + " |")
    for name, text, scale in TABLE_METRICS:
        cells = []
        for k in labels:
            v = verifications[k].verification
            ver, cl = getattr(v.verified, name) * scale, getattr(v.claimed, name) * scale
            if name == "footprint":
                cells.append(f"{ver:.1f}")
            elif name == "moving_mass":
                cells.append(f"{ver:.3f}")
            else:
                cells.append(f"{ver:.3g} ({cl:.3g})")
        lines.append(f"| {text} | " + " | ".join(cells) + " |")
    lines.append("| unreachable / singular poses (verified) | " + " | ".join(
        f"{verifications[k].verification.verified.n_unreachable} / {verifications[k].verification.verified.n_singular}"
        for k in labels) + " |")
    lines.append("| worst gap claimed vs verified | " + " | ".join(
        _gap_text(verifications[k].verification.worst_gap) for k in labels) + " |")
    return "\n".join(lines)


def _gap_text(gap: float) -> str:
    """A relative gap as a percentage; beyond 1000 % (a singularity the grid missed) as ``> 1000 %``."""
    return "> 1000 %" if not gap <= 10 else f"{100 * gap:.1f} %"


@dataclass(frozen=True)
class Column:
    """A table column: the design vector [m] and its :class:`Verification`."""

    design_vector: Array
    verification: Verification
