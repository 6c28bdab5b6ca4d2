"""Matplotlib figures of the analyses (PNG). Angles shown in degrees, lengths in mm.

Figures are built with :class:`matplotlib.figure.Figure` directly (no ``pyplot``), so importing
this module selects no backend and leaves the caller's matplotlib state alone.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np
import pinocchio as pin
from matplotlib.colors import LogNorm, Normalize
from matplotlib.figure import Figure
from matplotlib.projections.polar import PolarAxes
from matplotlib.ticker import FixedLocator, FormatStrFormatter, NullFormatter

from .dexterity import SINGULAR_THRESHOLD, ConeMap
from .workspace import boundary_points

__all__ = [
    "plot_comparison", "plot_cone_map", "plot_convergence", "plot_pareto", "plot_plane_map", "plot_polar_maps",
    "plot_runner_histograms", "plot_task_workspace_plane", "plot_tradeoff", "plot_trajectory", "plot_wall_push",
    "plot_workspace_3d",
]


def _close(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    return path


def plot_cone_map(cmap: ConeMap, field: str, title: str, path: str | Path) -> Path:
    """Polar map over the cone.

    Azimuth ``psi``, radius ``theta`` [deg]; ``field`` is ``"mu_p"`` or ``"mu_s"``. Unreachable poses are
    grey, singular ones (mu < 0.01) outlined.
    """
    mu = getattr(cmap.dexterity, field)
    fig = Figure(figsize=(5.8, 5.4), layout="constrained")
    ax = cast(PolarAxes, fig.add_subplot(projection="polar"))
    psi = np.concatenate([cmap.psi, cmap.psi[:, :1] + 2 * math.pi], axis=1)
    th = np.degrees(np.concatenate([cmap.theta, cmap.theta[:, :1]], axis=1))
    val = np.concatenate([mu, mu[:, :1]], axis=1)
    reach = np.concatenate([cmap.dexterity.reachable, cmap.dexterity.reachable[:, :1]], axis=1)
    shown = np.ma.masked_where(~reach, val)
    mesh = ax.pcolormesh(psi, th, shown, shading="gouraud", cmap="viridis", vmin=0, vmax=1)
    if (~reach).any():
        ax.contourf(psi, th, (~reach).astype(float), levels=[0.5, 1.5], colors=["0.6"])
    if (val < SINGULAR_THRESHOLD).any():
        ax.contour(psi, th, val, levels=[SINGULAR_THRESHOLD], colors="red", linewidths=0.8)
    ax.set_title(title, fontsize=10)
    _radial_ticks(ax, float(th.max()))
    name = {"mu_p": "mu_P", "mu_s": "mu_S"}.get(field, field)
    cbar = fig.colorbar(mesh, ax=ax, shrink=0.75, pad=0.1, location="bottom",
                        label=f"{name} [-] (inverse condition number; singular below {SINGULAR_THRESHOLD:g})")
    cbar.ax.axvline(SINGULAR_THRESHOLD, color="red", lw=1.5)
    singular = float(np.mean(val[:, :-1][reach[:, :-1]] < SINGULAR_THRESHOLD)) if reach.any() else 0.0
    note = (f"red: {name} = {SINGULAR_THRESHOLD:g} ({100 * singular:.1f} % of the cone below)" if singular else
            f"{name} never below {SINGULAR_THRESHOLD:g} (min {float(val[reach].min()):.3f})")
    ax.text(0.5, -0.07, "angle: azimuth psi [deg], radius: tilt theta [deg]\n" + note + "; grey: unreachable",
            transform=ax.transAxes, ha="center", va="top", fontsize=7.5)
    return _close(fig, path)


def plot_plane_map(design: Any, X: Any, Y: Any, mu: Any, reachable: Any, path: str | Path, phi_p: float = 0.0) -> Path:
    """mu_P over the platform plane [mm] with the cone section (Fig. 13)."""
    fig = Figure(figsize=(5.6, 4.8))
    ax = fig.subplots()
    mesh = ax.pcolormesh(X * 1000, Y * 1000, np.ma.masked_where(~reachable, mu), shading="auto", cmap="viridis",
                         vmin=0, vmax=1)
    ax.contour(X * 1000, Y * 1000, mu, levels=[SINGULAR_THRESHOLD], colors="red", linewidths=0.8)
    t = np.linspace(0, 2 * math.pi, 200)
    r = design.section_radius * 1000
    ax.plot(r * np.cos(t), r * np.sin(t), "w--", lw=1.2, label=f"section of the 26 deg cone, r = {r:.0f} mm")
    ax.set_aspect("equal")
    ax.set_xlabel("Px [mm]")
    ax.set_ylabel("Py [mm]")
    ax.set_title(f"3-RRR dexterity mu_P over the platform plane z = H = {design.H * 1000:.0f} mm, platform angle "
                 f"phi_p = {math.degrees(phi_p):.0f} deg\n(grey: unreachable; red: mu_P = {SINGULAR_THRESHOLD:g}, "
                 "singular inside)", fontsize=9)
    ax.set_facecolor("0.6")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), fontsize=8, frameon=False)
    cbar = fig.colorbar(mesh, ax=ax, label="mu_P [-] (inverse condition number)")
    cbar.ax.axhline(SINGULAR_THRESHOLD, color="red", lw=1.5)
    return _close(fig, path)


def plot_task_workspace_plane(design: Any, delta: float, reachable_xy: Any, path: str | Path) -> Path:
    """The task workspace in the 3-RRR plane (Fig.

    14): base joints, the reach circles of Eq. 34, the cone section and its points E_i, and the platform
    positions actually reachable at phi = 0.
    """
    X, Y, reach = reachable_xy
    fig = Figure(figsize=(5.6, 5.6))
    ax = fig.subplots()
    ax.contourf(X * 1000, Y * 1000, reach.astype(float), levels=[0.5, 1.5], colors=["#cfe8cf"])
    A = design.geometry.base_points() * 1000
    ax.plot(*np.vstack([A, A[:1]]).T, "k-", lw=1)
    t = np.linspace(0, 2 * math.pi, 300)
    R = (design.L1 + design.L2 + design.L3 - delta) * 1000
    for k, a in enumerate(A):
        ax.plot(a[0] + R * np.cos(t), a[1] + R * np.sin(t), ":", lw=0.8, color=f"C{k}")
        ax.plot(*a, "o", color=f"C{k}", label=f"A{k + 1}, reach L1+L2+L3-delta = {R:.0f} mm")
    r = design.section_radius * 1000
    ax.plot(r * np.cos(t), r * np.sin(t), "r-", lw=1.5, label=f"cone section, r = {r:.1f} mm")
    E = boundary_points(design.geometry, design.workspace) * 1000
    ax.plot(E[:, 0], E[:, 1], "r.", ms=6, label="E_i (Eq. 35)")
    ax.set_aspect("equal")
    lim = 1.15 * max(np.abs(A).max(), r)
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title(f"Task workspace in the 3-RRR plane z = H = {design.H * 1000:.0f} mm\n"
                 "(green: platform centres reachable at self-rotation phi = 0)", fontsize=9)
    ax.legend(fontsize=7.5, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=2, frameon=False)
    return _close(fig, path)


def plot_workspace_3d(device: Any, q: Any, path: str | Path) -> Path:
    """The task cone, its section, the stroke and the device's links at ``q`` (Fig. 15)."""
    d = device.design
    m, data = device.model, device.model.createData()
    pin.forwardKinematics(m, data, q)
    pin.updateFramePlacements(m, data)

    def p(name: str) -> Any:
        return data.oMf[m.getFrameId(name)].translation * 1000

    fig = Figure(figsize=(6.5, 6.5))
    ax = fig.add_subplot(projection="3d")
    t = np.linspace(0, 2 * math.pi, 60)
    T_max = d.stroke_range[1] * 1000
    for z in np.linspace(0, T_max, 2)[1:]:
        r = z * math.tan(d.cone_half_angle)
        ax.plot(r * np.cos(t), r * np.sin(t), z, color="0.6", lw=0.6)
    for a in np.linspace(0, 2 * math.pi, 12, endpoint=False):
        r = T_max * math.tan(d.cone_half_angle)
        ax.plot([0, r * math.cos(a)], [0, r * math.sin(a)], [0, T_max], color="0.75", lw=0.5)
    H = d.H * 1000
    rs = d.section_radius * 1000
    ax.plot(rs * np.cos(t), rs * np.sin(t), H, "r-", lw=1.5, label="section by the 3-RRR plane")
    for z, lab, style, color in zip(np.array(d.stroke_range) * 1000, ("stroke start", "stroke end"), ("--", "-."),
                                    ("C1", "C2"), strict=True):
        rz = z * math.tan(d.cone_half_angle)
        ax.plot(rz * np.cos(t), rz * np.sin(t), z, style, lw=1.0, color=color,
                label=f"cone at the {lab}, T = {z:.0f} mm")
    for i in (1, 2, 3):
        pts = [p(f"leg{i}_proximal"), p(f"leg{i}_distal"),
               p("platform_link") if i == 1 else p(f"leg{i}_tip")]
        ax.plot(*np.array(pts).T, "-o", color="C0", lw=2.5, ms=3)
    C = [p("platform_link"), p("platform_c2"), p("platform_c3"), p("platform_link")]
    ax.plot(*np.array(C).T, "-", color="C1", lw=2)
    ax.plot(*np.array([[0, 0, d.translation_motor_offset * 1000], p("handle")]).T, "-", color="k", lw=2)
    ax.scatter(*p("handle"), color="red", s=40, label="handle")
    ax.scatter(0, 0, 0, color="k", s=30, label="pivot O")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
    ax.set_box_aspect((1, 1, 1.3))
    pose = device.pose(q, check_closure=False)
    ax.set_title(f"Task workspace (cone {math.degrees(d.cone_half_angle):.0f} deg, "
                 f"{(d.stroke_range[1] - d.stroke_range[0]) * 1000:.0f} mm stroke) and the nHH at\npsi "
                 f"{math.degrees(pose.psi):.0f}, theta {math.degrees(pose.theta):.0f}, "
                 f"phi {math.degrees(pose.phi):.0f} deg, T {pose.T * 1000:.0f} mm", fontsize=10)
    ax.legend(fontsize=7, loc="upper left")
    return _close(fig, path)


def _radial_ticks(ax: PolarAxes, r_max: float) -> None:
    """Tilt ticks every 5 deg inside the rim, their labels on a light box (readable on any colour)."""
    ticks = [t for t in range(5, int(r_max) + 1, 5) if t < r_max - 2]
    ax.set_rticks(ticks)
    ax.set_rlabel_position(112)
    ax.tick_params(labelsize=7)
    for lbl in ax.get_yticklabels():
        lbl.set_bbox({"facecolor": "white", "alpha": 0.7, "pad": 0.6, "linewidth": 0})


def plot_polar_maps(psi: Any, theta: Any, fields: dict[str, Any], label: str | Sequence[str], path: str | Path,
                    symmetric: bool = False, title: str | None = None,
                    levels: Mapping[str, Sequence[tuple[float, str]]] | None = None, log: bool = False,
                    shared_scale: bool = False) -> Path:
    """Side-by-side polar maps over the cone: azimuth ``psi`` as the angle, tilt ``theta`` [deg] as the radius.

    Parameters
    ----------
    psi, theta : numpy.ndarray
        Grids (n_theta, n_psi) [rad].
    fields : dict
        Panel title -> values on the grid; one panel and one colour bar each.
    label : str or sequence of str
        The colour-bar label with its unit, one for all panels or one per panel.
    path : str or pathlib.Path
        The PNG to write.
    symmetric : bool
        A diverging map centred on 0 for the panels whose values change sign (others get a
        sequential map over their own range, so that a nearly constant panel still shows its variation).
    title : str, optional
        The figure's title: what the maps are and the slice they show.
    levels : dict, optional
        Panel title -> ``(value, text)`` thresholds drawn as black contours on the map and as lines on
        its colour bar (``text`` goes in the panel's note, e.g. ``"rating 0.8 N m"``).
    log : bool
        Logarithmic colour scale (positive values).
    shared_scale : bool
        One colour range for all panels (their common min and max).
    """
    n = len(fields)
    labels = [label] * n if isinstance(label, str) else list(label)
    fig = Figure(figsize=(4.3 * n, 4.9), layout="constrained")
    P = np.concatenate([psi, psi[:, :1] + 2 * math.pi], axis=1)
    T = np.degrees(np.concatenate([theta, theta[:, :1]], axis=1))
    values = [np.concatenate([np.asarray(v, dtype=float), np.asarray(v, dtype=float)[:, :1]], axis=1)
              for v in fields.values()]
    common = (min(float(v.min()) for v in values), max(float(v.max()) for v in values))
    for k, (name, V) in enumerate(zip(fields, values, strict=True)):
        ax = cast(PolarAxes, fig.add_subplot(1, n, k + 1, projection="polar"))
        lo, hi = common if shared_scale else (float(V.min()), float(V.max()))
        norm: Any
        if log:
            floor = max(lo, hi * 1e-4, 1e-12)
            if hi > floor * (1 + 1e-6):
                norm = LogNorm(vmin=floor, vmax=hi)
            else:  # a constant panel: a narrow range around its value
                norm = LogNorm(vmin=floor / 1.25, vmax=floor * 1.25)
            cmap = "viridis"
            V = np.maximum(V, floor)
        elif symmetric and lo < 0 < hi:
            lim = max(abs(lo), abs(hi))
            norm, cmap = Normalize(-lim, lim), "coolwarm"
        else:
            pad = 1e-9 * max(abs(lo), abs(hi), 1.0) if hi <= lo else 0.0
            norm, cmap = Normalize(lo - pad, hi + pad), "viridis"
        mesh = ax.pcolormesh(P, T, V, shading="gouraud", cmap=cmap, norm=norm)
        ax.set_title(name, fontsize=9)
        _radial_ticks(ax, float(T.max()))
        cbar = fig.colorbar(mesh, ax=ax, shrink=0.65, pad=0.08, location="bottom")
        cbar.set_label(labels[k], fontsize=8)
        cbar.ax.tick_params(labelsize=7)
        if log:  # decades only: the minor ticks' labels of a short log range run into each other
            cbar.ax.xaxis.set_minor_formatter(NullFormatter())
            if norm.vmax / norm.vmin < 10:
                cbar.ax.xaxis.set_major_formatter(FormatStrFormatter("%.3g"))
                cbar.ax.xaxis.set_major_locator(FixedLocator(np.geomspace(norm.vmin, norm.vmax, 4).tolist()))
        notes = []
        if hi - lo <= 1e-6 * max(abs(hi), 1e-12):
            notes.append(f"constant over the cone: {hi:.4g}")
        for value, text in (levels or {}).get(name, ()):
            for v in ((-value, value) if symmetric and lo < 0 < hi else (value,)):
                if lo < v < hi and V.shape[0] > 1:
                    ax.contour(P, T, V, levels=[v], colors="k", linewidths=1.2, linestyles="solid")
                if norm.vmin <= v <= norm.vmax:
                    cbar.ax.axvline(v, color="k", lw=1.5)
            magnitude = np.abs(np.asarray(fields[name], dtype=float))
            share = float(np.mean(magnitude > value))
            notes.append(f"black: {text} ({100 * share:.1f} % of the grid points above)" if share else
                         f"{text}: not reached (largest {magnitude.max():.3g})")
        if notes:
            ax.text(0.5, -0.08, "\n".join(notes), transform=ax.transAxes, ha="center", va="top", fontsize=7)
    if title:
        fig.suptitle(title + "\nangle: azimuth psi [deg], radius: tilt theta [deg]", fontsize=10)
    else:
        fig.suptitle("angle: azimuth psi [deg], radius: tilt theta [deg]", fontsize=9)
    return _close(fig, path)


def plot_wall_push(res: Any, path: str | Path) -> Path:
    """Handle position against the wall, wanted and rendered wall force, motor torques and limits.

    The homing (device in its fixture) is shaded; the approach and the push are marked.
    """
    fig = Figure(figsize=(8, 9))
    axes = fig.subplots(3, 1, sharex=True)
    n = res.wall.normal
    surface = float(res.wall.point @ n)
    for ax in axes:
        ax.axvspan(0.0, res.homing_time, color="0.85", lw=0)
        ax.axvline(res.push_start, color="0.5", lw=0.8, ls=":")
        ax.grid(alpha=0.3)
    ax = axes[0]
    ax.plot(res.t, (res.position @ n - surface) * 1000, label="handle, true (outside > 0)")
    ax.plot(res.t, (res.measured @ n - surface) * 1000, lw=0.8, label="handle, from the encoders")
    ax.plot(res.t, (res.target @ n - surface) * 1000, "--", label="hand target")
    ax.axhline(0, color="k", lw=0.8, label="wall surface")
    ax.set_ylabel("distance to wall [mm]")
    ax.legend(fontsize=8, loc="upper right")
    ax.text(res.homing_time / 2, 0.03, "homing", transform=ax.get_xaxis_transform(), ha="center", fontsize=8)
    ax.text(res.push_start, 0.03, " push starts", transform=ax.get_xaxis_transform(), fontsize=8)
    ax = axes[1]
    ax.plot(res.t, res.wanted, label="wanted (after safety layer)")
    ax.plot(res.t, res.rendered, "--", label="rendered by the motors")
    ax.plot(res.t, res.wall.stiffness * res.penetration, ":", label="stiffness x true penetration")
    ax.set_ylabel("wall force [N]")
    ax.legend(fontsize=8, loc="upper left")
    ax = axes[2]
    for k in range(4):
        ax.plot(res.t, res.motor[:, k], lw=0.9, label=f"motor {k + 1}")
    peak = float(np.abs(res.motor).max())
    lim = float(res.limits.max())
    if peak > 0.5 * lim:  # the limits are in view
        ax.axhline(lim, color="r", lw=0.8, ls="--", label="limit")
        ax.axhline(-lim, color="r", lw=0.8, ls="--")
    ax.set_title(f"motor commands (largest {peak:.3f} N m = {100 * peak / lim:.0f} % of the {lim:.1f} N m limit)",
                 fontsize=9)
    ax.set_ylabel("motor torque [N m]")
    ax.set_xlabel("t [s] from power-up")
    ax.legend(fontsize=8, ncol=5, loc="lower left")
    fig.suptitle(f"Haptic loop as deployed: encoder counts + IMU in, currents out, 1 kHz\nhoming, then the hand "
                 f"pushes into a {res.wall.stiffness:.0f} N/m wall", fontsize=10)
    return _close(fig, path)


def plot_trajectory(traj: Any, path: str | Path) -> Path:
    """The gesture in the cone (Fig. 19 analogue): polar plot of (psi, theta) with time as colour."""
    fig = Figure(figsize=(5.4, 5.0), layout="constrained")
    ax = cast(PolarAxes, fig.add_subplot(projection="polar"))
    sc = ax.scatter(traj.psi, np.degrees(traj.theta), c=traj.t, s=4, cmap="viridis")
    ax.set_rmax(26)
    _radial_ticks(ax, 26.0)
    ax.set_title("Surgical gesture (synthetic) in the cone\nangle: azimuth psi [deg], radius: tilt theta [deg]",
                 fontsize=10)
    fig.colorbar(sc, ax=ax, shrink=0.8, pad=0.1, label="t [s]")
    return _close(fig, path)


def plot_comparison(cmp: Any, path: str | Path, paper: dict[str, Any] | None = None) -> Path:
    """Dexterity of the nHH and the SPM along the gesture at one self-rotation (Figs. 20-22)."""
    fig = Figure(figsize=(8, 4.4), layout="constrained")
    ax = fig.subplots()
    for mu, reach, label, color in ((cmp.mu_nhh, cmp.reach_nhh, "nHH (3-RRR, mu_P)", "C0"),
                                    (cmp.mu_spm, cmp.reach_spm, "SPM", "C3")):
        ax.plot(cmp.t, np.where(reach, mu, np.nan), color=color, label=label)
        if (~reach).any():
            ax.plot(cmp.t[~reach], np.zeros((~reach).sum()), "x", color=color, label=f"{label}: unreachable")
    if paper:
        for name, color in (("nHH", "C0"), ("SPM", "C3")):
            ax.axhline(paper[name][2], color=color, ls=":", lw=1, label=f"paper's mean, {name}")
    ax.axhline(SINGULAR_THRESHOLD, color="k", ls="--", lw=0.9, label=f"singular below mu = {SINGULAR_THRESHOLD:g}")
    low = cmp.t[np.asarray(cmp.reach_nhh) & (np.asarray(cmp.mu_nhh) < SINGULAR_THRESHOLD)]
    if low.size:
        ax.plot(low, np.full(low.size, SINGULAR_THRESHOLD), "v", color="C0", ms=4, label="nHH below the threshold")
    ax.set_ylim(0, 1)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("dexterity [-] (inverse condition number)")
    ax.set_title(f"Dexterity along the gesture, slice self-rotation phi = {math.degrees(cmp.phi):.0f} deg held "
                 "(any T: neither index depends on it)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7.5, ncol=3, loc="upper center", bbox_to_anchor=(0.5, -0.14), frameon=False)
    return _close(fig, path)


def plot_convergence(best: Any, mean: Any, path: str | Path, title: str = "GA convergence (feasible individuals)",
                     reference: tuple[float, str] | None = None) -> Path:
    """Best and mean objective M [-] of the feasible individuals per generation.

    ``reference``: ``(M, label)`` of a design to compare with (e.g. the paper's L_op), drawn as a
    horizontal line.
    """
    fig = Figure(figsize=(6.5, 4.2), layout="constrained")
    ax = fig.subplots()
    g = np.arange(1, len(best) + 1)
    ax.plot(g, best, label="best M")
    ax.plot(g, mean, label="population mean M")
    if reference is not None:
        ax.axhline(reference[0], color="k", ls="--", lw=1, label=f"{reference[1]}: M = {reference[0]:.4f}")
    ax.set_xlabel("generation")
    ax.set_ylabel("M = sigma mu_P + (1 - sigma) mu_S [-]")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(alpha=0.3)
    return _close(fig, path)


def plot_runner_histograms(runs: Any, path: str | Path, title: str) -> Path:
    """Cycle-time and start-jitter histograms of real-time runs, deadlines marked.

    ``runs``: ``(label, RunStats)`` pairs (:class:`~nhh_pin.hardware.RunStats`); log-scale counts,
    times in microseconds, each run's deadline (its period) as a dashed line, cycles past it
    counted in the legend.
    """
    fig = Figure(figsize=(10, 4.8), layout="constrained")
    ax_c, ax_j = fig.subplots(1, 2)
    top = max(float(max(st.cycle_time.max(), st.period)) for _, st in runs) * 1e6
    top_j = max(float(st.jitter.max()) for _, st in runs) * 1e6
    bins = np.geomspace(10.0, max(top, 100.0) * 1.05, 90)
    bins_j = np.geomspace(0.1, max(top_j, 1.0) * 1.05, 90)
    for k, (label, st) in enumerate(runs):
        color = f"C{k}"
        missed = int(st.missed.sum())
        ax_c.hist(st.cycle_time * 1e6, bins=bins, histtype="step", color=color, lw=1.2,
                  label=f"{label}: median {np.median(st.cycle_time) * 1e6:.0f} us, {missed} missed")
        ax_c.axvline(st.period * 1e6, color=color, ls="--", lw=0.9)
        ax_j.hist(np.maximum(st.jitter, 1e-7) * 1e6, bins=bins_j, histtype="step", color=color, lw=1.2,
                  label=f"{label}: p99 {np.percentile(st.jitter, 99) * 1e6:.0f} us, max {st.jitter.max() * 1e6:.0f} us")
    for ax in (ax_c, ax_j):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylim(0.5, ax.get_ylim()[1] * 40)  # headroom for the legend
        ax.set_ylabel("cycles")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8, loc="upper right")
    ax_c.set_xlabel("cycle time, read to write [us] (dashed: the deadline, one period)")
    ax_c.set_title("cycle time", fontsize=10)
    ax_j.set_xlabel("start time minus due time [us]")
    ax_j.set_title("start-time jitter", fontsize=10)
    fig.suptitle(title, fontsize=10)
    return _close(fig, path)


def plot_pareto(F: Any, marks: dict[str, tuple[float, float, str]], path: str | Path, title: str,
                knee: int | None = None, knee_verified: tuple[float, float] | None = None, goal: float = 12.0) -> Path:
    """Pareto front of the synthesis: worst-case guaranteed force [N] against worst-case apparent mass [kg].

    Coloured by footprint (base circumradius) [mm]. ``F`` (n, 3) minimised objectives ``(-force
    [N], mass [kg], footprint [m])`` on the optimisation grid; ``marks`` maps a label to ``(force
    [N], mass [kg], note)`` of reference designs (drawn at the right edge, with their values in the
    legend, when their mass is off the axis); ``knee`` the index of the knee design in ``F`` and
    ``knee_verified`` its verified ``(force [N], mass [kg])``; ``goal`` [N] a horizontal line.
    """
    F = np.asarray(F, dtype=float)
    fig = Figure(figsize=(8.4, 6.4))
    ax = fig.subplots()
    force, mass, foot = -F[:, 0], F[:, 1], 1000 * F[:, 2]
    x_lo, x_hi = 0.8 * mass.min(), 1.25 * mass.max()
    for _f, m, _ in marks.values():
        if np.isfinite(m) and m < 3 * mass.max():
            x_lo, x_hi = min(x_lo, 0.9 * m), max(x_hi, 1.1 * m)
    sc = ax.scatter(mass, force, c=foot, cmap="viridis", s=28, edgecolors="k", linewidths=0.3,
                    label=f"Pareto set ({len(F)} designs, optimisation grid)", zorder=3)
    fig.colorbar(sc, ax=ax, label="footprint: base circumradius [mm]")
    if knee is not None:
        ax.scatter([mass[knee]], [force[knee]], marker="*", s=340, facecolors="none", edgecolors="red", linewidths=1.8,
                   label=f"knee: {force[knee]:.2f} N, {mass[knee]:.3f} kg, {foot[knee]:.0f} mm (optimisation grid)",
                   zorder=4)
        if knee_verified is not None:
            ax.scatter([knee_verified[1]], [knee_verified[0]], marker="x", s=80, color="red", zorder=4,
                       label=f"knee verified: {knee_verified[0]:.2f} N, {knee_verified[1]:.3f} kg")
    symbols = iter(["s", "D", "^", "v"])
    for label, (f, m, note) in marks.items():
        off = not (np.isfinite(m) and m <= x_hi)
        ax.scatter([x_hi * 0.985 if off else m], [f], marker=">" if off else next(symbols), s=90, facecolors="none",
                   edgecolors="k", linewidths=1.4, clip_on=False, zorder=4,
                   label=f"{label} (verified): {f:.2f} N, {m:.3g} kg, {note}" + (" - mass off the axis" if off else ""))
    ax.axhline(goal, color="tab:red", ls="--", lw=1, label=f"goal: {goal:g} N everywhere (omega.7 continuous)")
    ax.set_xlim(x_lo, x_hi)
    ax.set_ylim(-0.3, max(goal, float(force.max())) * 1.08)
    ax.set_xlabel("worst-case lateral apparent mass at the handle [kg]")
    ax.set_ylabel("worst-case guaranteed handle force [N]")
    ax.set_title(title, fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7.5, loc="upper center", bbox_to_anchor=(0.5, -0.11), ncol=1, frameon=False)
    return _close(fig, path)


def plot_tradeoff(margin: Sequence[Any], path: str | Path, title: str, force: Sequence[Any] = (),
                  rating: Sequence[tuple[float, float]] = (), mu_min: float = 0.05, mu_goal: float = 0.1,
                  force_goal: float = 12.0, rated_torque: float = 0.8, rating_label: str = "",
                  extra_force: dict[str, tuple[float, float]] | None = None) -> Path:
    """What the self-rotation range and the motors cost: up to three panels side by side.

    ``margin``: :class:`~nhh_pin.analysis.tradeoff.MarginPoint` items, the best worst-case
    ``mu_P`` [-] found per self-rotation range ``phi_max``; ``force``: the same for the
    guaranteed force [N] under the synthesis constraints; ``rating``: ``(motor torque [N m],
    worst-case guaranteed force [N])`` of one design (``rating_label`` names it) with scaled motors,
    against the ``force_goal`` [N] and the ``rated_torque`` [N m] of the device's motors;
    ``extra_force`` maps a label to ``(phi_max [deg], force [N])`` of other results to mark on
    the force panel (e.g. the NSGA-II knee).
    """
    panels = 1 + bool(force) + bool(rating)
    fig = Figure(figsize=(5.4 * panels, 4.6))
    axes = np.atleast_1d(fig.subplots(1, panels))
    ax = axes[0]
    phi = [math.degrees(p.phi_max) for p in margin]
    ax.semilogy(phi, np.maximum([p.value for p in margin], 1e-5), "o-", color="tab:blue",
                label="best design found (GA per range)")
    ax.axhline(mu_min, color="tab:orange", ls="--", label=f"constraint mu_P >= {mu_min:g}")
    ax.axhline(mu_goal, color="tab:green", ls=":", label=f"goal mu_P >= {mu_goal:g}")
    ax.set_xlabel("self-rotation range |phi| <= phi_max [deg]")
    ax.set_ylabel("best worst-case mu_P [-] (log scale)")
    ax.set_ylim(top=2 * max(mu_goal, *(p.value for p in margin)))
    ax.set_title("singularity margin", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    k = 1
    if force:
        ax = axes[k]
        k += 1
        phf = [math.degrees(p.phi_max) for p in force]
        ax.plot(phf, [p.value for p in force], "o-", color="tab:purple",
                label=f"best found by a GA (mu_P >= {mu_min:g}, gravity <= 50 %)")
        for label, (ph, f) in (extra_force or {}).items():
            ax.plot([ph], [f], "*", ms=14, color="tab:red", label=label)
        ax.axhline(force_goal, color="tab:red", ls="--", label=f"goal {force_goal:g} N")
        ax.set_xlabel("self-rotation range |phi| <= phi_max [deg]")
        ax.set_ylabel("best worst-case guaranteed force [N]")
        ax.set_title(f"guaranteed force, {rated_torque:g} N m motors\n(0 N: no feasible design found)", fontsize=10)
        ax.set_ylim(0, 1.5 * max(force_goal, *(p.value for p in force)))
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    if rating:
        ax = axes[k]
        tq = np.array([r[0] for r in rating])
        fr = np.array([r[1] for r in rating])
        ax.plot(tq, fr, "o-", color="tab:brown", label=rating_label or "design with scaled motors")
        ax.axhline(force_goal, color="tab:red", ls="--", label=f"goal {force_goal:g} N")
        ax.axvline(rated_torque, color="0.4", ls=":", label=f"the nHH's motors: {rated_torque:g} N m")
        if fr.max() >= force_goal > fr.min():  # where the goal is met, by linear interpolation
            need = float(np.interp(force_goal, fr, tq))
            ax.plot([need], [force_goal], "v", color="tab:red", ms=9, label=f"goal met at about {need:.2f} N m")
        ax.set_xlabel("motor torque rating [N m] (all four motors)")
        ax.set_ylabel("worst-case guaranteed force [N]")
        ax.set_title("guaranteed force against the motor rating", fontsize=10)
        ax.set_xlim(0, 1.05 * tq.max())
        ax.set_ylim(0, 1.3 * max(force_goal, float(fr.max())))
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="upper left")
    fig.suptitle(title, fontsize=10)
    fig.subplots_adjust(wspace=0.3, top=0.82)
    return _close(fig, path)
