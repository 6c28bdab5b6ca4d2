"""Figures of the synthesis: the Pareto front and the singularity-margin trade-off (matplotlib PNGs;
the Agg backend is selected inside each function, never at import)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np


def plot_pareto(F: np.ndarray, marks: dict, path, title: str, knee: int | None = None,
                knee_verified: tuple | None = None, goal: float = 12.0) -> Path:
    """Pareto front: worst-case guaranteed force [N] against worst-case apparent mass [kg],
    coloured by footprint [mm].

    ``F`` (n, 3) minimised objectives ``(-force [N], mass [kg], footprint [m])`` on the
    optimisation grid; ``marks`` maps a label to ``(force [N], mass [kg], note)`` of reference
    designs (drawn at the right edge, with their values in the legend, when their mass is off the
    axis); ``knee`` the index of the knee design in ``F`` and ``knee_verified`` its verified
    ``(force, mass)``; ``goal`` [N] a horizontal line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8.4, 5.6), constrained_layout=True)
    force, mass, foot = -F[:, 0], F[:, 1], 1000 * F[:, 2]
    x_lo, x_hi = 0.8 * mass.min(), 1.25 * mass.max()
    for _f, m, _ in marks.values():
        if np.isfinite(m) and m < 3 * mass.max():
            x_lo, x_hi = min(x_lo, 0.9 * m), max(x_hi, 1.1 * m)
    sc = ax.scatter(mass, force, c=foot, cmap="viridis", s=28, edgecolors="k", linewidths=0.3,
                    label=f"Pareto set ({len(F)} designs, optimisation grid)", zorder=3)
    fig.colorbar(sc, ax=ax, label="footprint: base circumradius [mm]")
    if knee is not None:
        ax.scatter([mass[knee]], [force[knee]], marker="*", s=340, facecolors="none", edgecolors="red", linewidths=1.8,
                   label=f"knee: {force[knee]:.2f} N, {mass[knee]:.3f} kg, {foot[knee]:.0f} mm (grid)", zorder=4)
        if knee_verified is not None:
            ax.scatter([knee_verified[1]], [knee_verified[0]], marker="x", s=80, color="red", zorder=4,
                       label=f"knee verified: {knee_verified[0]:.2f} N, {knee_verified[1]:.3f} kg")
    symbols = iter(["s", "D", "^", "v"])
    for label, (f, m, note) in marks.items():
        off = not (np.isfinite(m) and m <= x_hi)
        ax.scatter([x_hi * 0.985 if off else m], [f], marker=">" if off else next(symbols), s=90, facecolors="none",
                   edgecolors="k", linewidths=1.4, clip_on=False, zorder=4,
                   label=f"{label}: {f:.2f} N, {m:.3g} kg, {note}" + (" (mass off the axis)" if off else ""))
    ax.axhline(goal, color="tab:red", ls="--", lw=1, label=f"goal: {goal:g} N (omega.7 continuous)")
    ax.set_xlim(x_lo, x_hi)
    ax.set_ylim(-0.3, max(goal, force.max()) * 1.08)
    ax.set_xlabel("worst-case lateral apparent mass at the handle [kg]")
    ax.set_ylabel("worst-case guaranteed handle force [N]")
    ax.set_title(title, fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7.5, loc="center right")
    p = Path(path)
    fig.savefig(p, dpi=130)
    plt.close(fig)
    return p


def plot_margin_tradeoff(points, path, mu_min: float = 0.05, mu_goal: float = 0.1, title: str = "",
                         force_points=None, force_goal: float = 12.0, extra_force: dict | None = None) -> Path:
    """Best worst-case ``mu_p`` found against the self-rotation range ``phi_max`` [deg]
    (``points``: :class:`~nhh_pin.analysis.tradeoff.MarginPoint`), and, with ``force_points``, the
    best worst-case guaranteed force [N] found under the synthesis constraints (second panel);
    ``extra_force`` maps a label to ``(phi_max [deg], force [N])`` of other results to mark there."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = 2 if force_points else 1
    fig, axes = plt.subplots(1, n, figsize=(6.2 * n, 4.4), constrained_layout=True, squeeze=False)
    ax = axes[0, 0]
    phi = [math.degrees(p.phi_max) for p in points]
    ax.semilogy(phi, np.maximum([p.mu_p for p in points], 1e-5), "o-", color="tab:blue",
                label="best design found (GA, per range)")
    ax.axhline(mu_min, color="tab:orange", ls="--", label=f"constraint mu_P >= {mu_min:g}")
    ax.axhline(mu_goal, color="tab:green", ls=":", label=f"goal mu_P >= {mu_goal:g}")
    ax.set_xlabel("self-rotation range |phi| <= phi_max [deg]")
    ax.set_ylabel("largest worst-case mu_P over the bounds [-] (log)")
    ax.set_title("singularity margin", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    if force_points:
        ax = axes[0, 1]
        phf = [math.degrees(p.phi_max) for p in force_points]
        ax.plot(phf, [p.mu_p for p in force_points], "o-", color="tab:purple",
                label="best design found (GA: mu_P >= 0.05, gravity <= 50 %)")
        for label, (ph, f) in (extra_force or {}).items():
            ax.plot([ph], [f], "*", ms=14, color="tab:red", label=label)
        ax.axhline(force_goal, color="tab:red", ls="--", label=f"goal {force_goal:g} N")
        ax.set_xlabel("self-rotation range |phi| <= phi_max [deg]")
        ax.set_ylabel("largest worst-case guaranteed force [N]")
        ax.set_title("guaranteed force (0: no feasible design found)", fontsize=10)
        ax.set_ylim(bottom=0)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    p = Path(path)
    fig.savefig(p, dpi=130)
    plt.close(fig)
    return p
