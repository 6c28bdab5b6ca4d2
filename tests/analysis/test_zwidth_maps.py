"""Z-width maps over the task workspace and the stiffness cap they give the safety layer (analysis/zwidth/maps.py,
control/stiffness.py): against the 1-DoF reduction, the general passivity condition, a brute-force lookup, and the
1-DoF simulation with friction and quantisation at poses off the grid."""

import math
from pathlib import Path

import numpy as np
import pytest

import nhh_pin
from nhh_pin.analysis.zwidth.boundaries import excitations, large_amplitude
from nhh_pin.analysis.zwidth.maps import MapGrid, zwidth_map
from nhh_pin.analysis.zwidth.one_dof import Grip, SampledWall, contact_energy, contact_growth, port_energy
from nhh_pin.analysis.zwidth.reduction import DIRECTIONS, reduce_along, reduce_to_direction
from nhh_pin.analysis.zwidth.theory import coulomb_masked_rate, sampled_passivity_limit, z_domain_stiffness_limit
from nhh_pin.control import (
    HapticLoop,
    PassiveEnvironment,
    SafetySettings,
    Spring,
    StiffnessCap,
    TorsionWall,
    VirtualWall,
    ViscousField,
    declared_impedance,
)
from nhh_pin.control.stiffness import least_friction
from nhh_pin.errors import InputError, SingularConfigurationError
from nhh_pin.hardware import TwinErrors
from nhh_pin.model.compiled_terms import CompiledTerms


@pytest.fixture(scope="module")
def dev():
    return nhh_pin.load()


@pytest.fixture(scope="module")
def zmap(dev):
    return zwidth_map(dev, MapGrid.over(dev, 12, 4, 3, 3))


def test_the_map_is_the_reduction_at_each_pose(dev, zmap):
    draw = TwinErrors().draw(dev, seed=3)
    rng = np.random.default_rng(0)
    for flat in rng.choice(int(np.prod(zmap.grid.shape)), 5, replace=False):
        idx = np.unravel_index(flat, zmap.grid.shape)
        psi, theta, phi, T = zmap.grid.poses()[flat]
        assert (zmap.grid.psi[idx[3]], zmap.grid.theta[idx[2]], zmap.grid.phi[idx[0]], zmap.grid.T[idx[1]]) == (
            psi, theta, phi, T)
        q = dev.ik(psi, theta, phi, T)
        for name in DIRECTIONS:
            one = reduce_to_direction(dev, q, name, draw)
            got = zmap.one_dof(draw, name, idx)
            assert (got.mass, got.viscous, got.coulomb, got.resolution) == pytest.approx(
                (one.mass, one.viscous, one.coulomb, one.resolution), rel=1e-9)


def test_the_caps_meet_the_general_passivity_condition(dev, zmap):
    """The closed form 2 b / (T (2 d + 1)) against Colgate & Schenkel's condition evaluated on the frequencies, and
    the damped wall's caps point by point; linear in the rate. The friction that counts (the hand free to move the
    other directions) is at most the friction of a motion along the direction alone."""
    draw = TwinErrors().draw(dev, seed=1)
    b = zmap.least_viscous(draw)
    assert np.all(b <= zmap.viscous(draw) * (1 + 1e-12)) and np.all(b > 0)
    for rate, delay in ((1000.0, 1), (2000.0, 0), (4000.0, 2)):
        caps = zmap.passivity_caps(draw, rate, delay)
        for idx in ((0, 0, 0, 0), (2, 1, 3, 7), (1, 2, 1, 4)):
            for i in range(4):
                assert caps[(i, *idx)] == pytest.approx(sampled_passivity_limit(b[(i, *idx)], 1 / rate, 0.0, delay),
                                                        rel=1e-6)
    damped = zmap.passivity_caps(draw, 1000.0, 1, damping=0.1)   # through the loop's velocity filter
    backward = zmap.passivity_caps(draw, 1000.0, 1, damping=0.1, velocity_cutoff=None)
    for idx in ((0, 0, 0, 0), (2, 1, 3, 7)):
        assert damped[(0, *idx)] == pytest.approx(sampled_passivity_limit(b[(0, *idx)], 1e-3, 0.1, 1, 2001,
                                                                          SafetySettings().velocity_cutoff), rel=1e-12)
        assert backward[(0, *idx)] == pytest.approx(sampled_passivity_limit(b[(0, *idx)], 1e-3, 0.1, 1, 2001),
                                                    rel=1e-12)
        # the filter changes a damped wall's limit (its lag; and above its cutoff it passes less of the damping,
        # so that a B above the friction, never passive through the backward difference, can be at low K)
        assert abs(damped[(0, *idx)] - backward[(0, *idx)]) > 0.05 * max(damped[(0, *idx)], backward[(0, *idx)])
    np.testing.assert_allclose(zmap.passivity_caps(draw, 2000.0), 2 * zmap.passivity_caps(draw, 1000.0))
    with pytest.raises(InputError, match="rate_hz"):
        zmap.passivity_caps(draw, 0.0)
    with pytest.raises(InputError, match="friction"):
        zmap.passivity_caps(object(), 1000.0)


@pytest.mark.heavy
def test_a_held_contact_is_stable_above_the_passivity_cap(dev, zmap):
    """The z-domain stability of the linear 1-DoF contact (the other directions held still): with no hand at the
    passivity condition of that motion (B = 0: the same condition), so at or above the cap (which lets the hand move
    the others); with a grip above it."""
    draw = TwinErrors().draw(dev, seed=0)
    caps = zmap.passivity_caps(draw, 1000.0)[DIRECTIONS["lateral"]]
    held = 2 * zmap.viscous(draw)[DIRECTIONS["lateral"]] / (1e-3 * 3)
    grips = Grip.range()
    none = zmap.stability_limits(draw, 1000.0, grips["none"], "lateral")
    light = zmap.stability_limits(draw, 1000.0, grips["light"], "lateral")
    np.testing.assert_allclose(none, held, rtol=5e-3)
    assert np.all(none >= caps * (1 - 1e-4))   # passive for every hand: stable with none
    assert np.all(light > caps)
    idx = (1, 1, 2, 5)
    one = zmap.one_dof(draw, "lateral", idx).linear
    assert light[idx] == pytest.approx(z_domain_stiffness_limit(one, grips["light"], SampledWall(0.0, 0.0, 1000.0, 1)),
                                       rel=1e-3)


def test_the_dask_map_is_the_serial_one(dev):
    from nhh_pin.analysis.multiobjective import DaskCluster

    grid = MapGrid.over(dev, 3, 2, 2, 1)
    serial = zwidth_map(dev, grid)
    with DaskCluster(1, processes=False) as client:
        parallel = zwidth_map(dev, grid, client)
    np.testing.assert_allclose(parallel.mass, serial.mass, rtol=1e-12)
    np.testing.assert_allclose(parallel.joint_rates, serial.joint_rates, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(parallel.resolution, serial.resolution)


def test_the_cap_at_the_pose_is_the_maps_formula(dev, zmap):
    """StiffnessCap (the tree's velocity map from a ChainState, the compiled terms' Jt) against the map (Device.terms,
    Device.velocity_map): the cap of a wall along the handle's x axis is the lateral passivity cap, any normal's is
    the smallest eigenvalue's, the torsion's the torsion's; the smallest friction over 5000 random directions is no
    lower than the eigenvalue's and comes within 2 % of it."""
    draw = TwinErrors().draw(dev, seed=4)
    cap = StiffnessCap(dev, draw, 1000.0)
    axes, anywhere = zmap.passivity_caps(draw, 1000.0), zmap.translation_caps(draw, 1000.0)
    ct = CompiledTerms(dev.chain, dev.handle_frame, nhh_pin.control.SafetySettings().blend)
    rng = np.random.default_rng(3)
    for flat in rng.choice(int(np.prod(zmap.grid.shape)), 6, replace=False):
        idx = np.unravel_index(flat, zmap.grid.shape)
        q = dev.ik(*zmap.grid.poses()[flat])
        D = cap.damping(q, ct.terms(q, gravity=False).Jt)
        R = dev.pose(q).placement.rotation
        k_any, k_tor = cap.caps(D)
        assert k_any == pytest.approx(anywhere[idx], rel=1e-9)
        assert k_tor == pytest.approx(axes[(3, *idx)], rel=1e-9)
        assert cap.caps(D, R, R[:, 0])[0] == pytest.approx(axes[(0, *idx)], rel=1e-9)
        assert cap.caps(D, R, R[:, 2])[0] == pytest.approx(axes[(2, *idx)], rel=1e-9)
        np.testing.assert_allclose(cap.damping(q), D, rtol=1e-9, atol=1e-12)
        # the least friction of a wall along u is the least any motion v with u . v = 1 dissipates: the closed-form
        # minimiser attains it, random motions with the same rate along u dissipate more, and the least over 5000
        # random normals comes within 2 % of the no-normal value from above
        u = rng.normal(size=(5000, 3))
        u /= np.linalg.norm(u, axis=1)[:, None]
        b_u = np.array([least_friction(D, R, R @ x) for x in u[:200]])
        for x, b in zip(u[:20], b_u, strict=False):
            u4 = np.r_[x, 0.0]
            v_star = np.linalg.solve(D, u4)
            v_star /= u4 @ v_star
            assert v_star @ D @ v_star == pytest.approx(b, rel=1e-9)
            z = rng.normal(size=(50, 4))
            z -= np.outer(z @ u4, u4)
            assert np.all(np.einsum("ni,ij,nj->n", v_star + z, D, v_star + z) >= b * (1 - 1e-12))
            assert b <= x @ D[:3, :3] @ x * (1 + 1e-12)
        b_any = least_friction(D)
        b_all = np.array([1.0 / (x @ np.linalg.inv(D)[:3, :3] @ x) for x in u])
        assert b_all.min() >= b_any * (1 - 1e-12)
        assert b_all.min() <= b_any * 1.02
        assert b_u.min() >= b_any * (1 - 1e-12)


def test_the_factor_meets_the_general_passivity_condition(dev):
    """The factor s of a wall (K, B): the scaled wall (sK, sB) is on Colgate & Schenkel's boundary with the loop's
    velocity filter (20 001 frequencies against the cap's 512), a wall within it is left alone; a rotational spring
    on the torsion's."""
    draw = TwinErrors().draw(dev, seed=0)
    cap = StiffnessCap(dev, draw, 2000.0)
    q = dev.ik(0.3, 0.2, -0.4, 0.25)
    D, R = cap.damping(q), dev.pose(q).placement.rotation
    n = R @ np.array([0.6, 0.8, 0.0])
    b = least_friction(D, R, n)
    for K, B in ((5000.0, 0.0), (5000.0, 0.2), (800.0, 2.0), (300.0, 0.05)):
        wall = VirtualWall(point=[0, 0, 0], normal=n, stiffness=K, damping=B)
        s = cap.factor(declared_impedance(wall), D, R)
        limit = sampled_passivity_limit(b, 1 / 2000.0, s * B, 1, velocity_cutoff=cap.velocity_cutoff)
        if s < 1:
            assert s * K == pytest.approx(limit, rel=2e-3)
        else:
            assert K <= limit * (1 + 2e-3)
    spring = Spring(target_position=[0, 0, 0], stiffness=1.0, damping=0.0, rotational_stiffness=50.0,
                    rotational_damping=0.0)
    s = cap.factor(declared_impedance(spring), D, R)
    b_torsion = least_friction(D, torsion=True)
    assert b_torsion <= D[3, 3]
    assert s * 50.0 == pytest.approx(sampled_passivity_limit(b_torsion, 1 / 2000.0, 0.0, 1), rel=2e-3)
    assert declared_impedance(ViscousField()).stiffness is None
    assert cap.factor(declared_impedance(ViscousField()), D, R) == 1.0
    assert declared_impedance(PassiveEnvironment(VirtualWall(point=[0, 0, 0], normal=n), 1e-3)).stiffness == 2000.0
    for kwargs, match in (({"rate_hz": 0.0}, "rate_hz"), ({"delay": -1}, "delay"), ({"friction": object()}, "friction"),
                          ({"refresh_time": math.inf}, "refresh_time")):
        with pytest.raises(InputError, match=match):
            StiffnessCap(**{"device": dev, "friction": draw, "rate_hz": 1000.0, **kwargs})


def _without_and_with_cap(dev, env, q0, cap, compiled):
    """The loop's wanted wrench after 30 still cycles at ``q0``, without the cap and with it, every command within the
    motors' limits; and the capped loop."""
    wrenches = []
    for safety in (SafetySettings(ramp_time=1e-3), SafetySettings(ramp_time=1e-3, stiffness_cap=cap)):
        loop = HapticLoop(dev, env, safety=safety, compiled=compiled)
        loop.start(q0)
        qa = dev.actuated(q0)
        for k in range(30):
            tau = loop.step(qa, t=k * 1e-3)
            assert np.all(np.abs(tau) <= loop.limits + 1e-12)
        wrenches.append(loop.wanted.copy())
    return wrenches, loop


@pytest.mark.parametrize("compiled", [True, False])
def test_the_loop_renders_a_wall_beyond_the_cap_at_the_cap(dev, compiled):
    """A 3000 N/m wall 1 mm deep at the handle: with the cap the loop's wrench is the uncapped one times the factor
    (said once, counted every cycle); its damping matrix refreshed as the handle moves."""
    draw = TwinErrors().draw(dev, seed=0)
    q0 = dev.ik(0.2, 0.3, 0.1, 0.27)
    P = dev.pose(q0)
    n = -P.placement.rotation[:, 0]
    wall = VirtualWall(point=P.placement.translation + 0.001 * n, normal=n, stiffness=3000.0, damping=0.0)
    cap = StiffnessCap(dev, draw, 1000.0)
    s = cap.factor(declared_impedance(wall), cap.damping(q0), P.placement.rotation)
    assert 0 < s < 1
    wrenches, loop = _without_and_with_cap(dev, wall, q0, cap, compiled)
    assert loop.capped_cycles >= 25 and len(loop.notices) == 1 and loop.notices[0].kind == "stiffness_cap"
    assert loop.cap_refreshes >= 1
    refreshes = loop.cap_refreshes
    qa = dev.actuated(q0)
    for k in range(30, 60):       # the handle still: refreshed every refresh_time (20 ms) only
        loop.step(qa, t=k * 1e-3)
    assert loop.cap_refreshes - refreshes <= 2
    assert len(loop.notices) == 1
    np.testing.assert_allclose(wrenches[1], s * wrenches[0], rtol=1e-6, atol=1e-9)
    assert np.linalg.norm(wrenches[0][:3]) == pytest.approx(3.0, rel=0.05)


@pytest.mark.parametrize("compiled", [True, False])
def test_the_loop_renders_a_torsion_wall_beyond_the_cap_at_the_torsion_cap(dev, compiled):
    """A stop about the shaft (TorsionWall, 200 N m/rad, 0.8 mrad deep: 0.16 N m, below the loop's 0.2 N m torque cap)
    declares a rotational stiffness: the loop scales its torque by the factor of the torsion cap (the friction about
    the shaft), says so once, and renders a torque about the shaft only."""
    draw = TwinErrors().draw(dev, seed=0)
    q0 = dev.ik(0.2, 0.3, 0.1, 0.27)
    R = dev.pose(q0).placement.rotation
    wall = TorsionWall(R, angle=0.0008, rotational_stiffness=200.0)
    cap = StiffnessCap(dev, draw, 1000.0)
    D = cap.damping(q0)
    s = cap.factor(declared_impedance(wall), D, R)
    assert s == pytest.approx(cap.caps(D)[1] / 200.0, rel=1e-9) and 0 < s < 1
    wrenches, loop = _without_and_with_cap(dev, wall, q0, cap, compiled)
    assert loop.capped_cycles >= 25 and [e.kind for e in loop.notices] == ["stiffness_cap"]
    np.testing.assert_allclose(wrenches[1], s * wrenches[0], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(np.cross(wrenches[0][3:], R[:, 2]), 0.0, atol=1e-9)
    assert wrenches[0][3:] @ R[:, 2] == pytest.approx(200.0 * 0.0008, rel=1e-6)   # the loop given exact readings


def _passive(one, wall, excite):
    return min(port_energy(one, wall, e, 1, 16) for e in excite) >= -1e-12


def test_the_cap_holds_at_random_poses_on_another_twin_and_hand(dev):
    """The issue's generalisation test, on the 1-DoF simulation with the Coulomb friction and the encoder: ten
    random poses (none on the maps' grid), the friction of a twin seed (11) the figures were not made with, a hand
    (0.2 kg, 5 N s/m, 400 N/m) outside the maps' grips. With K the cap of a wall whose normal may point anywhere:
    at 0.7 K the handle's three axes and the least-dissipating motion of the least damped wall are passive for the
    velocity sources of passivity_limit and their contacts settle, held or not; at 1.5 K that motion is active.
    Along the motion w (4,) a wall of normal u works through u . w: its stiffness on w's coordinate is K (u . w)^2."""
    draw = TwinErrors().draw(dev, seed=11)
    cap = StiffnessCap(dev, draw, 1000.0)
    hand = Grip(0.2, 5.0, 400.0)
    rng = np.random.default_rng(2028)
    speeds = []
    for _ in range(10):
        q = dev.ik(*dev.random_pose(rng))
        D = cap.damping(q)
        k = cap.caps(D)[0]
        Dinv = np.linalg.inv(D)
        u4 = np.append(np.linalg.eigh(Dinv[:3, :3])[1][:, -1], 0.0)   # the least damped wall's normal
        worst = Dinv @ u4 / np.linalg.norm(Dinv @ u4)                  # the motion that dissipates least for it
        gain = float(u4 @ worst) ** 2
        ones = [(reduce_along(dev, q, w, draw), 1.0) for w in np.eye(4)[:3]] + [(reduce_along(dev, q, worst, draw), gain)]
        assert ones[-1][0].viscous / gain == pytest.approx(least_friction(D), rel=1e-9)
        for one, g in ones:
            wall = SampledWall(0.7 * k * g, 0.0, 1000.0, 1, unilateral=True)
            assert _passive(one, wall, excitations(one.resolution, large_amplitude(one, 1e-3)))
            for grip in (Grip(), hand):
                energy = contact_energy(one, grip, SampledWall(0.7 * k * g, 0.0, 1000.0, 1), 5e-3, 0.0, 6000)
                assert contact_growth(energy) < 1.0
        weakest, g = ones[-1]
        wall = SampledWall(1.5 * k * g, 0.0, 1000.0, 1, unilateral=True)
        assert not _passive(weakest, wall, excitations(weakest.resolution, large_amplitude(weakest, 1e-3)))
        # ... at amplitudes where the Coulomb friction is negligible: for it to be active despite the Coulomb
        # friction, the handle would have to move faster than a hand does (docs/zwidth.md: 7.6-24.7 m/s here, the
        # constant-speed motion's pi / 4 of the sine's peak rate)
        rate = math.pi / 4 * coulomb_masked_rate(weakest.viscous, weakest.coulomb, 1.5)
        speeds.append(rate * float(np.linalg.norm(worst[:3])))
    assert min(speeds) > 4.0   # ten times the friction compensation's fade speed


class _Declares:
    """A wall that declares what it is given (hostile declarations)."""

    def __init__(self, wall, **declared):
        self.wall, self.declared = wall, declared

    def __getattr__(self, name):
        if name in ("wall", "declared"):
            raise AttributeError(name)
        if name in self.declared:
            value = self.declared[name]
            if isinstance(value, Exception):
                raise value
            return value
        raise AttributeError(name)

    def wrench(self, state):
        return self.wall.wrench(state)


@pytest.mark.parametrize("compiled", [True, False])
def test_the_cap_fails_safe_and_says_so(dev, compiled, monkeypatch):
    """A declaration the cap cannot read (NaN, negative, a property that raises, a bad normal) is an "environment"
    fault, never an exception out of step(); an environment that declares nothing is rendered uncapped with a notice;
    where the damping matrix cannot be computed the wrench is withheld with its own notice."""
    draw = TwinErrors().draw(dev, seed=0)
    q0 = dev.ik(0.2, 0.3, 0.1, 0.27)
    P = dev.pose(q0)
    n = -P.placement.rotation[:, 0]
    wall = VirtualWall(point=P.placement.translation + 0.001 * n, normal=n, stiffness=30.0, damping=0.0)
    cap = StiffnessCap(dev, draw, 1000.0)
    qa = dev.actuated(q0)

    def run(env, steps=5):
        loop = HapticLoop(dev, env, safety=SafetySettings(ramp_time=1e-3, stiffness_cap=cap), compiled=compiled)
        loop.start(q0)
        for k in range(steps):
            tau = loop.step(qa, t=k * 1e-3)
            assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= loop.limits + 1e-12)
        return loop

    for declared in ({"stiffness": math.nan}, {"stiffness": -1.0}, {"stiffness": "stiff"},
                     {"stiffness": RuntimeError("boom")}, {"stiffness": 10.0, "normal": "abc"},
                     {"stiffness": 10.0, "normal": [0.0, 0.0, 0.0]}, {"stiffness": 10.0, "damping": -5.0}):
        loop = run(_Declares(wall, **declared))
        assert loop.watchdog.counts["environment"] >= 1, declared
        assert "stiffness cap" in loop.events[0].message
    loop = run(ViscousField(1.0, 0.0))
    assert [e.kind for e in loop.notices] == ["stiffness_cap_inactive"] and loop.watchdog.counts["environment"] == 0
    loop = run(_Declares(wall, stiffness=np.float64(30.0), normal=np.asarray(n)))   # numpy scalars are numbers
    assert loop.watchdog.counts["environment"] == 0

    def singular(*args, **kwargs):
        raise SingularConfigurationError("forced")
    monkeypatch.setattr(cap, "damping", singular)
    loop = run(wall)
    assert [e.kind for e in loop.notices] == ["stiffness_cap_unavailable"]
    np.testing.assert_array_equal(loop.wanted, np.zeros(6))
    with pytest.raises(InputError, match="stiffness_cap"):
        knee = nhh_pin.Device(nhh_pin.Design.load(Path(__file__).resolve().parents[2] / "docs" / "synthesis_knee.toml"))
        HapticLoop(knee, wall, safety=SafetySettings(stiffness_cap=cap))
