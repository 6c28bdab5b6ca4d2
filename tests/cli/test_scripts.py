"""End-to-end runs of the scripts, as a user would call them (marked slow: they start processes)."""

import csv
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = sorted(p.name for p in (ROOT / "scripts").glob("*.py"))
#: tools of the repository, not jobs of the library (no entry point)
DEV_SCRIPTS = {"mutation_test.py", "bug_injection.py", "bench_before_after.py"}


def run(*args, timeout=300):
    return subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout,
                          check=True)


@pytest.mark.parametrize("script", SCRIPTS)
def test_every_script_has_help(script):
    assert "usage" in run(f"scripts/{script}", "--help").stdout


def test_dexterity_maps(tmp_path):
    out = run("scripts/dexterity_maps.py", "--out", str(tmp_path), "--n-psi", "40", "--n-theta", "12").stdout
    assert "mu_S > 0.5 over the whole cone" in out and "r = 60.97 mm" in out
    for name in ("mu_s_cone.png", "mu_p_cone_phim20.png", "mu_p_cone_phip0.png", "mu_p_cone_phip20.png",
                 "mu_p_plane_phi0.png", "task_workspace_plane.png", "task_workspace_3d.png"):
        assert (tmp_path / name).stat().st_size > 10_000, name
    with open(tmp_path / "dexterity_cone_phip0.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 40 * 12
    assert all(0.0 <= float(r["mu_p"]) <= 1.0 and 0.0 <= float(r["mu_s"]) <= 1.0 for r in rows)


def test_make_urdf_writes_a_design(tmp_path):
    design = tmp_path / "d.toml"
    design.write_text("L3 = 0.065\n")
    run("scripts/make_urdf.py", "--design", str(design), "--out", str(tmp_path / "x.urdf"))
    assert "<robot" in (tmp_path / "x.urdf").read_text()


def test_gravity_comp_main_job(tmp_path):
    out = run("scripts/gravity_comp.py", "--out", str(tmp_path), "--grid", "12", "4", "2", "3").stdout
    assert "released without compensation the handle moves" in out
    for name in ("gravity_sweep.csv", "gravity_motor_torques.png", "apparent_inertia.png"):
        assert (tmp_path / name).stat().st_size > 1000, name
    with open(tmp_path / "gravity_sweep.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 12 * 4 * 2 * 3


def test_wrench_rendering_script(tmp_path):
    out = run("scripts/wrench_rendering.py", "--out", str(tmp_path), "--grid", "8", "3", "--samples", "10").stdout
    assert "Table 2" in out and "omega.7" in out
    assert (tmp_path / "force_capability.png").stat().st_size > 1000
    with open(tmp_path / "force_capability.csv") as f:
        assert len(list(csv.DictReader(f))) == 8 * 3


def test_simulate_haptics_script(tmp_path):
    out = run("scripts/simulate_haptics.py", "--out", str(tmp_path), "--duration", "1.2").stdout
    assert "any limit exceeded: False" in out and "encoder offsets calibrated" in out
    assert (tmp_path / "wall_push.png").stat().st_size > 10_000
    bad = subprocess.run([sys.executable, "scripts/simulate_haptics.py", "--stiffness", "-5"], cwd=ROOT,
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "positive" in bad.stderr


@pytest.mark.heavy
def test_pose_sensing_script(tmp_path):
    out = run("scripts/pose_sensing.py", "--out", str(tmp_path), "--poses", "40", "--replay-duration", "2",
              "--rim-phis", "1", "--stop-seeds", "1").stdout
    assert "0 wrong, " in out and "normal-status cycles on a wrong configuration: 0" in out
    assert "friction stops on the realistic twin (24 runs, seeds 0-0): 0 lost the pose" in out  # 12 under the 20 ms rule
    report = json.loads((tmp_path / "pose_sensing.json").read_text())
    assert report["census"]["poses"] == 40 and report["census"]["fk_with_imu"]["wrong"] == 0
    assert len(report["friction_stops"]) == 24 and sum(bool(r["lost"]) for r in report["friction_stops"]) == 0
    for name in ("mode_census.png", "replay_workspace.png"):
        assert (tmp_path / name).stat().st_size > 10_000


@pytest.mark.parametrize("fault", ["none", "drive_fault"])
def test_canopen_script(tmp_path, fault):
    """The tutorial's command: the loop over the virtual bus with simulated CiA 402 drives, a fault and recovery."""
    out = run("scripts/canopen_drives.py", "--out", str(tmp_path), "--cycles", "300", "--fault", fault).stdout
    assert "bring-up:" in out and "to OPERATION ENABLED" in out
    assert "RPDO1 mapping: 0x60400010 0x60710010" in out and "TPDO1 mapping: 0x60410010 0x60640020" in out
    for label in ("DeployedLoop.cycle over CAN", "simulated plant step", "HapticLoop.step", "CAN path (the rest)",
                  "host write()", "host read() CPU"):
        assert label in out
    report = json.loads((tmp_path / "canopen.json").read_text())
    assert report["cycles"] == 300 and 9.0 <= report["frames_per_cycle"] <= 9.5
    if fault != "none":  # seen at once on a quiet machine; a loaded one (a late answer to a SYNC) may take a cycle more
        assert re.search(r"fault drive_fault: seen after [0-2] cycle\(s\), zero torque in that cycle: True; normal again "
                         r"\d+ cycles after the recovery", out), out
        assert report["zero_torque_at_fault"] and report["recovered_after"] > 0


def test_safety_report_script(tmp_path):
    out = run("scripts/safety_report.py", "--out", str(tmp_path), "--fuzz-calls", "400", "--kick-duration", "2",
              "--stiffnesses", "2000").stdout
    assert "commands beyond limits 0, non-finite 0, untyped errors 0" in out
    report = json.loads((tmp_path / "safety_report.json").read_text())
    assert report["fuzz"]["renderer_calls"] + report["fuzz"]["loop_calls"] == 400
    assert report["wall"]["with_imu"]["faults"] == {}
    for name in ("wall_scenario.png", "kicks.png"):
        assert (tmp_path / name).stat().st_size > 10_000


def test_bench_scripts_run_small():
    assert "whole cycle / kernel floor" in run("scripts/bench_loop.py", "--cycles", "300").stdout
    assert "torques_for_wrench" in run("scripts/bench.py", "--n", "300", "--cold", "3", "--maps", "1").stdout


def test_compare_spm_script(tmp_path):
    out = run("scripts/compare_spm.py", "--out", str(tmp_path)).stdout
    assert out.count("nHH |") == 3 and out.count("SPM |") == 3
    for tag in ("p0", "p50", "m10"):
        assert (tmp_path / f"dexterity_phi{tag}.png").stat().st_size > 10_000


def test_make_gesture_reproduces_the_shipped_file(tmp_path):
    run("scripts/make_gesture.py", "--out", str(tmp_path / "g.csv"))
    assert (tmp_path / "g.csv").read_text() == (ROOT / "nhh_pin" / "data" / "gesture.csv").read_text()


def test_optimize_design_script(tmp_path):
    out = run("scripts/optimize_design.py", "--population", "12", "--generations", "5", "--out", str(tmp_path)).stdout
    assert "best design L" in out and "paper L_op" in out
    for name in ("result.json", "optimum.toml", "optimum.urdf", "convergence.png"):
        assert (tmp_path / name).stat().st_size > 100, name


def test_view_export_needs_no_display(tmp_path):
    out = run("scripts/view.py", "--export", str(tmp_path / "scene.html")).stdout
    assert "http://127.0.0.1:" in out
    html = (tmp_path / "scene.html").read_text()
    assert "<html" in html.lower() and len(html) > 100_000  # self-contained: the viewer's code is inlined


def test_a_broken_design_file_is_one_line_and_exit_status_2(tmp_path):
    bad = tmp_path / "broken.toml"
    bad.write_text("L1 = = 0.08\n")
    for design in (bad, tmp_path / "missing.toml"):
        proc = subprocess.run([sys.executable, "scripts/gravity_comp.py", "--design", str(design), "--out", str(tmp_path)],
                              cwd=ROOT, capture_output=True, text=True, timeout=120)
        assert proc.returncode == 2
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: InvalidDesignError:"), proc.stderr
        assert "Traceback" not in proc.stderr


def test_entry_points_are_declared_for_every_job():
    import tomllib

    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    for name in set(SCRIPTS) - DEV_SCRIPTS:
        job = name.removesuffix(".py")
        assert scripts.get("nhh-" + job.replace("_", "-")) == f"nhh_pin.cli.{job}:run", job


def test_every_injected_bug_names_code_that_exists_once():
    """scripts/bug_injection.py replaces exact texts: each must still be in its file, once."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("bug_injection", ROOT / "scripts" / "bug_injection.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    for description, path, old, new in module.BUGS:
        assert (ROOT / path).read_text().count(old) == 1, description
        assert old != new, description
