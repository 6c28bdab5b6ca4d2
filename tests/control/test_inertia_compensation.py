"""Inertia compensation (control/inertia_compensation.py): the torques against the model's inertia and virtual work,
the estimate's filter against its closed form, and on the twin the mass felt and a released handle."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import nhh_pin
from nhh_pin.analysis.transparency import (
    Compensation,
    configuration_at,
    felt_mass,
    free_space_pass,
    pass_distance,
    standard_passes,
)
from nhh_pin.control import (
    ConstantWrench,
    FrictionCompensation,
    HandleState,
    InertiaCompensation,
    PassiveEnvironment,
    VirtualWall,
    declared_impedance,
)
from nhh_pin.errors import InputError
from nhh_pin.hardware import DeployedLoop, Hand, SimulatedDevice, TwinErrors

KNEE = Path(__file__).resolve().parents[2] / "docs" / "synthesis_knee.toml"
DT = 1e-3


@pytest.fixture(scope="module")
def knee():
    return nhh_pin.Device(nhh_pin.Design.load(KNEE))


def test_a_steady_acceleration_is_paid_through_the_models_inertia(knee):
    """Motor rates growing at a constant a (4,): once the estimate has settled, the motor torques the wrench asks
    (J_h^T F) are fraction M_a a, the wrench in handle coordinates is fraction Lambda (Jt a) (the apparent inertia,
    a second composition), and its power on the twist is fraction (M_a a) . qa_dot (virtual work)."""
    rng = np.random.default_rng(3)
    for fraction in (0.5, 0.8):
        for _ in range(4):
            q = knee.ik(*knee.random_pose(rng))
            a = rng.normal(scale=0.5, size=4) * np.array([1.0, 1.0, 1.0, 0.05])
            ic = InertiaCompensation(knee, fraction=fraction, fade_speed=1e9, fade_rate=1e9, max_force=1e9,
                                     max_moment=1e9)
            for k in range(400):   # 0.4 s: 50 time constants of the 20 Hz low-pass
                qa_dot = a * (k * DT)
                F = ic.compensation(k * DT, q, qa_dot)
            np.testing.assert_allclose(ic.acceleration, a, rtol=1e-9, atol=1e-12)
            terms = knee.terms(q, gravity=False)
            M_a = knee.dynamics.actuated_inertia(q)
            np.testing.assert_allclose(terms.J_h.T @ F, fraction * M_a @ a, rtol=1e-7, atol=1e-10)
            R = terms.placement.rotation
            f_handle = np.r_[R.T @ F[:3], F[3:] @ R[:, 2]]
            np.testing.assert_allclose(f_handle, fraction * knee.apparent_inertia(q) @ (terms.Jt @ a), rtol=1e-7,
                                       atol=1e-10)
            np.testing.assert_allclose(np.cross(R[:, 2], F[3:]), 0.0, atol=1e-12)   # no moment across the shaft
            assert F @ (terms.J_h @ qa_dot) == pytest.approx(fraction * (M_a @ a) @ qa_dot, rel=1e-7)


def test_the_estimate_is_a_first_order_low_pass_of_the_rates_difference(knee):
    """A step of acceleration: the estimate after n cycles is a (1 - (1 - g)^(n-1)), g = 1 - exp(-2 pi fc T) (closed
    form); a constant rate gives nothing; a gap in the time stamps, or a stamp going back, restarts it at zero."""
    q = knee.ik(0.2, 0.3, 0.1, 0.26)
    ic = InertiaCompensation(knee, cutoff=10.0)
    a = np.array([0.0, 0.0, 0.0, 0.2])
    gain = 1.0 - math.exp(-2 * math.pi * 10.0 * DT)
    for k in range(30):
        ic.compensation(k * DT, q, a * k * DT)
        expected = 0.0 if k == 0 else 1.0 - (1.0 - gain) ** k   # the first call only starts the estimate
        assert ic.acceleration[3] == pytest.approx(0.2 * expected, rel=1e-9, abs=1e-15), k
    steady = InertiaCompensation(knee)
    for k in range(50):
        F = steady.compensation(k * DT, q, np.full(4, 0.05))
    np.testing.assert_array_equal(F, 0.0)
    twin = InertiaCompensation(knee, cutoff=10.0)   # the same history without the repeated call
    for k in range(31):
        twin.compensation(k * DT, q, a * k * DT)
    F = ic.compensation(30 * DT, q, a * 30 * DT)
    assert np.any(F != 0.0)
    before = ic.acceleration
    np.testing.assert_array_equal(ic.compensation(30 * DT, q, a * 40 * DT), F)   # the same cycle again: the same
    np.testing.assert_array_equal(ic.acceleration, before)
    ic.compensation(31 * DT, q, a * 31 * DT)
    twin.compensation(31 * DT, q, a * 31 * DT)
    np.testing.assert_array_equal(ic.acceleration, twin.acceleration)   # the repeat's rates were not kept
    prev = ic.acceleration[3]
    ic.compensation(31 * DT + 4e-3, q, a * 35 * DT)                      # cycles missed: 4 ms, spanned
    g4 = 1.0 - math.exp(-2 * math.pi * 10.0 * 4e-3)
    assert ic.acceleration[3] == pytest.approx(prev + g4 * (0.2 - prev), rel=1e-9)
    np.testing.assert_array_equal(ic.compensation(31 * DT + 10e-3, q, a * 36 * DT), 0.0)   # 6 ms: restarted
    assert not np.any(ic.acceleration)
    ic.compensation(31 * DT + 11e-3, q, a * 37 * DT)
    assert np.any(ic.acceleration)                                                         # 1 ms: it runs again
    np.testing.assert_array_equal(ic.compensation(0.0, q, a * 38 * DT), 0.0)              # back in time
    short = InertiaCompensation(knee, max_gap=1.5e-3)
    short.compensation(0.0, q, np.zeros(4))
    short.compensation(1e-3, q, a * 1e-3)
    assert short.acceleration[3] == pytest.approx(0.2 * (1.0 - math.exp(-2 * math.pi * 20.0 * 1e-3)), rel=1e-9)
    short.compensation(3e-3, q, a * 3e-3)
    assert not np.any(short.acceleration)
    tiny = InertiaCompensation(knee)
    tiny.compensation(1.0, q, np.zeros(4))
    tiny.compensation(float(np.nextafter(1.0, 2.0)), q, np.full(4, 1e300))   # a step of one ulp: overflow
    assert np.all(np.isfinite(tiny.acceleration))
    ic.reset()
    np.testing.assert_array_equal(ic.compensation(1.0, q, np.full(4, 9.0)), 0.0)


def test_the_compensation_is_bounded_fades_and_wraps(knee):
    """max_force / max_moment scale the whole wrench down together; the speed fade as the friction compensation's;
    a wrapped environment's wrench is added and its declared impedance seen through; fraction 0 renders nothing."""
    q = knee.ik(0.1, 0.25, 0.0, 0.27)
    Jt = knee.terms(q, gravity=False).Jt

    def settled(ic, rendered_rate, rendered_acc):
        rate, acc = np.linalg.solve(Jt, rendered_rate), np.linalg.solve(Jt, rendered_acc)
        for k in range(300):
            F = ic.compensation(k * DT, q, rate + acc * (k * DT - 0.299))
        return F

    big = np.array([20.0, 0.0, 10.0, 50.0])   # handle-frame accelerations [m/s^2 x 3, rad/s^2]
    free = settled(InertiaCompensation(knee, max_force=1e9, max_moment=1e9), np.zeros(4), big)
    capped = settled(InertiaCompensation(knee, max_force=0.5, max_moment=1e9), np.zeros(4), big)
    assert np.linalg.norm(free[:3]) > 0.5
    np.testing.assert_allclose(capped, free * 0.5 / np.linalg.norm(free[:3]), rtol=1e-6)
    moment = settled(InertiaCompensation(knee, max_force=1e9, max_moment=1e-3), np.zeros(4), big)
    assert np.linalg.norm(moment[3:]) == pytest.approx(1e-3, rel=1e-6)
    np.testing.assert_allclose(moment, free * 1e-3 / np.linalg.norm(free[3:]), rtol=1e-6)
    acc = np.array([1.0, 0.0, 0.0, 0.0])
    ref = settled(InertiaCompensation(knee, fade_speed=1e9, fade_rate=1e9), np.array([0.3, 0, 0, 0]), acc)
    half = settled(InertiaCompensation(knee, fade_speed=0.2, fade_rate=1e9), np.array([0.3, 0, 0, 0]), acc)
    np.testing.assert_allclose(half, 0.5 * ref, rtol=1e-6, atol=1e-12)
    none = settled(InertiaCompensation(knee, fade_speed=0.2, fade_rate=1e9), np.array([0.41, 0, 0, 0]), acc)
    np.testing.assert_array_equal(none, 0.0)
    np.testing.assert_array_equal(settled(InertiaCompensation(knee, fraction=0.0), np.zeros(4), big), 0.0)
    push = ConstantWrench(np.array([0.3, -0.2, 0.1, 0.0, 0.0, 0.01]))
    wrapped = InertiaCompensation(knee, push)
    P = knee.pose(q).placement
    hs = HandleState(0.0, q, knee.actuated(q), np.zeros(4), P.translation, P.rotation, np.zeros(3), np.zeros(3))
    np.testing.assert_allclose(wrapped.wrench(hs), push.wrench(hs))
    assert declared_impedance(wrapped).stiffness is None
    assert "0.5 of the model" in repr(wrapped)
    wall = VirtualWall(point=[0, 0, 0], normal=[1, 0, 0], stiffness=300.0)
    detent = type("Detent", (), {"rotational_stiffness": 2.0, "wrench": lambda self, s: np.zeros(6)})()
    deep = wall
    for _ in range(5):   # deeper than declared_impedance looks
        deep = PassiveEnvironment(deep, DT)
    draw = TwinErrors().draw(knee, seed=0)
    for env in (wall, FrictionCompensation(knee, draw, wall), detent, deep):   # a wall, inside, about the shaft, deep
        with pytest.raises(InputError, match="declares a stiffness"):
            InertiaCompensation(knee, env)
    inner = FrictionCompensation(knee, draw)
    later = InertiaCompensation(knee, inner)
    later.wrench(hs)
    inner.environment = wall                      # a wall put in after the construction: refused at the next call
    with pytest.raises(InputError, match="declares a stiffness"):
        later.wrench(hs)
    later.environment = None
    later.wrench(hs)


def test_bad_input_is_a_typed_error(knee):
    for kwargs, match in (({"fraction": 1.0}, "fraction"), ({"fraction": 0.81}, "fraction"),
                          ({"fraction": -0.1}, "fraction"), ({"max_gap": 0.0}, "max_gap"),
                          ({"fraction": True}, "fraction"), ({"cutoff": 0.0}, "cutoff"),
                          ({"max_force": -1.0}, "max_force"), ({"max_moment": float("nan")}, "max_moment"),
                          ({"fade_speed": 0.0}, "fade_speed"), ({"environment": object()}, "environment")):
        with pytest.raises(InputError, match=match):
            InertiaCompensation(knee, **kwargs)
    with pytest.raises(InputError, match="device"):
        InertiaCompensation(object())
    ic = InertiaCompensation(knee)
    q = knee.ik(0.1, 0.25, 0.0, 0.27)
    for args, match in (((float("nan"), q, np.zeros(4)), "t"), ((0.0, q[:5], np.zeros(4)), "q"),
                        ((0.0, q, np.array([0, 0, np.inf, 0])), "qa_dot")):
        with pytest.raises(InputError, match=match):
            ic.compensation(*args)
    with pytest.raises(InputError, match="inertia compensation needs the loop"):
        Compensation("x", inertia=0.5)
    for bad in (0.9, float("nan"), True, "0.5"):
        with pytest.raises(InputError, match="inertia expected"):
            Compensation("x", knee, inertia=bad)


def test_on_the_exact_twin_the_hand_feels_less_mass(knee):
    """The plant is the model (no friction): with half the inertia paid, the mass fitted to the hand's force over
    a pass is 0.5-0.7 of the model's felt mass (0.5 at low frequencies; the estimate's lag pays less of the 50 ms
    ramps), where without it the fit is the felt mass; the force at constant speed stays small (the estimate's
    noise) and the loop normal throughout."""
    passes = standard_passes(knee)
    q_c = knee.ik(0.0, 0.2, 0.0, knee.design.workspace.mid_stroke)
    for name in ("lateral y", "axial"):
        m = felt_mass(knee, q_c, passes[name].tangent(0.04))
        r = free_space_pass(knee, passes[name], 0.1, Compensation("half", knee, inertia=0.5), errors=None)
        assert 0.5 * m < r.apparent_mass < 0.7 * m, (name, r.apparent_mass, m)
        assert r.rms_force < 0.08, name
        assert set(r.status) == {"normal"}, name
    slow = free_space_pass(knee, passes["axial"], 0.1, Compensation("half", knee, inertia=0.5), errors=None, dt=2e-3)
    m = felt_mass(knee, q_c, passes["axial"].tangent(0.04))
    assert 0.5 * m < slow.apparent_mass < 0.8 * m   # a 500 Hz loop: the estimate spans its 2 ms steps


@pytest.mark.parametrize("seed", [0, 4])
def test_a_released_handle_stops_with_the_inertia_paid(knee, seed):
    """On the realistic twin, 0.8 of its friction paid and the most of the model's inertia accepted (0.8): the hand
    drags the handle at 0.2 m/s and lets go while it moves; the handle stops within 50 mm, the loop normal
    throughout; the compensation acted (its estimate saw the drag's acceleration). Seed 4: the twin whose inertia
    the model overestimates most (1 / lambda_max 0.91, its torque constants up to 1.046: the small-gain margin
    of the module docstring at its thinnest)."""
    fraction = 0.8
    draw = TwinErrors().draw(knee, seed=seed)
    for name in ("lateral x", "axial"):
        path = standard_passes(knee)[name]
        q0 = configuration_at(knee, path.start)

        def target(t, path=path):
            return path.point(float(pass_distance(np.array([t - 0.4]), 0.2, 0.05, 1.0)[0]))
        sim = SimulatedDevice(knee, q0, errors=TwinErrors(), seed=seed,
                              hand=Hand(target, stiffness=3000.0, damping=40.0, tremor=0.0, release_time=0.6))
        env = InertiaCompensation(knee, FrictionCompensation(knee, draw), fraction)
        loop = nhh_pin.HapticLoop(knee, env, nhh_pin.control.SafetySettings(ramp_time=0.2))
        deployed = DeployedLoop(loop, sim.encoders, sim.drive)
        loop.start(knee.fk(sim.encoders.to_joint(sim.read().counts), q_guess=sim.q))
        P, seen = [], 0.0
        for _ in range(1600):
            deployed.cycle(sim)
            P.append(sim.handle_position())
            seen = max(seen, float(np.abs(knee.terms(sim.q, gravity=False).Jt[:3] @ env.acceleration).max()))
        P = np.array(P)
        v = np.linalg.norm(np.diff(P, axis=0), axis=1) / DT
        assert v[598] > 0.15, name                        # moving when released
        assert v[-100:].max() < 1e-3, name                # stopped
        assert np.linalg.norm(P[-1] - P[600]) < 0.05, name
        assert set(loop.cycles) == {"normal"}, (name, loop.cycles)
        assert seen > 1.0, name   # [m/s^2]: the drag's 0.2 m/s in 50 ms, seen through the 20 Hz low-pass
