"""PNG figures of teleoperation runs (matplotlib, Agg backend chosen inside each function)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .metrics import phase_masks


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _spans(mask: np.ndarray, t: np.ndarray) -> list:
    """``(start, end)`` times [s] of the runs of True in ``mask``."""
    m = np.r_[False, mask, False].astype(int)
    d = np.diff(m)
    return [(t[a], t[min(b, t.size - 1)]) for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1))]


def _shade(ax, result, legend: bool = False) -> None:
    """Shade the clutch (orange), contact (red) and master-fault hold (grey) phases."""
    L = result.log
    t = L["t"]
    labelled = set()

    def span(a, b, color, alpha, label):
        ax.axvspan(a, b, color=color, alpha=alpha, lw=0, label=label if legend and label not in labelled else None)
        labelled.add(label)

    for a, b in result.scenario.clutch:
        span(a, b, "tab:orange", 0.15, "clutch pressed")
    if result.scenario.contact is not None:
        span(*result.scenario.contact, "tab:red", 0.08, "contact phase")
    for a, b in _spans((L["coupled"] == 0) & (L["clutch"] == 0), t):
        span(a, b, "0.5", 0.3, "master watchdog fault: slave held")
    ax.set_xlim(t[0], t[-1])


def _title(result) -> str:
    c = result.config
    return (f"{c.robot}, {c.mapping} mapping 1:{c.scale:g}, delay {c.delay * 1000:.0f} ms, "
            f"passivity {'on' if c.passivity else 'off'}")


def plot_tracking(result, path: str | Path) -> Path:
    """Tip tracking error [mm] and RCM error [um] over the run, clutch and contact phases shaded."""
    plt = _pyplot()
    L = result.log
    t = L["t"]
    free = phase_masks(result)["free"]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    a1.plot(t, L["tip_error"] * 1e3, lw=0.8, color="tab:blue", label="|tip - received target|")
    rms = np.sqrt(np.mean(L["tip_error"][free] ** 2)) * 1e3
    a1.axhline(rms, color="k", ls="--", lw=0.8, label=f"free-motion RMS {rms:.3f} mm")
    a1.axhline(1.0, color="tab:red", ls=":", lw=1, label="goal 1 mm RMS")
    a1.set_ylabel("tip tracking error [mm]")
    _shade(a1, result, legend=True)
    a1.legend(loc="upper right", fontsize=8, ncol=2)
    a1.set_title(f"Slave tip tracking and RCM error — {_title(result)}", fontsize=10)
    a2.plot(t, L["rcm_error"] * 1e6, lw=0.8, color="tab:green", label="trocar to shaft line")
    a2.set_ylabel("RCM error [µm]")
    a2.set_xlabel("time [s]")
    a2.text(0.01, 0.9, f"max {L['rcm_error'].max() * 1e6:.2f} µm (goal 500 µm)", transform=a2.transAxes, fontsize=8)
    _shade(a2, result)
    a2.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_force(result, path: str | Path) -> Path:
    """The slave's tip force and the master's rendered vs scaled (requested) force [N]."""
    plt = _pyplot()
    L = result.log
    t = L["t"]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    a1.plot(t, np.linalg.norm(L["tip_force"], axis=1), color="tab:red", lw=1, label="|tip force| (tissue on the tip)")
    a1.set_ylabel("slave tip force [N]")
    _shade(a1, result, legend=True)
    a1.legend(loc="upper left", fontsize=8)
    a1.set_title(f"Force feedback — {_title(result)}", fontsize=10)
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
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_clutch(result, path: str | Path) -> Path:
    """Distance travelled by the master's handle and the slave's tip [mm] and the clutch events."""
    plt = _pyplot()
    L = result.log
    t = L["t"]
    hand = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(L["handle"], axis=0), axis=1))] * 1e3
    tip = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(L["tip"], axis=0), axis=1))] * 1e3
    fig, ax = plt.subplots(figsize=(9, 4))
    ax.plot(t, hand, color="tab:blue", label="master handle")
    ax.plot(t, tip, color="tab:green", label="slave tip")
    for te, kind in result.clutch_events:
        ax.axvline(te, color="tab:orange", ls="--", lw=1)
        ax.text(te, ax.get_ylim()[1] * 0.95, f" {kind}", color="tab:orange", fontsize=8, va="top")
    _shade(ax, result, legend=True)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("path length travelled [mm]")
    ax.set_title(f"Clutch: the slave holds while the master moves — {_title(result)}", fontsize=10)
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_passivity(runs: dict, path: str | Path) -> Path:
    """The delayed contact with and without the passivity controller: tip force [N] and observed
    energy [J]. ``runs`` maps a label to a result."""
    plt = _pyplot()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    colors = ("tab:red", "tab:blue", "tab:green")
    first = next(iter(runs.values()))
    for (label, r), c in zip(runs.items(), colors):
        t = r.log["t"]
        a1.plot(t, np.linalg.norm(r.log["tip_force"], axis=1), color=c, lw=0.9, label=label)
        a2.plot(t, r.log["energy"], color=c, lw=0.9, label=label)
    a1.set_ylabel("slave tip force [N]")
    a1.set_ylim(top=1.3 * max(np.linalg.norm(r.log["tip_force"], axis=1).max() for r in runs.values()))
    cfg = first.config
    a1.set_title(f"Delayed contact ({cfg.delay * 1000:.0f} ms each way, tissue {cfg.tissue_stiffness:.0f} N/m, "
                 f"1:{cfg.scale:g}): passivity observer/controller", fontsize=10)
    a1.legend(loc="upper right", fontsize=8, ncol=2)
    a2.axhline(0, color="k", lw=0.6)
    a2.set_ylabel("observed energy [J]")
    a2.set_xlabel("time [s]")
    a2.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def write_csv(result, path: str | Path) -> Path:
    """The per-cycle log as CSV, SI units in the column names."""
    L = result.log
    names = {"handle": ["x_m", "y_m", "z_m"], "hand_target": ["x_m", "y_m", "z_m"], "target": ["x_m", "y_m", "z_m"],
             "tip": ["x_m", "y_m", "z_m"], "tip_force": ["x_N", "y_N", "z_N"], "force_received": ["x_N", "y_N", "z_N"],
             "requested": ["x_N", "y_N", "z_N"], "wanted": ["x_N", "y_N", "z_N"], "rendered": ["x_N", "y_N", "z_N"],
             "motor": ["1_Nm", "2_Nm", "3_Nm", "4_Nm"]}
    scalars = {"t": "t_s", "T": "T_m", "tip_error": "tip_error_m", "rcm_error": "rcm_error_m", "clutch": "clutch",
               "energy": "energy_J", "pc_damping": "pc_damping_Nspm", "ik_ok": "ik_ok", "penetration": "penetration_m",
               "cycle_time": "cycle_time_s", "qp_time": "qp_time_s"}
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
