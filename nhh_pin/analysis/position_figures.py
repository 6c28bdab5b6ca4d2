"""The figure of a position-control run (:mod:`nhh_pin.analysis.position_tracking`), built with matplotlib's Figure."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from matplotlib.figure import Figure

from .position_tracking import TrackingResult

__all__ = ["plot_tracking"]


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
