"""Faults whose law the Python path and the compiled cycle each carry: raised with the same kind and
message on both (the Python path runs every cycle with ``compiled=False``, and the unusual ones
otherwise)."""

import math
import re

import pytest
from helpers import still_environment

from nhh_pin.control import HapticLoop, SafetySettings

DT = 1e-3
POSE = (0.3, math.radians(10), 0.0, 0.28)



@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "python"])
def test_overspeed_is_named_with_the_speed_and_the_limit(device, compiled):
    loop = HapticLoop(device, still_environment(), SafetySettings(max_speed=0.05, speed_limit=0.01), compiled=compiled)
    q = device.ik(*POSE)
    loop.start(q)
    qa = device.actuated(q)
    for k in range(6):
        loop.step(qa + [0, 0, 0, 5e-4 * k], k * DT)  # 0.5 m/s along the shaft
        if loop.fault is not None:
            break
    assert loop.fault is not None and loop.fault.kind == "overspeed"
    m = re.fullmatch(r"handle speed ([0-9.]+) m/s > 0\.05 m/s", loop.fault.message)
    assert m and float(m.group(1)) > 0.05, loop.fault.message


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "python"])
def test_an_impossible_step_is_named_with_the_distance_and_its_bound(device, compiled):
    loop = HapticLoop(device, still_environment(), compiled=compiled)
    loop.start()
    qa = device.actuated(device.home())
    for k in range(20):
        loop.step(qa, k * DT, device.kinematics.shaft_rotation(device.home()))
    reading = qa.copy()
    reading[3] += 0.002  # 2 mm in 1 ms from rest
    loop.step(reading, 20 * DT, device.kinematics.shaft_rotation(device.home()))
    assert loop.fault.kind == "encoder_jump"
    assert re.fullmatch(r"reading \[.*\] not followed: the handle would move 2\.00 mm in 1\.0 ms \(at most [0-9.]+ mm\); "
                        r"the pose is kept", loop.fault.message), loop.fault.message
