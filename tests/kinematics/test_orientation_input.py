"""An IMU sample already parsed (a ShaftOrientation) is checked again when it comes back: consistent,
it is passed through as it is; an axis that is not its rotation's z column, or not unit, is refused."""

import math

import numpy as np
import pytest
from pinocchio.utils import rotate

from nhh_pin import InputError
from nhh_pin.kinematics import ShaftOrientation, parse_shaft_orientation


def test_a_parsed_sample_passes_through_and_an_inconsistent_one_is_refused():
    R = rotate("x", 0.3) @ rotate("y", -0.2)
    parsed = parse_shaft_orientation(R)
    assert parse_shaft_orientation(parsed) is parsed
    np.testing.assert_array_equal(parsed.axis, R[:, 2])
    axis_only = ShaftOrientation(np.array([0.0, math.sin(0.3), math.cos(0.3)]), None)
    assert parse_shaft_orientation(axis_only) is axis_only
    for wrong in (R[:, 0].copy(), R @ rotate("x", 1e-3)[:, 2]):  # another column; the z column 1 mrad off
        with pytest.raises(InputError, match="the axis is not the rotation's z column"):
            parse_shaft_orientation(ShaftOrientation(wrong, R))
    with pytest.raises(InputError):
        parse_shaft_orientation(ShaftOrientation(np.array([0.0, 0.0, 2.0]), None))
