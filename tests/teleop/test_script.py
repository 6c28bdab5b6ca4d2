"""scripts/teleoperate.py: help with defaults, clear errors for bad input, a short run's outputs."""

import csv
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "teleoperate.py"


def _run(*args, timeout=300):
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=timeout)


def test_help_shows_defaults():
    out = _run("--help")
    assert out.returncode == 0
    for flag in ("--robot", "--scale", "--delay", "--passivity", "--mapping", "--out", "--meshcat"):
        assert flag in out.stdout
    assert "(default: panda)" in out.stdout and "(default: 2.0)" in out.stdout


@pytest.mark.parametrize("args, message", [
    (("--robot", "kuka"), "unknown slave robot 'kuka'"),
    (("--scale", "0"), "scale: expected a positive motion scaling"),
    (("--scale", "-1"), "scale: expected a positive motion scaling"),
    (("--delay", "500"), "delay: expected a one-way delay in [0, 0.1] s"),
])
def test_bad_inputs_give_clear_errors(args, message):
    out = _run(*args, "--duration", "1")
    assert out.returncode == 2
    assert message in out.stderr and "Traceback" not in out.stderr


def test_short_run_writes_plots_and_log(tmp_path):
    out = _run("--duration", "2.0", "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr
    for name in ("teleop_tracking.png", "teleop_force.png", "teleop_clutch.png", "teleop_log.csv"):
        assert (tmp_path / name).stat().st_size > 1000
    assert "RCM error max" in out.stdout and "teleop cycle median" in out.stdout
    with open(tmp_path / "teleop_log.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2001 and float(rows[-1]["t_s"]) == pytest.approx(2.0)
    assert max(float(r["rcm_error_m"]) for r in rows) < 5e-4
