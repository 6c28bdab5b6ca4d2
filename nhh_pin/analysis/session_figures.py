"""A figure of a recorded session (:mod:`nhh_pin.hardware.recording`): the handle's motion, the wrench, the torques.

Built with :class:`matplotlib.figure.Figure` directly (no ``pyplot``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ..hardware.recording import Session, recorded_numbers

__all__ = ["plot_session"]

_FAULTED = ("fault", "recovering", "unhomed")
_LEGEND = {"loc": "lower left", "bbox_to_anchor": (0.0, 1.0), "ncols": 5, "fontsize": 8, "frameon": False}


def plot_session(session: Session, path: str | Path, title: str = "Recorded session") -> Path:
    """Three panels over the session's time [s], written to ``path`` (PNG).

    The readings (joint angles [deg], the insertion [mm]), the wanted wrench's force [N], the motor torques
    [mN m]; the cycles not in normal operation are shaded, the watchdog's events marked.
    """
    cycles = session.cycles
    t = np.array([recorded_numbers(c["t"], 1)[0] for c in cycles])
    finite = np.flatnonzero(np.isfinite(t))
    t = t - (t[finite[0]] if finite.size else 0.0)
    readings = np.array([recorded_numbers(c["readings"], 4) for c in cycles])
    wanted = np.array([recorded_numbers(c["wanted"], 6) for c in cycles])
    torques = np.array([recorded_numbers(c["torques"], 4) for c in cycles])
    faulted = np.array([c["status"] in _FAULTED for c in cycles])
    fig = Figure(figsize=(9.0, 7.5), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    for k, name in enumerate(("theta1", "theta2", "theta3")):
        axes[0].plot(t, np.degrees(readings[:, k]), label=name)
    ax_t = axes[0].twinx()
    ax_t.plot(t, 1000 * readings[:, 3], "k--", label="T")
    axes[0].set_ylabel("joint angle [deg]")
    ax_t.set_ylabel("insertion T [mm]")
    lines = axes[0].get_legend_handles_labels()
    extra = ax_t.get_legend_handles_labels()
    axes[0].legend(lines[0] + extra[0], lines[1] + extra[1], **_LEGEND)
    for k, name in enumerate("xyz"):
        axes[1].plot(t, wanted[:, k], label=f"F{name}")
    axes[1].set_ylabel("wanted force [N]")
    axes[1].legend(**_LEGEND)
    for k in range(4):
        axes[2].plot(t, 1000 * torques[:, k], label=f"motor {k + 1}")
    axes[2].set_ylabel("motor torque [mN m]")
    axes[2].set_xlabel("time [s]")
    axes[2].legend(**_LEGEND)
    for ax in axes:
        ax.grid(alpha=0.3)
        if faulted.any():
            ax.fill_between(t, 0, 1, where=faulted, transform=ax.get_xaxis_transform(), color="tab:red", alpha=0.12,
                            step="mid", label=None)
    first: dict[str, float] = {}
    for e in session.events:
        te = e["timestamp"]["sec"] + 1e-9 * e["timestamp"]["nsec"] - float(cycles[0]["t"])
        first.setdefault(e["name"], te)
    for k, (name, te) in enumerate(first.items()):
        axes[2].annotate(name, (te, 0.06 + 0.45 * (k % 2)), xycoords=("data", "axes fraction"), fontsize=7,
                         rotation=90, va="bottom", color="tab:red", bbox={"fc": "white", "ec": "none", "alpha": 0.8})
    fig.suptitle(f"{title} ({len(cycles)} cycles; shaded: fault, recovery or unhomed)")
    path = Path(path)
    fig.savefig(path, dpi=110)
    return path
