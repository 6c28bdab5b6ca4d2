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


def pytest_collection_modifyitems(config, items):
    """The tests marked ``heavy`` first, the rest in file order.

    The README's test command runs on two (or more) xdist workers; a heavy test started last would run alone while
    the other worker idles (the transparency run, the longest, ran alone at the end of a 23-minute run before).
    """
    items.sort(key=lambda item: item.get_closest_marker("heavy") is None)
