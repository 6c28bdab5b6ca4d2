"""The figure of a position-control run (:mod:`nhh_pin.analysis.position_tracking`), built with matplotlib's Figure."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from matplotlib.figure import Figure

from .position_census import TwinCensus
from .position_tracking import TrackingResult

__all__ = ["plot_census", "plot_tracking"]


def plot_tracking(runs: Sequence[tuple[str, TrackingResult]], path: str | Path, title: str) -> Path:
    """The handle's path against the reference (first run), the tracking error and the motor torques of every run.

    ``runs`` are ``(label, result)`` pairs (a seed, a design); positions in mm (base frame), errors in mm,
    torques in N m, time in s from the trajectory's start. The tracking stop, if any, is marked.
    """
    fig = Figure(figsize=(11, 8.5))
    fig.suptitle(title, fontsize=10)
    grid = fig.add_gridspec(2, 2)
    ax = fig.add_subplot(grid[0, 0])
    label, first = runs[0]
    ax.plot(first.reference[:, 1] * 1000, first.reference[:, 2] * 1000, "k--", lw=1.0, label="reference")
    ax.plot(first.position[:, 1] * 1000, first.position[:, 2] * 1000, lw=0.9, label=f"handle, true ({label})")
    ax.set_xlabel("handle y [mm]")
    ax.set_ylabel("handle z [mm]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=8)
    ax.set_title("path (base frame, seen along x)", fontsize=9)
    ax.grid(alpha=0.3)
    ax = fig.add_subplot(grid[0, 1])
    for label, res in runs:
        ax.plot(res.t, res.error * 1000, lw=0.8, label=f"{label}: RMS {res.rms * 1000:.3f}, max {res.max * 1000:.3f} mm")
        if res.stop_time is not None:
            ax.axvline(res.stop_time, color="r", lw=0.8, ls=":")
    ax.set_xlabel("time from the trajectory's start [s]")
    ax.set_ylabel("|handle - reference| [mm]")
    ax.set_title("tracking error (true handle position)", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    ax = fig.add_subplot(grid[1, :])
    for k in range(4):
        ax.plot(first.t, first.motor[:, k], lw=0.8, label=f"motor {k + 1}")
    ax.set_xlabel("time from the trajectory's start [s]")
    ax.set_ylabel("motor torque [N m]")
    ax.set_title(f"motor commands ({runs[0][0]})", fontsize=9)
    ax.legend(fontsize=8, ncol=4)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    return out


def plot_census(censuses: Sequence[tuple[str, Sequence[TwinCensus]]], path: str | Path, title: str) -> Path:
    """Each census move's largest position and rate error over their bounds (1 = a tracking stop), per design.

    ``censuses`` are ``(design label, twins)`` pairs (:func:`~nhh_pin.analysis.position_census.position_census`);
    one panel per design, the moves along the handle's path and in joint space marked apart, stops in red.
    """
    fig = Figure(figsize=(5.6 * len(censuses), 5.4))
    fig.suptitle(title, fontsize=10)
    for k, (label, twins) in enumerate(censuses):
        ax = fig.add_subplot(1, len(censuses), k + 1)
        moves = [m for t in twins for m in t.moves]
        for space, marker in (("handle", "o"), ("joint", "s")):
            ms = [m for m in moves if m.space == space and not m.stopped]
            ax.scatter([m.position_ratio for m in ms], [m.rate_ratio for m in ms], marker=marker, s=18, alpha=0.7,
                       label=f"{space} space ({len(ms)} moves)")
        stops = [m for m in moves if m.stopped]
        if stops:
            ax.scatter([m.position_ratio for m in stops], [m.rate_ratio for m in stops], c="r", marker="x", s=40,
                       label=f"tracking stop ({len(stops)})")
        ax.axvline(1.0, color="r", lw=0.8, ls="--")
        ax.axhline(1.0, color="r", lw=0.8, ls="--")
        top = max([1.1] + [m.position_ratio * 1.05 for m in moves] + [m.rate_ratio * 1.05 for m in moves])
        ax.set_xlim(0, top)
        ax.set_ylim(0, top)
        ax.set_aspect("equal")
        ax.set_xlabel("max position error / tracking_bound [-]")
        ax.set_ylabel("max rate error / rate_bound [-]")
        worst = max([0.0] + [max(m.position_ratio, m.rate_ratio) for m in moves])
        ax.set_title(f"{label}: {len(moves)} moves, {sum(t.refused for t in twins)} refused, worst {worst:.2f}",
                     fontsize=9)
        ax.legend(fontsize=7, loc="lower right")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    return out
