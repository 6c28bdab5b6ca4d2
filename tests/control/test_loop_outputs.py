"""What the loop publishes each cycle besides the torques: the handle state its environment sees
(the readings and the configuration, read-only) and, when profiling, one time per stage."""

import math

import numpy as np
import pytest
from helpers import still_environment

from nhh_pin.control import HapticLoop
from nhh_pin.control.loop import STAGES

DT = 1e-3
POSE = (0.3, math.radians(10), 0.0, 0.28)


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "python"])
def test_the_handle_state_carries_this_cycles_readings_and_pose(device, compiled):
    loop = HapticLoop(device, still_environment(), compiled=compiled,
                      profile=True)
    q0 = device.ik(*POSE)
    loop.start(q0)
    cycles = 12
    for k in range(cycles):
        q = device.ik(POSE[0] + 1e-3 * k, POSE[1], POSE[2] + 2e-3 * k, POSE[3] + 1e-4 * k)
        qa = device.actuated(q)
        loop.step(qa, k * DT)
        state = loop.state
        assert state.t == k * DT
        np.testing.assert_array_equal(state.qa, qa)
        np.testing.assert_allclose(state.q, q, atol=1e-9)
        np.testing.assert_allclose(state.position, device.pose(q).placement.translation, atol=1e-9)
        with pytest.raises(ValueError):
            state.qa[0] = 1.0  # read-only: an environment cannot change the loop's readings
    assert set(loop.stage_times) == set(STAGES)
    for name in STAGES:
        times = loop.stage_times[name]
        assert len(times) == cycles and all(0.0 <= x < 1.0 for x in times), name
    assert all(loop.stage_times["total"][k] >= loop.stage_times["fk"][k] for k in range(cycles))
    fused = loop.fused["run"]
    assert fused == (cycles - 1 if compiled else 0)  # (no rate estimate on the first cycle: the stages run it)
    for k in range(cycles):  # each stage took some time, and the stages make up the total
        parts = [loop.stage_times[name][k] for name in STAGES[:-1]]
        if compiled and k > 0:  # a fused cycle: the pose and the terms in one call, its time under "fk"
            assert parts[1] == 0.0
            parts = parts[:1] + parts[2:]
        assert all(x > 0.0 for x in parts), parts
        assert sum(parts) == pytest.approx(loop.stage_times["total"][k], rel=1e-9, abs=1e-12)
