import numpy as np
import pytest

import nhh_pin


@pytest.fixture(scope="session")
def device():
    return nhh_pin.load()


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
