"""The frozen-encoder rule under a push reports the push along the named joint's motion, by the
formula the docs give: ``|J_h[:, k] . F| / |J_h[:3, k]|`` [N] for the environment's wrench F."""

import math
import re

import numpy as np
import pytest

from nhh_pin.control import HapticLoop
from nhh_pin.control.environments import Spring

DT = 1e-3
POSE = (0.3, math.radians(10), 0.0, 0.28)


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "python"])
@pytest.mark.parametrize("axis", [0, 2])  # lateral (a revolute's motion), along the shaft (the translation's)
def test_the_reported_push_is_the_force_along_the_joints_motion(device, compiled, axis):
    q = device.ik(*POSE)
    qa = device.actuated(q)
    placement = device.pose(q).placement
    offset = 0.01 * placement.rotation[:, axis]
    loop = HapticLoop(device, Spring(target_position=placement.translation + offset, stiffness=500.0, damping=0.0),
                      compiled=compiled)
    loop.start(q)
    for k in range(40):
        loop.step(qa, k * DT)
        if loop.fault is not None:
            break
    m = re.search(r"pushes ([0-9.]+) N along joint ([1-4])'s motion", loop.fault.message)
    assert m, loop.fault.message
    push, joint = float(m.group(1)), int(m.group(2)) - 1
    F = np.r_[500.0 * offset, np.zeros(3)]  # the spring's wrench on the hand at rest [N, N m]
    J = loop.terms.J_h
    expected = abs(J[:, joint] @ F) / np.linalg.norm(J[:3, joint])
    assert push == pytest.approx(expected, abs=0.006)  # printed with 2 decimals
    assert expected > 0.5  # above frozen_force: the reason it tripped
