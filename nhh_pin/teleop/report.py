"""What the ``nhh-teleoperate`` job does: run, plot, log, summarise; the passivity experiment; the meshcat view."""

from __future__ import annotations

import os
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ..model import Device
from .bilateral import TeleopConfig, TeleopResult, simulate_teleoperation
from .metrics import summary
from .plots import plot_clutch, plot_force, plot_passivity, plot_tracking, write_csv
from .scenario import Scenario
from .scene import MasterView, TeleopViewer

__all__ = ["REPORT_FILES", "format_summary", "load_average", "oscillation", "passivity_experiment", "run_report",
           "show_meshcat"]

#: The files :func:`run_report` writes (after the prefix).
REPORT_FILES = ("tracking.png", "force.png", "clutch.png", "log.csv")


def load_average() -> float:
    """The 1-minute load average of the machine (NaN where the OS does not tell)."""
    try:
        return float(os.getloadavg()[0])
    except OSError:  # pragma: no cover - not on Linux/macOS
        return float("nan")


def run_report(device: Device, cfg: TeleopConfig, scenario: Scenario, out: Path, prefix: str = "teleop_",
               progress: bool = False, record: Path | None = None) -> tuple[TeleopResult, dict[str, Any]]:
    """Simulate, then write ``{prefix}tracking.png``, ``force.png``, ``clutch.png`` and ``log.csv`` in ``out``.

    ``record``: also record the master's loop to this MCAP file.

    Returns the result and its :func:`~nhh_pin.teleop.metrics.summary` (plus ``load_before``,
    ``load_after``: the 1-minute load average around the run).
    """
    out.mkdir(parents=True, exist_ok=True)
    load0 = load_average()
    res = simulate_teleoperation(device, cfg, scenario, progress=progress, record=record)
    s = summary(res)
    s["load_before"], s["load_after"] = load0, load_average()
    plot_tracking(res, out / f"{prefix}tracking.png")
    plot_force(res, out / f"{prefix}force.png")
    plot_clutch(res, out / f"{prefix}clutch.png")
    write_csv(res, out / f"{prefix}log.csv")
    return res, s


def passivity_experiment(device: Device, cfg: TeleopConfig, out: Path, delay: float = 0.05, stiffness: float = 1000.0,
                         duration: float = 4.0, prefix: str = "teleop_") -> dict[str, tuple[TeleopResult, dict[str, Any]]]:
    """The delayed contact without and with the passivity controller; writes ``{prefix}passivity.png``.

    The hand pushes the tip ``0.02`` m into a tissue of ``stiffness`` [N/m] from 0.5 s on, with
    ``delay`` [s] each way. Returns label -> (result, summary).
    """
    out.mkdir(parents=True, exist_ok=True)
    sc = Scenario(duration=duration, clutch=(), contact=(0.5, duration), target_penetration=0.02)
    runs = {}
    for pc in (False, True):
        c = replace(cfg, delay=delay, passivity=pc, tissue_stiffness=stiffness, obstacle=False)
        r = simulate_teleoperation(device, c, sc)
        runs[f"{delay * 1000:.0f} ms, passivity controller {'on' if pc else 'off'}"] = r
    plot_passivity(runs, out / f"{prefix}passivity.png")
    return {k: (r, summary(r)) for k, r in runs.items()}


def oscillation(result: TeleopResult, window: tuple[float, float]) -> float:
    """Peak-to-peak of the tip force norm [N] within ``window`` [s]."""
    L = result.log
    w = (L["t"] >= window[0]) & (L["t"] <= window[1])
    return float(np.ptp(np.linalg.norm(L["tip_force"][w], axis=1)))


def format_summary(s: dict[str, Any], cfg: TeleopConfig) -> str:
    """The summary table of :func:`~nhh_pin.teleop.metrics.summary` (mm, um, %)."""
    rows = [
        ("RCM error max / RMS", f"{s['rcm_max'] * 1e3:.4f} / {s['rcm_rms'] * 1e3:.4f} mm", "<= 0.5 mm max"),
        ("tip error, free motion RMS / max", f"{s['tip_rms_free'] * 1e3:.3f} / {s['tip_max_free'] * 1e3:.3f} mm",
         "<= 1 mm RMS"),
    ]
    if "force_error" in s:
        rows.append(("steady contact: rendered vs scaled", f"{s['force_rendered']:.3f} N vs {s['force_scaled']:.3f} N "
                     f"(rel. error {s['force_error']:.1e})", "<= 5 %"))
        rows.append(("  tip force, penetration", f"{s['tip_force_steady']:.3f} N, {s['penetration_steady'] * 1e3:.2f} mm "
                     f"(vs tissue law: rel. {s.get('tissue_law_error', float('nan')):.1e})", "independent"))
        rows.append(("  axial force vs k_f/k x tip force . d", f"rel. error {s['axial_error']:.1e}", "independent"))
        rows.append(("  hand spring + rendered force", f"rel. {s['hand_balance_error']:.1e} of the rendered",
                     "equilibrium"))
    unc = s["uncertain_stretches"]
    stretches = ", ".join(f"{a:.3f}-{b:.3f}" for a, b in unc[:4]) + (" ..." if len(unc) > 4 else "")
    faults = ", ".join(f"{k} {v}" for k, v in s["fault_counts"].items()) or "none"
    rows += [
        ("master motor command max", f"{s['motor_ratio_max'] * 100:.1f} % of limit", "<= 100 %"),
        ("slave joints within limits", str(s["slave_within_limits"]), "True"),
        ("slave joint speed max", f"{s['slave_speed_ratio_max'] * 100:.1f} % of limit", "<= 100 %"),
        ("IK holds", f"{s['ik_holds']}", "0"),
        ("master near-singular (uncertain)", f"{len(unc)} stretch(es), {s['uncertain_time']:.3f} s"
         + (f": {stretches} s" if unc else ""), "slave holds"),
        ("master watchdog events / faulty cycles", f"{s['watchdog_events']} / {faults}", "pose_lost 0"),
        ("slave held for the master", f"{s['holds_for_master']} time(s), coupled {s['coupled_share'] * 100:.1f} % "
         "of cycles", ""),
        ("teleop cycle median / p99 (wall)", f"{s['cycle_median'] * 1e6:.0f} / {s['cycle_p99'] * 1e6:.0f} us "
         f"({s['cycles']} cycles)", "median <= 400 us"),
        ("teleop cycle median / p99 (CPU)", f"{s['cycle_cpu_median'] * 1e6:.0f} / {s['cycle_cpu_p99'] * 1e6:.0f} us",
         ""),
        ("  master haptic loop median / p99", f"{s['loop_median'] * 1e6:.0f} / {s['loop_p99'] * 1e6:.0f} us", ""),
        ("  mapping + clutch, slave side medians", f"{s['map_median'] * 1e6:.0f}, {s['slave_median'] * 1e6:.0f} us", ""),
        ("  slave QP solve median / p99", f"{s['qp_median'] * 1e6:.0f} / {s['qp_p99'] * 1e6:.0f} us "
         f"({cfg.solver})", ""),
    ]
    if "load_before" in s:
        rows.append(("load average (1 min) before / after", f"{s['load_before']:.2f} / {s['load_after']:.2f} "
                     f"on {os.cpu_count()} cores", ""))
    w = max(len(r[0]) for r in rows)
    w2 = max(len(r[1]) for r in rows)
    head = (f"{cfg.robot}, {cfg.mapping} mapping 1:{cfg.scale:g}, delay {cfg.delay * 1000:.0f} ms, passivity "
            f"{'on' if cfg.passivity else 'off'}, ik {cfg.ik}, servo tau {cfg.servo_tau * 1000:.0f} ms, master IMU "
            f"{'on' if cfg.imu else 'off'}")
    lines = [head, f"{'figure':>{w}} | {'measured':<{w2}} | goal"]
    lines += [f"{a:>{w}} | {b:<{w2}} | {c}" for a, b, c in rows]
    return "\n".join(lines)


def show_meshcat(master: MasterView, result: TeleopResult, out: Path, page: str = "teleop_scene.html",
                 frames: int = 200, dt: float = 0.02) -> Path:
    """Play the run in meshcat, then export the last frame as a self-contained page.

    ``master`` is the nHH's viewer (:class:`nhh_pin.viz.Viewer`); master and slave are shown side
    by side with the trocar and the tissue. The server is stopped (by PID) before returning.
    """
    L = result.log
    idx = np.linspace(0, L["t"].size - 1, frames).astype(int)
    with TeleopViewer(master, result.slave, result.tissue) as view:
        print(f"meshcat: {view.url}")
        for k in idx:
            view.show_slave(L["q_slave"][k])
            view.show_master(L["q_master"][k])
            time.sleep(dt)
        return view.export(out / page)
