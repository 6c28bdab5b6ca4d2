"""nhh-zwidth end to end (slow: it starts a process): the table's simulated limits against the theory, the figure."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[2]


def test_the_table_and_the_figure(tmp_path):
    out = subprocess.run([sys.executable, "scripts/zwidth.py", "--directions", "torsion", "--rates", "2000",
                          "--counts", "4096", "1024", "--damping-fractions", "0", "0.3", "--delays", "0", "1",
                          "--figure-points", "2", "--no-progress", "--out", str(tmp_path)],
                         cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    with open(tmp_path / "theory_table.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 * 2 * 2
    for row in rows:
        assert abs(float(row["stability_ratio"]) - 1) < 0.02 and abs(float(row["colgate_ratio"]) - 1) < 0.02
        ao = float(row["abbott_okamura_ratio"])
        assert (row["delay"] == "0" and float(row["damping"]) == 0) == (ao == ao)   # NaN where it does not apply
        assert ao != ao or abs(ao - 1) < 0.05
    # the coarser encoder: four times the resolution
    res = sorted({float(r["resolution"]) for r in rows})
    assert res[1] == pytest.approx(4 * res[0], rel=1e-9)
    assert "| torsion" not in out.stdout and "### torsion" in (tmp_path / "theory_table.md").read_text()
    assert (tmp_path / "zwidth_theory_torsion.png").stat().st_size > 20_000
    bad = subprocess.run([sys.executable, "scripts/zwidth.py", "--rates", "0"], cwd=ROOT, capture_output=True,
                         text=True)
    assert bad.returncode == 2 and "rates" in bad.stderr


def test_the_maps_quick(tmp_path):
    """nhh-zwidth-maps --quick here (no Dask workers): the CSV's caps against the formula from its own columns (the
    least friction, at most the friction of the motion along the direction alone), the any-normal cap no larger than
    any axis's, the figures written."""
    out = subprocess.run([sys.executable, "scripts/zwidth_maps.py", "--quick", "--workers", "0", "--rates", "1000",
                          "2000", "--no-progress", "--out", str(tmp_path)], cwd=ROOT, capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr
    with open(tmp_path / "zwidth_maps.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 8 * 3
    for row in rows:
        for d in ("lateral", "lateral_y", "axial", "torsion"):
            b = float(row[f"least_viscous_{d}"])
            assert b <= float(row[f"viscous_{d}"]) * (1 + 1e-4)
            assert float(row[f"cap_{d}_1000Hz"]) == pytest.approx(2 * b / (3e-3), rel=1e-4)
            assert float(row[f"cap_{d}_2000Hz"]) == pytest.approx(2 * float(row[f"cap_{d}_1000Hz"]), rel=1e-4)
        assert float(row["cap_translation_1000Hz"]) <= min(float(row[f"cap_{d}_1000Hz"])
                                                           for d in ("lateral", "lateral_y", "axial")) * (1 + 1e-4)
    for name in ("zwidth_caps.png", "zwidth_translation_cap.png", "zwidth_stability_lateral.png"):
        assert (tmp_path / name).stat().st_size > 20_000
    assert "cap of a wall with any normal" in out.stdout
    bad = subprocess.run([sys.executable, "scripts/zwidth_maps.py", "--grid", "0", "3", "1", "1"], cwd=ROOT,
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "grid" in bad.stderr



def test_the_full_twin_check_one_pose(tmp_path):
    """nhh-zwidth-twin on one pose of the paper design at 2 kHz: the table and the JSON agree, the 1.5x wall is active.

    (The library's test runs 1 kHz: this one runs the loop, the twin and the cap at another rate.)
    """
    out = subprocess.run([sys.executable, "scripts/zwidth_twin.py", "--no-knee", "--poses", "1", "--factors", "1.5",
                          "--periods", "2", "--rates", "2000", "--workers", "1", "--out", str(tmp_path)],
                         cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    run = json.loads((tmp_path / "zwidth_twin.json").read_text())["runs"]
    assert len(run) == 1 and not run[0]["passive"] and len(run[0]["energy_uJ"]) == 2
    clean = [e for e, cut in zip(run[0]["energy_uJ"], run[0]["interrupted"], strict=True) if not cut]
    assert run[0]["total_uJ"] == pytest.approx(sum(clean)) and run[0]["total_uJ"] < 0
    assert run[0]["active"] and run[0]["rate_hz"] == 2000 and run[0]["cycles"] == 4600  # 2.3 s at 2 kHz:
    # the settle and ramp (1.3 s) and the two periods of the 2 Hz motion
    assert "| paper | 0 | 2000 | 1.5 | 0.010 |" in out.stdout and 0 < run[0]["peak_force_N"] < 8.0
    assert "2000 Hz, 1.5x the cap: passive in 0, active in 1 of 1 runs" in out.stdout
    bad = subprocess.run([sys.executable, "scripts/zwidth_twin.py", "--factors", "-1"], cwd=ROOT, capture_output=True,
                         text=True)
    assert bad.returncode == 2 and "factors" in bad.stderr
    bad = subprocess.run([sys.executable, "scripts/zwidth_twin.py", "--rates", "1001"], cwd=ROOT, capture_output=True,
                         text=True)  # 500.5 cycles per period of the 2 Hz motion: refused before any run
    assert bad.returncode == 2 and "whole number of cycles" in bad.stderr, bad.stderr


def test_the_full_twin_bisection_one_pose(tmp_path):
    """nhh-zwidth-twin --bisect 1 on one pose, lateral y, two periods per run: three runs (the two ends, then the
    middle), the bracket in the JSON and the table, the figure written; --bisect with one factor, factors out of
    order, too many steps or an amplitude refused, and --directions without --bisect."""
    out = subprocess.run([sys.executable, "scripts/zwidth_twin.py", "--no-knee", "--poses", "1", "--bisect", "1",
                          "--directions", "lateral y", "--periods", "2", "--workers", "1", "--out", str(tmp_path)],
                         cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    (row,) = json.loads((tmp_path / "zwidth_twin_boundaries.json").read_text())["boundaries"]
    assert row["direction"] == "lateral y" and row["bracketed"] and len(row["runs"]) == 3
    assert [r["factor"] for r in row["runs"]] == [0.7, 1.5, 1.1]
    decided = row["runs"][2]["verdict"] in ("passive", "active")   # the middle run may be within the noise
    assert row["high"] - row["low"] == pytest.approx(0.4 if decided else 0.8) and row["complete"] == decided
    assert row["max_force_N"] == 10.0   # axial walls only get more
    assert row["low"] < row["interpolated"] < row["high"]
    assert (f"| paper | 0 | 1000 | lateral y | {row['cap_N_per_m']:.0f} | {row['low']:.3f}-{row['high']:.3f} | "
            f"{row['interpolated']:.3f} |") in out.stdout
    assert (tmp_path / "zwidth_twin_boundaries.png").stat().st_size > 20_000
    for extra, match in ((["--bisect", "1", "--factors", "1.5"], "two factors, low then high"),
                         (["--bisect", "1", "--factors", "1.5", "0.7"], "two factors, low then high"),
                         (["--bisect", "21"], "at most 20"), (["--bisect", "1", "--amplitude", "0.01"], "amplitude"),
                         (["--directions", "axial"], "for --bisect only")):
        bad = subprocess.run([sys.executable, "scripts/zwidth_twin.py", "--poses", "1", *extra],
                             cwd=ROOT, capture_output=True, text=True)
        assert bad.returncode == 2 and match in bad.stderr, bad.stderr


def test_the_full_twin_bisection_of_a_torsion_wall(tmp_path):
    """nhh-zwidth-twin --bisect 0 --directions torsion on one pose at 2 kHz: a stop about the shaft, its cap in
    N m/rad, the loop's torque cap --bisect-torque per kHz (the force cap left at 10 N), the hand 20 times the
    highest wall about the shaft, both ends decided; --bisect-torque without --bisect, or without a torsion wall,
    refused."""
    out = subprocess.run([sys.executable, "scripts/zwidth_twin.py", "--no-knee", "--poses", "1", "--bisect", "0",
                          "--directions", "torsion", "--rates", "2000", "--bisect-torque", "0.75", "--periods", "3",
                          "--workers", "1", "--out", str(tmp_path)], cwd=ROOT, capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr
    (row,) = json.loads((tmp_path / "zwidth_twin_boundaries.json").read_text())["boundaries"]
    assert row["direction"] == "torsion" and row["unit"] == "N m/rad" and 5.0 < row["cap_N_per_m"] < 100.0
    assert row["max_torque_N_m"] == 1.5 and row["max_force_N"] == 10.0 and row["force_limit_N"] == 1.5
    assert row["hand_N_m_per_rad"] == pytest.approx(20 * 1.5 * row["cap_N_per_m"])
    assert row["bracketed"] and [r["verdict"] for r in row["runs"]] == ["passive", "active"]
    assert f"| paper | 0 | 2000 | torsion | {row['cap_N_per_m']:.0f} |" in out.stdout
    bad = subprocess.run([sys.executable, "scripts/zwidth_twin.py", "--poses", "1", "--bisect-torque", "1"],
                         cwd=ROOT, capture_output=True, text=True)
    assert bad.returncode == 2 and "for --bisect only" in bad.stderr, bad.stderr
    bad = subprocess.run([sys.executable, "scripts/zwidth_twin.py", "--poses", "1", "--bisect", "0",
                          "--bisect-torque", "1"], cwd=ROOT, capture_output=True, text=True)
    assert bad.returncode == 2 and "add --directions torsion" in bad.stderr, bad.stderr


def test_the_full_twin_bisection_of_a_damped_wall(tmp_path):
    """nhh-zwidth-twin --bisect 0 --damping-ratio 0.25 on one pose, lateral y, 1 kHz: the motion at the damped cap's
    binding frequency (a whole number of cycles), the energy balance judged, both theories in the JSON and the table,
    its own figure; --damping-ratio without --bisect refused."""
    out = subprocess.run([sys.executable, "scripts/zwidth_twin.py", "--no-knee", "--poses", "1", "--bisect", "0",
                          "--directions", "lateral y", "--factors", "0.8", "1.3", "--damping-ratio", "0.25",
                          "--workers", "1", "--out", str(tmp_path)], cwd=ROOT, capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr
    data = json.loads((tmp_path / "zwidth_twin_damped.json").read_text())
    (row,) = data["boundaries"]
    assert data["damping_ratio"] == 0.25 and row["measure"] == "balance" and row["damping_N_s_per_m"] > 0
    assert 1000.0 / row["frequency_hz"] == pytest.approx(round(1000.0 / row["frequency_hz"]), abs=1e-9)
    assert 50.0 < row["frequency_hz"] < 300.0 and row["backward_difference"] > row["theory"] > 1.0
    assert row["bracketed"] and [r["verdict"] for r in row["runs"]] == ["passive", "active"]
    assert f"| {row['frequency_hz']:.1f} | {row['theory']:.3f}, {row['backward_difference']:.3f} |" in out.stdout
    assert (tmp_path / "zwidth_twin_damped.png").stat().st_size > 20_000
    assert not (tmp_path / "zwidth_twin_boundaries.json").exists()
    bad = subprocess.run([sys.executable, "scripts/zwidth_twin.py", "--poses", "1", "--damping-ratio", "0.25"],
                         cwd=ROOT, capture_output=True, text=True)
    assert bad.returncode == 2 and "for --bisect only" in bad.stderr, bad.stderr


def test_the_held_contact_one_pose(tmp_path):
    """nhh-zwidth-contact on one pose, a torsion wall and a light grip, no bisection step: the settle, the two ends
    (0.9 settled, 1.1 unstable), the bracket in the JSON and the table, the figure written; a bracket out of order
    and too many steps refused."""
    out = subprocess.run([sys.executable, "scripts/zwidth_contact.py", "--no-knee", "--poses", "1", "--directions",
                          "torsion", "--grips", "light", "--bisect", "0", "--low", "0.9", "--high", "1.1",
                          "--substeps", "4", "--settle", "2", "--workers", "1", "--out", str(tmp_path)],
                         cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    (row,) = json.loads((tmp_path / "zwidth_contact.json").read_text())["boundaries"]
    assert row["direction"] == "torsion" and row["unit"] == "N m/rad" and row["bracketed"]
    (rest, *ends) = row["runs"]
    assert rest["settled"] and 0.4 < rest["factor"] < 0.6   # the settle, at half the limit linearised at the pose
    assert [(r["factor"], r["settled"]) for r in ends] == [(0.9, True), (1.1, False)]
    assert 0.85 < row["exact"] < 0.95 and row["one_dof"] > 0
    assert f"| paper | 0 | 1000 | torsion | light | {row['theory']:.1f} | 0.900-1.100 |" in out.stdout
    assert (tmp_path / "zwidth_contact.png").stat().st_size > 20_000
    for extra, match in ((["--low", "1.2", "--high", "1.1"], "low < high"), (["--bisect", "21"], "at most 20")):
        bad = subprocess.run([sys.executable, "scripts/zwidth_contact.py", "--poses", "1", *extra],
                             cwd=ROOT, capture_output=True, text=True)
        assert bad.returncode == 2 and match in bad.stderr, bad.stderr
