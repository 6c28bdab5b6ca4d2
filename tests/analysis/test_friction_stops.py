"""The realistic twin's friction stopping the handle is not a dead encoder (the frozen-encoder rule's false alarm)."""

import numpy as np
import pytest

import nhh_pin
from nhh_pin.analysis import friction_stops
from nhh_pin.analysis.friction_stops import friction_stop
from nhh_pin.analysis.transparency import standard_passes
from nhh_pin.control import SafetySettings


@pytest.mark.xfail(strict=True, reason="known false alarm (README, Frozen and slipping encoders): these friction stops "
                                       "lose the pose (0.82 rad/s, 0.115 and 0.057 m/s read at the stop)")
@pytest.mark.parametrize("path, speed, kind, seed", [("lateral y", 0.2, "release", 0), ("axial", 0.2, "release", 0),
                                                      ("axial", 0.3, "stop", 0)])
def test_a_friction_stop_on_the_twin_keeps_the_pose(device, path, speed, kind, seed):
    """A firm hand's drag on the realistic twin, released or stopped dead: the device's own friction stops the
    handle, which must not read as a dead encoder."""
    run = friction_stop(device, standard_passes(device)[path], speed, kind, seed)
    s = SafetySettings()
    assert run.lost is None
    assert run.revolute_rate < s.frozen_joint_rate / 1.3 and run.translation_rate < s.frozen_speed / 1.2
    assert run.revolute_rate > 0.0 or run.translation_rate > 0.0  # something stopped, and its rate was measured


def test_the_census_reports_the_lost_runs_with_the_rule_s_message(device):
    """The census's figures on a run the rule gets wrong today: the message names the joint and the rate."""
    run = friction_stop(device, standard_passes(device)["axial"], 0.2, "release", 0)
    assert run.lost is not None and "joint 4 reading unchanged for 30.0 ms right after moving at" in run.lost


def test_a_dead_encoder_on_the_same_run_is_still_caught(device):
    """The control: the same drag with the translation encoder dying mid-motion loses the pose."""
    real = friction_stops.SimulatedDevice

    def dying(*args, **kwargs):
        sim = real(*args, **kwargs)
        sim.freeze_encoders(0.4, joints=(3,))  # 0.3 s settle + 0.1 s of the 0.25 s drag at 0.2 m/s
        return sim

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(friction_stops, "SimulatedDevice", dying)
        run = friction_stop(device, standard_passes(device)["axial"], 0.2, "release", 0)
    assert run.lost is not None and "joint 4" in run.lost


def test_bad_arguments_are_named(device):
    path = standard_passes(device)["axial"]
    with pytest.raises(nhh_pin.InputError, match="kind"):
        friction_stop(device, path, 0.2, "drop")
    with pytest.raises(nhh_pin.InputError, match="speed"):
        friction_stop(device, path, np.nan, "stop")
