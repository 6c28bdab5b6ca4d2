"""The stability of a held contact on the full twin (analysis/zwidth/twin_contact.py): the linearised twin's sampled
loop against the 1-DoF z-domain and a direct simulation of its integrator, the twin's own contact against that
limit, the verdict, and bad arguments."""

import math

import numpy as np
import pytest

import nhh_pin
from nhh_pin.analysis.zwidth.one_dof import Grip, OneDofDevice, SampledWall
from nhh_pin.analysis.zwidth.theory import z_domain_stiffness_limit
from nhh_pin.analysis.zwidth.twin_contact import (
    FLOOR,
    ContactModel,
    ContactRun,
    contact_boundary,
    contact_limit,
    contact_matrix,
    contact_model,
    one_dof_limit,
    twin_contact,
)
from nhh_pin.errors import InputError
from nhh_pin.hardware import TwinErrors


@pytest.fixture(scope="module")
def dev():
    return nhh_pin.load()


@pytest.fixture(scope="module")
def pose(dev):
    return dev.ik(*dev.random_pose(np.random.default_rng(2028)))   # the maps' generalisation test's first pose


def _diagonal(mass, damping, hand_k, hand_b, rate=1000.0, delay=1, axis=0):
    u = np.eye(4)[axis]
    return ContactModel(np.diag(mass), np.diag(np.add(damping, hand_b)), np.diag(hand_k), u, u, rate, delay,
                        np.diag(hand_b))


@pytest.mark.parametrize("delay", [0, 1, 2])
def test_a_decoupled_contact_has_the_one_dof_z_domain_limit(delay):
    # four uncoupled directions, the wall along one: the limit is that direction's 1-DoF sampled loop's
    mass, damping, k, b = [0.3, 0.2, 0.5, 1e-4], [0.5, 0.7, 16.0, 0.02], [100.0, 200.0, 300.0, 0.01], [2.0] * 3 + [2e-4]
    for axis in (0, 2):
        model = _diagonal(mass, damping, k, b, 2000.0, delay, axis)
        one = z_domain_stiffness_limit(OneDofDevice(mass[axis], damping[axis], 0.0, 0.0),
                                       Grip(0.0, b[axis], k[axis]), SampledWall(0.0, 0.0, 2000.0, delay))
        assert contact_limit(model) == pytest.approx(one, rel=1e-4)


def test_the_twins_integrator_is_its_matrix_and_converges_to_the_hold(dev, pose):
    # a direct simulation of the twin's scheme (hand explicit, friction implicit, x after v) against the matrix
    model = contact_model(dev, pose, "lateral x", "light", 1000.0, 11, TwinErrors().without_coulomb())
    K, n_sub, T = 1500.0, 4, 1e-3
    h = T / n_sub
    rng = np.random.default_rng(0)
    x, v, f_prev = rng.normal(size=4) * 1e-3, rng.normal(size=4) * 1e-2, 0.3
    friction = model.damping - model.hand_damping
    z = np.r_[x, v, f_prev]
    A = contact_matrix(model, K, n_sub)
    for _ in range(50):
        f_now = -K * model.normal @ x
        for _ in range(n_sub):   # the force of the previous sample acts over this one
            rhs = model.mass @ v + h * (model.gain * f_prev - model.stiffness @ x - model.hand_damping @ v)
            v = np.linalg.solve(model.mass + h * friction, rhs)
            x = x + h * v
        f_prev = f_now
        z = A @ z
        np.testing.assert_allclose(z, np.r_[x, v, f_prev], rtol=1e-9, atol=1e-15)
    exact = contact_limit(model)
    errors = [contact_limit(model, n) / exact - 1 for n in (4, 8, 16, 32)]
    assert errors[0] > errors[1] > errors[2] > errors[3] > 0   # the scheme overstates the limit, less and less
    assert errors[3] < 0.02 and errors[2] / errors[3] == pytest.approx(2.0, rel=0.15)   # first order


@pytest.mark.parametrize("direction", ["lateral x", "torsion"])
def test_the_one_dof_reduction_is_the_contact_with_the_other_directions_held(dev, pose, direction):
    # the contact model restricted to the normal (the other directions held still: x = u s), with the model's
    # inertia and exact torque constants, is the 1-DoF reduction: the n-dimensional loop against the 1-DoF one
    errors = TwinErrors().without_coulomb()
    model = contact_model(dev, pose, direction, "light", 1000.0, 11, errors)
    u = model.normal
    one = one_dof_limit(dev, pose, u, "light", 1000.0, 11, errors)

    def held(M):
        return ContactModel(np.array([[u @ M @ u]]), np.array([[u @ model.damping @ u]]),
                            np.array([[u @ model.stiffness @ u]]), np.array([1.0]), np.array([1.0]), 1000.0, 1,
                            np.array([[u @ model.hand_damping @ u]]))

    assert contact_limit(held(dev.apparent_inertia(pose))) == pytest.approx(one, rel=1e-4)
    # the twin's drawn inertias move it a little; the free directions, at this pose, a lot (docs/zwidth.md)
    assert contact_limit(held(model.mass)) == pytest.approx(one, rel=0.05)
    assert contact_limit(model) < 0.8 * one


def test_on_the_full_twin_a_held_contact_settles_below_its_limit_and_not_above(dev, pose):
    b = contact_boundary(dev, pose, "lateral x", "light", 1000.0, 11, TwinErrors().without_coulomb(), low=0.9,
                         high=1.1, steps=0, substeps=4)
    assert b.bracketed, [(f, r.growth, r.separated) for f, r in b.runs]
    (f_rest, rest), (f_lo, settled), (f_hi, unstable) = b.runs
    assert rest.settled and f_rest == pytest.approx(0.5, rel=0.1) and (f_lo, f_hi) == (0.9, 1.1)
    assert np.abs(rest.final - b.rest).max() == 0.0
    assert settled.settled and settled.growth < 1 and not settled.separated
    assert not unstable.settled and (unstable.separated or unstable.growth > 1)
    assert unstable.peak_force < nhh_pin.control.SafetySettings().max_force   # the wall never clipped
    assert set(settled.statuses) == {"normal"}   # every cycle rendered
    assert 0.85 < b.exact < 0.95   # the twin's 4 sub-steps overstate the hold's limit by ~9 %
    # with the twin's Coulomb friction the same start settles well above the linear limit: the friction holds it
    held = twin_contact(dev, pose, "lateral x", 2.0 * b.theory, "light", 1000.0, 11, TwinErrors(), 4, start=b.rest)
    assert held.settled and held.rendered and not held.separated


def test_the_verdict():
    def run(growth, envelope, separated, statuses=None):
        return ContactRun(np.zeros(8), 1e-3, growth, envelope, separated, statuses or {"normal": 8}, 1.0, np.zeros(3))

    assert run(0.5, 5e-4, False).settled
    assert not run(0.5, 5e-4, False, {"normal": 6, "frozen_encoder": 2}).settled   # the wall dropped: no contact
    assert not run(1.2, 1.5 * FLOOR * 1e-3, False).settled
    assert not run(1.2, 5e-4, False).settled
    assert run(1.2, 0.5 * FLOOR * 1e-3, False).settled   # grew within the noise's floor
    assert not run(0.5, 1e-4, True).settled   # the handle left the wall: it chatters


def test_bad_arguments_are_typed_errors(dev, pose):
    with pytest.raises(InputError, match="direction"):
        contact_model(dev, pose, "sideways", "light")
    with pytest.raises(InputError, match="grip"):
        twin_contact(dev, pose, "axial", 1000.0, "iron")
    with pytest.raises(InputError, match="stiffness"):
        twin_contact(dev, pose, "axial", -1.0)
    with pytest.raises(InputError, match="stiffness"):
        twin_contact(dev, pose, "axial", math.nan)
    with pytest.raises(InputError, match="low < high"):
        contact_boundary(dev, pose, "axial", low=1.2, high=1.1)
    with pytest.raises(InputError, match="unstable without a wall"):
        contact_limit(_diagonal([0.3, 0.2, 0.5, 1e-4], [-5.0, 0.7, 16.0, 0.02], [100.0] * 4, [0.0] * 4))
