"""nhh-track-position end to end (slow: it starts a process)."""

import subprocess
import sys
from pathlib import Path

import pytest
from matplotlib.image import imread

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[2]


def test_the_script_prints_the_figures_and_writes_the_plot(tmp_path):
    out = subprocess.run([sys.executable, "scripts/track_position.py", "--out", str(tmp_path), "--seeds", "3",
                          "--duration", "1.0"], cwd=ROOT, capture_output=True, text=True, timeout=300, check=True)
    lines = out.stdout.splitlines()
    assert "realistic twin" in lines[0] and "1.000 s at 0.100 m/s" in lines[0]
    assert lines[1].startswith("seed 3: RMS ") and "tracking stop none" in lines[1]
    rms = float(lines[1].split("RMS ")[1].split(" mm")[0])
    assert 0.0 < rms <= 0.5
    png = tmp_path / "tracking.png"
    assert lines[-1] == f"wrote {png}"
    img = imread(png)[..., :3]
    assert (img < 0.9).any(axis=-1).mean() > 0.03  # not blank
    bad = subprocess.run([sys.executable, "scripts/track_position.py", "--speed", "-1"], cwd=ROOT,
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "positive" in bad.stderr
    short = subprocess.run([sys.executable, "scripts/track_position.py", "--duration", "0.1", "--out", str(tmp_path)],
                           cwd=ROOT, capture_output=True, text=True)
    assert short.returncode == 2 and "error: InputError" in short.stderr and "too short" in short.stderr


def test_a_run_beyond_the_rms_bound_exits_with_status_1(tmp_path, capsys):
    from nhh_pin.cli.track_position import main

    assert main(["--out", str(tmp_path), "--seeds", "3", "--duration", "0.5", "--max-rms", "0.001"]) == 1
    assert "beyond 0.001 mm" in capsys.readouterr().out
    assert main(["--out", str(tmp_path), "--seeds", "3", "--duration", "0.5", "--exact"]) == 0
    assert "within 0.5 mm" in capsys.readouterr().out
