"""Transparency in free space: the friction compensation against virtual work, the passes against physics."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import nhh_pin
from nhh_pin.analysis.transparency import (
    Compensation,
    PassPath,
    configuration_at,
    felt_mass,
    free_space_pass,
    pass_distance,
    pass_path,
    standard_passes,
)
from nhh_pin.closed_chain import ChainState
from nhh_pin.control import (
    FrictionCompensation,
    HandleState,
    InertiaCompensation,
    StiffnessCap,
    VirtualWall,
    declared_impedance,
    friction_compensation,
    inertia_compensation,
    joint_friction_efforts,
)
from nhh_pin.errors import InputError, NhhError, SingularConfigurationError
from nhh_pin.hardware import TwinErrors
from nhh_pin.model.handle import HandleTerms

KNEE = Path(__file__).resolve().parents[2] / "docs" / "synthesis_knee.toml"


@pytest.fixture(scope="module")
def knee():
    return nhh_pin.Device(nhh_pin.Design.load(KNEE))


def test_the_compensation_pays_the_joint_friction(knee):
    """Two formulations: the motor torques the wrench asks (J_h^T F) are fraction S^T tau_f, and its power on the
    handle's twist is fraction tau_f . v (virtual work); tau_f against its closed form; the default smoothing by
    joint type; a wrapped environment's wrench added and its declared impedance seen through."""
    draw = TwinErrors().draw(knee, seed=3)
    rng = np.random.default_rng(5)
    state = ChainState(knee.chain)
    for fraction in (1.0, 0.8):
        fc = FrictionCompensation(knee, draw, fraction=fraction, fade_speed=1e9, fade_rate=1e9)   # no fade here
        for _ in range(5):
            q = knee.ik(*knee.random_pose(rng))
            qa_dot = rng.normal(scale=0.3, size=4)
            F = fc.compensation(q, qa_dot)
            S = state.update(q).velocity_map
            v = S @ qa_dot
            tau_f = draw.coulomb * np.tanh(v / fc.smoothing) + draw.viscous * v
            np.testing.assert_allclose(joint_friction_efforts(v, draw.coulomb, draw.viscous, fc.smoothing), tau_f)
            J_h = knee.terms(q, gravity=False).J_h
            np.testing.assert_allclose(J_h.T @ F, fraction * S.T @ tau_f, rtol=1e-9, atol=1e-12)
            assert F @ (J_h @ qa_dot) == pytest.approx(fraction * tau_f @ v, rel=1e-9)
    names = list(knee.model.names)[1:]
    assert fc.smoothing[names.index("translation")] == 5e-3 and fc.smoothing[names.index("leg1_theta")] == 0.05
    wall = VirtualWall(point=[0, 0, 0], normal=[1, 0, 0], stiffness=300.0)
    wrapped = FrictionCompensation(knee, draw, wall)
    q = knee.ik(0.3, 0.2, 0.0, 0.27)
    P = knee.pose(q).placement
    hs = HandleState(0.0, q, knee.actuated(q), np.full(4, 0.1), P.translation, P.rotation, np.zeros(3), np.zeros(3))
    np.testing.assert_allclose(wrapped.wrench(hs), wall.wrench(hs) + wrapped.compensation(q, np.full(4, 0.1)))
    assert declared_impedance(wrapped).stiffness == 300.0
    left = fc.remaining()
    np.testing.assert_allclose(left.viscous, (1 - 0.8) * draw.viscous)
    over = FrictionCompensation(knee, type("F", (), {"coulomb": draw.coulomb, "viscous": 2 * draw.viscous})(),
                                fraction=0.8).remaining(draw)
    np.testing.assert_allclose(over.viscous, -0.6 * draw.viscous)          # signed: the joints it makes active
    with pytest.raises(InputError, match="viscous"):
        StiffnessCap(knee, over, 1000.0)
    np.testing.assert_allclose(FrictionCompensation(knee, draw, fraction=1.0).remaining(draw).coulomb, 0.0, atol=1e-15)
    more = FrictionCompensation(knee, draw, fraction=0.5).remaining(type("F", (), {"coulomb": 2 * draw.coulomb,
                                                                                   "viscous": 2 * draw.viscous})())
    np.testing.assert_allclose(more.viscous, 1.5 * draw.viscous)


def test_the_compensation_fades_with_the_handle_speed(knee):
    """Full up to fade_speed, none from twice it, linear between; likewise with the rate about the shaft."""
    draw = TwinErrors().draw(knee, seed=1)
    fc = FrictionCompensation(knee, draw, fraction=1.0, fade_speed=0.2, fade_rate=1.0)
    ref = FrictionCompensation(knee, draw, fraction=1.0, fade_speed=1e9, fade_rate=1e9)
    q = knee.ik(0.4, 0.25, 0.1, 0.26)
    Jt = knee.terms(q, gravity=False).Jt
    for rendered, expected in (((0.1, 0, 0, 0), 1.0), ((0.3, 0, 0, 0), 0.5), ((0, 0.4, 0, 0), 0.0),
                               ((0, 0, 0.25, 0), 0.75), ((0, 0, 0, 1.5), 0.5), ((0, 0, 0.3, 1.5), 0.25)):
        qa_dot = np.linalg.solve(Jt, np.array(rendered, dtype=float))
        np.testing.assert_allclose(fc.compensation(q, qa_dot), expected * ref.compensation(q, qa_dot), atol=1e-12)


def test_a_released_handle_stops(knee):
    """On the realistic twin the hand drags the handle at 0.2 m/s and lets go while it moves: with 0.8 of the
    twin's own friction paid the handle stops within 50 mm, the loop normal throughout (a model that pays more than
    the device loses would not: module docstring)."""
    from nhh_pin.hardware import DeployedLoop, Hand, SimulatedDevice
    draw = TwinErrors().draw(knee, seed=0)
    for name in ("lateral x", "axial"):
        path = standard_passes(knee)[name]
        q0 = configuration_at(knee, path.start)

        def target(t, path=path):
            return path.point(float(pass_distance(np.array([t - 0.4]), 0.2, 0.05, 1.0)[0]))
        sim = SimulatedDevice(knee, q0, errors=TwinErrors(), seed=0,
                              hand=Hand(target, stiffness=3000.0, damping=40.0, tremor=0.0, release_time=0.6))
        loop = nhh_pin.HapticLoop(knee, FrictionCompensation(knee, draw), nhh_pin.control.SafetySettings(ramp_time=0.2))
        deployed = DeployedLoop(loop, sim.encoders, sim.drive)
        loop.start(knee.fk(sim.encoders.to_joint(sim.read().counts), q_guess=sim.q))
        P = []
        for _ in range(1600):
            deployed.cycle(sim)
            P.append(sim.handle_position())
        P = np.array(P)
        v = np.linalg.norm(np.diff(P, axis=0), axis=1) / 1e-3
        assert v[598] > 0.15, name                        # moving when released
        assert v[-100:].max() < 1e-3, name                # stopped
        assert np.linalg.norm(P[-1] - P[600]) < 0.05, name
        assert set(loop.cycles) == {"normal"}, (name, loop.cycles)


def test_the_compensation_refuses_bad_input(knee, monkeypatch):
    draw = TwinErrors().draw(knee, seed=0)
    for kwargs, match in (({"friction": object()}, "coulomb"), ({"fraction": 1.5}, "fraction"),
                          ({"fraction": True}, "fraction"), ({"smoothing": 0.0}, "smoothing"),
                          ({"smoothing": [0.1, 0.2]}, "smoothing"), ({"environment": 3}, "environment")):
        with pytest.raises(InputError, match=match):
            FrictionCompensation(**{"device": knee, "friction": draw, **kwargs})
    fc = FrictionCompensation(knee, draw)
    q = knee.ik(0.3, 0.2, 0.0, 0.27)
    for qa_dot in (np.full(4, np.nan), np.ones(3), [1, 2, 3, np.inf]):
        with pytest.raises(InputError, match="qa_dot"):
            fc.compensation(q, qa_dot)
    with pytest.raises(InputError, match="fade_speed"):
        FrictionCompensation(knee, draw, fade_speed=0.0)

    class Bad:
        coulomb = np.full(knee.model.nv, -1.0)
        viscous = draw.viscous
    with pytest.raises(InputError, match="coulomb"):
        FrictionCompensation(knee, Bad())
    fc = FrictionCompensation(knee, draw)
    q = knee.ik(0.3, 0.2, 0.0, 0.27)
    for module, comp, call in ((friction_compensation, fc, lambda c: c.compensation(q, np.ones(4))),
                               (inertia_compensation, InertiaCompensation(knee),
                                lambda c: [c.compensation(t, q, np.full(4, t)) for t in (0.0, 1e-3)])):
        real = module.handle_terms

        def singular(*args, real=real, **kwargs):
            t = real(*args, **kwargs)
            return HandleTerms(t.J_h, np.zeros((4, 4)), t.tau_g, t.placement, t.singularity_index)
        call(comp)   # fine before the fault
        monkeypatch.setattr(module, "handle_terms", singular)
        with pytest.raises(SingularConfigurationError, match="singular"):
            call(comp)


def test_the_paths_and_thepass_distance(knee):
    """An arc keeps its distance from the remote centre and moves along its tangent; a line along its axis; the
    speed profile is continuous, at the speed between the ramps and covers length + speed * ramp."""
    c = knee.pose(knee.ik(0.0, 0.2, 0.0, 0.27)).placement.translation
    arc = pass_path("arc", c, [1.0, 0.0, 0.0], 0.08)
    for s in np.linspace(0, 0.1, 11):
        assert np.linalg.norm(arc.point(s)) == pytest.approx(np.linalg.norm(c), rel=1e-12)
        h = 1e-6
        np.testing.assert_allclose((arc.point(s + h) - arc.point(s - h)) / (2 * h), arc.tangent(s), atol=1e-6)
    np.testing.assert_allclose(arc.point(0.04), c, atol=1e-12)
    line = pass_path("line", c, [0.0, 0.0, 2.0], 0.08)
    np.testing.assert_allclose(line.point(0.04), c, atol=1e-12)
    np.testing.assert_allclose(line.tangent(0.0), [0, 0, 1])
    t = np.arange(-0.1, 1.0, 1e-4)
    s = pass_distance(t, 0.2, 0.05, 0.4)
    v = np.gradient(s, t)
    assert np.max(np.abs(np.diff(s))) < 0.2 * 1e-4 * 1.0001
    np.testing.assert_allclose(v[(t > 0.06) & (t < 0.44)], 0.2, rtol=1e-6)
    assert s[-1] == pytest.approx(0.4 * 0.2 + 0.2 * 0.05, rel=1e-12)
    for kind, d in (("circle", [1, 0, 0]), ("line", [0, 0, 0]), ("arc", c)):
        with pytest.raises(InputError):
            pass_path(kind, c, d, 0.08)
    assert isinstance(standard_passes(knee)["axial"], PassPath)


def test_a_pass_on_the_exact_twin_is_newton(knee):
    """On the exact twin (no friction, the plant is the model) with the CAD gravity compensation, the hand feels
    (almost) nothing at constant speed, and the mass fitted to its force is the model's felt mass (the apparent
    inertia with the self-rotation free); with the motors off, at rest its force balances the gravity (J_h^T f =
    the actuated gravity efforts)."""
    passes = standard_passes(knee)
    q_c = knee.ik(0.0, 0.2, 0.0, knee.design.workspace.mid_stroke)
    for name in ("lateral y", "axial"):
        r = free_space_pass(knee, passes[name], 0.2, Compensation("CAD", knee), errors=None)
        assert r.rms_force < 0.05, name
        assert r.apparent_mass == pytest.approx(felt_mass(knee, q_c, passes[name].tangent(0.05)), rel=0.1), name
    paper = nhh_pin.Device()
    path = standard_passes(paper)["lateral x"]
    r = free_space_pass(paper, path, 0.1, Compensation("off"), errors=None, settle=0.4)
    rest = (r.t > -0.1) & (r.t < 0)
    f = r.hand_force[rest].mean(axis=0)
    q0 = configuration_at(paper, path.start, 0.0)   # held there: the hand stretches by |f| / 3000 N/m
    J = paper.terms(q0, gravity=False).J_h[:3]
    tau_g = paper.gravity_motor_torques(q0) * paper.transmission.ratios
    assert np.linalg.norm(f) > 0.5
    np.testing.assert_allclose(J.T @ f, tau_g, atol=0.03 * np.abs(tau_g).max())


def test_friction_compensation_on_the_realistic_twin(knee):
    """The force opposing the motion scales with the part of the friction left: paying 0.8 of the twin's own
    friction leaves 0.2 of what the gravity compensation alone leaves (within 30 %), paying all of it leaves < 0.05 N
    at 0.1 m/s; the loop stays normal throughout."""
    draw = TwinErrors().draw(knee, seed=0)
    path = standard_passes(knee)["lateral y"]
    plain = free_space_pass(knee, path, 0.1, Compensation("CAD", knee))
    part = free_space_pass(knee, path, 0.1, Compensation("0.8", knee, friction=draw, fraction=0.8))
    full = free_space_pass(knee, path, 0.1, Compensation("1.0", knee, friction=draw, fraction=1.0))
    assert plain.resistance > 0.5
    assert part.resistance == pytest.approx(0.2 * plain.resistance, rel=0.3)
    assert abs(full.resistance) < 0.05 and full.rms_force < 0.2
    for r in (plain, part, full):
        assert set(r.status) == {"normal"}
    with pytest.raises(InputError, match="friction model needs the loop"):
        Compensation("x", friction=draw)
    with pytest.raises(InputError, match="speed"):
        free_space_pass(knee, path, 0.0, Compensation("off"))
    with pytest.raises(InputError, match="too short"):
        free_space_pass(knee, path, 0.3, Compensation("off"), length=0.02)
    far = PassPath("line", np.array([0.0, 0.0, 0.9]), np.array([0.0, 0.0, 1.0]))
    with pytest.raises(NhhError):
        free_space_pass(knee, far, 0.1, Compensation("off"))
    assert math.isfinite(plain.apparent_mass)
