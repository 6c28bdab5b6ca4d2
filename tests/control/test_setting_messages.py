"""Messages and payloads of the errors a user meets first: the renderer's arguments, the tracking
thresholds, an IMU that disagrees with every mode (its angle carried as the residual), and the
record of what a chain state computed."""

import math

import numpy as np
import pytest
from pinocchio.utils import rotate

from nhh_pin import AssemblyError, InputError
from nhh_pin.closed_chain import ChainState
from nhh_pin.control import TrackingSettings, WrenchRenderer
from nhh_pin.kinematics import parse_shaft_orientation

POSE = (0.3, math.radians(10), 0.0, 0.28)


def test_the_renderer_names_its_bad_arguments(device):
    with pytest.raises(InputError, match=r"^limit: expected shape \(4,\), got shape \(2,\)"):
        WrenchRenderer(device, limit=[1.0, 2.0])
    renderer = WrenchRenderer(device)
    terms = renderer.terms(device.ik(*POSE))
    with pytest.raises(InputError, match=r"^F: expected shape \(6,\), got shape \(3,\)"):
        renderer.command(terms, [1.0, 2.0, 3.0])


@pytest.mark.parametrize("name", ["max_step", "imu_tolerance", "reestablish_period", "jump_timeout"])
@pytest.mark.parametrize("bad", [0.0, -1.0, math.inf, True])
def test_tracking_thresholds_must_be_positive_and_finite(name, bad):
    with pytest.raises(InputError, match=rf"^TrackingSettings\.{name}: expected a positive finite value, got {bad!r}$"):
        TrackingSettings(**{name: bad})


def test_an_imu_that_disagrees_with_every_mode_carries_its_angle(device):
    q = device.ik(*POSE)
    R = device.kinematics.shaft_rotation(q) @ rotate("x", math.radians(20))
    with pytest.raises(AssemblyError, match="sensors disagree") as err:
        device.kinematics.select_by_orientation(device.actuated(q), parse_shaft_orientation(R), math.radians(3),
                                                math.radians(6))
    assert err.value.residual == pytest.approx(math.radians(20), abs=math.radians(0.5))


def test_a_chain_state_records_the_pinocchio_calls_of_its_update(device):
    state = ChainState(device.chain, device.ik(*POSE))
    assert state.computed[:4] == ["computeJointJacobians", "updateFramePlacements", "RigidConstraintModel.calc",
                                  "getConstraintsJacobian"]
    assert np.isfinite(state.residual_norm)
