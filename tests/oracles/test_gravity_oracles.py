"""Gravity with its sign, against closed forms built from the model's own masses (not the code's output).

* a handle released above the pivot falls: its height and its stroke decrease, its tilt grows, and the
  translation starts with the closed-form acceleration ``-m_h g cos(theta) / (m_h + armature)``;
* the translation motor holds exactly the weight component of what it carries along the shaft;
* the potential energy is ``-m g . c`` (c the centre of mass): it rises with the handle;
* a design with gravity flipped needs exactly the opposite compensation.
"""

import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest
from oracles.helpers import assembled_poses, joint_v_index, shaft_axis, subtree_mass

import nhh_pin


def _handle_height(device, q):
    return float(device.pose(q, check_closure=False).placement.translation[2])


def test_released_handle_falls_and_tilts(device):
    """Unactuated and released at rest above the pivot, the handle drops and the shaft falls over."""
    theta0 = math.radians(10)
    q0 = device.ik(0.4, theta0, 0.0, 0.28)
    sim = device.simulate(q0, np.zeros(device.model.nv), lambda t, q, v: np.zeros(4), dt=2e-3, duration=0.12)
    z = np.array([_handle_height(device, q) for q in sim.q])
    poses = [device.pose(q, check_closure=False) for q in sim.q]
    theta = np.array([p.theta for p in poses])
    T = np.array([p.T for p in poses])
    assert np.all(np.diff(z) < 0), "the handle must fall, monotonically, from rest"
    assert np.all(np.diff(theta) > 0), "the tilt must grow (an inverted pendulum about the pivot)"
    assert np.all(np.diff(T) < 0), "the handle must slide down the shaft"
    assert z[-1] < z[0] - 1e-3 and theta[-1] > theta0 + math.radians(0.5)


def test_translation_starts_with_the_closed_form_acceleration(device, rng):
    """At rest nothing couples to the handle's slide along the shaft (the rotations about O move it
    perpendicular to the shaft; the closures do not involve it), so
    ``(m_h + J_rotor (ratio / r_drum)^2) T_ddot = -m_h g . s``."""
    d = device.design
    m_h = subtree_mass(device.model, "translation")
    reflected = d.motor_rotor_inertia * (d.translation_capstan_ratio / d.translation_drum_radius) ** 2
    iT = joint_v_index(device.model, "translation")
    for q in assembled_poses(device, rng, 5):
        a = device.dynamics.forward(q, np.zeros(device.model.nv), np.zeros(4))
        expected = m_h * float(np.dot(d.gravity, shaft_axis(device, q))) / (m_h + reflected)
        assert expected < 0  # the handle is above the pivot: it slides down
        assert a[iT] == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("gravity", [(0.0, 0.0, -9.81), (1.5, -2.0, -9.0)])
def test_translation_motor_holds_the_weight_it_carries(gravity, rng):
    """The axial force of the gravity compensation is ``-m (g . s)``, ``m`` the mass the translation
    joint carries (from the model's body inertias, and equal to the design's handle mass): ``+m g cos(theta)``
    for gravity along -z. Through the capstan: force * r_drum / ratio."""
    dev = nhh_pin.load(nhh_pin.Design(gravity=gravity))
    d = dev.design
    m = subtree_mass(dev.model, "translation")
    assert m == pytest.approx(d.handle_mass, rel=1e-12)
    g = np.array(gravity)
    for q in assembled_poses(dev, rng, 6, min_index=0.0):
        s = shaft_axis(dev, q)
        expected = -m * float(g @ s)
        if gravity[:2] == (0.0, 0.0):
            assert expected == pytest.approx(m * 9.81 * math.cos(dev.pose(q).theta), rel=1e-12)
            assert expected > 0  # pushes the handle up the shaft
        assert dev.gravity_torques(q)[3] == pytest.approx(expected, rel=1e-10, abs=1e-12)
        motor = expected * d.translation_drum_radius / d.translation_capstan_ratio
        assert dev.gravity_motor_torques(q)[3] == pytest.approx(motor, rel=1e-10, abs=1e-12)


def test_potential_energy_rises_with_the_handle(device, rng):
    """``U = -M g . c`` (zero at O), so raising the handle by dT along the shaft costs ``m_h g cos(theta) dT``."""
    model = device.model
    g = np.array(device.design.gravity)
    total = sum(model.inertias[j].mass for j in range(1, model.njoints))
    m_h = subtree_mass(model, "translation")
    data = model.createData()
    for _ in range(6):
        psi, theta, phi, T = device.random_pose(rng)
        T = min(T, device.design.stroke_range[1] - 0.01)
        q = device.ik(psi, theta, phi, T)
        c = pin.centerOfMass(model, data, q)
        assert device.dynamics.potential_energy(q) == pytest.approx(-total * float(g @ c), rel=1e-12, abs=1e-15)
        up = device.ik(psi, theta, phi, T + 0.01)
        dU = device.dynamics.potential_energy(up) - device.dynamics.potential_energy(q)
        assert dU > 0
        assert dU == pytest.approx(m_h * -g[2] * math.cos(theta) * 0.01, rel=1e-9)


@pytest.mark.parametrize("gravity", [(0.0, 0.0, -9.81), (1.5, -2.0, -9.0)])
def test_flipped_gravity_needs_the_opposite_compensation(gravity, rng):
    up = nhh_pin.load(nhh_pin.Design(gravity=gravity))
    down = nhh_pin.load(dataclasses.replace(up.design, gravity=tuple(-x for x in gravity)))
    for q in assembled_poses(up, rng, 5, min_index=0.0):
        tau = up.gravity_torques(q)
        assert np.abs(tau).max() > 1e-3  # not trivially zero
        np.testing.assert_allclose(down.gravity_torques(q), -tau, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(down.gravity_motor_torques(q), -up.gravity_motor_torques(q), rtol=1e-13, atol=1e-15)
        assert down.dynamics.potential_energy(q) == pytest.approx(-up.dynamics.potential_energy(q), rel=1e-13)
