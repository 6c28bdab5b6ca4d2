"""The stiffness cap on the full twin without its Coulomb friction (analysis/zwidth/twin_port.py): the energy a hand
imposing the least-dissipating motion puts into a wall at 0.7x and 1.5x the cap, against the linear 1-DoF theory."""

import numpy as np
import pytest

import nhh_pin
from nhh_pin.analysis.zwidth.twin_port import least_damped_wall, twin_port_energy
from nhh_pin.control import StiffnessCap
from nhh_pin.control.stiffness import least_friction
from nhh_pin.errors import InputError
from nhh_pin.hardware import TwinErrors


@pytest.fixture(scope="module")
def dev():
    return nhh_pin.load()


@pytest.fixture(scope="module")
def pose(dev):
    return dev.ik(*dev.random_pose(np.random.default_rng(2028)))   # the maps' generalisation test's first pose


def test_the_least_damped_wall_is_the_caps_and_its_motion_dissipates_least(dev, pose):
    draw = TwinErrors().without_coulomb().draw(dev, seed=11)
    cap = StiffnessCap(dev, draw, 1000.0)
    wall = least_damped_wall(cap, pose)
    D = cap.damping(pose)
    assert np.linalg.norm(wall.normal) == pytest.approx(1.0) and wall.normal[3] == 0.0
    assert np.linalg.norm(wall.motion) == pytest.approx(1.0)
    # the motion's friction per unit of its rate along the normal is the least any motion meets
    assert wall.friction / float(wall.normal @ wall.motion) ** 2 == pytest.approx(least_friction(D), rel=1e-9)
    assert wall.cap == pytest.approx(cap.caps(D)[0], rel=1e-12)
    best = wall.motion / float(wall.normal @ wall.motion)   # the motion at a unit rate along the normal
    rng = np.random.default_rng(0)
    for _ in range(200):   # no other motion with the same rate along the normal dissipates less
        v = rng.normal(size=4)
        v -= (v @ wall.normal) * wall.normal
        v += wall.normal
        assert v @ D @ v >= best @ D @ best * (1 - 1e-9)
    # the cap of a wall along the least-damped normal is the cap over every direction
    assert cap.caps(D, dev.pose(pose).placement.rotation, dev.pose(pose).placement.rotation @ wall.normal[:3])[0] == \
        pytest.approx(wall.cap, rel=1e-9)


def test_on_the_full_twin_a_wall_at_0_7_the_cap_is_passive_and_at_1_5_active(dev, pose):
    """Every rendered period's energy: positive at 0.7x (the device absorbed it), negative at 1.5x (the wall gave it
    back), their mean within 30 % of the linear theory's (measured: -9 % and +6 %)."""
    for factor in (0.7, 1.5):
        r = twin_port_energy(dev, pose, factor, seed=11)
        assert r.depth > 0 and r.amplitude == 0.01   # the handle stayed in the wall; the amplitude's lower bound
        clean = r.per_period[~r.interrupted]
        assert clean.size >= 3 and np.all(np.sign(clean) == np.sign(r.theory))
        assert r.passive == (factor < 1) and r.energy == pytest.approx(float(np.sum(clean)))
        assert np.mean(clean) == pytest.approx(r.theory, rel=0.3)
        assert 0 < r.peak_force < 0.8 * 10.0   # the loop's max_force: the wall stayed linear


def test_the_default_amplitude_keeps_the_wall_below_the_force_cap(dev):
    """At 4 kHz the cap is 4x the 1 kHz one: at the generalisation test's third pose the energy rule's 10 mm would
    drive a 1.5x wall to ~30 N, which the loop clips at its max_force (10 N), and a clipped wall came out passive.
    The default amplitude is lowered so that the wall's peak force stays below 0.8 of max_force, measured."""
    rng = np.random.default_rng(2028)
    q = [dev.ik(*dev.random_pose(rng)) for _ in range(3)][2]
    r = twin_port_energy(dev, q, 1.5, seed=11, rate_hz=4000.0, periods=1)
    assert r.amplitude < 0.005 and r.depth > 0
    assert 0.5 * 8.0 < r.peak_force < 8.0 * 1.05   # the bound is met, and it is what set the amplitude


def test_bad_arguments_are_typed_errors(dev, pose):
    for kwargs, match in (({"factor": -1.0}, "factor"), ({"amplitude": 0.0}, "amplitude"),
                          ({"periods": 0}, "periods"), ({"frequency": float("nan")}, "frequency"),
                          ({"frequency": 3.0}, "whole number")):
        with pytest.raises(InputError, match=match):
            twin_port_energy(dev, pose, **{"factor": 1.0, **kwargs})
    with pytest.raises(InputError, match="q"):
        twin_port_energy(dev, np.zeros(3), 1.0)
