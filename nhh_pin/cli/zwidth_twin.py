"""The stiffness cap checked on the full twin: a wall at 0.7x the cap passive, one at 1.5x active.

For each design (the paper's optimum, and the synthesis knee unless --no-knee) and each of --poses random poses
(drawn from --pose-seed as the maps' generalisation test draws them), on the realistic twin --seed with its Coulomb
friction zeroed (every other error kept: inertias, viscous friction, encoder counts, current noise, DAC, one cycle
of delay), the haptic loop as deployed at each of --rates renders a wall of --factors times the stiffness cap at the
pose and rate (the cap made with the twin's own friction), along the least-damped normal, while a stiff hand moves
the handle along the motion that dissipates least for it (--amplitude at --frequency, --periods measured;
nhh_pin.analysis.zwidth.twin_port).
Prints the energy the hand put in per period against the linear theory's (positive: passive) and writes
zwidth_twin.json. With the twin's Coulomb friction no hand could make a 1.5x wall active (docs/zwidth.md).

--bisect N (at most 20): instead, per design, pose, rate and each of --directions (the wall's normal: lateral x,
lateral y, axial, or the least-damped one), bisect the wall's stiffness between the two --factors (low, high) for N
steps, the hand 20 times as stiff as the highest wall (nhh_pin.analysis.zwidth.twin_boundary: a run whose energy is
within two standard errors of zero, whose wall reached the force cap or whose handle left the wall gives no verdict
and stops the bisection); for an axial wall the loop's force cap is raised to --bisect-force N per kHz of the rate
(default 40: the same amplitude at every rate; an axial wall at the cap, ~11 kN/m at 1 kHz, needs more than the
default 10 N to move linearly; a lateral one keeps 10 N, which keeps its motors unsaturated); a torsion wall (a stop
about the shaft, nhh_pin.control.TorsionWall, its cap in N m/rad) has the loop's torque cap raised to --bisect-torque
N m per kHz (default 1; its cap, ~11 N m/rad at 1 kHz, needs more than the default 0.2 N m; its JSON row's "unit" is
N m/rad, and its cap_N_per_m, force_limit_N and preload_mm are in N m/rad, N m and mrad); writes
zwidth_twin_boundaries.json and a figure of the boundaries in units of the cap.

--bisect N --damping-ratio R: the walls are damped, B = R times the least friction b along the normal, and the
factors are in units of the damped wall's cap (its damping through the loop's velocity filter); the motion runs at
the frequency where that cap's condition binds (100-250 Hz; --frequency to choose another), 40 periods measured
after 0.3 s of lead-in, and the verdict is the energy balance (the viscous friction's dissipation less the motors'
work: at those frequencies the hand's work across the sampled port carries the integrator's share); the figure
then also shows the theory's boundary with the filter and with the backward difference alone.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis.zwidth.twin_boundary import passivity_boundary
from ..analysis.zwidth.twin_port import DIRECTIONS, check_whole_cycles, twin_port_energy
from ..control import SafetySettings
from ..errors import InputError, NhhError
from ..model import Design, Device
from ._common import (
    add_design_pair_arguments,
    design_pair,
    in_parallel,
    make_parser,
    nonnegative_float,
    nonnegative_int,
    positive_float,
    positive_int,
    random_poses,
    run_main,
    wrote,
)

PROG = "nhh-zwidth-twin"


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    add_design_pair_arguments(parser)
    parser.add_argument("--poses", type=positive_int, default=10, help="random poses per design")
    parser.add_argument("--pose-seed", type=nonnegative_int, default=2028, help="the poses' random seed")
    parser.add_argument("--seed", type=nonnegative_int, default=11, help="the twin's seed")
    parser.add_argument("--factors", type=positive_float, nargs="+", default=[0.7, 1.5], help="walls, times the cap")
    parser.add_argument("--amplitude", type=positive_float, default=None,
                        help="of the motion [m or rad] (default: the one at which its viscous friction dissipates "
                             "1e-4 J per period, within 0.01-0.03)")
    parser.add_argument("--frequency", type=positive_float, default=None,
                        help="of the motion [Hz] (default 2; with --damping-ratio, where the damped cap binds)")
    parser.add_argument("--damping-ratio", type=nonnegative_float, default=0.0,
                        help="with --bisect: the walls' damping over the least friction along their normal (see above)")
    parser.add_argument("--rates", type=positive_float, nargs="+", default=[1000.0],
                        help="the loop's rates [Hz] (the cap is made per rate; each a whole number of cycles per period)")
    parser.add_argument("--periods", type=positive_int, default=None,
                        help="periods measured (default 4; 40 with --damping-ratio)")
    parser.add_argument("--bisect", type=nonnegative_int, default=None, metavar="N",
                        help="bisection steps between the two --factors, per direction (see above)")
    parser.add_argument("--directions", nargs="+", choices=list(DIRECTIONS), default=None,
                        help="the walls' normals with --bisect (handle frame; torsion: a stop about the shaft; "
                             "default: lateral x, lateral y, axial)")
    parser.add_argument("--bisect-force", type=positive_float, default=None,
                        help="[N per kHz of the rate] the loop's force cap for an axial wall with --bisect (default "
                             "40; the others keep the default 10 N)")
    parser.add_argument("--bisect-torque", type=positive_float, default=None,
                        help="[N m per kHz of the rate] the loop's torque cap for a torsion wall with --bisect "
                             "(default 1; the others keep the default 0.2 N m)")
    parser.add_argument("--substeps", type=positive_int, default=4, help="the twin's integration sub-steps per cycle")
    parser.add_argument("--workers", type=positive_int, default=2, help="processes")
    parser.add_argument("--out", type=Path, default=Path("out/zwidth_twin"), help="output folder")
    return parser


def _task(job: tuple[str, Design, int, np.ndarray, float, float, int, float | None, float, int]) -> dict[str, object]:
    name, design, index, q, rate, factor, seed, amplitude, frequency, periods = job
    row: dict[str, object] = {"design": name, "pose": index, "rate_hz": rate, "factor": factor}
    try:
        r = twin_port_energy(Device(design), q, factor, seed=seed, amplitude=amplitude, frequency=frequency,
                             periods=periods, rate_hz=rate)
    except NhhError as exc:
        row["error"] = f"{type(exc).__name__}: {exc}"
        return row
    row.update(energy_uJ=(r.per_period * 1e6).tolist(), interrupted=r.interrupted.tolist(),
               total_uJ=r.energy * 1e6 if np.isfinite(r.energy) else None,
               theory_uJ=r.theory * 1e6, amplitude=r.amplitude, depth_mm=r.depth * 1e3, statuses=r.statuses,
               passive=r.passive, active=bool(r.energy < 0), cycles=int(sum(r.statuses.values())),
               peak_force_N=r.peak_force)
    return row


def _bisect_task(job: tuple[str, Design, int, np.ndarray, float, str, int, float, float, int, float, float | None,
                            int | None, int, float, float]) -> dict[str, Any]:
    (name, design, index, q, rate, direction, seed, low, high, steps, force, frequency, periods, substeps, ratio,
     torque) = job
    torsion = direction == "torsion"
    row: dict[str, Any] = {"design": name, "pose": index, "rate_hz": rate, "direction": direction,
                           "unit": "N m/rad" if torsion else "N/m"}
    try:
        b = passivity_boundary(Device(design), q, direction, rate, seed, low, high, steps, frequency=frequency,
                               periods=periods, max_force=force, substeps=substeps, damping_ratio=ratio,
                               max_torque=torque)
    except NhhError as exc:
        row["error"] = f"{type(exc).__name__}: {exc}"
        return row
    row.update(low=b.low, high=b.high, interpolated=b.interpolated if b.bracketed else None, bracketed=b.bracketed,
               complete=b.complete, cap_N_per_m=b.cap,
               amplitude=b.amplitude, preload_mm=b.preload * 1e3, max_force_N=force, max_torque_N_m=torque,
               force_limit_N=b.force_limit,
               hand_N_per_m=b.hand_stiffness, hand_N_m_per_rad=b.hand_rotational_stiffness,
               damping_N_s_per_m=b.damping, frequency_hz=b.frequency,
               theory=b.theory, backward_difference=b.backward_difference, measure=b.measure,
               runs=[{"factor": f, "total_uJ": r.energy * 1e6 if np.isfinite(r.energy) else None,
                      "theory_uJ": r.theory * 1e6 * int(np.sum(~r.interrupted)),
                      "interrupted": int(np.sum(r.interrupted)), "peak_force_N": r.peak_force, "verdict": why,
                      "energy_uJ": (r.per_period * 1e6).tolist()} for f, r, why in b.runs])
    return row


def _boundary_figure(path: Path, rows: list[dict[str, Any]], seed: int, steps: int, damping_ratio: float = 0.0) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    designs = list(dict.fromkeys(str(r["design"]) for r in rows))
    rates = sorted({float(r["rate_hz"]) for r in rows})
    damped = damping_ratio > 0
    directions = list(dict.fromkeys(str(r["direction"]) for r in rows))
    fig, axes = plt.subplots(1, len(designs), figsize=(6.4 * len(designs), 5.0 if damped else 4.4), squeeze=False,
                             sharey=True)
    colours, markers = plt.get_cmap("tab10"), "os^D"
    for ax, design in zip(axes[0], designs, strict=True):
        mine = [r for r in rows if r["design"] == design and "error" not in r]
        poses = sorted({int(r["pose"]) for r in mine})
        for i, rate in enumerate(rates):
            for j, direction in enumerate(directions):
                sel = [r for r in mine if r["rate_hz"] == rate and r["direction"] == direction]
                x = np.array([poses.index(int(r["pose"])) + 0.12 * (j - 0.5 * (len(directions) - 1))
                              + 0.04 * (i - 0.5 * (len(rates) - 1)) for r in sel])
                ok = np.array([bool(r["bracketed"]) for r in sel], dtype=bool)
                lo = np.array([float(r["low"]) for r in sel])
                hi = np.array([float(r["high"]) for r in sel])
                at = np.array([float(r["interpolated"]) if r["bracketed"] else math.nan for r in sel])
                ax.errorbar(x[ok], at[ok], yerr=np.vstack([at - lo, hi - at])[:, ok], fmt=markers[i % 4],
                            color=colours(j), ms=5, capsize=2, label=f"{direction}, {rate / 1000:g} kHz")
                if damped:   # the theory's boundaries at each run's frequency: with the loop's filter, without
                    first = i == 0 and j == 0 and design == designs[0]
                    ax.plot(x, [r["theory"] for r in sel], "_", color="k", ms=9, mew=1.6,
                            label="theory, the loop's velocity filter" if first else None)
                    ax.plot(x, [r["backward_difference"] for r in sel], "_", color="tab:red", ms=9, mew=1.2,
                            label="theory, backward difference alone" if first else None)
                for xk, r in zip(x[~ok], [r for r, k in zip(sel, ok, strict=True) if not k], strict=True):
                    (f0, e0, v0), (f1, e1, v1) = ((run["factor"], run["total_uJ"], run["verdict"]) for run in r["runs"][:2])
                    if v0 == "active":   # the low end already active: the boundary is below it
                        ax.plot(xk, f0, "v", color=colours(j), ms=7, mfc="none")
                    elif v1 == "passive":   # the high end still passive: above it
                        ax.plot(xk, f1, "^", color=colours(j), ms=7, mfc="none")
                    else:   # an end without a verdict
                        ax.plot(xk, f0 if v0 not in ("passive", "active") else f1, "x", color=colours(j), ms=7)
        ax.axhline(1.0, color="k", lw=0.8, ls=":")
        ax.set_xticks(range(len(poses)), [f"pose {p}" for p in poses])
        ax.set_xlim(-0.5, len(poses) - 0.5)
        ax.set_title(f"{design} design", fontsize=10)
        ax.grid(True, alpha=0.3)
    axes[0, 0].set_ylabel("passivity boundary / the damped wall's cap [-]" if damped
                          else "passivity boundary / stiffness cap [-]")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=max(1, len(directions) + damped), fontsize=8, frameon=False)
    wall = (f"a damped wall (B = {damping_ratio:g} b)" if damped else "a wall (B = 0)") + (
        " about the shaft" if directions == ["torsion"] else "")
    freqs = [float(r["frequency_hz"]) for r in rows if "frequency_hz" in r]
    extra = (f"\nthe motion at the frequency where the damped cap binds ({min(freqs):.0f}-{max(freqs):.0f} Hz), the "
             "energy balance judged; ticks: the theory's boundary at that frequency" if damped and freqs else "")
    fig.suptitle(f"Passivity boundary of {wall} on the full twin (seed {seed}, Coulomb friction zeroed), by "
                 f"bisection ({steps} steps at most)\nmarkers: where the line through the bracket ends' energies per "
                 f"period crosses zero; bars: the bracket; open triangles: outside the range; crosses: an end without "
                 f"a verdict; dotted: the cap{extra}", fontsize=9)
    fig.tight_layout(rect=(0, 0.15 if damped else 0.12, 1, 0.92 if damped else 0.95))
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def _bisect(args: argparse.Namespace, designs: list[tuple[str, Design]], rates: list[float]) -> int:
    if len(args.factors) != 2 or not args.factors[0] < args.factors[1]:
        raise InputError(f"--factors: --bisect needs two factors, low then high, got {args.factors}")
    if args.bisect > 20:
        raise InputError(f"--bisect: expected at most 20 steps, got {args.bisect}")
    low, high = args.factors
    directions = args.directions or ["lateral x", "lateral y", "axial"]
    if args.bisect_torque is not None and "torsion" not in directions:
        raise InputError("--bisect-torque is the torsion wall's torque cap: add --directions torsion")
    per_khz = 40.0 if args.bisect_force is None else args.bisect_force
    torque_per_khz = 1.0 if args.bisect_torque is None else args.bisect_torque
    default, default_torque = SafetySettings().max_force, SafetySettings().max_torque
    jobs = [(name, d, i, q, rate, direction, args.seed, low, high, args.bisect,
             per_khz * rate / 1000.0 if direction == "axial" else default, args.frequency, args.periods, args.substeps,
             args.damping_ratio, torque_per_khz * rate / 1000.0 if direction == "torsion" else default_torque)
            for name, d in designs
            for i, q in enumerate(random_poses(Device(d), args.poses, args.pose_seed))
            for rate in rates for direction in directions]
    rows = in_parallel(_bisect_task, jobs, args.workers, "boundaries", "boundary")
    print("| design | pose | rate [Hz] | direction | cap [N/m or N m/rad] | boundary / cap: bracket | interpolated | "
          "motion amplitude [mm or mrad] | runs interrupted | frequency [Hz] | theory: filtered, backward difference |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if "error" in r:
            print(f"| {r['design']} | {r['pose']} | {r['rate_hz']:g} | {r['direction']} | {r['error']} | | | | | | |")
            continue
        where = (f"{r['low']:.3f}-{r['high']:.3f}" if r["bracketed"] else "not bracketed") + (
            "" if r["complete"] else " (stopped: no verdict)")
        cut = sum(1 for run in r["runs"] if run["interrupted"])
        inter = f"{r['interpolated']:.3f}" if r["interpolated"] is not None else "-"
        print(f"| {r['design']} | {r['pose']} | {r['rate_hz']:g} | {r['direction']} | {r['cap_N_per_m']:.0f} | {where} | "
              f"{inter} | {float(r['amplitude']) * 1e3:.2f} | {cut} of {len(r['runs'])} | {r['frequency_hz']:.1f} | "
              f"{r['theory']:.3f}, {r['backward_difference']:.3f} |")
    ok = [r for r in rows if r.get("bracketed")]
    mid = np.array([float(r["interpolated"]) for r in ok])
    if mid.size:
        print(f"{len(ok)} of {len(rows)} boundaries bracketed: boundary / cap (interpolated) {mid.min():.3f}-"
              f"{mid.max():.3f} (median {np.median(mid):.3f})")
    stem = "zwidth_twin_damped" if args.damping_ratio > 0 else "zwidth_twin_boundaries"
    path = args.out / f"{stem}.json"
    path.write_text(json.dumps({"seed": args.seed, "pose_seed": args.pose_seed, "rates_hz": rates, "steps": args.bisect,
                                "substeps": args.substeps, "damping_ratio": args.damping_ratio, "boundaries": rows},
                               indent=1))
    print(wrote([path, _boundary_figure(args.out / f"{stem}.png", rows, args.seed, args.bisect,
                                               args.damping_ratio)]))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    designs = design_pair(args)
    rates = list(dict.fromkeys(args.rates))
    damped = args.damping_ratio > 0
    if damped and args.bisect is None:
        raise InputError("--damping-ratio is for --bisect only")
    if not damped:
        args.frequency = 2.0 if args.frequency is None else args.frequency
        args.periods = 4 if args.periods is None else args.periods
    for rate in rates if args.frequency is not None else ():  # refused before any run: whole cycles per period
        try:
            check_whole_cycles(rate, args.frequency)
        except InputError as exc:
            raise InputError(f"--rates / --frequency: {exc}") from exc
    if args.bisect is not None:
        if args.amplitude is not None:
            raise InputError("--bisect: the amplitude is the bisection's own (the one the highest wall allows, kept "
                             "for every run); drop --amplitude")
        return _bisect(args, designs, rates)
    if args.directions is not None or args.bisect_force is not None or args.bisect_torque is not None:
        raise InputError("--directions, --bisect-force and --bisect-torque are for --bisect only")
    jobs = [(name, d, i, q, rate, f, args.seed, args.amplitude, args.frequency, args.periods) for name, d in designs
            for i, q in enumerate(random_poses(Device(d), args.poses, args.pose_seed))
            for rate in rates for f in args.factors]
    rows: list[dict[str, Any]] = in_parallel(_task, jobs, args.workers, "walls", "run")
    print("| design | pose | rate [Hz] | wall / cap | amplitude | energy per rendered period, mean (min, max) [uJ] | "
          "linear theory [uJ] | passive | periods interrupted | cycles not rendered | peak wall force [N] |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for row in rows:
        if "error" in row:
            print(f"| {row['design']} | {row['pose']} | {row['rate_hz']:g} | {row['factor']:g} | | {row['error']} "
                  "| | | | | |")
            continue
        e = np.asarray(row["energy_uJ"])[~np.asarray(row["interrupted"], dtype=bool)]
        off = sum(v for k, v in row["statuses"].items() if k != "normal")
        spread = f"{e.mean():.1f} ({e.min():.1f}, {e.max():.1f})" if e.size else "none rendered"
        print(f"| {row['design']} | {row['pose']} | {row['rate_hz']:g} | {row['factor']:g} | {row['amplitude']:.3f} | "
              f"{spread} | "
              f"{row['theory_uJ']:.1f} | {'yes' if row['passive'] else ('no' if row['active'] else '-')} | "
              f"{sum(row['interrupted'])} of {len(e) + sum(row['interrupted'])} | {off} | {row['peak_force_N']:.1f} |")
    for rate, f in ((rate, f) for rate in rates for f in dict.fromkeys(args.factors)):
        mine = [r for r in rows if r["factor"] == f and r["rate_hz"] == rate]
        ok = [r for r in mine if "error" not in r]
        failed = len(mine) - len(ok)
        cut = sum(1 for r in ok if not (r["passive"] or r["active"]))
        print(f"{rate:g} Hz, {f:g}x the cap: passive in {sum(bool(r['passive']) for r in ok)}, active in "
              f"{sum(bool(r['active']) for r in ok)} of {len(ok)} runs ({cut} with every period interrupted, "
              f"{failed} failed)")
    path = args.out / "zwidth_twin.json"
    path.write_text(json.dumps({"seed": args.seed, "pose_seed": args.pose_seed, "rates_hz": rates, "runs": rows}, indent=1))
    print(wrote([path]))
    return 0


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
