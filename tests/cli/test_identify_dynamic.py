"""nhh-identify-dynamic end to end (slow: one twin of the paper's design, ~30 s)."""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.heavy
def test_one_twin_is_identified_with_the_prior_far_closer_than_by_least_squares(tmp_path):
    proc = subprocess.run([sys.executable, "scripts/identify_dynamic.py", "--no-knee", "--seeds", "1", "--workers", "1",
                           "--out", str(tmp_path)], cwd=ROOT, capture_output=True, text=True, timeout=600, check=True)
    assert "consistent model within 2 % of the true base parameters:" in proc.stdout
    report = json.loads((tmp_path / "identify_dynamic.json").read_text())
    assert report["prior"] is True and len(report["runs"]) == 1
    run = report["runs"][0]
    assert run["design"] == "paper" and run["seed"] == 0 and run["consistent"] is True
    assert all(math.isfinite(x) for x in run["held_out_rms_ratio"])
    # the stated prior keeps the directions the excitation does not see: the least squares alone is far off
    # (measured 2026-12-24: 2100 % alone, 0.77 % with the prior; the former weak pull towards the CAD: 1.7 %, its
    # white-noise intervals covering 0.61)
    assert run["consistent_error"] < 0.02 and run["posterior_error"] < 0.02 and run["least_squares_error"] > 1.0
    assert 0.85 <= run["coverage"] <= 1.0  # the posterior's intervals, correlated residual accounted for (0.94)
    assert run["cost_ratio"] >= 1.0  # the least squares is the data's own optimum: the consistent fit costs more
    # the intervals too narrow with the twin's Coulomb friction (3.07 measured; 1 for honest ones) ...
    assert report["coulomb"] is True and 1.5 < run["normalised_squared_error"] < 10.0


@pytest.mark.heavy
def test_without_the_coulomb_friction_the_same_twin_is_identified_with_intervals_not_too_narrow(tmp_path):
    subprocess.run([sys.executable, "scripts/identify_dynamic.py", "--no-knee", "--seeds", "1", "--workers", "1",
                    "--no-coulomb", "--out", str(tmp_path)], cwd=ROOT, capture_output=True, text=True, timeout=600,
                   check=True)
    report = json.loads((tmp_path / "identify_dynamic.json").read_text())
    assert report["coulomb"] is False
    run = report["runs"][0]
    # ... and not without it (measured 2026-12-24: 0.28 %, coverage 1.00, normalised squared error 0.70)
    assert run["consistent_error"] < 0.01 and run["coverage"] >= 0.9 and run["normalised_squared_error"] <= 1.6
    assert max(run["held_out_rms_ratio"]) <= 1.2


def test_a_bad_seed_count_is_refused():
    proc = subprocess.run([sys.executable, "scripts/identify_dynamic.py", "--seeds", "0"], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "expected an integer >= 1" in proc.stderr
