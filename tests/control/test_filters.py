"""The public signal laws the loop runs, called directly: LowPassFilter and slew_limit."""

import math

import numpy as np
import pytest

from nhh_pin import InputError
from nhh_pin.control import LowPassFilter
from nhh_pin.control.safety import slew_limit


def test_the_low_pass_filter_is_the_exact_first_order_response_at_any_sampling(rng):
    """A unit step of the input: after any sequence of steps dt the output is 1 - exp(-2 pi f_c t)."""
    f = LowPassFilter(20.0, 3)
    t, x = 0.0, np.array([1.0, -2.0, 0.5])
    for dt in rng.uniform(2e-4, 3e-3, 50):
        y = f.update(x.tolist(), dt)  # a list is taken as well
        t += dt
        np.testing.assert_allclose(y, x * (1.0 - math.exp(-2.0 * math.pi * 20.0 * t)), rtol=1e-12, atol=1e-15)
    assert y is f.value
    assert f.gain(1e-3) == pytest.approx(1.0 - math.exp(-2.0 * math.pi * 20.0 * 1e-3), rel=1e-15)
    f.reset()
    np.testing.assert_array_equal(f.value, 0.0)
    f.reset(np.array([1.0, 2.0, 3.0]))
    np.testing.assert_array_equal(f.update(np.array([1.0, 2.0, 3.0]), 1e-3), [1.0, 2.0, 3.0])
    for bad in (0.0, -1.0, math.inf, "20"):
        with pytest.raises(InputError, match="cutoff"):
            LowPassFilter(bad, 3)


def test_slew_limit_moves_each_component_at_most_one_step():
    previous = np.array([0.0, 1.0, -1.0, 0.2])
    out = slew_limit([3.0, 0.9, math.nan, -5.0], previous, 0.25)
    # up by the step, within the step exactly, a non-finite entry taken as 0 (one step toward it), down by the step
    np.testing.assert_allclose(out, [0.25, 0.9, -0.75, -0.05], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(previous, [0.0, 1.0, -1.0, 0.2])  # the previous command is not changed
    np.testing.assert_array_equal(slew_limit(previous, previous, 0.0), previous)
