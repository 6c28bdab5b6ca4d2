"""The watchdog's messages name what was seen, in SI units: the frozen-encoder rules' three cases,
and the report helpers that need a pose."""

import math
import re

import numpy as np
import pytest
from helpers import still_environment

from nhh_pin import NhhError
from nhh_pin.control import HapticLoop
from nhh_pin.control.environments import Spring

DT = 1e-3
POSE = (0.3, math.radians(10), 0.0, 0.28)



@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "python"])
@pytest.mark.parametrize("joint, rate, text", [(0, 0.8, "joint 1 reading unchanged for 30.0 ms right after moving at "
                                                         "0.8 rad/s: pose lost"),
                                               (3, 0.1, "joint 4 reading unchanged for 30.0 ms right after moving at "
                                                        "0.1 m/s: pose lost")])
def test_a_reading_that_stops_dead_is_named_with_its_rate_and_unit(device, compiled, joint, rate, text):
    loop = HapticLoop(device, still_environment(), compiled=compiled)
    q = device.ik(*POSE)
    loop.start(q)
    qa = device.actuated(q)
    step = np.zeros(4)
    step[joint] = rate * DT
    k = 0
    for k in range(100):  # moving at `rate`, then the reading freezes
        loop.step(qa + step * min(k, 30), k * DT)
        if loop.fault is not None:
            break
    assert loop.fault is not None and loop.fault.kind == "frozen_encoder"
    assert loop.fault.message == text and k == 60  # 30 ms after the last change
    assert loop.q is None  # the pose is lost


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "python"])
def test_still_readings_under_a_push_name_the_translation_or_all_four(device, compiled):
    q = device.ik(*POSE)
    qa = device.actuated(q)
    placement = device.pose(q).placement
    shaft, lateral = placement.rotation[:, 2], placement.rotation[:, 0]
    for direction, text in ((shaft, r"the translation reading unchanged for 30\.0 ms while the environment pushes "
                                    r"[0-9.]+ N along joint 4's motion \(beyond its threshold 0\.50 N: frozen_force \+ the "
                                    r"joint's frozen_friction\): no wrench until it moves \(the pose is kept\)"),
                            (lateral, r"all four readings unchanged for 30\.0 ms while the environment pushes "
                                      r"[0-9.]+ N along joint [123]'s motion")):
        spring = Spring(target_position=placement.translation + 0.01 * direction, stiffness=500.0, damping=0.0)
        loop = HapticLoop(device, spring, compiled=compiled)
        loop.start(q)
        for k in range(40):
            loop.step(qa, k * DT)
            if loop.fault is not None:
                break
        assert loop.fault is not None and loop.fault.kind == "frozen_encoder", direction
        assert re.match(text, loop.fault.message), loop.fault.message
        assert loop.q is not None


def test_the_applied_force_needs_a_pose(device):
    loop = HapticLoop(device, still_environment())
    with pytest.raises(NhhError, match="^no pose yet: the loop has not run a cycle with a pose$"):
        loop.applied_force(np.zeros(4))
