"""Inertia oracles: the motors' reflected rotor inertia, the kinetic energy, the apparent inertia at the handle.

* each motor adds ``J_rotor ratio^2`` to the inertia of its joint (ratio 4.1 for the revolute joints,
  capstan ratio / drum radius for the translation), measured through the constrained forward dynamics;
* the kinetic energy equals the body-by-body sum ``1/2 nu . I nu`` plus the rotors' energy;
* the apparent inertia ``Lambda`` renders the kinetic energy: ``1/2 xdot^T Lambda xdot`` is the kinetic
  energy of the joint motion ``v = S qa_dot`` that produces the handle velocity ``xdot``.
"""

import dataclasses

import numpy as np
import pytest
from oracles.helpers import (
    actuated_inertia_from_forward,
    actuated_v_indices,
    assembled_poses,
    body_kinetic_energy,
    rendered_map,
)

import nhh_pin

ROTOR = 3.0e-5  # [kg m^2], not the default, so that a hard-coded default cannot pass


def _reflected(design):
    """Rotor inertia seen at each actuated joint: motor speed = ratio x joint speed."""
    r = design.revolute_capstan_ratio
    r_T = design.translation_capstan_ratio / design.translation_drum_radius  # motor rad per m of stroke
    return design.motor_rotor_inertia * np.array([r, r, r, r_T]) ** 2


def test_each_motor_adds_rotor_inertia_times_ratio_squared(rng):
    base = nhh_pin.Design(motor_rotor_inertia=0.0)
    bare = nhh_pin.load(base)
    heavy = nhh_pin.load(dataclasses.replace(base, motor_rotor_inertia=ROTOR))
    expected = _reflected(heavy.design)
    assert expected[3] == pytest.approx(ROTOR * (3.4 / 0.015) ** 2)
    for q in assembled_poses(bare, rng, 4):
        dM = actuated_inertia_from_forward(heavy, q) - actuated_inertia_from_forward(bare, q)
        np.testing.assert_allclose(dM, np.diag(expected), rtol=1e-7, atol=1e-9 * expected.max())
        # the same through the kinetic energy of a unit motion of each actuator (joint space, with S)
        S = heavy.velocity_map(q)
        for k in range(4):
            dK = heavy.dynamics.kinetic_energy(q, S[:, k]) - bare.dynamics.kinetic_energy(q, S[:, k])
            assert dK == pytest.approx(0.5 * expected[k], rel=1e-10)
    # where the armature sits: on the actuated joints, nowhere else
    arm = np.asarray(heavy.model.armature)
    act = actuated_v_indices(heavy)
    np.testing.assert_allclose(arm[act], expected, rtol=1e-12)
    assert np.all(np.delete(arm, act) == 0.0)


def test_kinetic_energy_is_the_sum_over_the_bodies(device, rng):
    for q in assembled_poses(device, rng, 5):
        v = device.velocity_map(q) @ rng.normal(0.0, [1.0, 1.0, 1.0, 0.2])
        assert device.dynamics.kinetic_energy(q, v) == pytest.approx(body_kinetic_energy(device.model, q, v), rel=1e-12)
        M = device.dynamics.mass_matrix(q)
        np.testing.assert_array_equal(M, M.T)


def test_apparent_inertia_renders_the_kinetic_energy(device, rng):
    """For random handle velocities in the rendered directions, ``1/2 xdot^T Lambda xdot`` is the kinetic
    energy (body sum, with the rotors) of the closed-chain motion that produces them."""
    worst_wrong = 0.0
    for q in assembled_poses(device, rng, 6):
        Lam = device.apparent_inertia(q)
        np.testing.assert_allclose(Lam, Lam.T, rtol=1e-10, atol=1e-14)
        Jt = rendered_map(device, q)
        S = device.velocity_map(q)
        for _ in range(5):
            xdot = rng.normal(0.0, [0.1, 0.1, 0.1, 1.0])
            qa_dot = np.linalg.solve(Jt, xdot)
            v = S @ qa_dot
            ke = body_kinetic_energy(device.model, q, v)
            assert 0.5 * xdot @ Lam @ xdot == pytest.approx(ke, rel=1e-9)
            # the handle really moves with xdot: twist in the handle frame from the public Jacobian
            R = device.pose(q).placement.rotation
            tw = device.handle_jacobian(q) @ qa_dot
            np.testing.assert_allclose(np.r_[R.T @ tw[:3], R[:, 2] @ tw[3:]], xdot, rtol=1e-9, atol=1e-12)
            # the test can tell a wrong map: Jt^T M_a Jt does not render the energy
            Ma = S.T @ device.dynamics.mass_matrix(q) @ S
            worst_wrong = max(worst_wrong, abs(0.5 * xdot @ Jt.T @ Ma @ Jt @ xdot - ke) / ke)
    assert worst_wrong > 0.1
