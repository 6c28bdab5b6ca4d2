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
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..analysis.zwidth.twin_port import check_whole_cycles, twin_port_energy
from ..errors import InputError, NhhError
from ..model import Design, Device
from ._common import (
    add_design_pair_arguments,
    design_pair,
    make_parser,
    nonnegative_int,
    positive_float,
    positive_int,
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
    parser.add_argument("--frequency", type=positive_float, default=2.0, help="of the motion [Hz]")
    parser.add_argument("--rates", type=positive_float, nargs="+", default=[1000.0],
                        help="the loop's rates [Hz] (the cap is made per rate; each a whole number of cycles per period)")
    parser.add_argument("--periods", type=positive_int, default=4, help="periods measured")
    parser.add_argument("--workers", type=positive_int, default=2, help="processes")
    parser.add_argument("--out", type=Path, default=Path("out/zwidth_twin"), help="output folder")
    return parser


def _poses(device: Device, n: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [device.ik(*device.random_pose(rng)) for _ in range(n)]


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


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    designs = design_pair(args)
    rates = list(dict.fromkeys(args.rates))
    for rate in rates:  # refused before any run: each period a whole number of cycles
        try:
            check_whole_cycles(rate, args.frequency)
        except InputError as exc:
            raise InputError(f"--rates / --frequency: {exc}") from exc
    jobs = [(name, d, i, q, rate, f, args.seed, args.amplitude, args.frequency, args.periods) for name, d in designs
            for i, q in enumerate(_poses(Device(d), args.poses, args.pose_seed)) for rate in rates for f in args.factors]
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(tqdm(pool.map(_task, jobs), total=len(jobs), desc="walls", unit="run"))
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
