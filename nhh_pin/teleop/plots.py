"""PNG figures and the CSV log of teleoperation runs.

Figures are built with :class:`matplotlib.figure.Figure` directly (no ``pyplot``, no backend
switch), as :mod:`nhh_pin.analysis.figures` does. Times in s, lengths in mm or um, forces in N.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ..control import TrackingSettings
from .bilateral import TeleopResult
from .metrics import phase_masks, spans

__all__ = ["plot_clutch", "plot_force", "plot_passivity", "plot_tracking", "write_csv"]


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    fig.savefig(path, dpi=110)
    return path


def _shade(ax: Axes, result: TeleopResult, legend: bool = False) -> None:
    """Shade the clutch (orange), contact (red) and master-not-normal hold (grey) phases."""
    L = result.log
    t = L["t"]
    labelled: set[str] = set()

    def span(a: float, b: float, color: str, alpha: float, label: str) -> None:
        ax.axvspan(a, b, color=color, alpha=alpha, lw=0, label=label if legend and label not in labelled else None)
        labelled.add(label)

    for a, b in result.scenario.clutch:
        span(a, b, "tab:orange", 0.15, "clutch pressed")
    if result.scenario.contact is not None:
        span(*result.scenario.contact, "tab:red", 0.08, "contact phase")
    for a, b in spans(phase_masks(result)["held"], t):
        span(a, b, "0.5", 0.3, "master not in normal operation: slave held")
    ax.set_xlim(t[0], t[-1])


def _title(result: TeleopResult) -> str:
    c = result.config
    return (f"{c.robot}, {c.mapping} mapping 1:{c.scale:g}, delay {c.delay * 1000:.0f} ms, "
            f"passivity {'on' if c.passivity else 'off'}, master IMU {'on' if c.imu else 'off'}")


def plot_tracking(result: TeleopResult, path: str | Path) -> Path:
    """Tip tracking error [mm], RCM error [um] and the master's singularity index, phases shaded."""
    L = result.log
    t = L["t"]
    free = phase_masks(result)["free"]
    fig = Figure(figsize=(9, 8))
    a1, a2, a3 = fig.subplots(3, 1, sharex=True, gridspec_kw={"height_ratios": [3, 2, 2]})
    a1.plot(t, L["tip_error"] * 1e3, lw=0.8, color="tab:blue", label="|tip - received target|")
    rms = np.sqrt(np.mean(L["tip_error"][free] ** 2)) * 1e3 if free.any() else float("nan")
    a1.axhline(rms, color="k", ls="--", lw=0.8, label=f"free-motion RMS {rms:.3f} mm")
    a1.axhline(1.0, color="tab:red", ls=":", lw=1, label="goal 1 mm RMS")
    a1.set_ylabel("tip tracking error [mm]")
    a1.set_yscale("log")
    a1.set_ylim(1e-5, 1e3)  # room above the data for the legend
    _shade(a1, result, legend=True)
    a1.legend(loc="upper center", fontsize=7, ncol=3)
    a1.set_title(f"Slave tip tracking, RCM error, master singularity: {_title(result)}", fontsize=9)
    a2.plot(t, L["rcm_error"] * 1e6, lw=0.8, color="tab:green", label="trocar to shaft line")
    a2.set_ylabel("RCM error [µm]")
    a2.text(0.01, 0.85, f"max {L['rcm_error'].max() * 1e6:.2f} µm (goal 500 µm)", transform=a2.transAxes, fontsize=8)
    _shade(a2, result)
    a2.legend(loc="upper right", fontsize=7)
    ts = TrackingSettings()
    a3.semilogy(t, L["singularity_index"], lw=0.8, color="tab:purple", label="master singularity index (estimate)")
    a3.axhline(ts.uncertain_below, color="tab:red", ls=":", lw=1, label=f"uncertain below {ts.uncertain_below:.0e}")
    a3.axhline(ts.certain_above, color="tab:green", ls=":", lw=1, label=f"certain above {ts.certain_above:.0e}")
    a3.set_ylim(top=10 * max(float(np.nanmax(L["singularity_index"])), ts.certain_above))  # room for the legend
    a3.set_ylabel("index [-]")
    a3.set_xlabel("time [s]")
    _shade(a3, result)
    a3.legend(loc="upper right", fontsize=7, ncol=3)
    fig.tight_layout()
    return _save(fig, path)


def plot_force(result: TeleopResult, path: str | Path) -> Path:
    """The slave's tip force and the master's rendered vs scaled (requested) force [N]."""
    L = result.log
    t = L["t"]
    fig = Figure(figsize=(9, 6))
    a1, a2 = fig.subplots(2, 1, sharex=True)
    a1.plot(t, np.linalg.norm(L["tip_force"], axis=1), color="tab:red", lw=1, label="|tip force| (tissue on the tip)")
    a1.set_ylabel("slave tip force [N]")
    _shade(a1, result, legend=True)
    a1.legend(loc="upper left", fontsize=8)
    a1.set_title(f"Force feedback: {_title(result)}", fontsize=9)
    shaft = L["handle"] / np.maximum(np.linalg.norm(L["handle"], axis=1, keepdims=True), 1e-9)
    req_ax = np.sum(L["requested"] * shaft, axis=1)
    ren_ax = np.sum(L["rendered"] * shaft, axis=1)
    req_lat = np.linalg.norm(L["requested"] - req_ax[:, None] * shaft, axis=1)
    ren_lat = np.linalg.norm(L["rendered"] - ren_ax[:, None] * shaft, axis=1)
    a2.plot(t, req_ax, color="k", lw=2.5, alpha=0.35, label="scaled tip force, along the shaft")
    a2.plot(t, ren_ax, color="tab:blue", lw=0.9, label="rendered by the motors, along the shaft")
    a2.plot(t, req_lat, color="k", lw=2.5, alpha=0.2, label="scaled tip force, lateral")
    a2.plot(t, ren_lat, color="tab:purple", lw=0.9, label="rendered, lateral")
    a2.set_ylabel("master handle force [N]")
    a2.set_xlabel("time [s]")
    _shade(a2, result)
    a2.legend(loc="upper left", fontsize=8, ncol=2)
    fig.tight_layout()
    return _save(fig, path)


def plot_clutch(result: TeleopResult, path: str | Path) -> Path:
    """Distance travelled by the master's handle and the slave's tip [mm], and the clutch events."""
    L = result.log
    t = L["t"]
    hand = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(L["handle"], axis=0), axis=1))] * 1e3
    tip = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(L["tip"], axis=0), axis=1))] * 1e3
    fig = Figure(figsize=(11, 4))
    ax = fig.subplots()
    ax.plot(t, hand, color="tab:blue", label="master handle")
    ax.plot(t, tip, color="tab:green", label="slave tip")
    top = 1.08 * max(float(hand.max()), float(tip.max()), 1e-3)
    ax.set_ylim(0, top)
    for te, kind in result.clutch_events:
        ax.axvline(te, color="tab:orange", ls="--", lw=1)
        ax.text(te, top * 0.97, f" {kind}", color="tab:orange", fontsize=8, va="top")
    _shade(ax, result, legend=True)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("path length travelled [mm]")
    ax.set_title(f"Clutch: the slave holds while the master moves: {_title(result)}", fontsize=9)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)  # outside: clear of the curves and labels
    fig.tight_layout()
    return _save(fig, path)


def plot_passivity(runs: Mapping[str, TeleopResult], path: str | Path) -> Path:
    """The delayed contact with and without the passivity controller: tip force [N] and observed energy [J].

    ``runs`` maps a label to a result.
    """
    fig = Figure(figsize=(9, 6))
    a1, a2 = fig.subplots(2, 1, sharex=True)
    colors = ("tab:red", "tab:blue", "tab:green")
    first = next(iter(runs.values()))
    for (label, r), c in zip(runs.items(), colors, strict=False):
        t = r.log["t"]
        a1.plot(t, np.linalg.norm(r.log["tip_force"], axis=1), color=c, lw=0.9, label=label)
        a2.plot(t, r.log["energy"], color=c, lw=0.9, label=label)
    a1.set_ylabel("slave tip force [N]")
    a1.set_ylim(0, 1.3 * max(float(np.linalg.norm(r.log["tip_force"], axis=1).max()) for r in runs.values()))
    cfg = first.config
    a1.set_title(f"Delayed contact ({cfg.delay * 1000:.0f} ms each way, tissue {cfg.tissue_stiffness:.0f} N/m, "
                 f"1:{cfg.scale:g}): passivity observer/controller", fontsize=9)
    a1.legend(loc="upper right", fontsize=8, ncol=2)
    a2.axhline(0, color="k", lw=0.6)
    a2.set_ylabel("observed energy [J]")
    a2.set_xlabel("time [s]")
    a2.legend(loc="lower left", fontsize=8)
    a1.set_xlim(first.log["t"][0], first.log["t"][-1])
    fig.tight_layout()
    return _save(fig, path)


def write_csv(result: TeleopResult, path: str | Path) -> Path:
    """The per-cycle log as CSV, SI units in the column names."""
    L = result.log
    names = {"handle": ["x_m", "y_m", "z_m"], "hand_target": ["x_m", "y_m", "z_m"], "target": ["x_m", "y_m", "z_m"],
             "tip": ["x_m", "y_m", "z_m"], "tip_force": ["x_N", "y_N", "z_N"], "force_received": ["x_N", "y_N", "z_N"],
             "requested": ["x_N", "y_N", "z_N"], "wanted": ["x_N", "y_N", "z_N"], "rendered": ["x_N", "y_N", "z_N"],
             "motor": ["1_Nm", "2_Nm", "3_Nm", "4_Nm"]}
    scalars = {"t": "t_s", "T": "T_m", "tip_error": "tip_error_m", "rcm_error": "rcm_error_m", "clutch": "clutch",
               "coupled": "coupled", "master_status": "master_status", "singularity_index": "singularity_index",
               "energy": "energy_J", "pc_damping": "pc_damping_Nspm", "ik_ok": "ik_ok", "penetration": "penetration_m",
               "cycle_time": "cycle_time_s", "loop_time": "loop_time_s", "qp_time": "qp_time_s"}
    cols, header = [], []
    for key, name in scalars.items():
        cols.append(L[key][:, None])
        header.append(name)
    for key, suffixes in names.items():
        cols.append(L[key])
        header += [f"{key}_{s}" for s in suffixes]
    nq = L["q_slave"].shape[1]
    cols.append(L["q_slave"])
    header += [f"q{j + 1}_rad" for j in range(nq)]
    np.savetxt(path, np.hstack(cols), delimiter=",", header=",".join(header), comments="", fmt="%.9g")
    return Path(path)
