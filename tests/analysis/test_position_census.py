"""The false-stop census of position control: what it measures, that it sees a stop, its command line."""

import json

import numpy as np
import pytest

import nhh_pin
from nhh_pin.analysis.position_census import position_census
from nhh_pin.control import PositionSettings


def test_the_census_measures_each_moves_errors_against_the_bounds_the_stop_uses():
    twins = position_census(nhh_pin.Design(), seeds=[None], moves=2, settle=0.05)
    (twin,) = twins
    assert twin.seed is None and twin.failure is None and twin.stops == 0 and twin.faults == 0
    assert [m.space for m in twin.moves] == ["handle", "joint"]
    for m in twin.moves:
        assert 0.0 < m.position_ratio < 1.0 and 0.0 < m.rate_ratio < 1.0 and m.duration > 0.05
        assert not m.stopped and 0 <= m.position_joint < 4 and 0 <= m.rate_joint < 4


def test_a_census_with_a_bound_too_tight_records_the_stop_and_ends_the_twin():
    """The census can fail: a tracking bound of 0.1 mrad trips on the exact twin's first move."""
    tight = PositionSettings(tracking_bound=(1e-4, 1e-4, 1e-4, 1e-5))
    (twin,) = position_census(nhh_pin.Design(), seeds=[None], moves=3, settle=0.05, settings=tight)
    assert twin.stops == 1 and len(twin.moves) == 1 and twin.moves[0].stopped
    assert twin.moves[0].position_ratio >= 1.0 and twin.failure.startswith("tracking stop")


def test_the_default_limits_start_a_move_gently_enough_for_the_twins_static_friction():
    """Seed 3's joint-space move: stuck in static friction while its reference accelerates, a joint's rate error
    came to the bound (1.006 of it, a false stop) under the defaults of 2026-12-23 (jerk 600 rad/s^3, damping ratio
    0.4, 3 rad/s); the gentler start, the better damped modes and the lower rates of today's defaults leave it below 0.8."""
    previous = PositionSettings(damping_ratio=0.4, max_jerk=(600.0, 600.0, 600.0, 60.0), handle_jerk=20.0,
                                torsion_jerk=100.0, max_velocity=(3.0, 3.0, 3.0, 0.3))
    (before,) = position_census(nhh_pin.Design(), seeds=[3], moves=2, settings=previous)
    (now,) = position_census(nhh_pin.Design(), seeds=[3], moves=2)
    assert [m.space for m in now.moves] == [m.space for m in before.moves] == ["handle", "joint"]
    assert [m.goal for m in now.moves] == [m.goal for m in before.moves]
    assert before.stops == 1 and before.moves[1].stopped and before.moves[1].rate_ratio >= 1.0
    assert now.stops == 0 and now.failure is None and max(m.rate_ratio for m in now.moves) < 0.8
    assert now.moves[1].duration > before.moves[1].duration  # (the price: a slower start)


@pytest.mark.parametrize("moves, settle", [(0, 0.3), (True, 0.3), (2, -1.0), (2, float("nan"))])
def test_bad_census_arguments_are_input_errors(moves, settle):
    with pytest.raises(nhh_pin.InputError):
        position_census(nhh_pin.Design(), seeds=[None], moves=moves, settle=settle)


def test_the_census_command_writes_its_figure_and_json(tmp_path, capsys):
    from nhh_pin.cli.track_position import main

    assert main(["--census", "--exact", "--moves", "2", "--out", str(tmp_path), "--workers", "1"]) == 0
    out = capsys.readouterr().out
    assert "exact twin: 2 moves" in out and "0 false stops" in out
    data = json.loads((tmp_path / "census.json").read_text())
    assert data[0]["seed"] is None and len(data[0]["moves"]) == 2
    assert np.all([m["rate_ratio"] < 1 for m in data[0]["moves"]])
    assert (tmp_path / "census.png").stat().st_size > 20_000
