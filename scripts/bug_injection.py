"""Inject known, plausible bugs into a scratch copy of nhh_pin and report which test catches each.

The nine bugs that survived the suite before issue 19 (and a few more): for each, the library (never
the tests) is copied to a scratch folder, one line is changed, and the in-process suite runs with
``-x`` on that copy; the first failing test is the one that catches the bug. A bug no test catches is
reported as SURVIVED (exit status 1). A development tool, not a job of the library.

  python scripts/bug_injection.py                # every bug
  python scripts/bug_injection.py --only 1 5     # some of them
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: (description, file, the exact text, its replacement)
BUGS: list[tuple[str, str, str, str]] = [
    ("gravity upside down in the Pinocchio model", "nhh_pin/model/device.py",
     "self.model.gravity = pin.Motion(np.array(self.design.gravity), np.zeros(3))",
     "self.model.gravity = pin.Motion(-np.array(self.design.gravity), np.zeros(3))"),
    ("the motors' reflected rotor inertia (armature) missing", "nhh_pin/model/device.py",
     "self.model.armature[self.model.joints[self.model.getJointId(name)].idx_v] = inertia",
     "self.model.armature[self.model.joints[self.model.getJointId(name)].idx_v] = 0.0 * inertia"),
    ("armature with the wrong capstan ratio (ratio, not ratio squared)", "nhh_pin/model/transmission.py",
     "return self.rotor_inertia * self.ratios**2", "return self.rotor_inertia * self.ratios"),
    ("apparent inertia through the wrong map (Jt^T M Jt)", "nhh_pin/model/device.py",
     "return Jinv.T @ Ma @ Jinv", "return terms.Jt.T @ Ma @ terms.Jt"),
    ("overspeed damping of the safety layer removed", "nhh_pin/control/laws.py",
     "k = fade * limits[1] * (1.0 - limits[0] / speed)", "k = 0.0 * fade"),
    ("velocity filter removed (raw differences)", "nhh_pin/control/laws.py",
     "value[j] += gain * (x[j] - value[j])", "value[j] = x[j]"),
    ("warm fk Newton tolerance loosened from 1e-14 to 1e-6", "nhh_pin/kinematics/rrr.py",
     "tol: float = 1e-14, max_iter: int = 20", "tol: float = 1e-6, max_iter: int = 20"),
    ("a dexterity summary's minimum replaced by the mean", "nhh_pin/analysis/dexterity.py",
     '"mu_p_min": float(mp.min())', '"mu_p_min": float(mp.mean())'),
    ("the clip of HapticLoop's command to the motor limits removed", "nhh_pin/control/laws.py",
     "x = min(max(x, -lim), lim)\n        x = min(max(x, command[j] - step), command[j] + step)\n"
     "        command[j] = min(max(x, -lim), lim)",
     "x = min(max(x, command[j] - step), command[j] + step)\n        command[j] = x"),
    ("the slew limit removed", "nhh_pin/control/laws.py",
     "x = min(max(x, command[j] - step), command[j] + step)", "x = x"),
    ("the frozen-encoder rule after motion removed", "nhh_pin/control/laws.py",
     "if still[k] and rate_at_change[k] > freeze_rates[k] and not (qa[k] <= lo[k] or qa[k] >= hi[k]):", "if False:"),
    ("the impossible-motion test (encoder_jump) removed", "nhh_pin/control/loop.py",
     "if d > bound:", "if d > 1e9:"),
    ("the mode-change test of the warm step removed", "nhh_pin/kinematics/fk.py",
     "if det * det0 < 0.0:", "if False:"),
    ("the mode-change test of the compiled warm step removed", "nhh_pin/kinematics/compiled_warm.py",
     "if det * det0 < 0.0:", "if False:"),
    ("the range check of the readings removed", "nhh_pin/control/laws.py",
     "if not (qa[j] >= lo[j] - margin and qa[j] <= hi[j] + margin):", "if False:"),
    ("the cap on the rendered force removed", "nhh_pin/control/laws.py",
     "if nf > limits[2]:", "if False:"),
    ("the twin search near folds removed", "nhh_pin/kinematics/rrr.py",
     "if found and any(abs(reduced_determinant(k, theta, o[0], o[1])) < _TWIN_DET for o in found):", "if False:"),
    ("the IMU separation test removed (the nearest mode always chosen)", "nhh_pin/kinematics/fk.py",
     "if not second >= separation:", "if False:"),
    ("the fused cycle: the impossible-motion test removed", "nhh_pin/control/fused.py",
     "if d > bound:", "if d > 1e9:"),
    ("the fused cycle: the overspeed limit removed", "nhh_pin/control/fused.py",
     "if not (speed <= consts[C_MAX_SPEED]):", "if False:"),
    ("the fused cycle: the near-singular zone not left to the stages", "nhh_pin/control/fused.py",
     "if packed[O_INDEX] < consts[C_UNCERTAIN]:", "if False:"),
    ("the fused cycle: the rate filters updated in place (not all or nothing)", "nhh_pin/control/fused.py",
     "r = rates.copy()", "r = rates"),
    ("the fused cycle: the output law skipped (no clip, no slew limit)", "nhh_pin/control/fused.py",
     "output_into(tau, command, out_limits, max_torque_step)", "command[:] = tau"),
    ("the twin: a motor's viscous friction reflected with r, not r squared", "nhh_pin/hardware/twin_errors.py",
     "viscous[iv] = r * r * rng.uniform(*self.motor_viscous)", "viscous[iv] = r * rng.uniform(*self.motor_viscous)"),
    ("the twin: principal moments of inertia scaled, not second moments", "nhh_pin/hardware/twin_errors.py",
     "I_new = np.trace(sigma) * np.eye(3) - sigma",
     "I_new = mass_factor * (V * (np.linalg.eigvalsh(I_c) * f)) @ V.T"),
    ("the twin: the torque-constant errors not applied", "nhh_pin/hardware/simulated.py",
     "k = np.asarray(self.drive.torque_constant) * tw.torque_constant_factor",
     "k = np.asarray(self.drive.torque_constant) * 1.0"),
    ("the twin: no actuation delay", "nhh_pin/hardware/simulated.py",
     "self._pending.append(i)", "self._pending.appendleft(i)"),
    ("the twin: the encoder offsets dropped", "nhh_pin/hardware/simulated.py",
     "self._offset = tw.encoder_offset * self.encoders.resolution",
     "self._offset = 0.0 * tw.encoder_offset * self.encoders.resolution"),
    ("the implicit friction: Coulomb's sign flipped in the gradient", "nhh_pin/closed_chain/friction.py",
     "grad = A @ x - rhs + G.T @ f", "grad = A @ x - rhs + G.T @ (f - 2.0 * c * t)"),
    ("the implicit friction: passive joints' friction dropped (actuated rows only)", "nhh_pin/closed_chain/friction.py",
     "        G[:, j] = S[:, idx[j]]\n", "        G[:, j] = S[:, idx[j]] * (np.abs(S[:, idx[j]]) == 1.0)\n"),
    ("a jammed joint not locked", "nhh_pin/closed_chain/friction.py",
     "free[np.asarray(locked, dtype=int)] = False", "free[np.asarray(locked, dtype=int)] = True"),
]


def build_parser() -> argparse.ArgumentParser:
    """The tool's command-line arguments."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--only", type=int, nargs="+", help="numbers of the bugs to inject (1-based)")
    parser.add_argument("--timeout", type=int, default=1200, help="per bug [s]")
    return parser


def main() -> int:
    """Inject each bug, run the suite, print the catching test; exit 1 if any survived."""
    args = build_parser().parse_args()
    chosen = [(i, b) for i, b in enumerate(BUGS, 1) if not args.only or i in args.only]
    survived = 0
    for i, (what, path, old, new) in chosen:
        with tempfile.TemporaryDirectory() as tmp:
            work = Path(tmp)
            for name in ("nhh_pin", "tests", "robots", "docs", "scripts", "tools"):
                shutil.copytree(ROOT / name, work / name, symlinks=True)
            for name in ("pyproject.toml", "README.md"):
                shutil.copy(ROOT / name, work / name)
            target = work / path
            text = target.read_text()
            if text.count(old) != 1:
                print(f"{i:2d}. {what}: the text to change is not found once in {path} (update the tool)")
                survived += 1
                continue
            target.write_text(text.replace(old, new))
            env = dict(os.environ, PYTHONPATH=str(work))
            t0 = time.perf_counter()
            cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-m", "not slow",
                   "--ignore=tests/cli", "--ignore=tests/test_viz.py", "tests"]
            run = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True, timeout=args.timeout)
            dt = time.perf_counter() - t0
            failed = re.findall(r"^FAILED (\S+)", run.stdout, flags=re.M)
            if run.returncode == 0:
                survived += 1
                print(f"{i:2d}. {what}: SURVIVED ({dt:.0f} s)")
            else:
                catcher = failed[0] if failed else run.stdout.strip().splitlines()[-1]
                print(f"{i:2d}. {what}: caught by {catcher} ({dt:.0f} s)")
            sys.stdout.flush()
    return 1 if survived else 0


if __name__ == "__main__":
    raise SystemExit(main())
