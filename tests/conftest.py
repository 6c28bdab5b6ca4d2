import numpy as np
import pytest
from helpers import DEVICE_SCOPE

import nhh_pin

# Under mutation testing (mutmut sets MUTANT_UNDER_TEST in its runs) each test builds its own device:
# a session-scoped one is built inside the first test only, and mutmut would map the construction code
# (Device, ClosedChain, ForwardKinematics ``__init__``) to that test alone.


@pytest.fixture(scope=DEVICE_SCOPE)
def device():
    return nhh_pin.load()


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
