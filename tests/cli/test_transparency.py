"""nhh-transparency end to end (slow: it starts a process and identifies a twin)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.heavy
def test_the_transparency_quick(tmp_path):
    """--quick (the knee, 0.1 m/s) here: every pass ran; the force opposing the motion is linear in the part of the
    friction paid (0.8 of it leaves 0.2 of the gravity-only resistance plus 0.8 of the fully paid one's, to 0.05 N:
    a run of its own against two others); the identified friction within 0.05 N of the twin's own; half the inertia
    paid takes >= 10 % of the apparent mass away for < 0.1 N more RMS force; the figures
    written; a bad speed refused."""
    out = subprocess.run([sys.executable, "scripts/transparency.py", "--quick", "--workers", "0", "--no-progress",
                          "--out", str(tmp_path)], cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr
    rows = json.loads((tmp_path / "transparency.json").read_text())["rows"]
    assert len(rows) == 3 * 7 and all("error" not in r for r in rows)
    by = {(r["direction"], r["compensation"]): r for r in rows}
    for d in ("lateral x", "lateral y", "axial"):
        gravity = by[(d, "identified gravity")]["resistance"]
        full = by[(d, "+ identified friction")]["resistance"]
        part = by[(d, "+ identified friction x 0.8")]["resistance"]
        assert gravity > 0.5, d
        assert part == pytest.approx(0.2 * gravity + 0.8 * full, abs=0.05), d
        assert abs(by[(d, "+ the twin's own friction (reference)")]["rms_force"] - by[(d, "+ identified friction")]
                   ["rms_force"]) < 0.05, d
        inertia = by[(d, "+ identified friction + half the inertia")]   # less mass felt, not much more force
        assert inertia["apparent_mass"] < 0.9 * by[(d, "+ identified friction")]["apparent_mass"], d
        assert inertia["rms_force"] < by[(d, "+ identified friction")]["rms_force"] + 0.1, d
    for name in ("transparency_force.png", "transparency_traces.png"):
        assert (tmp_path / name).stat().st_size > 20_000
    assert "goal (<= 0.1 N RMS at 0.1 m/s" in out.stdout
    bad = subprocess.run([sys.executable, "scripts/transparency.py", "--speeds", "0"], cwd=ROOT, capture_output=True,
                         text=True)
    assert bad.returncode == 2 and "speeds" in bad.stderr
