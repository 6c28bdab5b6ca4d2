"""The frozen-encoder rule under a push reports the push along the named joint's motion, by the
formula the docs give: ``|J_h[:, k] . F| / |J_h[:3, k]|`` [N] for the environment's wrench F."""

import math
import re

import numpy as np
import pytest

from nhh_pin.control import HapticLoop, SafetySettings
from nhh_pin.control.environments import Spring
from nhh_pin.errors import InputError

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


def _pushed(device, compiled, axis, safety):
    """40 cycles still at POSE under a 5 N spring pull along the handle's axis ``axis``; the loop."""
    q = device.ik(*POSE)
    qa = device.actuated(q)
    placement = device.pose(q).placement
    spring = Spring(target_position=placement.translation + 0.01 * placement.rotation[:, axis], stiffness=500.0,
                    damping=0.0)
    loop = HapticLoop(device, spring, safety, compiled=compiled)
    loop.start(q)
    for k in range(40):
        loop.step(qa, k * DT)
    return loop


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "python"])
def test_a_push_the_joints_friction_holds_is_no_frozen_encoder(device, compiled):
    """Along the shaft the push is 5 N (the translation's column of J_h is a unit vector): with the translation's
    static friction at 6 N the still reading is what the device does; at 4 N, 1 N beyond it (> frozen_force 0.5), it
    is a fault. Laterally, the revolute joints' friction efforts [N m] over their columns' lengths [m]."""
    shaft_held = _pushed(device, compiled, 2, SafetySettings(frozen_friction=(0.0, 0.0, 0.0, 6.0)))
    assert shaft_held.fault is None and not shaft_held.events
    shaft_free = _pushed(device, compiled, 2, SafetySettings(frozen_friction=[0.0, 0.0, 0.0, 4.0]))
    assert shaft_free.fault is not None and "translation reading" in shaft_free.fault.message
    assert "pushes 5.00 N along joint 4's motion (beyond its threshold 4.50 N" in shaft_free.fault.message
    J = shaft_held.terms.J_h
    col = np.linalg.norm(J[:3, :3], axis=0)
    F = np.r_[5.0 * device.pose(device.ik(*POSE)).placement.rotation[:, 0], np.zeros(3)]
    push = np.abs(J[:, :3].T @ F) / col  # [N] along each revolute joint's motion
    holds = tuple((push * col * 1.1).tolist()) + (6.0,)  # each joint's friction 10 % above its push
    lateral_held = _pushed(device, compiled, 0, SafetySettings(frozen_friction=holds))
    assert lateral_held.fault is None
    short = tuple(((push - 1.0).clip(0.0) * col).tolist()) + (6.0,)  # 1 N beyond each joint's friction
    lateral_free = _pushed(device, compiled, 0, SafetySettings(frozen_friction=short))
    assert lateral_free.fault is not None and "all four readings" in lateral_free.fault.message


@pytest.mark.parametrize("bad", [(0.0, 0.0, 0.0), (0.0, 0.0, 0.0, -1.0), (0.0, 0.0, 0.0, math.nan), "abcd",
                                 (0.0, 0.0, True, 0.0), np.array(1.0), np.zeros((2, 2)), (0.0, 0.0, 0.0, 9.5),
                                 (1e300,) * 4])
def test_bad_frozen_friction_is_an_input_error(bad):
    """Including a shaft friction that with frozen_force reaches max_force (10 N): the rule would be off."""
    with pytest.raises(InputError, match="frozen_friction"):
        SafetySettings(frozen_friction=bad)


def test_frozen_friction_is_kept_as_four_floats():
    for given in ([0.1, 0.2, 0.3, 4], np.array([0.1, 0.2, 0.3, 4.0], dtype=np.float32), (np.float32(0.1), 0, 0, 4)):
        ff = SafetySettings(frozen_friction=given).frozen_friction
        assert isinstance(ff, tuple) and all(type(x) is float for x in ff) and ff[3] == 4.0
