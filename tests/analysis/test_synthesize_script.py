"""scripts/synthesize.py end to end on a tiny problem (narrow bounds around a feasible design)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

import nhh_pin
from nhh_pin.analysis.candidate import Candidate

ROOT = Path(__file__).resolve().parents[2]


def test_help_lists_defaults():
    out = subprocess.run([sys.executable, str(ROOT / "scripts/synthesize.py"), "--help"], capture_output=True,
                         text=True, check=True).stdout
    assert "--scheduler" in out and "default: 100" in out and "--seed" in out


def test_tiny_run_writes_every_output(tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg")
    cmd = [sys.executable, str(ROOT / "scripts/synthesize.py"), "--population", "8", "--max-generations", "2",
           "--phi-max", "20", "--grid", "6,2,3,2", "--mu-grid", "8,3,5", "--n-random", "200", "--workers", "0",
           "--max-refinements", "0", "--lower", "95,87.5,41,200,100", "--upper", "100,95.5,49,220,106",
           "--out", str(tmp_path)]
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    for name in ("pareto.csv", "pareto.json", "pareto.png", "knee.toml", "knee.urdf", "table.md", "summary.json"):
        assert (tmp_path / name).stat().st_size > 0, name
    data = json.loads((tmp_path / "pareto.json").read_text())
    knee = np.array(data["X_m"][data["knee"]])
    design = nhh_pin.Design.load(tmp_path / "knee.toml")
    np.testing.assert_allclose(design.design_vector, knee)
    assert design == Candidate.from_vector(knee, design).to_design()
    table = (tmp_path / "table.md").read_text()
    assert "paper L_op" in table and "knee design" in table and "guaranteed force [N]" in table
    assert "knee's worst gap" in res.stdout
