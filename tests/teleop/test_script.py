"""The nhh-teleoperate job (scripts/teleoperate.py): help with defaults, one-line errors for bad input, a short run."""

import csv
import sys

import pytest

from nhh_pin.cli import teleoperate


def test_help_shows_defaults():
    text = teleoperate.build_parser().format_help()
    for flag in ("--robot", "--scale", "--delay", "--passivity", "--mapping", "--out", "--meshcat", "--no-imu"):
        assert flag in text
    assert "(default: panda)" in text and "(default: 2.0)" in text


@pytest.mark.parametrize("args, message", [
    (("--robot", "kuka"), "error: UnknownRobotError: unknown slave robot 'kuka'"),
    (("--scale", "0"), "error: InputError: scale: expected a positive motion scaling"),
    (("--scale", "-1"), "error: InputError: scale: expected a positive motion scaling"),
    (("--delay", "500"), "error: InputError: delay: expected a one-way delay in [0, 0.1] s"),
])
def test_bad_inputs_give_one_line_and_exit_status_2(args, message, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["nhh-teleoperate", *args, "--duration", "1", "--out", str(tmp_path)])
    with pytest.raises(SystemExit) as exc:
        teleoperate.run()  # the entry point
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(message), err


def test_short_run_writes_plots_and_log(tmp_path, capsys):
    assert teleoperate.main(["--duration", "1.0", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    for name in ("teleop_tracking.png", "teleop_force.png", "teleop_clutch.png", "teleop_log.csv"):
        assert (tmp_path / name).stat().st_size > 1000
    assert "RCM error max" in out and "teleop cycle median" in out and "master IMU on" in out
    assert out.strip().splitlines()[-1].startswith("wrote ") and "teleop_log.csv" in out
    with open(tmp_path / "teleop_log.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 1001 and float(rows[-1]["t_s"]) == pytest.approx(1.0)
    assert max(float(r["rcm_error_m"]) for r in rows) < 5e-4
