"""Teleoperation in simulation: the nHH master drives an example-robot-data arm carrying a
laparoscopic instrument through a trocar, along the shipped surgical gesture with a clutch phase
and a tissue-contact phase, at 1 kHz on both sides. Writes PNG plots (tip tracking and RCM error,
master vs scaled slave force, clutch events) and a CSV log, and prints a summary table."""

import argparse
from pathlib import Path

import nhh_pin
from nhh_pin.teleop.bilateral import TeleopConfig
from nhh_pin.teleop.mapping import MAPPINGS
from nhh_pin.teleop.scenario import Scenario
from nhh_pin.teleop.slave import ARMS


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--robot", default="panda", help=f"slave arm of example-robot-data: {', '.join(sorted(ARMS))}")
    p.add_argument("--scale", type=float, default=2.0, help="motion scaling k (1:k), 1 to 5")
    p.add_argument("--force-scale", type=float, default=None, help="force scaling k_f (default: the motion scaling)")
    p.add_argument("--delay", type=float, default=0.0, help="one-way communication delay [ms], 0 to 50 (max 100)")
    p.add_argument("--passivity", action="store_true", help="enable the time-domain passivity controller")
    p.add_argument("--mapping", default="fulcrum", choices=MAPPINGS, help="laparoscopic (fulcrum) or natural")
    p.add_argument("--ik", default="qp", choices=("qp", "pink"), help="slave IK: hand-written QP or pin-pink")
    p.add_argument("--solver", default="daqp", help="qpsolvers backend of the slave QP")
    p.add_argument("--servo-tau", type=float, default=5.0, help="slave joint servo time constant [ms]")
    p.add_argument("--tissue-stiffness", type=float, default=400.0, help="soft tissue stiffness [N/m]")
    p.add_argument("--duration", type=float, default=20.0, help="simulated time [s] (>= 17 for the clutch and "
                   "contact phases at 9-11 s and 14-17 s)")
    p.add_argument("--out", type=Path, default=Path("out/teleop"), help="output folder")
    p.add_argument("--meshcat", action="store_true", help="play the run in meshcat (master and slave side by side) "
                   "and export the page to OUT/teleop_scene.html")
    p.add_argument("--passivity-experiment", action="store_true", help="also run the delayed contact (50 ms, "
                   "1000 N/m) without and with the passivity controller: OUT/teleop_passivity.png")
    p.add_argument("--bench", action="store_true", help="benchmark the qpsolvers backends and pink on the slave QP, "
                   "then exit")
    a = p.parse_args()
    try:
        run(a)
    except nhh_pin.NhhError as exc:  # bad input: a clear message, no traceback
        p.error(str(exc))


def run(a) -> None:
    from nhh_pin.teleop import report

    if a.bench:
        from nhh_pin.teleop.bench import bench_backends, bench_controllers, record_problems
        from nhh_pin.teleop.slave import SlaveRobot

        slave = SlaveRobot(a.robot)
        probs = record_problems(slave, 2000)
        print(f"slave QP ({a.robot}, {slave.model.nv} variables, 2 equalities, bounds), 2000 cycles x 5:")
        print(f"{'backend':>10} | {'median [us]':>11} | {'p99 [us]':>9} | failures | max |v - v_daqp| | max |A v - b|")
        for name, r in bench_backends(probs, repeats=5).items():
            print(f"{name:>10} | {r['median'] * 1e6:11.1f} | {r['p99'] * 1e6:9.1f} | {r['failures']:8d} | "
                  f"{r['deviation']:16.2e} | {r['rcm_residual']:.2e}")
        print("controller step (kinematics + QP build + solve), 5000 cycles of a moving target:")
        for name, r in bench_controllers(slave, 5000, solver=a.solver).items():
            print(f"{name:>16}: median {r['median'] * 1e6:6.1f} us, p99 {r['p99'] * 1e6:6.1f} us, QP median "
                  f"{r['qp_median'] * 1e6:6.1f} us, RCM max {r['rcm_max'] * 1e6:.3f} um, tip max "
                  f"{r['tip_max'] * 1e6:.1f} um")
        return
    cfg = TeleopConfig(robot=a.robot, mapping=a.mapping, scale=a.scale, force_scale=a.force_scale,
                       delay=a.delay / 1000, passivity=a.passivity, servo_tau=a.servo_tau / 1000, ik=a.ik,
                       solver=a.solver, tissue_stiffness=a.tissue_stiffness)
    scenario = Scenario(duration=a.duration) if a.duration >= 17 else Scenario(
        duration=a.duration, clutch=((0.3 * a.duration, 0.4 * a.duration),), recentre=0.02,
        contact=(0.45 * a.duration, 0.95 * a.duration) if a.duration >= 4 else None)
    dev = nhh_pin.load()
    res, s = report.run_report(dev, cfg, scenario, a.out, progress=True)
    print(report.format_summary(s, cfg))
    print(f"clutch events: {res.clutch_events}; wrote {a.out}/teleop_tracking.png, teleop_force.png, "
          f"teleop_clutch.png, teleop_log.csv")
    if a.passivity_experiment:
        runs = report.passivity_experiment(dev, cfg, a.out)
        for label, (r, sm) in runs.items():
            print(f"delayed contact, {label}: tip force peak-to-peak over 2-3.4 s "
                  f"{report.oscillation(r, (2.0, 3.4)):.3f} N, observed energy min {r.log['energy'].min():.3f} J, "
                  f"watchdog events {sm['watchdog_events']}, motor max {sm['motor_ratio_max'] * 100:.0f} %")
        print(f"wrote {a.out}/teleop_passivity.png")
    if a.meshcat:
        page = report.show_meshcat(dev, res, a.out)
        print(f"wrote {page}")


if __name__ == "__main__":
    main()
