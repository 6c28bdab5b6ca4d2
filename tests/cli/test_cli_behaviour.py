"""What a user sees on the command line: one-line typed errors, refused flags, --help, the "wrote" line.

In-process (through each job's ``run`` entry point or ``main``), so the checks are fast; the script
wrappers themselves are run end to end in ``test_scripts.py``.
"""

import importlib
import inspect
import math
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
JOBS = sorted(p.stem for p in (ROOT / "nhh_pin" / "cli").glob("*.py") if not p.stem.startswith("_"))
#: jobs with a --design option, and the arguments that keep them cheap up to the design's loading
DESIGN_JOBS = ["compare_spm", "device_report", "dexterity_maps", "gravity_comp", "make_urdf", "pose_sensing",
               "safety_report", "simulate_haptics", "teleoperate", "view", "wrench_rendering"]


def job(name):
    return importlib.import_module(f"nhh_pin.cli.{name}")


def run_job(name, argv, monkeypatch):
    """Call the job's entry point ``run()`` with ``argv``; return the exit status."""
    monkeypatch.setattr(sys, "argv", [f"nhh-{name}", *argv])
    with pytest.raises(SystemExit) as exc:
        job(name).run()
    return exc.value.code


def test_every_job_has_an_entry_point_through_run_main():
    for name in JOBS:
        src = inspect.getsource(job(name).run)
        assert "run_main(main)" in src, f"{name}.run does not go through run_main"


@pytest.mark.parametrize("name", DESIGN_JOBS)
@pytest.mark.parametrize("content", ["L1 = = 0.08\n", "L1 = 80\n", "base_angles = [0.0, 2.0]\n", None])
def test_a_bad_design_file_is_one_line_and_exit_status_2(name, content, tmp_path, monkeypatch, capsys):
    path = tmp_path / "design.toml"
    if content is not None:  # None: the file is missing
        path.write_text(content)
    has_out = "--out" in job(name).build_parser().format_help()
    out = ["--out", str(tmp_path / ("x.urdf" if name == "make_urdf" else "out"))] if has_out else []
    code = run_job(name, ["--design", str(path), *out], monkeypatch)
    err = capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: InvalidDesignError: "), err
    assert "Traceback" not in err


#: jobs that run the paper design and the knee design (--knee PATH, --no-knee)
KNEE_JOBS = ["calibrate", "identify_dynamic", "twin_report", "zwidth_contact", "zwidth_twin"]


@pytest.mark.parametrize("name", KNEE_JOBS)
def test_the_knee_jobs_share_their_design_options(name, tmp_path, monkeypatch, capsys):
    parser = job(name).build_parser()
    assert parser.parse_args([]).knee == ROOT / "docs" / "synthesis_knee.toml"
    assert parser.parse_args([]).knee.is_file()
    path = tmp_path / "knee.toml"
    path.write_text("L1 = 80\n")  # millimetres: refused before any twin runs
    code = run_job(name, ["--knee", str(path)], monkeypatch)
    err = capsys.readouterr().err
    assert code == 2
    assert err.strip().startswith("error: InvalidDesignError: ") and len(err.strip().splitlines()) == 1, err


def test_design_pair_is_the_paper_then_the_knee_unless_no_knee(tmp_path):
    from nhh_pin.model import Design
    design_pair = job("calibrate").design_pair  # the jobs' shared helper, as they import it
    parser = job("calibrate").build_parser()
    both = design_pair(parser.parse_args([]))
    assert [n for n, _ in both] == ["paper", "knee"]
    assert both[0][1] == Design.paper() and both[1][1] == Design.load(ROOT / "docs" / "synthesis_knee.toml")
    assert both[1][1] != Design.paper()
    assert [n for n, _ in design_pair(parser.parse_args(["--no-knee"]), "a", "b")] == ["a"]


def test_other_errors_keep_their_traceback(monkeypatch):
    mod = job("make_urdf")

    def broken(path):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(mod, "load_design", broken)
    monkeypatch.setattr(sys, "argv", ["nhh-make-urdf"])
    with pytest.raises(ZeroDivisionError):  # not turned into one line: a bug shows its traceback
        mod.run()


REFUSED = [
    ("gravity_comp", ["--grid", "36", "1", "3", "5"], "N_THETA"),
    ("gravity_comp", ["--grid", "0", "7", "3", "5"], "integer >= 1"),
    ("gravity_comp", ["--grid", "36", "7", "3", "x"], "expected an integer"),
    ("gravity_comp", ["--meshcat", "-3"], "positive"),
    ("simulate_haptics", ["--stiffness", "-5"], "positive"),
    ("simulate_haptics", ["--duration", "nan"], "positive"),
    ("simulate_haptics", ["--depth", "inf"], "positive"),
    ("dexterity_maps", ["--n-theta", "1"], "integer >= 2"),
    ("dexterity_maps", ["--delta", "-1"], ">= 0"),
    ("dexterity_maps", ["--phis", "400"], "[-180, 180]"),
    ("wrench_rendering", ["--grid", "8", "1"], "N_THETA"),
    ("wrench_rendering", ["--samples", "0"], "integer >= 1"),
    ("device_report", ["--grid", "8", "1", "3"], "N_THETA"),
    ("optimize_design", ["--population", "1"], "integer >= 2"),
    ("optimize_design", ["--sigma", "1.5"], "[0, 1]"),
    ("optimize_design", ["--generations", "0"], "integer >= 1"),
    ("optimize_design", ["--char-length", "-70"], "positive"),
    ("compare_spm", ["--phis", "200"], "[-179, 179]"),
    ("teleoperate", ["--scale", "-1"], "positive"),
    ("teleoperate", ["--tissue-stiffness", "-5"], "positive"),
    ("teleoperate", ["--delay", "-1"], ">= 0"),
    ("teleoperate", ["--duration", "0"], "positive"),
    ("synthesize", ["--grid", "36,0,5,2"], "integers >= 1"),
    ("synthesize", ["--workers", "-1"], ">= 0"),
    ("synthesize", ["--mu-min", "2"], "[0, 1]"),
    ("synthesize", ["--population", "1"], "integer >= 2"),
    ("bench", ["--n", "0"], "integer >= 1"),
    ("bench_loop", ["--cycles", "0"], "integer >= 1"),
    ("view", ["--loops", "0"], "integer >= 1"),
    ("pose_sensing", ["--poses", "0"], "integer >= 1"),
    ("pose_sensing", ["--stop-seeds", "-1"], ">= 0"),
    ("canopen_drives", ["--cycles", "10"], "integer >= 200"),
    ("safety_report", ["--stiffnesses", "-2000"], "positive"),
]


@pytest.mark.parametrize(("name", "argv", "why"), REFUSED, ids=[f"{n} {' '.join(a)}" for n, a, _ in REFUSED])
def test_bad_flags_are_refused_with_a_message(name, argv, why, monkeypatch, capsys):
    code = run_job(name, argv, monkeypatch)
    err = capsys.readouterr().err
    assert code == 2
    assert why in err, err
    assert "Traceback" not in err


def _help_entries(text):
    """Option -> its help entry (the lines of the options section from the option to the next one)."""
    section = text[text.index("options:"):]
    entries, current = {}, None
    for line in section.splitlines()[1:]:
        m = re.match(r"^  (-[-\w]+)", line)
        if m:
            current = m.group(1)
            entries[current] = line
        elif current and line.strip():
            entries[current] += " " + line.strip()
    return entries


@pytest.mark.parametrize("name", JOBS)
def test_help_documents_every_option_with_its_default(name):
    parser = job(name).build_parser()
    defaults = vars(parser.parse_args([]))
    for option, entry in _help_entries(parser.format_help()).items():
        if option in ("-h", "--help"):
            continue
        flags = re.match(r"^\s*(\S+(?:, \S+)*)(?: [A-Z_ ]+)?", entry).group(0)
        assert len(entry.split()) > len(flags.split()) + 1, f"{name} {option}: no help text"
        value = defaults[option.lstrip("-").replace("-", "_")]
        if value not in (None, False):
            assert "default" in entry, f"{name} {option}: its default {value!r} is not shown"


def _wrote(out):
    lines = [line for line in out.splitlines() if line.startswith("wrote ")]
    assert lines, out
    return [Path(p.strip()) for p in re.sub(r" in [0-9.]+ s$", "", lines[-1][len("wrote "):]).split(",")]


@pytest.mark.parametrize("grid", [("36", "7", "3", "4"), ("36", "7", "1", "5"), ("5", "2", "1", "1"),
                                  ("1", "2", "2", "2")], ids="x".join)
def test_gravity_comp_writes_what_it_says_for_any_grid(grid, tmp_path, capsys):
    assert job("gravity_comp").main(["--out", str(tmp_path), "--grid", *grid]) == 0
    out = capsys.readouterr().out
    files = _wrote(out)
    names = {p.name for p in files}
    assert names == {"gravity_sweep.csv", "gravity_motor_torques.png", "gravity_worst_case.png",
                     "apparent_inertia.png"}
    for p in files:
        assert p.is_file() and p.stat().st_size > 100, p
    n = math.prod(int(x) for x in grid)
    assert f"over {n} task poses" in out
    assert len((tmp_path / "gravity_sweep.csv").read_text().splitlines()) == n + 1


