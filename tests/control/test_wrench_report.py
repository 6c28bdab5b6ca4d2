"""The rendering report (WrenchResult) at the edges: a pose with no terms, a map that cannot be
inverted, and its printed form against the fields it prints."""

import dataclasses
import math

import numpy as np
import pytest
from helpers import MODULE_SCOPE

from nhh_pin import InputError
from nhh_pin.control import WrenchRenderer
from nhh_pin.model.handle import HandleTerms

POSE = (0.3, math.radians(10), 0.0, 0.28)


@pytest.fixture(scope=MODULE_SCOPE)
def renderer(device):
    return WrenchRenderer(device)


def _assert_renders_nothing(res):
    assert res.status == "singular" and res.residual == math.inf
    for name in ("motor_torques", "joint_efforts", "wanted_task", "rendered_task", "gravity_motor"):
        value = getattr(res, name)
        assert value.shape == (4,) and not value.any(), name
    assert res.rendered.shape == (6,) and not res.rendered.any()
    assert res.saturated.dtype == bool and res.saturated.shape == (4,) and not res.saturated.any()
    arrays = [res.motor_torques, res.joint_efforts, res.wanted_task, res.rendered_task, res.gravity_motor]
    assert len({id(a) for a in arrays}) == len(arrays)  # no two fields share one buffer


def test_a_pose_without_terms_renders_nothing_and_says_singular(renderer):
    _assert_renders_nothing(renderer.result(None, np.ones(6)))
    cmd = renderer.command(None, np.ones(6))
    np.testing.assert_array_equal(cmd.motor_torques, 0.0)
    assert cmd.status == "singular"


def test_a_rate_map_that_cannot_be_inverted_is_reported_singular(renderer, device):
    t = renderer.terms(device.ik(*POSE))
    broken = HandleTerms(J_h=t.J_h, Jt=np.zeros((4, 4)), tau_g=t.tau_g, placement=t.placement,
                         singularity_index=t.singularity_index)
    _assert_renders_nothing(renderer.result(broken, np.zeros(6)))


def test_the_printed_report_shows_its_fields(renderer, device):
    res = renderer.solve(device.ik(*POSE), [1.0, -2.0, 0.5, 0.0, 0.0, 0.01])
    text = repr(res)
    assert text.startswith(f"WrenchResult(status={res.status!r}, motor_torques=[")
    for value in res.motor_torques:
        assert f"{value:.4f}".rstrip("0").rstrip(".") in text
    assert f"residual={res.residual:.3g} N" in text
    assert f"saturated={res.saturated.tolist()})" in text
    assert "N m" in text and "[N, N, N, N m]" in text


def test_the_printed_report_rounds_its_arrays(renderer, device):
    """Torques to 4 decimals and the rendered task to 3, entries below them printed as 0."""
    res = renderer.solve(device.ik(*POSE), [1.0, -2.0, 0.5, 0.0, 0.0, 0.01])
    small = dataclasses.replace(res, motor_torques=np.array([1e-9, 0.123456789, -0.5, 0.25]),
                         rendered_task=np.array([1e-9, 1.23456789, -2.0, 0.5]))
    text = repr(small)
    assert "motor_torques=[ 0.      0.1235 -0.5     0.25  ]" in text, text
    assert "rendered_task=[ 0.     1.235 -2.     0.5  ]" in text, text
    assert "e-09" not in text


@pytest.mark.parametrize("F", [[1.0, 2.0], [np.nan] * 6, "six"])
def test_a_bad_request_is_named_in_the_report_path_too(renderer, device, F):
    t = renderer.terms(device.ik(*POSE))
    for terms in (t, None):
        with pytest.raises(InputError, match=r"^F: expected"):
            renderer.result(terms, F)
