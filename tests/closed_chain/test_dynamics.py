"""Dynamics and gravity compensation, checked by physics: equilibrium, virtual work, energy."""

import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest
from helpers import regular_configurations

import nhh_pin
from nhh_pin import ClosedChain, Design
from nhh_pin.closed_chain import Assembler, ChainState, ClosedChainDynamics, simulate
from nhh_pin.resources import example_robot_file


def _poses(device, rng, n, min_index=0.0):
    if min_index > 0.0:
        return regular_configurations(device, rng, n, min_index)
    return [device.ik(*device.random_pose(rng)) for _ in range(n)]


def test_gravity_compensation_holds_the_device(device, rng):
    dyn = device.dynamics
    zero = np.zeros(device.model.nv)
    worst_comp, least_free = 0.0, np.inf
    for q in _poses(device, rng, 120):
        tau = device.gravity_torques(q)
        worst_comp = max(worst_comp, np.abs(dyn.forward(q, zero, tau)).max())
        least_free = min(least_free, np.abs(dyn.forward(q, zero, np.zeros(4))).max())
    assert worst_comp < 1e-8
    assert least_free > 1e-2


def test_gravity_compensation_is_the_gradient_of_the_potential(device, rng):
    """tau = dU/dqa by central differences of the potential energy through the closed-chain fk."""
    h = 1e-5
    assembler = Assembler(device.chain)
    for q in _poses(device, rng, 15, min_index=1e-3):
        qa = device.actuated(q)
        fd = np.zeros(4)
        for k in range(4):
            dq = np.zeros(4)
            dq[k] = h
            up = device.dynamics.potential_energy(assembler.assemble(qa + dq, q, tol=1e-14))
            um = device.dynamics.potential_energy(assembler.assemble(qa - dq, q, tol=1e-14))
            fd[k] = (up - um) / (2 * h)
        np.testing.assert_allclose(device.gravity_torques(q), fd, atol=1e-6)


def test_motor_torques_go_through_the_capstans(device):
    q = device.ik(0.3, math.radians(20), 0.1, 0.3)
    tau = device.gravity_torques(q)
    d = device.design
    expected = np.r_[tau[:3] / d.revolute_capstan_ratio, tau[3] * d.translation_drum_radius / d.translation_capstan_ratio]
    np.testing.assert_allclose(device.gravity_motor_torques(q), expected)
    np.testing.assert_allclose(device.transmission.joint_efforts(expected), tau)


def test_kkt_and_pinocchio_forward_dynamics_agree(device, rng):
    dyn = device.dynamics
    for q in _poses(device, rng, 20, min_index=1e-3):
        v = device.velocity_map(q) @ rng.normal(0, [1, 1, 1, 0.2])
        tau = rng.normal(0, [0.5, 0.5, 0.5, 5.0])
        a_pin = dyn.forward(q, v, tau)
        a_kkt, _ = dyn.forward_kkt(q, v, tau)
        np.testing.assert_allclose(a_pin, a_kkt, atol=1e-8 * max(1.0, np.abs(a_kkt).max()))
        # the accelerations keep the closures: J a = -Jdot v
        J = ChainState(device.chain, q).closure_jacobian
        np.testing.assert_allclose(J @ a_pin, -device.chain.drift(device.model.createData(), q, v), atol=1e-8)


def test_drift_matches_finite_differences(device, rng):
    h = 1e-6
    for q in _poses(device, rng, 5, min_index=1e-3):
        v = device.velocity_map(q) @ rng.normal(0, 1, 4)
        chain = device.chain
        J_plus, J_minus = ChainState(chain, q + h * v).closure_jacobian, ChainState(chain, q - h * v).closure_jacobian
        dJv = (J_plus @ v - J_minus @ v) / (2 * h)
        drift = chain.drift(device.model.createData(), q, v)
        np.testing.assert_allclose(drift, dJv, atol=1e-6 * max(1, np.abs(dJv).max()))


def test_inverse_dynamics_reproduces_the_torques(device, rng):
    dyn = device.dynamics
    for q in _poses(device, rng, 20, min_index=1e-3):
        v = device.velocity_map(q) @ rng.normal(0, 1, 4)
        tau = rng.normal(0, [0.5, 0.5, 0.5, 5.0])
        a = dyn.forward(q, v, tau)
        np.testing.assert_allclose(dyn.inverse(q, v, a[device.actuated_idx]), tau, atol=1e-8)
    # and along a simulated motion, with accelerations from finite differences of the samples
    q0 = device.ik(0.5, math.radians(10), 0.0, 0.28)
    tau_c = device.gravity_torques(q0) + np.array([0.02, -0.01, 0.015, 0.3])
    sim = device.simulate(q0, np.zeros(14), lambda t, q, v: tau_c, dt=1e-4, duration=0.05)
    act = device.actuated_idx
    for k in (100, 250, 400):
        qa_dd = (sim.v[k + 1, act] - sim.v[k - 1, act]) / (2e-4)
        np.testing.assert_allclose(dyn.inverse(sim.q[k], sim.v[k], qa_dd), tau_c, rtol=1e-3, atol=1e-4)


def test_energy_is_conserved_without_actuation():
    """The device hanging (gravity +z): released at 12 deg it swings, frictionless and unactuated."""
    dev = nhh_pin.load(Design(gravity=(0.0, 0.0, 9.81)))
    q0 = dev.ik(0.4, math.radians(12), math.radians(5), 0.3)
    sim = dev.simulate(q0, np.zeros(14), lambda t, q, v: np.zeros(4), dt=1e-3, duration=1.0)
    energy_error = np.abs(sim.energy - sim.energy[0]).max()
    assert dev.pose(sim.q[-1], check_closure=False).theta != pytest.approx(math.radians(12), abs=1e-3)
    ke = max(dev.dynamics.kinetic_energy(q, v) for q, v in zip(sim.q, sim.v, strict=True))
    assert ke > 1e-3  # it really moves
    assert energy_error / ke < 1e-4
    assert sim.residual.max() < 1e-10


def test_simulation_keeps_the_closures_over_2_s(device):
    q0 = device.ik(0.2, math.radians(8), 0.0, 0.28)

    def torque(t, q, v):
        return device.gravity_torques(q, check_closure=False) + 0.01 * np.sin(2 * np.pi * t) * np.array([1, -1, 1, 5])

    sim = device.simulate(q0, np.zeros(14), torque, dt=1e-3, duration=2.0)
    assert sim.residual.max() < 1e-6
    assert np.abs(sim.q - q0).max() > 1e-3


def test_compensated_device_stays_and_released_one_falls(device):
    q0 = device.ik(0.3, math.radians(15), 0.0, 0.3)
    held = device.simulate(q0, np.zeros(14), lambda t, q, v: device.gravity_torques(q, check_closure=False), 1e-3, 0.5)
    fell = device.simulate(q0, np.zeros(14), lambda t, q, v: np.zeros(4), 1e-3, 0.3)
    p0 = device.pose(q0).placement.translation
    assert np.linalg.norm(device.pose(held.q[-1], check_closure=False).placement.translation - p0) < 1e-9
    assert np.linalg.norm(device.pose(fell.q[-1], check_closure=False).placement.translation - p0) > 0.01


def test_simulation_rejects_inconsistent_start(device):
    with pytest.raises(nhh_pin.ClosureViolation):
        bad = device.q_home.copy()
        bad[0] += 0.1
        device.simulate(bad, np.zeros(14), lambda t, q, v: np.zeros(4), 1e-3, 0.01)
    with pytest.raises(nhh_pin.InputError, match="v0"):
        device.simulate(device.q_home, np.ones(14), lambda t, q, v: np.zeros(4), 1e-3, 0.01)
    with pytest.raises(nhh_pin.InputError):
        device.simulate(device.q_home, np.zeros(14), lambda t, q, v: np.zeros(4), -1.0, 0.01)
    with pytest.raises(nhh_pin.InputError, match="torque_fn"):
        device.simulate(device.q_home, np.zeros(14), lambda t, q, v: np.full(4, np.nan), 1e-3, 0.01)
    with pytest.raises(nhh_pin.InputError, match="tau_a"):
        device.dynamics.forward(device.q_home, np.zeros(14), [np.nan, 0, 0, 0])


# --------------------------------------------------------- generic pieces on example-robot-data models
@pytest.fixture(scope="module", params=["ur_description/urdf/ur5_robot.urdf",
                                        "double_pendulum_description/urdf/double_pendulum.urdf"])
def open_chain(request):
    model = pin.buildModelFromUrdf(str(example_robot_file(request.param)))
    names = [model.names[j] for j in range(1, model.njoints)]
    return ClosedChainDynamics(ClosedChain(model, [], names))


def test_generic_dynamics_match_pinocchio_on_open_chains(open_chain, rng):
    dyn = open_chain
    m, d = dyn.model, dyn.model.createData()
    for _ in range(10):
        q = pin.randomConfiguration(m, -np.pi * np.ones(m.nq), np.pi * np.ones(m.nq))
        v, a, tau = rng.normal(size=m.nv), rng.normal(size=m.nv), rng.normal(size=m.nv)
        np.testing.assert_allclose(dyn.gravity(q), pin.computeGeneralizedGravity(m, d, q), atol=1e-12)
        np.testing.assert_allclose(dyn.inverse(q, v, a), pin.rnea(m, d, q, v, a), atol=1e-10)
        np.testing.assert_allclose(dyn.forward(q, v, tau), pin.aba(m, d, q, v, tau), atol=1e-9)
        np.testing.assert_allclose(dyn.actuated_inertia(q), dyn.mass_matrix(q), atol=1e-12)


def test_double_pendulum_conserves_energy():
    model = pin.buildModelFromUrdf(str(example_robot_file("double_pendulum_description/urdf/double_pendulum.urdf")))
    dyn = ClosedChainDynamics(ClosedChain(model, [], [model.names[1], model.names[2]]))
    sim = simulate(dyn, np.array([1.0, -0.5]), np.zeros(2), lambda t, q, v: np.zeros(2), 1e-3, 1.0)
    drift = np.abs(sim.energy - sim.energy[0]).max()
    assert drift / np.abs(sim.energy).max() < 1e-4


def test_design_gravity_direction_is_used():
    d = Design(gravity=(0.0, 0.0, -1.62))  # on the Moon
    dev = nhh_pin.load(d)
    q = dev.ik(0.3, 0.3, 0.0, 0.3)
    earth = nhh_pin.load(dataclasses.replace(d, gravity=(0.0, 0.0, -9.81)))
    np.testing.assert_allclose(dev.gravity_torques(q) * 9.81 / 1.62, earth.gravity_torques(q), rtol=1e-12)


def test_the_velocity_efforts_are_the_inverse_dynamics_at_zero_acceleration_less_gravity(device, rng):
    """One state update against the composition of :meth:`inverse` and :meth:`gravity` (a second formulation)."""
    dyn = device.dynamics
    for pose in [(0.3, 0.15, 0.1, 0.29), (2.0, 0.4, -0.5, 0.23), (-1.0, 0.3, 0.6, 0.3)]:
        q = device.ik(*pose)
        u = rng.normal(size=4) * [2.0, 2.0, 2.0, 0.2]
        v = device.velocity_map(q) @ u
        expected = dyn.inverse(q, v, np.zeros(4)) - dyn.gravity(q)
        np.testing.assert_allclose(dyn.velocity_efforts(q, u), expected, rtol=0, atol=1e-12 * np.abs(expected).max())
        assert np.abs(dyn.velocity_efforts(q, np.zeros(4))).max() < 1e-12  # at rest: none
        np.testing.assert_allclose(dyn.velocity_efforts(q, 2 * u), 4 * expected, rtol=0,  # quadratic in the rates
                                   atol=1e-11 * np.abs(expected).max())
