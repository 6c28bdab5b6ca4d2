"""Figures of the pose-sensing and safety checks (PNG, matplotlib ``Figure`` without ``pyplot``).

Angles in degrees, lengths in mm, time in s, torques in N m.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import cast

import numpy as np
from matplotlib.figure import Figure
from matplotlib.projections.polar import PolarAxes

from ..control import NORMAL_STATUSES
from .pose_sensing import ModeCensus, ReplayResult
from .safety_checks import KickResult, WallResult

__all__ = ["plot_kicks", "plot_mode_census", "plot_replay", "plot_wall_scenario"]


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    return path


def plot_mode_census(census: ModeCensus, cone_half_angle: float, path: str | Path) -> Path:
    """Where the encoders allow several assembly modes, and where the IMU cannot tell them apart.

    Left: the poses over the cone (azimuth psi, tilt theta [deg]), every self-rotation and
    translation projected. Right: the outcome of ``fk`` without and with the IMU.
    """
    fig = Figure(figsize=(12, 5))
    fig.subplots_adjust(wspace=0.45)
    ax = cast(PolarAxes, fig.add_subplot(1, 2, 1, projection="polar"))
    multi = np.array(census.multi_mode).reshape(-1, 4)
    amb = np.array(census.ambiguous).reshape(-1, 4)
    ax.scatter(multi[:, 0], np.degrees(multi[:, 1]), s=3, c="tab:blue", alpha=0.4,
               label=f"2-3 modes ({len(multi)} poses)")
    ax.scatter(amb[:, 0], np.degrees(amb[:, 1]), s=8, c="tab:purple", marker="x",
               label=f"IMU cannot tell ({len(amb)} poses)")
    ax.set_rmax(math.degrees(cone_half_angle) * 1.02)
    ax.set_rlabel_position(135)
    count = f"{census.poses:,}".replace(",", " ")
    ax.set_title(f"{count} random task poses (all phi, T): angle psi, radius theta [deg]", fontsize=9)
    ax.legend(loc="upper left", bbox_to_anchor=(-0.15, -0.05), fontsize=8, ncol=2)
    ax2 = fig.add_subplot(1, 2, 2)
    labels = ["without IMU", "with IMU"]
    right = [census.unique_right, census.imu_right]
    refused = [census.refused, census.imu_ambiguous + census.imu_inconsistent]
    wrong = [0, census.imu_wrong]
    x = np.arange(2)
    ax2.bar(x, right, color="tab:green", label="right mode")
    ax2.bar(x, refused, bottom=right, color="tab:orange", label="refused (AmbiguousAssembly)")
    ax2.bar(x, wrong, bottom=np.add(right, refused), color="tab:red", label="wrong mode")
    for k in range(2):
        ax2.text(x[k], right[k] / 2, f"{right[k]}", ha="center", fontsize=9)
        ax2.text(x[k], right[k] + refused[k] / 2, f"{refused[k]}", ha="center", fontsize=9)
        ax2.text(x[k], census.poses * 1.01, f"wrong: {wrong[k]}", ha="center", fontsize=9)
    ax2.set_xticks(x, labels)
    ax2.set_ylabel("poses")
    ax2.set_ylim(0, census.poses * 1.12)
    ax2.set_title("fk from the encoders alone, and with the IMU (0.5 deg noise, 1 deg bias)", fontsize=9)
    ax2.legend(fontsize=8, loc="lower center", bbox_to_anchor=(0.5, -0.3), ncol=3)
    return _save(fig, path)


def plot_replay(result: ReplayResult, title: str, path: str | Path) -> Path:
    """A replay: the singularity index of the tracked pose and the status of every cycle."""
    fig = Figure(figsize=(9, 5.2))
    ax, ax2 = fig.subplots(2, 1, sharex=True, height_ratios=[3, 1])
    ax.semilogy(result.t, result.index, lw=0.8, label="estimated parallel-singularity index of the tracked pose")
    ax.axhline(2e-4, color="r", ls="--", lw=0.8, label="uncertain below 2e-4 (fade to 0)")
    ax.axhline(2e-3, color="0.4", ls=":", lw=0.8, label="full rendering above 2e-3")
    ax.set_ylabel("index [-]")
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(alpha=0.3)
    ax.set_title(title, fontsize=10)
    names = ["exact", "qp", "fallback", "gravity_clipped", "uncertain", "recovering", "fault", "unhomed"]
    colors = ["tab:green", "tab:olive", "tab:cyan", "tab:blue", "tab:orange", "tab:purple", "tab:red", "0.3"]
    code = np.array([names.index(s) if s in names else len(names) - 1 for s in result.status])
    for k, c in enumerate(colors):
        sel = code == k
        if sel.any():
            ax2.scatter(result.t[sel], np.full(sel.sum(), k), s=2, c=c, marker="|")
    ax2.set_yticks(range(len(names)), names, fontsize=7)
    ax2.set_ylim(-0.5, len(names) - 0.5)
    ax2.set_xlabel("t [s]")
    normal = sum(v for s, v in result.statuses.items() if s in NORMAL_STATUSES)
    ax2.set_title(f"status per cycle: {normal} normal, {result.wrong_normal} of them on a wrong configuration; "
                  f"faults {sum(result.faults.values())}", fontsize=9)
    return _save(fig, path)


def plot_wall_scenario(with_imu: WallResult, without_imu: WallResult, path: str | Path) -> Path:
    """The README's wall at a rim singularity: depth in the wall, force wanted and rendered, status."""
    fig = Figure(figsize=(9, 7))
    axes = fig.subplots(3, 1, sharex=True, height_ratios=[2, 2, 1])
    for res, style, name in ((with_imu, "-", "with IMU"), (without_imu, "--", "without IMU")):
        axes[0].plot(res.t, res.penetration * 1000, style, label=name)
        axes[1].plot(res.t, res.rendered, style, label=f"rendered, {name}")
    axes[1].plot(with_imu.t, with_imu.wanted, ":", color="k", lw=0.8, label="k x penetration (capped at 10 N)")
    axes[0].set_ylabel("depth in the wall [mm]")
    axes[0].legend(fontsize=8, loc="upper left")
    axes[1].set_ylabel("wall force [N]")
    axes[1].legend(fontsize=8, loc="upper left")
    for ax in axes[:2]:
        ax.grid(alpha=0.3)
    names = ["exact", "qp", "uncertain", "recovering", "fault", "unhomed"]
    for row, res in enumerate((with_imu, without_imu)):
        for k, s in enumerate(names):
            sel = np.array([x == s for x in res.status])
            if sel.any():
                axes[2].scatter(res.t[sel], np.full(sel.sum(), row), s=4, marker="|", c=f"C{k}",
                                label=s if row == 0 or s not in with_imu.status else None)
    axes[2].set_yticks([0, 1], ["with IMU", "without IMU"], fontsize=8)
    axes[2].set_ylim(-0.6, 1.6)
    axes[2].set_xlabel("t [s]")
    axes[2].legend(fontsize=7, ncol=6, loc="upper center", bbox_to_anchor=(0.5, -0.45))
    axes[2].set_title("status per cycle", fontsize=9)
    fig.suptitle("Wall at x = 100 mm (2000 N/m), handle tilting towards +x at T = 300 mm, psi = 90 deg, and back",
                 fontsize=10)
    return _save(fig, path)


def plot_kicks(results: list[KickResult], goal: float, slew: float, path: str | Path) -> Path:
    """Largest cycle-to-cycle motor-command change per wall stiffness, with and without the slew limit."""
    fig = Figure(figsize=(7, 4.2))
    ax = fig.subplots()
    x = np.arange(len(results))
    ax.bar(x - 0.27, [r.largest_step_unlimited for r in results], 0.27, label="slew limit lifted")
    ax.bar(x, [r.largest_step_unlimited_away for r in results], 0.27,
           label="slew limit lifted, away from singularities (index > 2e-3)")
    ax.bar(x + 0.27, [r.largest_step for r in results], 0.27, label=f"slew limit {slew:.2f} N m/cycle (default)")
    ax.axhline(goal, color="r", ls="--", lw=0.8, label=f"goal {goal:.1f} N m per 1 ms cycle")
    ax.set_xticks(x, [f"{r.stiffness:.0e} N/m" for r in results])
    ax.set_xlabel("wall stiffness")
    ax.set_ylabel("largest motor-command step [N m]")
    ax.set_title("Fault-free replay over the whole workspace (every rim lobe) against a wall", fontsize=10)
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2)
    ax.grid(alpha=0.3, axis="y")
    return _save(fig, path)
