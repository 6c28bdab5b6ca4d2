"""Teleoperation in simulation.

The nHH master (with a simulated IMU on its shaft) drives an example-robot-data arm carrying a
laparoscopic instrument through a trocar, along the shipped surgical gesture with a clutch phase
and a tissue-contact phase, at 1 kHz on both sides. Writes PNG plots (tip tracking, RCM error and
the master's singularity index; master vs scaled slave force; clutch events) and a CSV log, and
prints a summary table (RCM, tracking, force, limits, the master's near-singular stretches, cycle
times with the load average).
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence
from pathlib import Path

from ..model import Device
from ..teleop import report
from ..teleop.bench import bench_backends, bench_controllers, bench_cycle, record_problems
from ..teleop.bilateral import IK_KINDS, TeleopConfig, simulate_teleoperation
from ..teleop.mapping import MAPPINGS
from ..teleop.metrics import summary
from ..teleop.scenario import Scenario
from ..teleop.slave import ARMS, SlaveRobot
from ._common import load_design, make_parser, nonnegative_float, positive_float, run_main, wrote

PROG = "nhh-teleoperate"


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    p = make_parser(__doc__, PROG)
    p.add_argument("--design", type=Path, help="design TOML file of the master (SI units); default: the paper's optimum")
    p.add_argument("--robot", default="panda", help=f"slave arm of example-robot-data: {', '.join(sorted(ARMS))}")
    p.add_argument("--scale", type=float, default=2.0, help="motion scaling k (1:k), 1 to 5")
    p.add_argument("--force-scale", type=positive_float, default=None,
                   help="force scaling k_f (default: the motion scaling)")
    p.add_argument("--delay", type=nonnegative_float, default=0.0,
                   help="one-way communication delay [ms], 0 to 50 (max 100)")
    p.add_argument("--passivity", action="store_true", help="enable the time-domain passivity controller")
    p.add_argument("--mapping", default="fulcrum", choices=MAPPINGS, help="laparoscopic (fulcrum) or natural")
    p.add_argument("--ik", default="qp", choices=IK_KINDS, help="slave IK: hand-written QP or pin-pink")
    p.add_argument("--solver", default="daqp", help="qpsolvers backend of the slave QP")
    p.add_argument("--servo-tau", type=positive_float, default=5.0, help="slave joint servo time constant [ms]")
    p.add_argument("--tissue-stiffness", type=positive_float, default=400.0, help="soft tissue stiffness [N/m]")
    p.add_argument("--no-imu", action="store_true", help="no IMU on the master's shaft (the loop then loses the pose "
                   "after a near-singular stretch)")
    p.add_argument("--duration", type=positive_float, default=20.0, help="simulated time [s] (>= 17 for the clutch and "
                   "contact phases at 9-11 s and 14-17 s)")
    p.add_argument("--out", type=Path, default=Path("out/teleop"), help="output folder")
    p.add_argument("--record", type=Path, default=None,
                   help="record the master's haptic loop to this MCAP file (nhh-replay plays it back)")
    p.add_argument("--meshcat", action="store_true", help="play the run in meshcat (master and slave side by side) "
                   "and export the page to OUT/teleop_scene.html")
    p.add_argument("--passivity-experiment", action="store_true", help="also run the delayed contact (50 ms, "
                   "1000 N/m) without and with the passivity controller: OUT/teleop_passivity.png")
    p.add_argument("--bench", action="store_true", help="benchmark the teleop cycle (in the run of --duration, then "
                   "replayed alone), the qpsolvers backends and pink on the slave QP, then exit")
    return p


def _bench(dev: Device, cfg: TeleopConfig, scenario: Scenario) -> None:
    robot, solver = cfg.robot, cfg.solver
    print(f"load average (1 min) {report.load_average():.2f} on {os.cpu_count()} cores")
    res = simulate_teleoperation(dev, cfg, scenario)
    s = summary(res)
    print(f"teleop cycle in the simulation ({s['cycles']} cycles): median {s['cycle_median'] * 1e6:.0f} us, p99 "
          f"{s['cycle_p99'] * 1e6:.0f} us (CPU {s['cycle_cpu_median'] * 1e6:.0f} / {s['cycle_cpu_p99'] * 1e6:.0f} us); "
          f"master loop {s['loop_median'] * 1e6:.0f}, mapping {s['map_median'] * 1e6:.0f}, slave "
          f"{s['slave_median'] * 1e6:.0f} (QP {s['qp_median'] * 1e6:.0f}) us")
    b = bench_cycle(dev, res)
    print(f"teleop cycle replayed alone ({b['cycles']} cycles, torques equal to the run's within "
          f"{b['torque_error']:.1e} N m): median {b['median'] * 1e6:.0f} us, p99 {b['p99'] * 1e6:.0f} us (CPU "
          f"{b['cpu_median'] * 1e6:.0f} / {b['cpu_p99'] * 1e6:.0f} us); master loop {b['loop'] * 1e6:.0f}, mapping "
          f"{b['map'] * 1e6:.0f}, slave {b['slave'] * 1e6:.0f} (QP {b['qp'] * 1e6:.0f}) us")
    slave = SlaveRobot(robot)
    probs = record_problems(slave, 2000)
    print(f"slave QP ({robot}, {slave.model.nv} variables, 2 equalities, bounds), 2000 cycles x 5:")
    print(f"{'backend':>13} | {'median [us]':>11} | {'p99 [us]':>9} | failures | max |v - v_daqp| | max |A v - b|")
    for name, r in bench_backends(slave, probs, repeats=5).items():
        print(f"{name:>13} | {r['median'] * 1e6:11.1f} | {r['p99'] * 1e6:9.1f} | {r['failures']:8d} | "
              f"{r['deviation']:16.2e} | {r['rcm_residual']:.2e}")
    print("controller step (kinematics + QP build + solve), 5000 cycles of a moving target:")
    for name, c in bench_controllers(slave, 5000, solver=solver).items():
        print(f"{name:>16}: median {c['median'] * 1e6:6.1f} us, p99 {c['p99'] * 1e6:6.1f} us, QP median "
              f"{c['qp_median'] * 1e6:6.1f} us, RCM max {c['rcm_max'] * 1e6:.3f} um, tip max {c['tip_max'] * 1e6:.1f} um")
    print(f"load average (1 min) {report.load_average():.2f}")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    a = build_parser().parse_args(argv)
    cfg = TeleopConfig(robot=a.robot, mapping=a.mapping, scale=a.scale, force_scale=a.force_scale,
                       delay=a.delay / 1000, passivity=a.passivity, servo_tau=a.servo_tau / 1000, ik=a.ik,
                       solver=a.solver, tissue_stiffness=a.tissue_stiffness, imu=not a.no_imu)
    if a.duration >= 17:
        scenario = Scenario(duration=a.duration)
    else:
        scenario = Scenario(duration=a.duration, clutch=((0.3 * a.duration, 0.4 * a.duration),), recentre=0.02,
                            contact=(0.45 * a.duration, 0.95 * a.duration) if a.duration >= 4 else None)
    dev = Device(load_design(a.design))
    if a.bench:
        _bench(dev, cfg, scenario)
        return 0
    res, s = report.run_report(dev, cfg, scenario, a.out, progress=True, record=a.record)
    print(report.format_summary(s, cfg))
    print(f"clutch events: {res.clutch_events}; slave held for the master: {res.hold_events}")
    files = [a.out / f"teleop_{name}" for name in report.REPORT_FILES] + ([a.record] if a.record else [])
    if a.passivity_experiment:
        runs = report.passivity_experiment(dev, cfg, a.out)
        for label, (r, sm) in runs.items():
            print(f"delayed contact, {label}: tip force peak-to-peak over 2-3.4 s "
                  f"{report.oscillation(r, (2.0, 3.4)):.3f} N, observed energy min {r.log['energy'].min():.3f} J, "
                  f"watchdog events {sm['watchdog_events']} ({sm['fault_counts'] or 'none'}), motor max "
                  f"{sm['motor_ratio_max'] * 100:.0f} %")
        files.append(a.out / "teleop_passivity.png")
    if a.meshcat:
        from ..viz import Viewer  # noqa: PLC0415 - meshcat is the optional viz extra

        files.append(report.show_meshcat(Viewer(dev), res, a.out))
    print(wrote(files))
    return 0


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
