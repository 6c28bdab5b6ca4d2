"""Gravity compensation of the nHH over its task workspace (the project's main job).

Sweeps the cone x stroke x self-rotation, prints per motor the compensation torque (max, mean,
% of the rating, where the maximum occurs), writes a CSV and PNG maps (one slice of the sweep,
and per motor the worst case over the whole workspace, against the motor rating), maps the
apparent inertia at the handle, and checks in simulation that the released device falls and the
compensated one stays.
"""

from __future__ import annotations

import argparse
import csv
import math
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..analysis.figures import plot_polar_maps
from ..analysis.sweeps import GravitySweep, gravity_sweep, inertia_map
from ..closed_chain import SimulationResult
from ..model import Design, Device
from ._common import load_design, make_parser, positive_float, positive_int, run_main, wrote

PROG = "nhh-gravity-comp"


def simulated_check(dev: Device, duration_free: float, duration_held: float
                    ) -> tuple[np.ndarray, SimulationResult, SimulationResult, float, float]:
    """Release the handle without compensation (it falls) and with it (it stays)."""
    q0 = dev.ik(math.radians(30), math.radians(15), 0.0, dev.design.stroke_range[1])
    p0 = dev.pose(q0).placement.translation

    def moved(sim: SimulationResult) -> float:
        return max(float(np.linalg.norm(dev.pose(q, check_closure=False).placement.translation - p0)) for q in sim.q)

    free = dev.simulate(q0, np.zeros(14), lambda t, q, v: np.zeros(4), 1e-3, duration_free)
    held = dev.simulate(q0, np.zeros(14), lambda t, q, v: dev.gravity_torques(q, check_closure=False), 1e-3,
                        duration_held)
    return q0, free, held, moved(free), moved(held)


def show_in_meshcat(dev: Device, sims: list[SimulationResult], seconds: float) -> None:
    """Replay the simulated release (falling) and hold in meshcat, then stop the server."""
    from ..viz import Viewer  # noqa: PLC0415 - meshcat is the optional viz extra

    with Viewer(dev) as viewer:
        viewer.draw_workspace()
        print(f"meshcat: {viewer.url}  (replaying the release and the hold for {seconds:.0f} s)")
        end = time.perf_counter() + seconds
        while time.perf_counter() < end:
            for sim in sims:
                for q in sim.q[::10]:
                    viewer.display(q)
                    time.sleep(0.01)


def plot_gravity_maps(sweep: GravitySweep, design: Design, names: Sequence[str], n_psi: int, n_theta: int,
                      out: Path) -> list[Path]:
    """The two figures of the sweep: one slice of it, and the worst case over the whole workspace.

    ``gravity_motor_torques.png``: the signed motor torques [N m] over the cone at the
    self-rotation nearest 0 and the longest stroke of the grid; ``gravity_worst_case.png``: per
    motor and cone point the largest ``|torque|`` over every self-rotation and stroke of the grid.
    Both mark the motor rating. Returns the files written.
    """
    rating = design.motor_nominal_torque
    shape = (n_psi, n_theta)
    phi0 = sweep.phi[np.argmin(np.abs(sweep.phi))]
    T_end = sweep.T.max()
    sel = (sweep.phi == phi0) & (sweep.T == T_end)
    psi_g = sweep.psi[sel].reshape(shape).T
    th_g = sweep.theta[sel].reshape(shape).T
    panels = [f"motor {name}" for name in names]
    levels = {p: [(rating, f"rating {rating:g} N m")] for p in panels}
    written = [plot_polar_maps(
        psi_g, th_g, {p: sweep.motor[sel, k].reshape(shape).T for k, p in enumerate(panels)}, "motor torque [N m]",
        out / "gravity_motor_torques.png", symmetric=True, levels=levels,
        title=f"Gravity compensation per motor, slice phi = {math.degrees(phi0):.0f} deg, T = {T_end * 1000:.0f} mm "
              f"(one of {sweep.psi.size // (n_psi * n_theta)} slices of the sweep)")]
    # the sweep's poses are ordered (psi, theta, phi, T): the cone point is the first two indices
    worst = np.abs(sweep.motor).reshape(n_psi, n_theta, -1, 4).max(axis=2)
    phis = np.unique(sweep.phi)
    Ts = np.unique(sweep.T)
    written.append(plot_polar_maps(
        psi_g, th_g, {p: worst[:, :, k].T for k, p in enumerate(panels)}, "max |motor torque| [N m] (log scale)",
        out / "gravity_worst_case.png", log=True, shared_scale=True, levels=levels,
        title=f"Gravity compensation, worst case per cone point over phi in [{math.degrees(phis[0]):.0f}, "
              f"{math.degrees(phis[-1]):.0f}] deg ({phis.size} values) and T in [{Ts[0] * 1000:.0f}, "
              f"{Ts[-1] * 1000:.0f}] mm ({Ts.size} values)"))
    return written


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    parser.add_argument("--design", type=Path, help="design TOML file (SI units); default: the paper's optimum")
    parser.add_argument("--out", type=Path, default=Path("out/gravity"), help="output folder")
    parser.add_argument("--grid", type=positive_int, nargs=4, default=(36, 7, 3, 5),
                        metavar=("N_PSI", "N_THETA", "N_T", "N_PHI"),
                        help="sweep grid: azimuths over 360 deg, tilts from 0 to the cone's edge (>= 2), strokes over "
                             "the stroke range, self-rotations over +-phi_max (1: the first end of each range; the "
                             "slice map takes the self-rotation nearest 0 and the longest stroke)")
    parser.add_argument("--meshcat", type=positive_float, nargs="?", const=30.0, default=None, metavar="SECONDS",
                        help="replay the simulated check in meshcat for SECONDS (default 30), then exit")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.grid[1] < 2:
        parser.error(f"--grid: N_THETA must be >= 2 (the cone's axis and its edge), got {args.grid[1]}")
    args.out.mkdir(parents=True, exist_ok=True)
    design = load_design(args.design)
    dev = Device(design)
    t0 = time.perf_counter()

    n_psi, n_theta, n_T, n_phi = args.grid
    sweep = gravity_sweep(dev, n_psi, n_theta, n_T, n_phi, show_progress=True)
    nominal = design.motor_nominal_torque
    print(f"gravity compensation over {sweep.psi.size} task poses (gravity {design.gravity} m/s^2), "
          f"motor rating {nominal} N m")
    print(f"{'motor':>14} | {'max [N m]':>9} {'mean':>8} {'p99':>8} {'% rating':>8} {'> rating':>8} | "
          "where the max occurs")
    names = ["1 (theta1)", "2 (theta2)", "3 (theta3)", "4 (T)"]
    for name, r in zip(names, sweep.table(nominal), strict=True):
        print(f"{name:>14} | {r['max']:9.5f} {r['mean']:8.5f} {r['p99']:8.5f} {r['percent']:7.1f}% "
              f"{r['over_rating'] * 100:7.2f}% | psi {r['psi_deg']:6.1f}, "
              f"theta {r['theta_deg']:4.1f}, phi {r['phi_deg']:5.1f} deg, T {r['T_mm']:5.1f} mm")
    eff_max = np.abs(sweep.efforts).max(axis=0)
    print(f"largest joint efforts: {eff_max[0]:.4f}, {eff_max[1]:.4f}, {eff_max[2]:.4f} N m, {eff_max[3]:.3f} N")
    with open(args.out / "gravity_sweep.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["psi_deg", "theta_deg", "phi_deg", "T_mm", "tau1_Nm", "tau2_Nm", "tau3_Nm", "force_T_N",
                    "motor1_Nm", "motor2_Nm", "motor3_Nm", "motor4_Nm"])
        for i in range(sweep.psi.size):
            w.writerow([f"{math.degrees(sweep.psi[i]):.2f}", f"{math.degrees(sweep.theta[i]):.2f}",
                        f"{math.degrees(sweep.phi[i]):.2f}", f"{sweep.T[i] * 1000:.1f}",
                        *(f"{x:.6e}" for x in sweep.efforts[i]), *(f"{x:.6e}" for x in sweep.motor[i])])

    outputs = [args.out / "gravity_sweep.csv", *plot_gravity_maps(sweep, design, names, n_psi, n_theta, args.out)]
    im = inertia_map(dev, n_psi, n_theta, show_progress=True)
    outputs.append(plot_polar_maps(
        im.psi, im.theta, {"lateral mass, smallest": im.lateral_min, "lateral mass, largest": im.lateral_max,
                           "axial mass": im.axial, "torsional inertia": im.torsion * 1e4},
        ["apparent mass [kg]", "apparent mass [kg]", "apparent mass [kg]", "apparent inertia [kg cm^2]"],
        args.out / "apparent_inertia.png",
        title=f"Apparent inertia at the handle, slice phi = {math.degrees(im.phi):.0f} deg, T = {im.T * 1000:.0f} mm "
              "(mid-stroke)"))
    print(f"apparent inertia at the handle (phi = 0, T = {im.T * 1000:.0f} mm): lateral {im.lateral_min.min():.3f}"
          f"-{im.lateral_max.max():.3f} kg, axial {im.axial.min():.3f}-{im.axial.max():.3f} kg, torsion "
          f"{im.torsion.min() * 1e4:.1f}-{im.torsion.max() * 1e4:.1f} kg cm^2")

    q0, free, held, fall, drift = simulated_check(dev, 0.3, 1.0)
    p_free = dev.pose(free.q[-1], check_closure=False)
    print(f"simulated check from psi 30, theta 15 deg, T {design.stroke_range[1] * 1000:.0f} mm: released without "
          f"compensation the handle moves {fall * 1000:.1f} mm in {free.t[-1]:.1f} s (tilt {math.degrees(p_free.theta):.1f} "
          f"deg); with compensation it drifts {drift * 1000:.1e} mm in {held.t[-1]:.1f} s "
          f"(closure residual <= {max(free.residual.max(), held.residual.max()):.1e})")
    print(f"{wrote(outputs)} in {time.perf_counter() - t0:.1f} s")
    if args.meshcat:
        show_in_meshcat(dev, [free, held], args.meshcat)
    return 0


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
