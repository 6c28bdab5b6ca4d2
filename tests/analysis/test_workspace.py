import math

import numpy as np
import pytest

from nhh_pin import Design, InputError
from nhh_pin.analysis.workspace import boundary_points, cone_grid, reach_constraint, section_radius


def test_section_radius_and_points():
    d = Design()
    assert section_radius(d.H, d.cone_half_angle) == pytest.approx(0.125 * math.tan(math.radians(26)))
    E = boundary_points(d.geometry, d.workspace)
    assert E.shape == (24, 2)  # rho = 0 : pi/12 : 2 pi (Eq. 35)
    np.testing.assert_allclose(np.linalg.norm(E, axis=1), d.section_radius)
    assert np.degrees(math.atan2(E[1, 1], E[1, 0])) == pytest.approx(15.0)


def test_reach_constraint_by_hand():
    d = Design()
    chk = reach_constraint(d.geometry, d.workspace, delta=0.01)
    A = d.geometry.base_points()
    E = boundary_points(d.geometry, d.workspace)
    i, j = 5, 2
    expected = (E[i, 0] - A[j, 0]) ** 2 + (E[i, 1] - A[j, 1]) ** 2 - (d.L1 + d.L2 + d.L3 - 0.01) ** 2
    assert chk.P[j, i] == pytest.approx(expected)
    assert chk.W_E == pytest.approx(chk.P.sum())
    assert chk.satisfied and chk.all_inside
    # a large margin makes the farthest points unreachable
    far = reach_constraint(d.geometry, d.workspace, delta=0.05)
    assert not far.all_inside
    with pytest.raises(InputError):
        reach_constraint(d.geometry, d.workspace, delta=-1.0)


def test_cone_grid():
    psi, theta = cone_grid(Design().workspace, 8, 3)
    assert psi.shape == theta.shape == (3, 8)
    assert theta.max() == pytest.approx(math.radians(26)) and theta.min() == 0
    with pytest.raises(InputError):
        cone_grid(Design().workspace, 0, 3)
