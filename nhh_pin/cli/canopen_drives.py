"""The haptic loop over CANopen: four simulated CiA 402 drives on python-can's virtual bus, brought up and timed.

The realistic twin (TwinErrors' defaults drawn from --seed; --exact: the controller's own model) sits behind four
simulated CiA 402 drives (canopen local nodes with the nHH drive's object dictionary; time runs on SYNC). The host
(CanopenDriver) configures them over SDO (heartbeat, cycle period, PDO mapping, cyclic synchronous torque mode),
starts them (NMT) and walks their state machines to OPERATION ENABLED; then the haptic loop renders a spring for
--cycles periods of 1 ms while a firm hand moves the handle. --fault injects one fault half-way (a drive fault, a
lost heartbeat, a missing PDO, a malformed frame, a bus-off) and recovers from it 20 cycles after the loop saw it.

Prints the bring-up, the PDO mapping, the statuses and events, the frames per cycle, and the time per cycle
(median and p99): the whole DeployedLoop.cycle over the bus, the simulated plant's step, HapticLoop.step, and the
CAN path (the rest). Writes canopen.json; --record also the session, in MCAP (nhh-replay plays it back).

--static-log: a static experiment's log (nhh-identify's static_log.npz, of the same design and twin) from which the
joints' static friction is taken (identification.frozen_friction_from) for the loop's frozen-encoder rule: without it
the rule takes a handle the shaft's friction holds still against the spring for a dead encoder, and withholds the
wrench (the 'fault' cycles of the statuses).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path

from ..analysis.canopen_session import FAULTS, run_over_can
from ..identification import frozen_friction_from
from ..identification.log_file import load_log
from ..model import Device
from ._common import int_at_least, load_design, make_parser, nonnegative_int, run_main, wrote

PROG = "nhh-canopen-drives"


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    parser.add_argument("--design", type=Path, help="design TOML file (SI units); default: the paper's optimum")
    parser.add_argument("--out", type=Path, default=Path("out/canopen"), help="output folder")
    parser.add_argument("--cycles", type=int_at_least(200), default=2000, help="SYNC periods of 1 ms after bring-up")
    parser.add_argument("--fault", choices=FAULTS, default="none", help="a fault to inject half-way")
    parser.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the realistic twin's draw")
    parser.add_argument("--exact", action="store_true", help="the exact twin instead of the realistic one")
    parser.add_argument("--record", type=Path, default=None,
                        help="record the session to this MCAP file (nhh-replay plays it back)")
    parser.add_argument("--static-log", type=Path, default=None,
                        help="a static experiment's log (nhh-identify's static_log.npz): the joints' static friction "
                             "for the frozen-encoder rule")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.record is not None:
        args.record.parent.mkdir(parents=True, exist_ok=True)
    device = Device(load_design(args.design))
    friction = (0.0, 0.0, 0.0, 0.0)
    if args.static_log is not None:
        friction = frozen_friction_from(load_log(args.static_log), device)
        print(f"static friction from {args.static_log}: {', '.join(f'{x:.3g}' for x in friction)} [N m x 3, N]")
    run = run_over_can(device, args.cycles, args.fault, args.seed, args.exact, show_progress=True, record=args.record,
                       frozen_friction=friction)
    print(f"bring-up: {run.bring_up_syncs} SYNCs to {', '.join(sorted(set(run.states)))}")
    for name, entries in run.mapping.items():
        print(f"  {name} mapping: {' '.join(entries)}")
    print(f"{run.cycles} cycles: statuses {run.statuses}")
    for e in run.events:
        print(f"  event {e}")
    if run.fault != "none":
        seen = f"seen after {run.fault_seen_after} cycle(s)" if run.fault_seen_after >= 0 else "NOT seen"
        back = (f"normal again {run.recovered_after} cycles after the recovery" if run.recovered_after >= 0
                else "not recovered")
        print(f"fault {run.fault}: {seen}, zero torque in that cycle: {run.zero_torque_at_fault}; {back}")
    print(f"frames per cycle: {run.frames_per_cycle:.2f}")
    for label, st in run.timings().items():
        print(f"{label:32s} median {st['median_us']:8.1f} us   p99 {st['p99_us']:8.1f} us   (n={st['n']:.0f})")
    path = args.out / "canopen.json"
    path.write_text(json.dumps(run.summary(), indent=1))
    print(wrote([path] + ([args.record] if args.record is not None else [])))
    failed = run.fault != "none" and (run.fault_seen_after < 0 or not run.zero_torque_at_fault
                                      or run.recovered_after < 0)
    return 1 if failed else 0


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
