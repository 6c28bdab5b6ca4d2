"""The 1-DoF sampled virtual wall: simulation against the exact z-domain loop and the passivity conditions.

Each comparison checks one computation against another that shares no code with it: the sub-stepped simulation
(:mod:`nhh_pin.analysis.zwidth.one_dof`) against the matrix exponential and eigenvalues of the sampled loop,
Colgate & Schenkel's closed form against the frequency condition evaluated numerically, the energies against
sums written here, and the bisection against a scan.
"""

import math

import numpy as np
import pytest

from nhh_pin.analysis.zwidth.boundaries import (
    bisect_limit,
    excitations,
    passivity_limit,
    settling_table,
    stability_limit,
    theory_table,
)
from nhh_pin.analysis.zwidth.one_dof import (
    Excitation,
    Grip,
    OneDofDevice,
    SampledWall,
    contact_energy,
    contact_growth,
    port_energy,
)
from nhh_pin.analysis.zwidth.theory import (
    abbott_okamura_limit,
    closed_loop_matrix,
    colgate_schenkel_limit,
    coulomb_masked_rate,
    sampled_passivity_limit,
    spectral_radius,
    z_domain_stiffness_limit,
)
from nhh_pin.errors import InputError

#: The nHH's axial direction at home on twin seed 0 (reduce_to_direction): mass, viscous and Coulomb friction.
AXIAL = OneDofDevice(0.66, 16.7, 6.6, 6.8e-6)
LATERAL = OneDofDevice(0.35, 0.49, 1.7, 2.6e-5)


@pytest.mark.parametrize("device", [AXIAL, LATERAL], ids=["axial", "lateral"])
@pytest.mark.parametrize("damping_fraction, delay, grip", [(0.0, 0, "none"), (0.25, 0, "none"), (-0.25, 1, "none"),
                                                          (0.0, 1, "firm"), (0.25, 1, "light")])
def test_the_simulated_stability_limit_is_the_z_domain_one(device, damping_fraction, delay, grip):
    wall = SampledWall(0.0, damping_fraction * device.viscous, 1000.0, delay)
    g = Grip.range()[grip]
    z = z_domain_stiffness_limit(device.linear, g, wall)
    sim = stability_limit(device.linear, g, wall)
    assert sim == pytest.approx(z, rel=0.005)  # the issue asks 2 %
    # the boundary is a boundary: the exact loop is stable 1 % below and unstable 1 % above
    assert spectral_radius(device.linear, g, wall.with_stiffness(0.99 * z)) < 1 < \
        spectral_radius(device.linear, g, wall.with_stiffness(1.01 * z))


def test_halving_the_sub_step_moves_the_stability_limit_by_less_than_a_tenth_of_a_percent():
    wall = SampledWall(0.0, 2.0, 2000.0, 1)
    coarse = stability_limit(LATERAL.linear, Grip.range()["light"], wall, n_sub=8)
    fine = stability_limit(LATERAL.linear, Grip.range()["light"], wall, n_sub=16)
    assert abs(coarse - fine) <= 1e-3 * fine


def test_the_simulated_contact_converges_to_the_sampled_loop_step_by_step():
    """The sub-stepped contact against the powers of the z-domain's state matrix, sample by sample: within 0.2 % at
    32 sub-steps, and the error halves with the sub-step (the implicit Euler of the friction is first order)."""
    device, grip = LATERAL.linear, Grip.range()["light"]
    wall = SampledWall(600.0, 0.1, 1000.0, 1)
    x0 = 1e-3
    a = closed_loop_matrix(device, grip, wall)
    # the state [x_k, v_k, x_{k-1}, F_{k-1}] before the first sample: at rest, no force commanded yet
    s = np.array([x0, 0.0, x0, 0.0])
    M, kt = device.mass + grip.mass, wall.stiffness + grip.stiffness
    ref = []
    for _ in range(400):
        s = a @ s
        ref.append(0.5 * M * s[1] ** 2 + 0.5 * kt * s[0] ** 2)
    ref = np.array(ref)

    def error(n_sub):
        return np.max(np.abs(contact_energy(device, grip, wall, x0, 0.0, 400, n_sub) - ref)) / np.max(ref)

    e16, e32 = error(16), error(32)
    assert e32 < 2e-3
    assert 0.4 * e16 < e32 < 0.6 * e16


def test_the_zero_order_hold_of_a_mass_and_damper_is_its_closed_form():
    """At K = 0: x(T) and v(T) of a mass with viscous friction under a constant force, written out."""
    m, c, T, u = 0.4, 3.0, 1e-3, 2.0
    a = closed_loop_matrix(OneDofDevice(m, c), Grip(), SampledWall(0.0, 0.0, 1 / T))
    # F_k = 0 (K = B = 0): the state matrix's first rows are A_d; B_d from a separate run with u through a spring
    np.testing.assert_allclose(a[:2, :2], [[1.0, (m / c) * (1 - math.exp(-c * T / m))], [0.0, math.exp(-c * T / m)]],
                               rtol=1e-12)
    # the force's column: K = 1 N/m, no damping -> the column of x_k is -B_d
    a1 = closed_loop_matrix(OneDofDevice(m, c), Grip(), SampledWall(1.0, 0.0, 1 / T))
    bd = -(a1[:2, 0] - a[:2, 0])
    x_t = (u / c) * (T - (m / c) * (1 - math.exp(-c * T / m)))
    v_t = (u / c) * (1 - math.exp(-c * T / m))
    np.testing.assert_allclose(bd * u, [x_t, v_t], rtol=1e-10)


def test_colgate_schenkels_closed_form_is_the_frequency_condition():
    b, T = 0.5, 1e-3
    for B in (0.0, 0.1, -0.2, 0.6):
        assert sampled_passivity_limit(b, T, B, 0) == pytest.approx(colgate_schenkel_limit(b, T, B), rel=1e-6, abs=1e-9)
    # a delay of one sample: b > 3 K T / 2 (worked out by hand: Re{(1 - e^-jwT) e^-jwT} / (1 - cos wT) = 2 cos wT + 1)
    assert sampled_passivity_limit(b, T, 0.0, 1) == pytest.approx(2 * b / (3 * T), rel=1e-6)


@pytest.mark.parametrize("damping, delay", [(0.0, 0), (4.0, 0), (-4.0, 0), (0.0, 1), (4.0, 1)])
@pytest.mark.parametrize("rate", [1000.0, 4000.0])
def test_the_simulated_passivity_limit_is_colgate_schenkels(damping, delay, rate):
    wall = SampledWall(0.0, damping, rate, delay)
    sim = passivity_limit(AXIAL.linear, wall)
    theory = sampled_passivity_limit(AXIAL.viscous, wall.period, damping, delay)
    assert sim == pytest.approx(theory, rel=0.01)  # the issue asks 10 %


@pytest.mark.parametrize("delay", [1, 2])
@pytest.mark.parametrize("fraction", [-0.5, 0.5, 0.8])
def test_with_a_delay_and_damping_the_worst_frequency_between_the_periods_is_found(delay, fraction):
    """With a delay and B != 0 the worst frequency lies between integer periods (e.g. ~5.3 samples at d = 1,
    B = b / 2): the excitations' fine frequency grid finds it."""
    wall = SampledWall(0.0, fraction * LATERAL.viscous, 1000.0, delay)
    theory = sampled_passivity_limit(LATERAL.viscous, wall.period, wall.damping, delay)
    assert passivity_limit(LATERAL.linear, wall) == pytest.approx(theory, rel=0.005)


@pytest.mark.parametrize("coulomb, resolution, mode", [(0.05, 1e-5, "quantisation"), (6.6, 6.8e-6, "sampling"),
                                                       (0.2, 4e-5, "quantisation")])
@pytest.mark.parametrize("rate", [1000.0, 4000.0])
def test_the_simulated_passivity_limit_is_abbott_and_okamuras(coulomb, resolution, mode, rate):
    device = OneDofDevice(0.66, 16.7, coulomb, resolution)
    wall = SampledWall(0.0, 0.0, rate, 0, unilateral=True)
    theory = abbott_okamura_limit(device.viscous, coulomb, wall.period, resolution)
    binding = "quantisation" if 2 * coulomb / resolution < 2 * device.viscous / wall.period else "sampling"
    if binding != mode:
        pytest.skip(f"at {rate} Hz the {binding} mode binds")
    assert passivity_limit(device, wall) == pytest.approx(theory, rel=0.03)


def test_port_energy_is_the_sum_of_the_dissipations_and_the_walls_work():
    """Straight lines between the samples: sum of b dx^2 / T + f_c |dx| + F_k dx over a period, written out."""
    device = OneDofDevice(0.3, 2.0, 0.4, 0.0)
    wall = SampledWall(700.0, 0.3, 1000.0, 1)
    e = Excitation(0.01, 0.004, 16, 0.7)
    T = wall.period
    x = e.centre + e.amplitude * np.sin(2 * np.pi * np.arange(-3, 17) / 16 + e.phase)   # x[n] at sample n - 3
    force = -(wall.stiffness * x[1:] + wall.damping * np.diff(x) / T)                  # force[n]: F at sample n - 2
    total = 0.0
    for k in range(16):   # over sample k the wall holds F_{k-1} (one cycle of delay); the hand pushes b v + f_c - F
        step = x[k + 4] - x[k + 3]
        total += device.viscous * step ** 2 / T + device.coulomb * abs(step) - force[k + 1] * step
    assert port_energy(device, wall, e, 1, n_sub=8) == pytest.approx(total, rel=1e-9)
    assert port_energy(device, wall, e, 3, n_sub=8) == pytest.approx(3 * total, rel=1e-9)


def test_a_sine_excitation_dissipates_more_than_the_straight_lines_through_its_samples():
    wall = SampledWall(0.0, 0.0, 1000.0)
    for p in (2, 4, 16):
        lines = Excitation(0.0, 0.01, p, math.pi / 2)
        sine = Excitation(0.0, 0.01, p, math.pi / 2, "sine")
        assert port_energy(AXIAL.linear, wall, sine) > port_energy(AXIAL.linear, wall, lines) > 0


def test_a_device_held_within_its_coulomb_band_does_not_move():
    device = OneDofDevice(0.3, 1.0, 2.0, 0.0)
    grip = Grip(0.0, 0.0, 0.0, push=1.5)  # 1.5 N of push against 2 N of friction, no wall
    energy = contact_energy(device, grip, SampledWall(0.0), 0.0, 0.0, n_cycles=100)
    # x stays 0: the energy about x_eq (undefined at K = k_h = 0 -> 0) is 0
    assert np.all(energy == 0.0) and contact_growth(energy) == 0.0


def test_a_device_the_friction_holds_off_the_equilibrium_has_settled():
    device = OneDofDevice(0.36, 0.5, 1.7, 2.6e-5)
    # 300 N/m x 5 mm = 1.5 N < 1.7 N: the device never moves; 2000 N/m: it moves, then the friction holds it
    for k in (300.0, 2000.0):
        energy = contact_energy(device, Grip(), SampledWall(k, 0.0, 1000.0, 1), 5e-3, 0.0, 4000)
        assert energy[-1] > 0 and contact_growth(energy) == 0.0
    # 20 000 N/m: it does not settle, the friction notwithstanding
    assert contact_growth(contact_energy(device, Grip(), SampledWall(2e4, 0.0, 1000.0, 1), 5e-3, 0.0, 4000)) > 1


def test_a_run_that_overflowed_diverged():
    assert contact_growth(np.full(10, np.nan)) == math.inf
    assert contact_growth(np.r_[np.ones(9), np.inf]) == math.inf


def test_the_grips_of_a_rotation_are_the_fingers_at_their_lever():
    lin, rot = Grip.range()["firm"], Grip.range(0.01)["firm"]
    assert (rot.mass, rot.damping, rot.stiffness) == pytest.approx((lin.mass * 1e-4, lin.damping * 1e-4,
                                                                     lin.stiffness * 1e-4), rel=1e-12)
    with pytest.raises(InputError, match="lever"):
        Grip.range(0.0)


def test_bisect_limit_finds_a_threshold_and_says_when_there_is_none():
    assert bisect_limit(lambda k: k <= 1234.5, rel_tol=1e-6) == pytest.approx(1234.5, rel=1e-6)
    assert bisect_limit(lambda k: k <= 1e-3) == pytest.approx(1e-3, rel=1e-3)
    assert bisect_limit(lambda k: False) == 0.0
    assert bisect_limit(lambda k: True) == math.inf


def test_the_excitations_cover_both_modes():
    ex = excitations(1e-5)
    assert {e.samples for e in ex} >= {2, 256}
    assert any(e.amplitude < 1e-7 for e in ex)  # motions of a hundredth of a count
    edge = [e for e in ex if e.amplitude < 1e-5]
    assert all(abs(e.centre / 1e-5 - round(e.centre / 1e-5)) < 1e-6 for e in edge)  # across a count's edge
    assert not any(e.amplitude < 1e-5 for e in excitations(0.0))


def test_the_theory_table_agrees_with_itself():
    rows = theory_table(LATERAL, rates=(2000.0,), resolutions=(LATERAL.resolution,), dampings=(0.0,))
    (row,) = rows
    r = row.ratios()
    assert r["stability"] == pytest.approx(1.0, abs=0.005)
    assert r["colgate"] == pytest.approx(1.0, abs=0.01)
    assert r["abbott_okamura"] == pytest.approx(1.0, abs=0.03)
    assert math.isnan(theory_table(LATERAL, rates=(2000.0,), resolutions=(0.0,), dampings=(0.1,))[0].ratios()[
        "abbott_okamura"])


@pytest.mark.parametrize("make, match", [
    (lambda: OneDofDevice(0.0, 1.0), "mass"),
    (lambda: OneDofDevice(1.0, -1.0), "viscous"),
    (lambda: OneDofDevice(1.0, 1.0, math.nan), "coulomb"),
    (lambda: OneDofDevice(1.0, 1.0, 0.0, "1e-5"), "resolution"),
    (lambda: Grip(mass=-0.1), "mass"),
    (lambda: SampledWall(-1.0), "stiffness"),
    (lambda: SampledWall(1.0, rate_hz=0.0), "rate"),
    (lambda: SampledWall(1.0, delay=True), "delay"),
    (lambda: SampledWall(1.0, delay=1.5), "delay"),
    (lambda: SampledWall(1.0, unilateral="yes"), "unilateral"),
    (lambda: Excitation(0.0, 0.0, 4), "amplitude"),
    (lambda: Excitation(0.0, 1.0, 1), "samples"),
    (lambda: Excitation(0.0, 1.0, 4, shape="square"), "shape"),
    (lambda: contact_energy(LATERAL, Grip(), SampledWall(1.0), math.inf), "x0"),
    (lambda: port_energy(LATERAL, SampledWall(1.0), Excitation(0.0, 1.0, 4), 0), "n_periods"),
    (lambda: passivity_limit(LATERAL, SampledWall(1.0), []), "excitation"),
    (lambda: Excitation(0.0, 1.0, 8, cycles=5), "cycles"),
    (lambda: colgate_schenkel_limit(math.nan, 1e-3), "viscous"),
    (lambda: colgate_schenkel_limit(1.0, 0.0), "period"),
    (lambda: abbott_okamura_limit(1.0, 0.1, 1e-3, -1e-5), "resolution"),
    (lambda: abbott_okamura_limit(1.0, math.nan, 1e-3, 1e-5), "coulomb"),
    (lambda: sampled_passivity_limit(1.0, 1e-3, 0.0, -3), "delay"),
    (lambda: sampled_passivity_limit(1.0, 1e-3, 0.0, 2.5), "delay"),
    (lambda: contact_growth(np.ones(5)), "8 energies"),
])
def test_bad_input_is_a_clear_error(make, match):
    with pytest.raises(InputError, match=match):
        make()


def test_the_friction_widens_what_settles_from_a_large_start():
    rows = settling_table(LATERAL, rates=(1000.0,), x0=5e-3)
    assert [r.grip for r in rows] == ["none", "light", "firm"]
    for r in rows:
        # the linear limit is the z-domain's; the friction (1.7 N) holds what the linear loop would not
        assert r.linear == pytest.approx(z_domain_stiffness_limit(LATERAL.linear, Grip.range()[r.grip],
                                                                  SampledWall(0.0, 0.0, 1000.0, 1)), rel=0.005)
        assert r.with_friction > r.linear


@pytest.mark.parametrize("factor", [1.5, 3.0])
def test_below_the_coulomb_masked_rate_a_wall_above_its_limit_is_passive_and_above_it_active(factor):
    """The 1-DoF simulation (port_energy, with the Coulomb friction) against the closed form: a linear wall at
    ``factor`` times the viscous passivity limit (one cycle of delay, B = 0), a sinusoidal velocity source. At 0.95
    of the rate it is passive at every frequency; at 1.05 it is active at the low frequencies, where the delayed
    wall's excess is largest (at 4 and 16 samples per period it generates less, and stays passive)."""
    m, b, fc, T = 0.3, 0.05, 0.02, 1e-3
    wall = SampledWall(factor * sampled_passivity_limit(b, T, 0.0, delay=1), 0.0, 1.0 / T, 1)
    rate = coulomb_masked_rate(b, fc, factor)
    assert rate == pytest.approx(4 * fc / ((factor - 1) * math.pi * b))
    device = OneDofDevice(m, b, fc)
    for samples in (4, 16, 64, 256, 1000, 4000):
        w = 2 * math.pi / (samples * T)
        below = port_energy(device, wall, Excitation(0.0, 0.95 * rate / w, samples, shape="sine"))
        above = port_energy(device, wall, Excitation(0.0, 1.05 * rate / w, samples, shape="sine"))
        assert below > 0
        if samples >= 64:
            assert above < 0
    # without the Coulomb friction the same wall is active at any rate
    assert port_energy(OneDofDevice(m, b), wall, Excitation(0.0, 1e-3, 1000, shape="sine")) < 0


def test_the_coulomb_masked_rate_edges_and_bad_input():
    assert coulomb_masked_rate(0.05, 0.0, 1.5) == 0.0
    assert coulomb_masked_rate(0.05, 0.02, 1.0) == math.inf
    assert coulomb_masked_rate(0.0, 0.02, 2.0) == math.inf
    assert coulomb_masked_rate(0.05, 0.0, 0.5) == math.inf    # below the limit: never active, friction or not
    assert coulomb_masked_rate(0.0, 0.0, 2.0) == math.inf
    for bad in [(-0.1, 0.02, 1.5), (0.05, -1.0, 1.5), (0.05, 0.02, math.nan), (0.05, 0.02, -1.0)]:
        with pytest.raises(InputError):
            coulomb_masked_rate(*bad)
