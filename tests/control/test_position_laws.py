"""The laws of position control against second formulations (numpy), on both law sets."""

import math

import numpy as np
import pytest

from nhh_pin.control import position_laws

SETS = [pytest.param(position_laws.COMPILED, id="compiled"), pytest.param(position_laws.PYTHON, id="python")]


@pytest.mark.parametrize("laws", SETS)
def test_reference_interpolates_as_numpy_interp_and_rests_after_the_end(laws, rng):
    n, dt, t0 = 37, 2e-3, 5.0
    table = rng.normal(size=(n, position_laws.R_SIZE))
    times = t0 + dt * np.arange(n)
    out = np.zeros(position_laws.R_SIZE)
    for t in rng.uniform(t0, times[-1], 50):
        assert not laws.reference_into(float(t), t0, dt, table, out)
        expected = [np.interp(t, times, table[:, c]) for c in range(table.shape[1])]
        np.testing.assert_allclose(out, expected, rtol=0, atol=1e-12)
    assert laws.reference_into(t0 - 1.0, t0, dt, table, out) is False  # before the start: the first sample
    np.testing.assert_array_equal(out, table[0])
    rates = slice(position_laws.R_QD, position_laws.R_FF)
    for t in (times[-1], times[-1] + 3.0):  # at and after the end: the last sample, at rest
        assert laws.reference_into(float(t), t0, dt, table, out) is True
        np.testing.assert_array_equal(out[rates], np.zeros(4))
        last = table[-1].copy()
        last[rates] = 0.0
        np.testing.assert_array_equal(out, last)
    single = rng.normal(size=(1, position_laws.R_SIZE))
    assert laws.reference_into(0.0, 0.0, dt, single, out) is True  # one sample: held, at rest
    np.testing.assert_array_equal(out[:4], single[0, :4])
    np.testing.assert_array_equal(out[rates], np.zeros(4))


@pytest.mark.parametrize("laws", SETS)
def test_friction_is_coulomb_tanh_plus_viscous_at_the_motor_speed(laws, rng):
    ratios = np.array([4.1, 4.1, 4.1, 226.7])
    coulomb, viscous, smoothing = np.array([0.01, 0.02, 0.03, 0.04]), np.array([1e-4, 2e-4, 3e-4, 4e-4]), 2.0
    out = np.zeros(4)
    for _ in range(20):
        qd = rng.normal(scale=0.5, size=4)
        laws.friction_into(qd, ratios, coulomb, viscous, smoothing, out)
        w = ratios * qd
        np.testing.assert_allclose(out, coulomb * np.tanh(w / smoothing) + viscous * w, rtol=1e-13, atol=1e-16)
    # continuous and odd through zero speed, its slope there by central differences
    h = 1e-7
    up, down = np.zeros(4), np.zeros(4)
    laws.friction_into(np.full(4, h), ratios, coulomb, viscous, smoothing, up)
    laws.friction_into(np.full(4, -h), ratios, coulomb, viscous, smoothing, down)
    np.testing.assert_allclose(up, -down, rtol=1e-12)
    np.testing.assert_allclose((up - down) / (2 * h), ratios * (coulomb / smoothing + viscous), rtol=1e-6)
    # far above the smoothing speed the Coulomb term is its full value
    laws.friction_into(np.full(4, 1e3), ratios, coulomb, np.zeros(4), smoothing, out)
    np.testing.assert_allclose(out, coulomb, rtol=1e-12)


@pytest.mark.parametrize("laws", SETS)
def test_rate_check_low_passes_the_rate_error_and_names_the_first_joint_beyond(laws):
    bound, dt, gain = np.array([0.3, 0.3, 0.3, 0.03]), 1e-3, 0.1
    qd_des = np.array([0.5, 0.0, 0.0, 0.0])
    qa = np.array([0.1, 0.2, 0.3, 0.25])
    err = np.zeros(4)
    # a joint that stops while its reference moves at 0.5 rad/s: the filtered error 0.5 (1 - (1 - gain)^k)
    for k in range(1, 40):
        j = laws.rate_check(qd_des, qa, qa, dt, gain, err, bound)
        assert err[0] == pytest.approx(0.5 * (1 - (1 - gain) ** k), rel=1e-12)
        assert j == (0 if err[0] > 0.3 else -1)
    moving = qa + np.array([0.0, 0.0, 0.0, -0.04]) * dt  # the translation moving at -0.04 m/s against 0
    err = np.zeros(4)
    assert laws.rate_check(np.zeros(4), moving, qa, dt, 1.0, err, bound) == 3
    assert err[3] == pytest.approx(0.04)
    assert laws.rate_check(np.zeros(4), np.full(4, math.nan), qa, dt, 1.0, err, bound) == 0


@pytest.mark.parametrize("laws", SETS)
def test_tracking_check_names_the_first_joint_beyond_its_bound(laws):
    bound = np.array([0.01, 0.01, 0.01, 0.003])
    err = np.zeros(4)
    q_des = np.array([0.1, 0.2, 0.3, 0.25])
    assert laws.tracking_check(q_des, q_des - bound * 0.999, bound, err) == -1
    np.testing.assert_allclose(err, bound * 0.999, rtol=1e-9)
    assert laws.tracking_check(q_des, q_des + np.array([0.0, 0.0, 0.0, 0.0031]), bound, err) == 3
    assert laws.tracking_check(q_des, q_des + np.array([0.0, -0.02, 0.0, 0.01]), bound, err) == 1
    assert err[1] == pytest.approx(0.02)
    assert laws.tracking_check(q_des, np.array([0.1, 0.2, math.nan, 0.25]), bound, err) == 2  # not finite: beyond


@pytest.mark.parametrize("laws", SETS)
def test_command_is_the_capped_pid_through_the_ratios_plus_the_feed_forward(laws, rng):
    L = position_laws
    ratios = np.array([4.1, 4.1, 4.1, 226.7])
    ki = np.array([500.0, 0, 900, 4e4])
    cap, icap = np.array([0.05, 0.05, 0.05, 2.0]), np.array([0.02, 0.02, 0.02, 0.5])
    out, integral, dt = np.zeros(4), np.zeros(4), 1e-3
    mine = np.zeros(4)  # the integral by a second formulation: a running sum, clamped
    capped = clamped = 0
    for _ in range(400):
        qa, qd, q_des, qd_des = (rng.normal(scale=s, size=4) for s in (1e-3, 0.1, 1e-3, 0.1))
        q_des += 5e-4  # a bias: the integral grows to its clamp
        ff, fr = rng.normal(scale=0.05, size=4), rng.normal(scale=0.01, size=4)
        D, K = rng.normal(scale=0.1, size=(4, 4)), rng.normal(scale=30.0, size=(4, 4))
        ref = np.concatenate([q_des, qd_des, ff, D.ravel(), K.ravel()])
        assert ref.size == L.R_SIZE
        laws.position_command_into(qa, qd, ref, fr, ki, cap, icap, ratios, dt, integral, out)
        mine = np.clip(mine + ki * (q_des - qa) * dt, -icap, icap)
        clamped += int((np.abs(mine) == icap).sum())
        effort = K @ (q_des - qa) + D @ (qd_des - qd) + mine
        capped += int((np.abs(effort) > cap).sum())
        np.testing.assert_allclose(integral, mine, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(out, np.clip(effort, -cap, cap) / ratios + ff + fr, rtol=1e-12, atol=1e-15)
    assert capped > 50 and clamped > 50  # the cap and the clamp were exercised (and the free branches: 1600 entries)
    assert integral[1] == 0.0  # ki = 0: no integral
