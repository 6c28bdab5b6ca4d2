"""Figures of merit of a teleoperation run (:class:`~nhh_pin.teleop.bilateral.TeleopResult`), SI units."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .bilateral import MASTER_STATUSES, TeleopResult
from .tissue import SoftTissue

__all__ = ["phase_masks", "spans", "status_stretches", "summary"]

Mask = NDArray[np.bool_]


def spans(mask: Mask, t: NDArray[np.float64]) -> list[tuple[float, float]]:
    """``(start, end)`` times [s] of the runs of True in ``mask`` over the sample times ``t`` [s]."""
    m = np.r_[False, mask, False].astype(int)
    d = np.diff(m)
    last = t.size - 1
    return [(float(t[a]), float(t[min(int(b), last)])) for a, b in zip(np.flatnonzero(d == 1),
                                                                       np.flatnonzero(d == -1), strict=True)]


def phase_masks(result: TeleopResult, settle: float = 0.5) -> dict[str, Mask]:
    """Boolean masks over the log's cycles.

    ``free``: coupled, no clutch, no contact phase, no tissue contact, after the first ``settle``
    [s] and the delay; ``clutch``; ``steady_contact`` (the scenario's steady window); ``contact``
    (the tip in the tissue); ``held`` (decoupled by the master's loop out of normal operation).
    """
    L, sc = result.log, result.scenario
    t = L["t"]
    contact_phase = np.zeros(t.size, bool)
    if sc.contact is not None:
        a, b = sc.contact
        contact_phase = (t >= a) & (t <= b + 0.5)
    clutch = L["clutch"] > 0
    touching = np.linalg.norm(L["tip_force"], axis=1) > 0
    coupled = L["coupled"] > 0
    free = (t >= settle + result.config.delay) & ~clutch & ~contact_phase & ~touching & coupled
    steady = np.zeros(t.size, bool)
    win = sc.steady_contact()
    if win is not None:
        steady = (t >= win[0]) & (t <= win[1])
    return {"free": free, "clutch": clutch, "steady_contact": steady, "contact": touching,
            "held": ~coupled & ~clutch}


def status_stretches(result: TeleopResult, status: str) -> list[tuple[float, float]]:
    """``(start, end)`` [s] of the stretches where the master's loop had ``status`` (e.g. ``"uncertain"``)."""
    L = result.log
    return spans(L["master_status"] == MASTER_STATUSES.index(status), L["t"])


def summary(result: TeleopResult) -> dict[str, Any]:
    """The run's figures (SI units).

    RCM error max/RMS [m], free-motion tip error RMS/max [m], steady-contact force tracking
    (rendered vs scaled tip force, relative, with three independent checks), largest master motor
    command over its limit, whether any slave joint left its limits or exceeded its speed limit,
    IK holds, the master watchdog's events and counts, the master's near-singular ("uncertain")
    stretches, cycle-time statistics [s].
    """
    L = result.log
    m = phase_masks(result)
    slave = result.slave
    q = L["q_slave"]
    dq = np.abs(np.diff(q, axis=0)) / result.config.dt
    unc = status_stretches(result, "uncertain")
    out: dict[str, Any] = {
        "rcm_max": float(L["rcm_error"].max()),
        "rcm_rms": float(np.sqrt(np.mean(L["rcm_error"] ** 2))),
        "tip_rms_free": float(np.sqrt(np.mean(L["tip_error"][m["free"]] ** 2))) if m["free"].any() else float("nan"),
        "tip_max_free": float(L["tip_error"][m["free"]].max()) if m["free"].any() else float("nan"),
        "motor_ratio_max": float((np.abs(L["motor"]) / result.limits).max()),
        "slave_within_limits": bool(np.all(q >= slave.lower - 1e-9) and np.all(q <= slave.upper + 1e-9)),
        "slave_speed_ratio_max": float((dq / slave.velocity_limit).max()) if dq.size else 0.0,
        "ik_holds": int(result.holds),
        "watchdog_events": len(result.events),
        "fault_counts": {k: v for k, v in result.fault_counts.items() if v},
        "pose_lost": int(result.fault_counts.get("pose_lost", 0)),
        "uncertain_stretches": unc,
        "uncertain_time": float(np.sum(L["master_status"] == MASTER_STATUSES.index("uncertain")) * result.config.dt),
        "coupled_share": float(np.mean(L["coupled"])),
        "holds_for_master": sum(1 for _, e in result.hold_events if e.startswith("hold")),
        "cycle_median": float(np.median(L["cycle_time"])),
        "cycle_p99": float(np.percentile(L["cycle_time"], 99)),
        "cycle_cpu_median": float(np.median(L["cycle_cpu"])),
        "cycle_cpu_p99": float(np.percentile(L["cycle_cpu"], 99)),
        "qp_median": float(np.median(L["qp_time"])),
        "qp_p99": float(np.percentile(L["qp_time"], 99)),
        "loop_median": float(np.median(L["loop_time"])),
        "loop_p99": float(np.percentile(L["loop_time"], 99)),
        "map_median": float(np.median(L["map_time"])),
        "slave_median": float(np.median(L["slave_time"])),
        "cycles": int(L["t"].size),
    }
    s = m["steady_contact"]
    if s.any():
        want = L["requested"][s].mean(axis=0)
        got = L["rendered"][s].mean(axis=0)
        out["force_scaled"] = float(np.linalg.norm(want))
        out["force_rendered"] = float(np.linalg.norm(got))
        out["force_error"] = float(np.linalg.norm(got - want) / max(float(np.linalg.norm(want)), 1e-12))
        tip = L["tip_force"][s].mean(axis=0)
        out["tip_force_steady"] = float(np.linalg.norm(tip))
        out["penetration_steady"] = float(L["penetration"][s].mean())
        # independent checks: the tissue law at the actual tip, the axial part through the mapping's
        # k_f / k, and the master's equilibrium with the hand's spring
        soft = next((c for c in result.tissue.contacts if isinstance(c, SoftTissue)), None)
        if soft is not None:
            out["tissue_law_error"] = float(abs(out["tip_force_steady"] - soft.stiffness * out["penetration_steady"])
                                            / max(out["tip_force_steady"], 1e-12))
        cfg = result.config
        d = L["target_rx"][s].mean(axis=0).reshape(3, 3)[:, 2]
        h = L["handle"][s].mean(axis=0)
        shaft = h / np.linalg.norm(h)
        axial_expected = -cfg.k_f / cfg.scale * float(tip @ d)
        out["axial_error"] = float(abs(got @ shaft - axial_expected) / max(abs(axial_expected), 1e-12))
        hand = cfg.hand.stiffness * (L["hand_target"][s] - L["handle"][s]).mean(axis=0)
        out["hand_balance_error"] = float(np.linalg.norm(hand + got) / max(float(np.linalg.norm(got)), 1e-12))
    return out
