"""nhh-synthesize and nhh-bench-dask end to end on tiny problems (narrow bounds around a feasible design)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import nhh_pin
from nhh_pin.analysis.candidate import Candidate

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
TINY = ["--population", "8", "--max-generations", "2", "--phi-max", "20", "--grid", "6,2,3,2", "--mu-grid", "8,3,5",
        "--dense-grid", "12,3,5,3", "--n-random", "200", "--workers", "0", "--max-refinements", "0",
        "--lower", "95,87.5,41,200,100", "--upper", "100,95.5,49,220,106"]


def _run(*args, timeout=300):
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, env=env, timeout=timeout)


def test_help_lists_defaults():
    out = " ".join(_run("scripts/synthesize.py", "--help").stdout.split())
    assert "--scheduler" in out and "(default: 100)" in out and "(default: 50.0)" in out and "--dense-grid" in out


def test_tiny_run_writes_every_output(tmp_path):
    res = _run("scripts/synthesize.py", *TINY, "--tradeoff", "15,20", "--ratings", "0.8,1.6", "--out", str(tmp_path))
    assert res.returncode == 0, res.stderr[-2000:]
    for name in ("pareto.csv", "pareto.json", "pareto.png", "knee.toml", "knee.urdf", "table.md", "summary.json",
                 "tradeoff.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    data = json.loads((tmp_path / "pareto.json").read_text())
    knee = np.array(data["X_m"][data["knee"]])
    design = nhh_pin.Design.load(tmp_path / "knee.toml")
    np.testing.assert_allclose(design.design_vector, knee)
    assert design == Candidate.from_vector(knee, design).to_design()
    table = (tmp_path / "table.md").read_text()
    assert "paper L_op" in table and "knee design" in table and "guaranteed force [N]" in table
    assert "knee's worst gap" in res.stdout and "against the motor rating: 0.8 N m ->" in res.stdout
    summary = json.loads((tmp_path / "summary.json").read_text())
    forces = [r["force_N"] for r in summary["force_vs_rating"]]
    assert forces[1] > forces[0] > 0  # stronger motors, larger guaranteed force


def test_infeasible_workspace_is_reported(tmp_path):
    """The issue's |phi| <= 50 deg: no design meets mu_P >= 0.05; the run says so and exits normally."""
    args = [a for a in TINY if a not in ("--phi-max", "20")]
    res = _run("scripts/synthesize.py", *args, "--lower", "10,10,40,100,100", "--upper", "100,100,70,300,250",
               "--out", str(tmp_path))
    assert res.returncode == 0, res.stderr[-2000:]
    assert "no feasible design over cone 26 deg x full stroke 112 mm x |phi| <= 50 deg" in res.stdout
    assert "least_infeasible" in json.loads((tmp_path / "summary.json").read_text())


def test_bad_argument_is_one_line_and_exit_status_2(tmp_path):
    res = _run("scripts/synthesize.py", *TINY, "--population", "2", "--out", str(tmp_path))
    assert res.returncode == 2 and res.stderr.strip().startswith("error: InputError: population"), res.stderr
    res = _run("scripts/synthesize.py", *TINY, "--dense-grid", "10,3,5,3", "--out", str(tmp_path))
    assert res.returncode == 2 and "error: InputError: dense" in res.stderr, res.stderr


@pytest.mark.heavy
def test_bench_dask_runs_small(tmp_path):
    res = _run("scripts/synthesize.py", *TINY, "--ratings", "", "--out", str(tmp_path))
    assert res.returncode == 0, res.stderr[-2000:]
    out = _run("scripts/bench_dask.py", "--designs", str(tmp_path / "pareto.json"), "--repeats", "1", "--skip-run")
    assert out.returncode == 0, out.stderr[-2000:]
    assert "(a) same objectives in every setting: True" in out.stdout and "overhead per task" in out.stdout
