"""The frozen-encoder rule's rate at a stop (laws.stillness_into): its recursive moments against a batch fit."""

import numpy as np
import pytest

from nhh_pin.control import laws
from nhh_pin.control.laws import HELD_FACTOR, N_MOMENTS, stillness_reset

TIMES = np.array([3e-3, 3e-3, 3e-3, 2e-3])
LONG = 0.02


def _batch_rate(ts, xs, k, tau, long_time):
    """The rate at a change at sample ``k`` (>= 3), straight from its definition (numpy least squares)."""
    u = (ts[:k] - ts[k]) / tau
    w = np.exp(u)
    A = np.stack([np.ones(k), u, u * u], 1) * np.sqrt(w)[:, None]
    c = np.linalg.lstsq(A, (xs[:k] - xs[k]) * np.sqrt(w), rcond=None)[0]
    fitted = c[1] / tau
    p = k - 1  # the mean speed at the previous sample, over the intervals up to it
    wl = np.exp((ts[1:p + 1] - ts[p]) / long_time)
    held = (wl * np.abs(np.diff(xs[:p + 1]))).sum() / (wl * np.diff(ts[:p + 1])).sum()
    dx = xs[k] - xs[k - 1]
    if fitted * dx > 0:
        return min(abs(fitted), HELD_FACTOR * held)
    return 0.0


def _run(ts, X, laws_set=laws.PYTHON, long_time=LONG):
    ss, rc, m = np.full(4, ts[0]), np.zeros(4), np.zeros((4, N_MOMENTS))
    stillness_reset(m)
    out = []
    for k in range(1, len(ts)):
        laws_set.stillness_into(X[k].copy(), X[k - 1].copy(), ts[k], ts[k - 1], TIMES, long_time, ss, rc, m)
        out.append((rc.copy(), ss.copy()))
    return out


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("compiled", [False, True])
def test_the_recursive_rate_is_the_batch_fit(seed, compiled):
    """Random stamps (0.2-2 ms apart), random walks held for random spells: at every change of every joint the
    rate equals the batch weighted least squares and long average over all the earlier samples (to 1e-9
    relative, once the quadratic is determined: six earlier samples); still_since is the change's stamp."""
    rng = np.random.default_rng(seed)
    n = 80
    ts = np.cumsum(rng.uniform(2e-4, 2e-3, n))
    steps = rng.normal(0, 1e-3, (n, 4)) + 5e-4  # a drift, so that both directions and the sign rule occur
    steps[rng.random((n, 4)) < 0.3] = 0.0
    X = np.cumsum(steps, 0)
    out = _run(ts, X, laws.COMPILED if compiled else laws.PYTHON)
    checked = 0
    for k in range(1, n):
        rc, ss = out[k - 1]
        for j in range(4):
            if X[k, j] != X[k - 1, j]:
                assert ss[j] == ts[k]
                if k >= 6:
                    ref = _batch_rate(ts, X[:, j], k, TIMES[j], LONG)
                    assert rc[j] == pytest.approx(ref, rel=1e-9, abs=1e-12)
                    checked += 1
    assert checked > 150


def test_a_constant_speed_reads_its_speed_and_a_partial_last_step_does_not_change_it():
    """A reading moving at 0.8 rad/s (not quantised) that freezes 10 % into an interval: the rate read at its
    last change is 0.8 (the changed reading is not in the fit)."""
    ts = np.arange(60) * 1e-3
    x = 0.8 * np.minimum(ts, ts[39] + 1e-4)
    out = _run(ts, np.repeat(x[:, None], 4, 1))
    np.testing.assert_allclose(out[39][0], 0.8, rtol=1e-9)
    np.testing.assert_allclose(out[-1][1], ts[40])  # still since the partial step


def test_a_glitch_undone_and_a_knock_from_rest_are_not_motions():
    """At rest, a reading jumping 1 rad for one sample and back reads 0 (the change goes against the fit); a
    knock from rest, 1 rad/s for 4 ms (4 mrad, quantised), reads 0.30 rad/s (twice its mean speed over the long
    time), below the rule's 0.5, where the fit alone reads 0.77."""
    ts = np.arange(100) * 1e-3
    x = np.zeros(100)
    x[50] = 1.0
    out = _run(ts, np.repeat(x[:, None], 4, 1))
    assert out[50][0][0] == 0.0  # the return at sample 51
    x = np.zeros(100)
    x[50:54] = 1e-3 * np.arange(1, 5)
    x[54:] = 4e-3
    x = np.round(x / 3.741e-4) * 3.741e-4
    last = max(k for k in range(1, 100) if x[k] != x[k - 1])
    rate = _run(ts, np.repeat(x[:, None], 4, 1))[last - 1][0][0]
    fitted_alone = _run(ts, np.repeat(x[:, None], 4, 1), long_time=1e-4)[last - 1][0][0]  # a long time of 0.1 ms
    assert 0.0 < rate < 0.5 < fitted_alone
    assert rate == pytest.approx(0.30, abs=0.02) and fitted_alone == pytest.approx(0.77, abs=0.02)


def test_a_stop_decelerating_reads_slow():
    """A reading decelerating uniformly from 3 rad/s to rest in 20 ms (150 rad/s^2), quantised to 0.37 mrad: the
    rate at its last change is below half the rule's 0.5 rad/s; the same reading frozen at 3 rad/s reads 3."""
    ts = np.arange(150) * 1e-3
    tau = np.clip(ts - 0.04, 0, 0.02)
    x = np.where(ts < 0.04, 3.0 * ts, 0.12 + 3.0 * tau - 75.0 * tau * tau)
    x = np.round(x / 3.741e-4) * 3.741e-4
    out = _run(ts, np.repeat(x[:, None], 4, 1))
    last = max(k for k in range(1, 150) if x[k] != x[k - 1])
    assert 0.0 < out[last - 1][0][0] < 0.25
    x = np.round(3.0 * np.minimum(ts, 0.04) / 3.741e-4) * 3.741e-4
    out = _run(ts, np.repeat(x[:, None], 4, 1))
    last = max(k for k in range(1, 150) if x[k] != x[k - 1])
    assert out[last - 1][0][0] == pytest.approx(3.0, rel=0.02)
