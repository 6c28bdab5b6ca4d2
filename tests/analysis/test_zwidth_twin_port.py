"""The stiffness cap on the full twin without its Coulomb friction (analysis/zwidth/twin_port.py): the energy a hand
imposing the least-dissipating motion puts into a wall at 0.7x and 1.5x the cap, against the linear 1-DoF theory;
walls along stated normals, and the bisection of the passivity boundary (twin_boundary.py)."""

import numpy as np
import pytest

import nhh_pin
from nhh_pin.analysis.zwidth.twin_boundary import (
    RESOLUTION,
    PassivityBoundary,
    binding_frequency,
    passivity_boundary,
    verdict,
)
from nhh_pin.analysis.zwidth.twin_port import DIRECTIONS, TwinPortEnergy, twin_port_energy, wall_motion
from nhh_pin.control import StiffnessCap
from nhh_pin.control.stiffness import least_friction
from nhh_pin.control.wrench import solve_wrench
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
    wall = wall_motion(cap, pose)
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


def test_a_wall_along_a_stated_normal_has_its_caps_cap_and_the_least_dissipating_motion(dev, pose):
    """Along each handle-frame axis and about the shaft: the cap is the cap along that base-frame normal (about the
    shaft, the torsion cap), the motion the least dissipating with a unit rate along the normal (200 random others
    dissipate more), and no axis's cap is below the least-damped wall's."""
    cap = StiffnessCap(dev, TwinErrors().without_coulomb().draw(dev, seed=11), 1000.0)
    D, R = cap.damping(pose), dev.pose(pose).placement.rotation
    least = wall_motion(cap, pose).cap
    rng = np.random.default_rng(1)
    for name, n in DIRECTIONS.items():
        wall = wall_motion(cap, pose, n)
        if n == "torsion":   # about the shaft: the caps' torsion term [N m/rad], not comparable with the others
            np.testing.assert_array_equal(wall.normal, [0.0, 0.0, 0.0, 1.0])
            assert wall.cap == pytest.approx(cap.caps(D)[1], rel=1e-12)
        else:
            if n is not None:
                assert np.allclose(wall.normal, np.append(n, 0.0))
                assert wall.cap == pytest.approx(cap.caps(D, R, R @ np.asarray(n))[0], rel=1e-12), name
            assert wall.cap >= least * (1 - 1e-9), name
        best = wall.motion / float(wall.normal @ wall.motion)
        for _ in range(200):
            v = rng.normal(size=4)
            v -= (v @ wall.normal) * wall.normal
            v += wall.normal
            assert v @ D @ v >= best @ D @ best * (1 - 1e-9), name
        # the wall's excess over the motion's friction: the theory's (1 - factor) pi b omega A^2 at factor 0
        alpha = 1.5e-3   # T (2 d + 1) / 2 at 1 kHz, one cycle of delay
        assert wall.cap * alpha * float(wall.normal @ wall.motion) ** 2 == pytest.approx(wall.friction, rel=1e-6)
    assert wall_motion(cap, pose, (0.0, 0.0, 2.0)).cap == pytest.approx(wall_motion(cap, pose, (0, 0, 1)).cap)
    for bad in ((0.0, 0.0, 0.0), (1.0, np.nan, 0.0), (1.0, 0.0)):
        with pytest.raises(InputError, match="normal"):
            wall_motion(cap, pose, bad)


def test_a_verdict_only_where_the_run_says_something():
    """The sign of the rendered periods' sum, and no verdict with fewer than two rendered periods, a non-finite
    energy, the wall's force at the limit (or unknown), the handle out of the wall, or the sum within two standard
    errors of zero. The interpolated boundary uses each end's energy per rendered period: two runs of the same
    energy per period, one with a period cut, give the same line."""
    def run(per_period, interrupted=None, peak=5.0, depth=1e-3):
        per_period = np.asarray(per_period, dtype=float)
        cut = np.zeros(per_period.size, dtype=bool) if interrupted is None else np.asarray(interrupted, dtype=bool)
        return TwinPortEnergy(per_period, cut, 0.0, 0.01, depth, {"normal": 100}, peak)

    assert verdict(run([3e-5, 2.5e-5, 3.5e-5]), 10.0) == (True, "passive")
    assert verdict(run([-3e-5, -2.5e-5, -3.5e-5]), 10.0) == (False, "active")
    assert verdict(run([5e-5, -9e-5, -8e-5, 9e-5], [True, False, False, True]), 10.0) == (False, "active")
    for r, why in ((run([1e-5, 1e-5], [True, True]), "0 period"), (run([9e-5, 1e-30], [True, False]), "1 period"),
                   (run([1e-5]), "fewer than two"), (run([1e-5, np.nan, 2e-5]), "not finite"),
                   (run([1e-5, 1e-5], peak=10.0), "reached the limit"), (run([1e-5, 1e-5], peak=np.nan), "unknown"),
                   (run([1e-5, 1e-5], depth=0.0), "left the wall"), (run([1.8e-5, -9e-5, -15e-5, 0.9e-5]), "unresolved")):
        passive, reason = verdict(r, 10.0)
        assert passive is None and why in reason, reason
    # at the edge of the resolution: a sum of 2.01 standard errors is decided, 1.99 is not
    e = np.array([1.0, -1.0, 1.0, -1.0]) * 1e-5
    sd = float(np.std(e, ddof=1)) * 2.0
    assert verdict(run(e + 2.01 * RESOLUTION / 2 * sd / 4), 10.0)[0] is True
    assert verdict(run(e + 1.99 * RESOLUTION / 2 * sd / 4), 10.0)[0] is None
    # passive at 0.8 (+30 uJ per period, one of four periods cut), active at 1.2 (-10 uJ per period, all four):
    # the line through the means crosses zero at 0.8 + 0.4 * 30 / 40 = 1.1 (through the sums, 90 / 130: 1.077)
    low, high = run([3e-5, 2.9e-5, 9.9, 3.1e-5], [False, False, True, False]), run([-1e-5, -0.9e-5, -1.1e-5, -1e-5])
    b = PassivityBoundary("lateral x", 1000.0, 0.8, 1.2, 100.0, 0.01, 1e-3, 3e4, 10.0,
                          ((0.8, low, "passive"), (1.2, high, "active")), True, True)
    assert b.interpolated == pytest.approx(1.1, rel=1e-9) and b.boundary == pytest.approx(1.0)


def test_the_bisection_keeps_a_passive_low_and_an_active_high_wall(dev, pose):
    """Lateral x at the first pose, two periods per run: every decided run at or below the bracket's low end was
    passive, every one at or above its high end active; a run the noise does not decide stops the bisection inside
    the bracket; the boundary within 0.25 of the cap (measured with four periods and three steps: 0.9-1.0). A range
    that does not bracket it says so."""
    b = passivity_boundary(dev, pose, "lateral x", steps=2, periods=2)
    assert b.bracketed and 3 <= len(b.runs) <= 4
    assert [f for f, _, _ in b.runs][:2] == [0.7, 1.5] and b.hand_stiffness == 3e4   # a lateral wall: the study's hand
    assert b.force_limit == 10.0   # the loop's max_force: the motors deliver more (27 N) along x here
    decided = [(f, r, why) for f, r, why in b.runs if why in ("passive", "active")]
    for _, r, _ in b.runs:
        assert r.amplitude == b.amplitude and np.isfinite(r.energy)   # one motion for every run
    for f, r, why in decided:
        assert f <= b.low or f >= b.high   # no decided run inside the bracket
        assert r.passive == (f <= b.low) and why == ("passive" if f <= b.low else "active")
    if b.complete:
        assert len(decided) == 4
    else:   # stopped at a run inside the bracket that the noise does not decide (measured: 0.9 with two periods)
        f, r, why = b.runs[-1]
        assert why.startswith("unresolved") and b.low < f < b.high and len(decided) == len(b.runs) - 1
    assert b.high - b.low == pytest.approx(0.8 / 2 ** (len(decided) - 2)) and abs(b.boundary - 1.0) < 0.25
    e = {f: r.energy for f, r, _ in b.runs}   # the zero of the line through the bracket's two energies
    assert b.low < b.interpolated < b.high
    assert e[b.low] + (e[b.high] - e[b.low]) * (b.interpolated - b.low) / (b.high - b.low) == pytest.approx(0, abs=1e-12)
    above = passivity_boundary(dev, pose, "lateral x", low=1.3, high=1.5, steps=3, periods=2)
    assert not above.bracketed and len(above.runs) == 2 and np.isnan(above.boundary) and np.isnan(above.interpolated)
    for kwargs, match in (({"direction": "sideways"}, "direction"), ({"direction": np.array([1.0, 0, 0])}, "direction"),
                          ({"low": 1.5, "high": 0.7}, "low < high"), ({"steps": -1}, "steps"),
                          ({"steps": 21}, "steps"), ({"max_force": 0.0}, "max_force")):
        with pytest.raises(InputError, match=match):
            passivity_boundary(dev, pose, **kwargs)


def test_an_axial_wall_with_the_force_cap_raised_moves_linearly(dev, pose):
    """An axial wall's cap is ~11 kN/m (the translation's friction): with the loop's 10 N the motion would be
    ~0.1 mm. With 40 N the bisection's motion keeps the wall below the cap (peak force < 40 N) at both ends, the hand
    is 20 times the highest wall, and the two ends come out passive and active, each decided."""
    b = passivity_boundary(dev, pose, "axial", steps=0, periods=3, max_force=40.0)
    assert b.cap > 5e3 and b.preload < 1e-3 and b.amplitude > 3e-4
    assert b.hand_stiffness == pytest.approx(20 * 1.5 * b.cap)
    assert b.bracketed and [why for _, _, why in b.runs] == ["passive", "active"]
    for _, r, _ in b.runs:
        assert 0 < r.peak_force < 40.0 and r.depth > 0


def test_a_torsion_wall_at_0_7_the_torsion_cap_is_passive_and_at_1_5_active(dev, pose):
    """A stop about the shaft (TorsionWall) at the first pose, 1 kHz, the loop's torque cap raised to 1 N m (the
    torsion cap is ~11 N m/rad: at the default 0.2 N m the motion would be ~3 mrad): the wall's normal is the torsion,
    its cap the caps' torsion one, the motion the least-dissipating one for it, the hand 20 times the highest wall
    about the shaft, and every rendered period's energy has the theory's sign, their mean within 50 % of it
    (measured: -25 % at 0.7x, -12 % at 1.5x); the wall stays below the torque limit."""
    draw = TwinErrors().without_coulomb().draw(dev, 11)
    cap = StiffnessCap(dev, draw, 1000.0)
    D = cap.damping(pose)
    w = wall_motion(cap, pose, "torsion")
    np.testing.assert_array_equal(w.normal, [0.0, 0.0, 0.0, 1.0])
    assert w.cap == pytest.approx(cap.caps(D)[1]) and w.normal_friction == pytest.approx(least_friction(D, torsion=True))
    np.testing.assert_allclose(w.motion, np.linalg.solve(D, w.normal) / np.linalg.norm(np.linalg.solve(D, w.normal)),
                               atol=1e-12)
    b = passivity_boundary(dev, pose, "torsion", steps=0, periods=3, max_torque=1.0)
    assert b.cap == pytest.approx(w.cap) and b.force_limit == 1.0   # the loop's torque cap: the motors give ~6 N m
    assert b.hand_rotational_stiffness == pytest.approx(20 * 1.5 * b.cap) and b.hand_stiffness == 3e4
    assert b.bracketed and [why for _, _, why in b.runs] == ["passive", "active"]
    for _, r, _ in b.runs:
        clean = r.per_period[~r.interrupted]
        assert clean.size >= 2 and np.all(np.sign(clean) == np.sign(r.theory)) and r.depth > 0
        assert np.mean(clean) == pytest.approx(r.theory, rel=0.5)
        assert 0 < r.peak_force < 0.8 * 1.0
    with pytest.raises(InputError, match="torsion"):
        wall_motion(cap, pose, "twist")
    with pytest.raises(InputError, match="damped torsion"):
        passivity_boundary(dev, pose, "torsion", damping_ratio=0.25)


def test_the_motion_keeps_the_wall_below_what_the_motors_deliver(dev):
    """At the generalisation test's eighth pose the motors deliver only ~5 N along the handle's y beyond the gravity
    compensation (the loop's cap is 10 N): the force limit is theirs, checked against the renderer (at 0.98 of it
    the wall's force is rendered with no motor saturated; at 1.05 one saturates), and the wall's peak force stays
    below 0.8 of it. Along x at the first pose it is the loop's 10 N."""
    rng = np.random.default_rng(2028)
    q = [dev.ik(*dev.random_pose(rng)) for _ in range(8)][7]
    b = passivity_boundary(dev, q, "lateral y", steps=0, periods=2)
    assert b.force_limit < 8.0
    n = dev.pose(q).placement.rotation[:, 1]   # the handle's y, base frame: the wall's outward normal
    inside = solve_wrench(q, np.r_[0.98 * b.force_limit * n, 0, 0, 0], device=dev)
    assert not np.any(inside.saturated) and inside.status == "exact"
    beyond = solve_wrench(q, np.r_[1.05 * b.force_limit * n, 0, 0, 0], device=dev)
    assert np.any(beyond.saturated)
    for _, r, _ in b.runs:
        assert 0 < r.peak_force < 0.8 * b.force_limit * 1.05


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


def test_a_damped_walls_boundary_is_the_filtered_theorys_not_the_backward_differences(dev):
    """A wall damped at b/4 along the handle's y at home, 1 kHz: the motion at the frequency where the damped cap
    binds (100 Hz), the energy balance judged. The twin's boundary is within 5 % of the sinusoid's with the loop's
    velocity filter (measured 1.014 against 1.035), and below the backward difference's (1.151): a cap made without
    the filter would let an active damped wall through. Every run rendered every cycle (the motion starts before the
    frozen-encoder rule's 30 ms) and stayed linear (the wall kept pushing, below the force limit)."""
    b = passivity_boundary(dev, dev.q_home, "lateral y", steps=1, low=0.8, high=1.3, damping_ratio=0.25)
    assert b.frequency == pytest.approx(100.0) and b.measure == "balance" and b.damping > 0
    assert b.theory == pytest.approx(1.035, abs=0.01) and b.backward_difference > 1.12
    assert b.bracketed and b.complete and [why for _, _, why in b.runs][:2] == ["passive", "active"]
    assert abs(b.interpolated / b.theory - 1.0) < 0.05 and b.interpolated < b.backward_difference / 1.08
    for _, r, _ in b.runs:
        assert not r.interrupted.any() and r.statuses == {"normal": int(sum(r.statuses.values()))}
        assert r.depth > 0 and r.peak_force < 0.8 * b.force_limit
        # the balance against the linear theory per period, within a quarter of the 0.8x run's (measured: 0.02 at
        # 0.8x, 0.24 at 1.3x: the twin's energy falls 10 % faster with the stiffness than the theory's)
        assert np.mean(r.balance) == pytest.approx(r.theory, abs=0.3 * b.runs[0][1].theory)
        assert np.array_equal(r.per_period, r.balance)   # the measure judged is the balance
        # the port's work carries the integrator's share at 100 Hz: tens of times the friction's
        assert np.mean(r.port) > 20 * abs(np.mean(r.balance))
    (e0, t0), (e1, t1) = ((np.mean(r.balance), r.theory) for _, r, _ in b.runs[:2])
    assert (e1 - e0) / (t1 - t0) == pytest.approx(1.0, abs=0.2)   # the slope in the stiffness (measured 1.10)


def test_at_low_frequencies_the_balance_is_the_port(dev):
    """At 2 Hz, axially at home, the energy balance (friction less motors) and the hand's work across the port agree
    per period to 10 % (measured 4 %), the integrator's share small there."""
    r = twin_port_energy(dev, dev.q_home, 0.8, seed=11, amplitude=1e-3, normal=DIRECTIONS["axial"], preload=3e-4,
                         max_force=40.0, hand_stiffness=3e5, periods=3, measure="balance")
    clean = ~r.interrupted
    assert clean.sum() >= 2 and np.array_equal(r.per_period, r.balance)
    assert np.mean(r.balance[clean]) == pytest.approx(np.mean(r.port[clean]), rel=0.1)
    assert np.mean(r.balance[clean]) == pytest.approx(r.theory, rel=0.3)
    for kwargs, match in (({"measure": "hand"}, "measure"), ({"lead_in": -1}, "lead_in"),
                          ({"damping_ratio": -0.1}, "damping_ratio"), ({"hand_rotational_stiffness": 0.0},
                                                                       "hand_rotational_stiffness")):
        with pytest.raises(InputError, match=match):
            twin_port_energy(dev, dev.q_home, 0.8, **kwargs)
    with pytest.raises(InputError, match="damping_ratio"):
        passivity_boundary(dev, dev.q_home, "axial", damping_ratio=float("nan"))


def test_a_lightly_or_heavily_damped_wall(dev):
    """Below ~0.06 b of damping the condition binds as the frequency tends to zero: the bisection is the slow one of
    B = 0 (2 Hz, the port judged); at 0.1-0.2 b it binds at 31-90 Hz; beyond ~2.1 b no stiffness is passive, a typed
    error (it was a division by zero). A damped wall needs a stated amplitude, the balance a twin without Coulomb
    friction."""
    draw = TwinErrors().without_coulomb().draw(dev, 11)
    cap = StiffnessCap(dev, draw, 1000.0)
    assert binding_frequency(cap, 0.5, 0.0) == 0.0 and binding_frequency(cap, 0.5, 0.02) == 0.0
    assert 30.0 < binding_frequency(cap, 0.5, 0.05) < 60.0 and binding_frequency(cap, 0.5, 0.125) == 100.0
    light = passivity_boundary(dev, dev.q_home, "lateral y", steps=0, periods=2, damping_ratio=0.02)
    assert light.frequency == 2.0 and light.measure == "port" and light.damping > 0
    assert light.theory == pytest.approx(1.0, abs=1e-3)   # it binds at low frequencies: the 2 Hz sinusoid's is the cap
    # which is (b + B) / alpha(0): 1.02 times the undamped wall's
    assert light.cap == pytest.approx(1.02 * wall_motion(cap, dev.q_home, DIRECTIONS["lateral y"]).cap, rel=1e-6)
    with pytest.raises(InputError, match="no stiffness"):
        passivity_boundary(dev, dev.q_home, "lateral y", damping_ratio=2.5)
    with pytest.raises(InputError, match="amplitude"):
        twin_port_energy(dev, dev.q_home, 0.8, damping_ratio=0.25, normal=DIRECTIONS["axial"])
    with pytest.raises(InputError, match="Coulomb"):
        twin_port_energy(dev, dev.q_home, 0.8, TwinErrors(), measure="balance")
