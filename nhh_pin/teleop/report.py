"""What ``scripts/teleoperate.py`` does: run, plot, log, summarise (and the passivity experiment,
the benchmarks and the meshcat view)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from .bilateral import TeleopConfig, simulate_teleoperation
from .metrics import summary
from .plots import plot_clutch, plot_force, plot_passivity, plot_tracking, write_csv
from .scenario import Scenario


def run_report(device, cfg: TeleopConfig, scenario: Scenario, out: Path, prefix: str = "teleop_",
               progress: bool = False):
    """Simulate, write ``{prefix}tracking.png``, ``force.png``, ``clutch.png`` and ``log.csv`` in
    ``out``; return ``(result, summary)``."""
    out.mkdir(parents=True, exist_ok=True)
    res = simulate_teleoperation(device, cfg, scenario, progress=progress)
    plot_tracking(res, out / f"{prefix}tracking.png")
    plot_force(res, out / f"{prefix}force.png")
    plot_clutch(res, out / f"{prefix}clutch.png")
    write_csv(res, out / f"{prefix}log.csv")
    return res, summary(res)


def passivity_experiment(device, cfg: TeleopConfig, out: Path, delay: float = 0.05, stiffness: float = 1000.0,
                         duration: float = 4.0, prefix: str = "teleop_"):
    """The delayed contact without and with the passivity controller (the hand pushes into the
    tissue from 0.5 s on); writes ``{prefix}passivity.png``; returns label -> (result, summary)."""
    out.mkdir(parents=True, exist_ok=True)
    sc = Scenario(duration=duration, clutch=(), contact=(0.5, duration), target_penetration=0.02)
    runs = {}
    for pc in (False, True):
        c = replace(cfg, delay=delay, passivity=pc, tissue_stiffness=stiffness, obstacle=False)
        r = simulate_teleoperation(device, c, sc)
        runs[f"{delay * 1000:.0f} ms, passivity controller {'on' if pc else 'off'}"] = r
    plot_passivity(runs, out / f"{prefix}passivity.png")
    return {k: (r, summary(r)) for k, r in runs.items()}


def oscillation(result, window: tuple[float, float]) -> float:
    """Peak-to-peak of the tip force norm [N] within ``window`` [s]."""
    L = result.log
    w = (L["t"] >= window[0]) & (L["t"] <= window[1])
    return float(np.ptp(np.linalg.norm(L["tip_force"][w], axis=1)))


def format_summary(s: dict, cfg: TeleopConfig) -> str:
    """The summary table (mm, us, %)."""
    rows = [
        ("RCM error max / RMS", f"{s['rcm_max'] * 1e3:.4f} / {s['rcm_rms'] * 1e3:.4f} mm", "<= 0.5 mm max"),
        ("tip error, free motion RMS / max", f"{s['tip_rms_free'] * 1e3:.3f} / {s['tip_max_free'] * 1e3:.3f} mm",
         "<= 1 mm RMS"),
    ]
    if "force_error" in s:
        rows.append(("steady contact: rendered vs scaled", f"{s['force_rendered']:.3f} N vs {s['force_scaled']:.3f} N "
                     f"(rel. error {s['force_error']:.1e})", "<= 5 %"))
        rows.append(("  tip force, penetration", f"{s['tip_force_steady']:.3f} N, {s['penetration_steady'] * 1e3:.2f} mm",
                     ""))
        rows.append(("  axial force vs k_f/k x tip force . d", f"rel. error {s['axial_error']:.1e}", "independent"))
        rows.append(("  hand spring + rendered force", f"rel. {s['hand_balance_error']:.1e} of the rendered",
                     "equilibrium"))
    rows += [
        ("master motor command max", f"{s['motor_ratio_max'] * 100:.1f} % of limit", "<= 100 %"),
        ("slave joints within limits", str(s["slave_within_limits"]), "True"),
        ("slave joint speed max", f"{s['slave_speed_ratio_max'] * 100:.1f} % of limit", "<= 100 %"),
        ("IK holds / master watchdog events", f"{s['ik_holds']} / {s['watchdog_events']}", "0 / 0"),
        ("slave held for a master fault", f"{s['hold_events'] // 2} time(s), coupled {s['coupled_share'] * 100:.1f} % "
         "of cycles", ""),
        ("teleop cycle median / p99 (wall)", f"{s['cycle_median'] * 1e6:.0f} / {s['cycle_p99'] * 1e6:.0f} us "
         f"({s['cycles']} cycles)", "median <= 400 us"),
        ("teleop cycle median / p99 (CPU)", f"{s['cycle_cpu_median'] * 1e6:.0f} / {s['cycle_cpu_p99'] * 1e6:.0f} us",
         ""),
        ("  master haptic loop median", f"{s['loop_median'] * 1e6:.0f} us", ""),
        ("  slave QP solve median / p99", f"{s['qp_median'] * 1e6:.0f} / {s['qp_p99'] * 1e6:.0f} us "
         f"({cfg.solver})", ""),
    ]
    w = max(len(r[0]) for r in rows)
    w2 = max(len(r[1]) for r in rows)
    head = (f"{cfg.robot}, {cfg.mapping} mapping 1:{cfg.scale:g}, delay {cfg.delay * 1000:.0f} ms, passivity "
            f"{'on' if cfg.passivity else 'off'}, ik {cfg.ik}, servo tau {cfg.servo_tau * 1000:.0f} ms")
    lines = [head, f"{'figure':>{w}} | {'measured':<{w2}} | goal"]
    lines += [f"{a:>{w}} | {b:<{w2}} | {c}" for a, b, c in rows]
    return "\n".join(lines)


def show_meshcat(device, result, out: Path, page: str = "teleop_scene.html", frames: int = 200, dt: float = 0.02):
    """Play the run in meshcat (master and slave side by side, trocar, tissue), then export the last
    frame as a self-contained page; the server is stopped before returning."""
    import time

    from .scene import TeleopViewer

    L = result.log
    idx = np.linspace(0, L["t"].size - 1, frames).astype(int)
    with TeleopViewer(device, result.slave, result.tissue) as view:
        print(f"meshcat: {view.url}")
        for k in idx:
            view.show_slave(L["q_slave"][k])
            view.show_master(L["q_master"][k])
            time.sleep(dt)
        return view.export(out / page)
