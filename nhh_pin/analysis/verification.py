"""Verified worst cases: a design re-evaluated far more densely than the optimisation saw it.

:func:`verify` evaluates a design on the optimisation grid (the *claimed* worst cases), then on
a dense grid (by default the optimisation grid with every spacing divided by ``factor``, 4; a
dense grid given must contain the optimisation grid's nodes), on ``n_random`` random poses, and
finally polishes each metric's worst case by a local pattern search: around each of the few
worst poses found, the 3^4 poses at plus or minus one step on each axis (first step: one dense
spacing) are evaluated, the search re-centred on the worst and the step halved, eight times. The
*verified* worst case of each metric is the worst over all of these poses. Its relative ``gap``
to the claimed value (``(claimed - verified) / |claimed|`` for a metric to maximise, the opposite
for one to minimise; >= 0 since the dense grid contains the optimisation grid) says whether the
optimisation grid was fine enough.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import InputError
from ..model import Design
from .mass_model import MassModel, mass_model
from .performance import (
    METRIC_SENSE,
    Performance,
    PoseMetrics,
    WorkspaceGrid,
    dexterity_scan,
    evaluate,
    pose_metrics,
    random_poses,
    summarize,
)

__all__ = ["GAP_METRICS", "Verification", "relative_gap", "verify"]

#: metrics whose gap is checked against the tolerance (the design objectives and constraints)
GAP_METRICS = ("force", "torsion", "gravity_load", "apparent_mass", "mu_p")


@dataclass(frozen=True)
class Verification:
    """``claimed`` (optimisation grid) and ``verified`` :class:`Performance`, and how they differ.

    The relative ``gap`` per metric, the grids, the number of random and polishing poses and the
    time [s].
    """

    claimed: Performance
    verified: Performance
    gap: dict[str, float]
    grid: WorkspaceGrid
    dense: WorkspaceGrid
    mu_grid: WorkspaceGrid | None
    n_random: int
    n_polish: int
    seconds: float

    @property
    def worst_gap(self) -> float:
        """Largest gap over :data:`GAP_METRICS`."""
        return max(self.gap[k] for k in GAP_METRICS)

    def as_dict(self) -> dict[str, Any]:
        """Plain-data view (for JSON)."""
        return {"claimed": self.claimed.as_dict(), "verified": self.verified.as_dict(), "gap": dict(self.gap),
                "grid": self.grid.label(), "dense_grid": self.dense.label(),
                "mu_grid": None if self.mu_grid is None else self.mu_grid.label(), "n_random": self.n_random,
                "n_polish": self.n_polish, "seconds": self.seconds}


def relative_gap(name: str, claimed: float, verified: float) -> float:
    """How much the claimed worst case of metric ``name`` overstates the verified one (>= 0)."""
    diff = (claimed - verified) if METRIC_SENSE[name] > 0 else (verified - claimed)
    if diff <= 0:
        return 0.0
    if not math.isfinite(diff):
        return math.inf
    return diff / abs(claimed) if claimed != 0 else math.inf


def _zoom(design: Design, model: MassModel, metrics: PoseMetrics, name: str, spacing: tuple[float, ...], k_starts: int,
          iterations: int, limits: ArrayLike | None, char_length: float | None) -> PoseMetrics:
    """Local refinement of the worst poses of metric ``name`` (see the module docstring)."""
    lo = np.array([-np.inf, 0.0, -design.self_rotation_max, design.stroke_range[0]])
    hi = np.array([np.inf, design.cone_half_angle, design.self_rotation_max, design.stroke_range[1]])
    v = getattr(metrics, name)
    order = np.argsort(METRIC_SENSE[name] * v)  # worst first
    starts = np.stack([metrics.psi, metrics.theta, metrics.phi, metrics.T], axis=-1)[order[:k_starts]]
    steps = np.linspace(-1.0, 1.0, 3)
    offsets = np.stack(np.meshgrid(steps, steps, steps, steps, indexing="ij"), axis=-1).reshape(-1, 4)
    half = np.asarray(spacing, dtype=float)
    found = []
    for _ in range(iterations):
        pts = np.clip(starts[:, None, :] + offsets[None] * half, lo, hi).reshape(-1, 4)
        m = pose_metrics(design, pts[:, 0], pts[:, 1], pts[:, 2], pts[:, 3], limits=limits, char_length=char_length,
                         model=model)
        found.append(m)
        val = getattr(m, name).reshape(len(starts), -1)
        best = np.argmin(val, axis=1) if METRIC_SENSE[name] > 0 else np.argmax(val, axis=1)
        starts = pts.reshape(len(starts), -1, 4)[np.arange(len(starts)), best]
        half = half / 2
    return PoseMetrics.concatenate(found)


def verify(design: Design, grid: WorkspaceGrid, mu_grid: WorkspaceGrid | None = None, factor: int = 4,
           n_random: int = 10_000, seed: int = 0, polish: bool = True, k_starts: int = 4,
           limits: ArrayLike | None = None, char_length: float | None = None,
           dense: WorkspaceGrid | None = None) -> Verification:
    """:class:`Verification` of ``design`` whose optimisation used ``grid`` (and the singularity scan ``mu_grid``).

    ``design`` is a :class:`~nhh_pin.Design` or a :class:`~nhh_pin.analysis.candidate.Candidate`;
    the dense grids are ``dense`` (default: ``grid`` refined by ``factor``) and ``mu_grid`` refined
    by ``factor``.

    Raises
    ------
    InputError
        ``n_random < 0``, ``k_starts < 1``, a ``dense`` grid that does not contain ``grid`` (and a
        bad ``factor``, see :meth:`WorkspaceGrid.refined`).
    """
    if n_random < 0:
        raise InputError(f"n_random: expected >= 0 random poses, got {n_random}")
    if k_starts < 1:
        raise InputError(f"k_starts: expected >= 1 starting poses of the pattern search, got {k_starts}")
    t0 = time.perf_counter()
    model = mass_model(design)
    claimed = evaluate(design, grid=grid, mu_grid=mu_grid, limits=limits, char_length=char_length)
    dense = grid.refined(factor) if dense is None else dense
    if not dense.contains(grid):
        raise InputError(f"dense: expected a grid that contains the optimisation grid {grid.label()}, got {dense.label()}")
    parts = [pose_metrics(design, *dense.poses(design), limits=limits, char_length=char_length, model=model)]
    if n_random:
        parts.append(pose_metrics(design, *random_poses(design, n_random, np.random.default_rng(seed)),
                                  limits=limits, char_length=char_length, model=model))
    allm = PoseMetrics.concatenate(parts)
    n_polish = 0
    if polish:
        lo_T, hi_T = design.stroke_range
        spacing = (2 * math.pi / dense.n_psi, design.cone_half_angle / (dense.n_theta - 1),
                   2 * design.self_rotation_max / (dense.n_phi - 1), (hi_T - lo_T) / (dense.n_T - 1))
        zoomed = [_zoom(design, model, allm, name, spacing, k_starts, 8, limits, char_length) for name in GAP_METRICS]
        n_polish = sum(z.psi.size for z in zoomed)
        allm = PoseMetrics.concatenate([allm] + zoomed)
    verified = summarize(design, allm, model)
    if mu_grid is not None:
        scan = dexterity_scan(design, mu_grid.refined(factor), char_length)
        where = dict(verified.worst_pose)
        if scan.mu_p < verified.mu_p:
            where["mu_p"] = scan.worst_pose
        verified = replace(verified, mu_p=min(verified.mu_p, scan.mu_p), worst_pose=where,
                           reach_violation=max(verified.reach_violation, scan.reach_violation),
                           n_unreachable=verified.n_unreachable + scan.n_unreachable,
                           n_poses=verified.n_poses + scan.n_poses)
    gap = {name: relative_gap(name, getattr(claimed, name), getattr(verified, name)) for name in METRIC_SENSE}
    return Verification(claimed=claimed, verified=verified, gap=gap, grid=grid, dense=dense, mu_grid=mu_grid,
                        n_random=n_random,
                        n_polish=n_polish, seconds=time.perf_counter() - t0)
