"""The realistic twin's friction stopping the handle is not a dead encoder (the frozen-encoder rule's false alarm)."""

import re

import numpy as np
import pytest

import nhh_pin
from nhh_pin.analysis import friction_stops
from nhh_pin.analysis.friction_stops import friction_stop
from nhh_pin.analysis.transparency import standard_passes
from nhh_pin.control import SafetySettings


@pytest.mark.parametrize("path, speed, kind, seed", [("lateral y", 0.2, "release", 0), ("axial", 0.2, "release", 0),
                                                      ("axial", 0.3, "stop", 0), ("lateral x", 0.3, "stop", 1),
                                                      ("lateral y", 0.1, "release", 1)])
def test_a_friction_stop_on_the_twin_keeps_the_pose(device, path, speed, kind, seed):
    """A firm hand's drag on the realistic twin, released or stopped dead: the device's own friction stops the
    handle, which must not read as a dead encoder (each of these lost the pose under the 20 ms average of
    2026-12-24), with a margin to the thresholds."""
    run = friction_stop(device, standard_passes(device)[path], speed, kind, seed)
    s = SafetySettings()
    assert run.lost is None
    assert run.revolute_rate < s.frozen_joint_rate / 1.3 and run.translation_rate < s.frozen_speed / 1.3


@pytest.mark.parametrize("at", [0.36, 0.4, 0.45])
def test_a_dead_encoder_on_the_same_run_is_caught_at_the_rate_it_had(device, at):
    """The control: the same drag along the shaft with the translation encoder dying mid-motion loses the pose,
    and the rule reads the rate the reading had then (the finite difference of the same run's readings, without
    the death, over the 5 ms around it)."""
    readings: list[tuple[float, float]] = []

    class Recording(friction_stops.HapticLoop):
        def step(self, encoders, t, *args, **kwargs):
            readings.append((t, float(encoders[3])))
            return super().step(encoders, t, *args, **kwargs)

    real = friction_stops.SimulatedDevice

    def dying(*args, **kwargs):
        sim = real(*args, **kwargs)
        sim.freeze_encoders(at, joints=(3,))  # 0.3 s settle, then the ramp (0.05 s) and the drag at 0.2 m/s
        return sim

    path = standard_passes(device)["axial"]
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(friction_stops, "HapticLoop", Recording)
        friction_stop(device, path, 0.2, "release", 0)
    ts, xs = np.array(readings).T
    k = int(np.searchsorted(ts, at))
    true_rate = abs(xs[k + 2] - xs[k - 3]) / (ts[k + 2] - ts[k - 3])  # centred on the death
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(friction_stops, "SimulatedDevice", dying)
        run = friction_stop(device, path, 0.2, "release", 0)
    assert run.lost is not None and "joint 4 reading unchanged for 30.0 ms right after moving at" in run.lost
    rate = float(re.search(r"moving at ([0-9.e+-]+) m/s", run.lost).group(1))
    threshold = SafetySettings().frozen_speed
    assert true_rate > 1.5 * threshold
    if at < 0.4:  # 10 ms after the ramp: the rate read is bounded by twice the one over the long time (20 ms)
        assert threshold < rate < true_rate, (rate, true_rate)
    else:
        assert abs(rate - true_rate) < 0.1 * true_rate, (rate, true_rate)


def test_bad_arguments_are_named(device):
    path = standard_passes(device)["axial"]
    with pytest.raises(nhh_pin.InputError, match="kind"):
        friction_stop(device, path, 0.2, "drop")
    with pytest.raises(nhh_pin.InputError, match="speed"):
        friction_stop(device, path, np.nan, "stop")
