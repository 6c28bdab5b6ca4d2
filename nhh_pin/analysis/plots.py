"""Figures of the synthesis: the Pareto front and the singularity-margin trade-off (matplotlib PNGs;
the Agg backend is selected inside each function, never at import)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np


def plot_pareto(F: np.ndarray, marks: dict, path, title: str, knee: int | None = None) -> Path:
    """Pareto front: worst-case guaranteed force [N] against worst-case apparent mass [kg],
    coloured by footprint [mm].

    ``F`` (n, 3) minimised objectives ``(-force [N], mass [kg], footprint [m])``; ``marks`` maps a
    label to ``(force [N], mass [kg], note)`` of reference designs (e.g. the paper's L_op);
    ``knee`` the index of the knee design in ``F``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8.0, 5.6), constrained_layout=True)
    force, mass, foot = -F[:, 0], F[:, 1], 1000 * F[:, 2]
    sc = ax.scatter(mass, force, c=foot, cmap="viridis", s=28, edgecolors="k", linewidths=0.3, label="Pareto set")
    fig.colorbar(sc, ax=ax, label="footprint: base circumradius [mm]")
    if knee is not None:
        ax.scatter([mass[knee]], [force[knee]], marker="*", s=320, facecolors="none", edgecolors="red", linewidths=1.8,
                   label=f"knee: {force[knee]:.2f} N, {mass[knee]:.3f} kg, {foot[knee]:.0f} mm")
    symbols = iter(["s", "D", "^", "v"])
    for label, (f, m, note) in marks.items():
        ax.scatter([m], [f], marker=next(symbols), s=80, facecolors="none", edgecolors="k", linewidths=1.4,
                   label=f"{label}: {f:.2f} N, {m:.3g} kg ({note})")
    ax.axhline(12.0, color="tab:red", ls="--", lw=1, label="goal: 12 N (omega.7 continuous)")
    ax.set_xscale("log")
    ax.set_xlabel("worst-case lateral apparent mass at the handle [kg] (log)")
    ax.set_ylabel("worst-case guaranteed handle force [N]")
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7.5, loc="best")
    p = Path(path)
    fig.savefig(p, dpi=130)
    plt.close(fig)
    return p


def plot_margin_tradeoff(points, path, mu_min: float = 0.05, mu_goal: float = 0.1, title: str = "") -> Path:
    """Best worst-case ``mu_p`` found against the self-rotation range ``phi_max`` [deg]
    (``points``: :class:`~nhh_pin.analysis.tradeoff.MarginPoint`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 4.4), constrained_layout=True)
    phi = [math.degrees(p.phi_max) for p in points]
    mu = [p.mu_p for p in points]
    ax.semilogy(phi, np.maximum(mu, 1e-5), "o-", color="tab:blue", label="best design found (GA, per range)")
    ax.axhline(mu_min, color="tab:orange", ls="--", label=f"constraint mu_P >= {mu_min:g}")
    ax.axhline(mu_goal, color="tab:green", ls=":", label=f"goal mu_P >= {mu_goal:g}")
    ax.set_xlabel("self-rotation range |phi| <= phi_max [deg]")
    ax.set_ylabel("largest worst-case mu_P over the bounds [-] (log)")
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    p = Path(path)
    fig.savefig(p, dpi=130)
    plt.close(fig)
    return p
