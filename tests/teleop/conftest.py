"""Shared runs of the bilateral simulation (module-scoped: each run is a few seconds)."""

import pytest

import nhh_pin
from nhh_pin.teleop.bilateral import TeleopConfig, simulate_teleoperation
from nhh_pin.teleop.scenario import Scenario

SHORT = Scenario(duration=4.2, clutch=((1.0, 1.6),), contact=(2.0, 4.0), recentre=0.02)


@pytest.fixture(scope="session")
def master():
    return nhh_pin.load()


@pytest.fixture(scope="session")
def short_run(master):
    """Panda, fulcrum mapping 1:2, no delay: free motion, a clutch phase, steady contact."""
    return simulate_teleoperation(master, TeleopConfig(), SHORT)
