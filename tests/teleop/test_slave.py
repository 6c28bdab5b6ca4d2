"""The slave arm: example-robot-data models, the instrument frames, insertion through the trocar."""

import numpy as np
import pinocchio as pin
import pytest

import nhh_pin
from nhh_pin.teleop.slave import ARMS, Instrument, SlaveRobot, TrocarUnreachable, UnknownRobotError


@pytest.mark.parametrize("robot", ["panda", "ur5"])
def test_inserted_configuration(robot):
    s = SlaveRobot(robot, insertion=0.07)
    assert s.within_limits(s.q0)
    # tip frame 350 mm from the flange along its z axis, recomputed from the URDF's own flange frame
    data = s.model.createData()
    pin.framesForwardKinematics(s.model, data, s.q0)
    flange = data.oMf[s.model.getFrameId(ARMS[robot].flange)]
    tip = data.oMf[s.tip_frame]
    assert np.allclose(tip.translation, flange.translation + 0.35 * flange.rotation[:, 2], atol=1e-12)
    assert np.allclose(tip.rotation, flange.rotation)
    # inserted 70 mm beyond the trocar, straight down, the shaft line through the trocar
    assert np.allclose(tip.translation, s.trocar + 0.07 * np.array([0, 0, -1.0]), atol=1e-8)
    assert np.linalg.norm(s.rcm_error(s.q0)) < 1e-9
    assert s.insertion_depth(s.q0) == pytest.approx(0.07, abs=1e-8)


def test_rcm_error_is_the_distance_to_the_line(rng):
    s = SlaveRobot("panda")
    for _ in range(20):
        q = rng.uniform(s.lower, s.upper)
        b, z = s.shaft(q)
        e = s.rcm_error(q)
        # independent: the distance from a point to a line through two of its points (area / base)
        a2 = b + 0.35 * z
        dist = np.linalg.norm(np.cross(a2 - b, b - s.trocar)) / np.linalg.norm(a2 - b)
        assert np.linalg.norm(e) == pytest.approx(dist, rel=1e-9, abs=1e-12)
        assert abs(e @ z) < 1e-12


def test_bad_inputs_raise_typed_errors():
    with pytest.raises(UnknownRobotError, match="unknown slave robot 'kuka'.*expected one of"):
        SlaveRobot("kuka")
    with pytest.raises(TrocarUnreachable, match="cannot insert"):
        SlaveRobot("panda", trocar=[2.0, 0.0, 0.2])
    with pytest.raises(nhh_pin.InputError, match="insertion"):
        SlaveRobot("panda", insertion=0.5)
    with pytest.raises(nhh_pin.InputError, match="trocar"):
        SlaveRobot("panda", trocar=[np.nan, 0, 0])
    with pytest.raises(nhh_pin.InputError, match="shaft_length"):
        Instrument(shaft_length=-1.0)
    assert issubclass(UnknownRobotError, nhh_pin.NhhError) and issubclass(TrocarUnreachable, nhh_pin.NhhError)
