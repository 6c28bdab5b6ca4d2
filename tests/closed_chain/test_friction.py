"""The sub-stepped integrator with implicit friction: closed forms on a slider, energy balance and convergence on the nHH."""

import math

import numpy as np
import pinocchio as pin
import pytest

from nhh_pin.closed_chain import ClosedChain, ClosedChainDynamics, Integrator
from nhh_pin.closed_chain.friction import FrictionIntegrator, JointFriction
from nhh_pin.errors import InputError
from nhh_pin.hardware import TwinErrors
from nhh_pin.model import NHH_CLOSURES
from nhh_pin.model.urdf import ACTUATED_JOINTS

MASS, G = 0.5, 9.81


def _slider():
    """A vertical prismatic joint carrying MASS under gravity (no closure)."""
    m = pin.Model()
    j = m.addJoint(0, pin.JointModelPZ(), pin.SE3.Identity(), "slider")
    m.appendBodyToJoint(j, pin.Inertia(MASS, np.zeros(3), np.eye(3) * 1e-3), pin.SE3.Identity())
    m.lowerPositionLimit[:], m.upperPositionLimit[:] = -100.0, 100.0
    return ClosedChainDynamics(ClosedChain(m, [], ["slider"]))


def _run(integ, q, v, n, dt=1e-3, tau=(0.0,), locked=()):
    out = []
    for _ in range(n):
        q, v = integ.step(q, v, np.array(tau), dt, locked=locked)
        out.append((q.copy(), v.copy()))
    return out


def test_a_slider_slides_at_g_minus_c_over_m():
    dyn, c = _slider(), 1.5  # Coulomb 1.5 N < m g = 4.9 N: it slides, the friction at its full level once v >> v_s
    integ = FrictionIntegrator(dyn, JointFriction(np.array([c]), np.zeros(1), np.array([1e-5])), substeps=4)
    traj = _run(integ, np.zeros(1), np.zeros(1), 200)
    t = 0.2
    assert traj[-1][1][0] == pytest.approx(-(G - c / MASS) * t, rel=2e-3)
    assert traj[-1][0][0] == pytest.approx(-0.5 * (G - c / MASS) * t * t, rel=1e-2)


def test_a_slider_under_its_coulomb_level_creeps_at_the_regularised_speed():
    dyn, c, vs = _slider(), 6.0, 1e-4  # m g = 4.905 N < 6 N: it holds, creeping at v_s atanh(m g / c)
    integ = FrictionIntegrator(dyn, JointFriction(np.array([c]), np.zeros(1), np.array([vs])), substeps=4)
    traj = _run(integ, np.zeros(1), np.zeros(1), 300)
    assert traj[-1][1][0] == pytest.approx(-vs * math.atanh(MASS * G / c), rel=1e-6)
    assert abs(traj[-1][0][0]) < 0.3 * 2 * vs  # 0.3 s at most twice v_s: it holds


def test_a_viscous_slider_follows_the_exponential_approach_to_its_terminal_speed():
    dyn, b = _slider(), 20.0
    integ = FrictionIntegrator(dyn, JointFriction(np.zeros(1), np.array([b]), np.ones(1)), substeps=20)
    traj = _run(integ, np.zeros(1), np.zeros(1), 100)
    t = np.arange(1, 101) * 1e-3
    exact = -(MASS * G / b) * (1.0 - np.exp(-b * t / MASS))
    np.testing.assert_allclose([v[0] for _, v in traj], exact, rtol=2e-3)


def test_a_locked_slider_stays_and_a_free_one_falls_freely():
    dyn = _slider()
    integ = FrictionIntegrator(dyn, JointFriction.none(1), substeps=3)
    traj = _run(integ, np.array([0.1]), np.array([0.2]), 50, locked=(0,))
    assert all(q[0] == 0.1 for q, _ in traj)
    assert all(v[0] == 0.0 for _, v in traj)
    free = _run(integ, np.zeros(1), np.zeros(1), 100)  # no friction: free fall, first order in the sub-step
    assert free[-1][1][0] == pytest.approx(-G * 0.1, rel=1e-12)
    assert free[-1][0][0] == pytest.approx(-0.5 * G * 0.1**2, rel=1e-2)


@pytest.fixture(scope="module")
def twin_plant(device):
    draw = TwinErrors().draw(device, seed=3)
    dyn = ClosedChainDynamics(ClosedChain(draw.plant_model(device), NHH_CLOSURES, ACTUATED_JOINTS))
    return draw, dyn


def _energy(dyn, q, v):
    return dyn.kinetic_energy(q, v) + dyn.potential_energy(q)


def test_friction_dissipates_what_its_power_says_on_the_nhh(device, twin_plant):
    """Energy balance: E(t) - E(0) = integral of the friction power sum_j f_j(w_j) w_j, passive joints included."""
    draw, dyn = twin_plant
    fr = JointFriction(draw.coulomb * 0.2, draw.viscous * 20.0, draw.stiction_velocity * 100.0)
    integ = FrictionIntegrator(dyn, fr, substeps=8)
    q, v = device.ik(0.4, 0.35, 0.2, 0.25), np.zeros(device.model.nv)
    E0, work, dt = _energy(dyn, q, v), 0.0, 1e-3
    for _ in range(150):
        p_before = float(fr.efforts(v) @ v)
        q, v = integ.step(q, v, np.zeros(4), dt)
        p_after = float(fr.efforts(v) @ v)
        work += 0.5 * dt * (p_before + p_after)
    assert work < -2e-4  # it dissipated something measurable (the handle fell)
    assert _energy(dyn, q, v) - E0 == pytest.approx(work, rel=0.05)


def test_without_friction_the_substeps_agree_with_rk4(device, twin_plant):
    """A second formulation: the sub-stepped semi-implicit Euler against one RK4 step per cycle."""
    _, dyn = twin_plant
    q0, v0 = device.ik(0.4, 0.35, 0.2, 0.25), np.zeros(device.model.nv)
    a, b = FrictionIntegrator(dyn, JointFriction.none(device.model.nv), substeps=16), Integrator(dyn)
    qa, va, qb, vb = q0, v0, q0, v0
    pa, pb = [], []
    for _ in range(200):
        qa, va = a.step(qa, va, np.zeros(4), 1e-3)
        qb, vb = b.step(qb, vb, np.zeros(4), 1e-3)
        pa.append(device.pose(qa, check_closure=False).placement.translation)
        pb.append(device.pose(qb, check_closure=False).placement.translation)
    pa, pb = np.array(pa), np.array(pb)
    p0 = device.pose(q0).placement.translation
    travel = np.abs(pb - p0).max()
    assert travel > 5e-3  # it moved
    assert np.abs(pa - pb).max() < 0.01 * travel


@pytest.mark.parametrize("coulomb", [True, False])
def test_halving_the_substep_changes_a_released_trajectory_by_less_than_one_percent(device, twin_plant, coulomb):
    """The issue's criterion, on a trajectory whose friction changes sign: a spring swings the handle through the rest."""
    draw, dyn = twin_plant
    fr = JointFriction(draw.coulomb * coulomb, draw.viscous, draw.stiction_velocity)
    q0 = device.ik(0.4, 0.35, 0.2, 0.25)
    p0 = device.pose(q0).placement.translation

    def spring(s, q, v):  # 3000 N/m to a point 10 mm off: the handle swings about it, the friction reversing
        terms = device.terms(q, check_closure=False, gravity=False)
        return terms.J_h[:3].T @ (3000.0 * (p0 + np.array([0.01, 0.0, 0.0]) - terms.placement.translation))

    trajs = []
    for substeps in (4, 8):
        integ = FrictionIntegrator(dyn, fr, substeps)
        q, v = q0, np.zeros(device.model.nv)
        hold = dyn.gravity(q0)
        p = []
        for _ in range(300):
            q, v = integ.step(q, v, hold, 1e-3, external=spring)
            p.append(device.pose(q, check_closure=False).placement.translation - p0)
        trajs.append(np.array(p))
    travel = np.abs(trajs[1]).max()
    speeds = np.diff(trajs[1][:, 0])
    moving = speeds[np.abs(speeds) > 1e-7]
    reversals = int(np.sum(np.sign(moving[1:]) != np.sign(moving[:-1])))
    assert travel > 5e-3 and reversals >= 6  # it moved and turned back (9 times)
    assert np.abs(trajs[0] - trajs[1]).max() < 0.01 * travel


def test_bad_friction_and_substeps_are_typed_errors(device, twin_plant):
    _, dyn = twin_plant
    nv = device.model.nv
    integ = FrictionIntegrator(dyn, JointFriction.none(nv))
    q = device.ik(0.4, 0.35, 0.2, 0.25)
    for locked in ((-1,), (4,), (1.0,)):
        with pytest.raises(InputError, match="locked"):
            integ.step(q, np.zeros(nv), np.zeros(4), 1e-3, locked=locked)
    with pytest.raises(InputError, match="dt"):
        integ.step(q, np.zeros(nv), np.zeros(4), math.nan)
    with pytest.raises(InputError, match="substeps"):
        FrictionIntegrator(dyn, JointFriction.none(nv), substeps=0)
    with pytest.raises(InputError, match="coulomb"):
        FrictionIntegrator(dyn, JointFriction(-np.ones(nv), np.zeros(nv), np.ones(nv)))
    with pytest.raises(InputError, match="stiction_velocity"):
        FrictionIntegrator(dyn, JointFriction(np.zeros(nv), np.zeros(nv), np.zeros(nv)))
    with pytest.raises(InputError, match="viscous"):
        FrictionIntegrator(dyn, JointFriction(np.zeros(nv), np.full(nv, np.nan), np.ones(nv)))
    with pytest.raises(InputError, match="coulomb"):
        FrictionIntegrator(dyn, JointFriction(np.zeros(3), np.zeros(nv), np.ones(nv)))


def test_a_solve_that_carries_joints_across_their_friction_kink_converges_to_the_stationary_point():
    """Recorded where 60 Newton iterations were not enough (the twin then stopped with ConvergenceError)."""
    from friction_cases import FREE, M_A, U0, U_FREE, VS, B, C, H, S  # noqa: PLC0415

    from nhh_pin.closed_chain.friction import implicit_friction  # noqa: PLC0415

    c, b = H * C, H * B
    u, iterations = implicit_friction(M_A, S, U_FREE, U0, FREE, c, b, VS)
    assert iterations > 60  # the case still needs more than the former cap
    w = S @ u
    gradient = M_A @ (u - U_FREE) + S.T @ (c * np.tanh(w / VS) + b * w)  # stationarity of the sub-step's function
    assert np.abs(gradient).max() < 1e-9 * np.abs(M_A @ U_FREE).max()


def test_a_falling_slider_stops_on_its_end_stop_and_leaves_it_when_pushed_out():
    """Closed forms: free fall to the stop at -d (arrival at sqrt(2 d / g)), then at rest exactly on it under
    gravity or a push below m g; a push above m g lifts it off at (tau - m g) / m."""
    dyn, d = _slider(), 0.05
    integ = FrictionIntegrator(dyn, JointFriction.none(1), substeps=4, stops=([-d], [0.3]))
    traj = _run(integ, np.zeros(1), np.zeros(1), 200)
    qs, vs = np.array([q[0] for q, _ in traj]), np.array([v[0] for _, v in traj])
    arrival = math.sqrt(2 * d / G)
    k = int(np.argmax(qs == -d))
    assert (k + 1) * 1e-3 == pytest.approx(arrival, abs=2e-3)  # (first order in the sub-step)
    assert (qs[k:] == -d).all() and (vs[k:] == 0.0).all() and (qs >= -d).all()  # on the stop, at rest: inelastic
    held = _run(integ, np.array([-d]), np.zeros(1), 50, tau=(0.9 * MASS * G,))
    assert all(q[0] == -d and v[0] == 0.0 for q, v in held)
    lifted = _run(integ, np.array([-d]), np.zeros(1), 100, tau=(2 * MASS * G,))
    assert lifted[-1][1][0] == pytest.approx(G * 0.1, rel=1e-9)  # (2 m g - m g) / m for 0.1 s, off the stop at once
    up = _run(integ, np.zeros(1), np.zeros(1), 400, tau=(2 * MASS * G,))  # the upper stop, from below
    assert up[-1][0][0] == 0.3 and up[-1][1][0] == 0.0
    assert max(q[0] for q, _ in up) == 0.3


def test_end_stops_are_checked(device, twin_plant):
    _, dyn = twin_plant
    for stops in (([0.0] * 4,), ([0.0] * 3, [1.0] * 3), ([0.0] * 4, [0.0] * 4), ([math.nan] * 4, [1.0] * 4)):
        with pytest.raises(InputError, match="stops"):
            FrictionIntegrator(dyn, JointFriction.none(dyn.model.nv), stops=stops)



def test_without_friction_a_solve_near_a_singularity_converges_to_the_free_rates():
    """No friction: the sub-step's minimiser is ``u_free`` itself, however badly scaled the inertia metric.

    Recorded (``friction_cases.SINGULAR_*``): the full Newton step's round-off stayed above the step tolerance and
    the twin stopped with ConvergenceError after 200 iterations, where the chain was about not to assemble.
    """
    from friction_cases import FREE, SINGULAR_M_A, SINGULAR_S, SINGULAR_U0, SINGULAR_U_FREE, VS  # noqa: PLC0415

    from nhh_pin.closed_chain.friction import implicit_friction  # noqa: PLC0415

    zero = np.zeros(VS.size)
    u, iterations = implicit_friction(SINGULAR_M_A, SINGULAR_S, SINGULAR_U_FREE, SINGULAR_U0, FREE, zero, zero, VS)
    assert 0 < iterations < 10
    np.testing.assert_allclose(u, SINGULAR_U_FREE, rtol=0, atol=1e-8)
    # and the same with friction: stationary to the gradient's round-off
    c, b = np.full(VS.size, 1e-5), np.full(VS.size, 1e-7)
    u, iterations = implicit_friction(SINGULAR_M_A, SINGULAR_S, SINGULAR_U_FREE, SINGULAR_U0, FREE, c, b, VS)
    assert iterations > 0
    w = SINGULAR_S @ u
    gradient = SINGULAR_M_A @ (u - SINGULAR_U_FREE) + SINGULAR_S.T @ (c * np.tanh(w / VS) + b * w)
    assert np.abs(gradient).max() < 1e-9 * np.abs(SINGULAR_M_A @ SINGULAR_U_FREE).max()
