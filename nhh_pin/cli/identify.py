"""Identify an nHH's gravity and torque constants from static poses: plan -> run -> log -> identified model.

1. plan: --poses random static poses of the design (away from parallel singularities), each crossed slowly
   from both sides (Coulomb friction makes one holding torque indeterminate; the two sides cancel it);
2. run it under position control on the realistic twin (--seed: hardware.TwinErrors' defaults), twice: as
   it is, and carrying a known payload at the handle (--payload-mass; the torque constants scale each motor's
   row and only a known load tells them from the masses). --logs DIR fits saved logs instead of running;
3. log: DIR/static_log.npz and DIR/static_payload_log.npz (identification.save_log);
4. fit: the 8 gravity base parameters and the 4 torque-constant factors by weighted least squares with
   95 % intervals, combined with the CAD's prior (what static poses barely see stays near the CAD; --no-prior:
   the least squares alone), their physically consistent completion near the CAD, written as
   DIR/nhh.identified.toml, which nhh_pin.load(design, identified=path) loads. A model outside the CAD's
   plausible bounds is refused (IdentificationError: more poses).

Prints the parameter table (identified +- 95 %, the CAD's, and the twin's truth when it ran on the twin) and
writes DIR/identify.json and DIR/identify_torques.png (measured against predicted motor torques).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .._progress import progress
from ..analysis.identification_report import plot_static_identification
from ..hardware.payload import Payload
from ..identification.log_file import load_log, save_log
from ..identification.payload import payload_device
from ..identification.pipeline import identify_static
from ..identification.static import frozen_friction_from, run_on_twin, static_plan
from ..model import Design, load
from ._common import make_parser, positive_float, positive_int, run_main, wrote

PROG = "nhh-identify"
LOGS = ("static_log.npz", "static_payload_log.npz")


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    parser.add_argument("--design", type=Path, default=None, help="the design's TOML file (default: the paper's)")
    parser.add_argument("--seed", type=int, default=0, help="the twin's seed (its errors' draw)")
    parser.add_argument("--poses", type=positive_int, default=14, help="static poses of the plan")
    parser.add_argument("--plan-seed", type=int, default=1000, help="seed of the plan's poses")
    parser.add_argument("--payload-mass", type=positive_float, default=2.0, help="the known payload at the handle [kg]")
    parser.add_argument("--no-prior", action="store_true",
                        help="the least squares alone (default: with the CAD's prior, 15 %% on masses, 5 mm on centres)")
    parser.add_argument("--logs", type=Path, default=None, help="fit the logs saved in this folder instead of running")
    parser.add_argument("--out", type=Path, default=Path("out/identify"), help="output folder")
    return parser


def _table(ident: object, beta_cad: np.ndarray, beta_true: np.ndarray | None,
           factor_true: np.ndarray | None) -> list[str]:
    fit, base = ident.fit, ident.base  # type: ignore[attr-defined]
    head = f"{'#':>2}  {'base parameter':<58} {'identified':>10} {'+-95%':>8} {'CAD':>10}"
    lines = [head + (f" {'twin':>10} {'in':>3}" if beta_true is not None else "") + "   [kg m; a mass (.m) in kg]"]
    for i in range(base.rank):
        name = base.describe(i)
        name = name if len(name) <= 58 else name[:55] + "..."
        row = f"{i + 1:>2}  {name:<58} {fit.beta[i]:>10.6f} {fit.half_width[i]:>8.6f} {beta_cad[i]:>10.6f}"
        if beta_true is not None:
            row += f" {beta_true[i]:>10.6f} {'yes' if abs(beta_true[i] - fit.beta[i]) <= fit.half_width[i] else 'NO':>3}"
        lines.append(row)
    for i in range(4):
        row = (f"{i + 1:>2}  {f'torque-constant factor, motor {i + 1}':<58} {fit.torque_constant_factor[i]:>10.4f} "
               f"{fit.factor_half_width[i]:>8.4f} {1.0:>10.4f}")
        if factor_true is not None:
            row += f" {factor_true[i]:>10.4f}"
        lines.append(row)
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    design = Design.paper() if args.design is None else Design.load(args.design)
    device = load(design)
    start = time.perf_counter()
    beta_true = factor_true = None
    if args.logs is None:
        plan = static_plan(device, args.poses, seed=args.plan_seed)
        payload = Payload(args.payload_mass)
        runs = [(None, device), (payload, payload_device(device, payload))]
        logs = []
        for load_, controller in progress(runs, True, "static experiment (unloaded, loaded)"):
            log, sim = run_on_twin(device, plan, args.seed, payload=load_, loop_device=controller)
            logs.append(log)
        log0, log1 = logs
        for lg, name in zip(logs, LOGS, strict=True):
            save_log(lg, args.out / name)
        source = (f"nhh-identify: {args.poses} static poses (plan seed {args.plan_seed}) with and without a "
                  f"{args.payload_mass} kg payload, on the realistic twin seed {args.seed}")
        guesses = plan.configurations
    else:
        log0, log1 = (load_log(args.logs / name) for name in LOGS)
        source = f"nhh-identify: the logs in {args.logs}"
        guesses = None
    ident = identify_static(device, log0, log1, source, guesses, prior=not args.no_prior)
    model_path = args.out / "nhh.identified.toml"
    ident.model.save(model_path)
    reg, base = ident.regressor, ident.base
    beta_cad = base.of(reg.parameters_of(device.model).vector())
    if args.logs is None:
        assert sim.twin is not None
        beta_true = base.of(reg.parameters_of(sim.twin.plant_model(device)).vector())
        factor_true = sim.twin.torque_constant_factor.copy()
    print(f"{'the paper design' if args.design is None else args.design}: {log0.n} poses, simulated experiment "
          f"{log0.duration + log1.duration:.1f} s, computing {time.perf_counter() - start:.1f} s")
    print("\n".join(_table(ident, beta_cad, beta_true, factor_true)))
    friction = frozen_friction_from(log0, device)
    print(f"static friction at the joints (the crossings' largest band x 1.25, for SafetySettings.frozen_friction): "
          f"{', '.join(f'{x:.3g}' for x in friction)} [N m x 3, N]")
    summary: dict[str, object] = {
        "poses": log0.n, "experiment_s": log0.duration + log1.duration, "compute_s": time.perf_counter() - start,
        "base_parameters": [base.describe(i) for i in range(base.rank)], "beta": ident.fit.beta.tolist(),
        "beta_half_width": ident.fit.half_width.tolist(), "beta_cad": beta_cad.tolist(),
        "torque_constant_factor": ident.fit.torque_constant_factor.tolist(),
        "torque_constant_factor_half_width": ident.fit.factor_half_width.tolist(), "model": str(model_path),
        "frozen_friction": list(friction)}
    if beta_true is not None and factor_true is not None:
        rel = float(np.linalg.norm(ident.fit.beta - beta_true) / np.linalg.norm(beta_true))
        rel_cad = float(np.linalg.norm(beta_cad - beta_true) / np.linalg.norm(beta_true))
        kt = np.abs(ident.fit.torque_constant_factor / factor_true - 1) * 100
        print(f"against the twin: |beta - beta_twin| / |beta_twin| = {rel * 100:.2f} % (CAD {rel_cad * 100:.2f} %), "
              f"{int(ident.fit.covers(beta_true).sum())}/{base.rank} within their 95 % intervals; torque constants "
              f"off by [{', '.join(f'{x:.2f}' for x in kt)}] %")
        summary.update({"beta_twin": beta_true.tolist(), "relative_error": rel, "relative_error_cad": rel_cad,
                        "torque_constant_factor_twin": factor_true.tolist(), "torque_constant_error_pct": kt.tolist()})
    (args.out / "identify.json").write_text(json.dumps(summary, indent=1))
    figure = args.out / "identify_torques.png"
    plot_static_identification(ident, log0, beta_cad, figure,
                               f"twin seed {args.seed}" if args.logs is None else str(args.logs))
    print(wrote([model_path, args.out / "identify.json", figure] + [args.out / n for n in LOGS]))
    return 0


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)
