"""Dynamic identification: excitation trajectories, the filtered pipeline, WLS and its intervals, the consistent fit."""

import math

import numpy as np
import pinocchio as pin
import pytest
from helpers import MODULE_SCOPE

import nhh_pin
from nhh_pin.control import JointTrajectory
from nhh_pin.errors import InputError, NhhError, SingularConfigurationError, UnreachablePose
from nhh_pin.hardware import SimulatedDevice, TwinErrors
from nhh_pin.identification import (
    ClosedChainRegressor,
    ExcitationLog,
    FilterSettings,
    FourierExcitation,
    IdentificationData,
    base_matrix,
    base_parameters,
    consistent_fit,
    gaussian_posterior,
    identification_data,
    identify,
    log_cholesky_to_parameters,
    optimise_excitation,
    parameter_prior,
    prediction_rms,
    residual_inflation,
    run_excitation,
    true_parameters,
    weighted_least_squares,
)
from nhh_pin.model import IdentifiedModel, is_physically_consistent

FREQUENCY = 0.5  # Hz: a 2 s period keeps the tests short


@pytest.fixture(scope=MODULE_SCOPE)
def setup(device):
    reg = ClosedChainRegressor(device)
    base = base_parameters(reg, "dynamic")
    exc = optimise_excitation(reg, base, FREQUENCY, 5, seed=3, max_evaluations=0, starts=4, samples=40)
    draw = TwinErrors().draw(device, 5)
    return reg, base, exc, draw


def _exact_data(reg, exc, p, samples=120):
    """Rows at the excitation's exact states (no filter): b = Y p."""
    t = np.arange(samples) * exc.period / samples
    Q = exc.configurations(reg.device, t)
    _, qd, qdd = exc.at(t)
    Y = np.vstack([reg.regressor(q, v, a) for q, v, a in zip(Q, qd, qdd, strict=True)])
    return IdentificationData(Y, Y @ p, np.tile(np.arange(4), samples), t)


def test_the_excitation_starts_at_rest_repeats_and_its_derivatives_are_its_positions(device, setup):
    _, _, exc, _ = setup
    q0, qd0, qdd0 = exc.at([0.0])
    np.testing.assert_allclose(qd0, 0.0, atol=1e-12)
    np.testing.assert_allclose(qdd0, 0.0, atol=1e-10)
    qT, qdT, _ = exc.at([exc.period])
    np.testing.assert_allclose(qT, q0, atol=1e-12)
    np.testing.assert_allclose(qdT, 0.0, atol=1e-10)
    t = np.linspace(0.1, 1.9, 7)
    h = 1e-6
    q, qd, qdd = exc.at(t)
    np.testing.assert_allclose((exc.at(t + h)[0] - exc.at(t - h)[0]) / (2 * h), qd, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose((exc.at(t + h)[1] - exc.at(t - h)[1]) / (2 * h), qdd, rtol=1e-6, atol=1e-5)
    # the mean over a period is the centre (the home's joints by default)
    tt = np.arange(400) * exc.period / 400
    np.testing.assert_allclose(exc.at(tt)[0].mean(axis=0), device.actuated(device.home()), atol=1e-12)
    traj = exc.trajectory(device, periods=1, dt=4e-3)
    assert isinstance(traj, JointTrajectory) and traj.samples == 501
    assert min(device.parallel_singularity_index(q) for q in traj.configurations[::10]) >= 1e-3
    np.testing.assert_allclose(traj.qd, exc.at(np.arange(traj.samples) * traj.dt)[1], atol=1e-12)


def test_optimising_lowers_the_condition_number_within_the_limits(device, setup):
    reg, base, exc, _ = setup
    from nhh_pin.identification import base_condition_number
    t = np.arange(40) * exc.period / 40
    before = base_condition_number(reg, base, exc.configurations(device, t), *exc.at(t)[1:])
    better = optimise_excitation(reg, base, FREQUENCY, 5, seed=3, max_evaluations=12, starts=4, samples=40)
    after = base_condition_number(reg, base, better.configurations(device, t), *better.at(t)[1:])
    assert math.isfinite(before) and after <= before
    _, qd, qdd = better.at(np.arange(400) * better.period / 400)
    assert (np.abs(qd) <= np.array([2.0, 2.0, 2.0, 0.2]) + 1e-9).all()
    assert (np.abs(qdd) <= np.array([20.0, 20.0, 20.0, 2.0]) + 1e-9).all()


def test_an_excitation_outside_the_workspace_is_a_typed_error(device, setup):
    _, _, exc, _ = setup
    a, b = exc.a.copy(), exc.b.copy()
    a[3] *= 50.0  # the stroke far beyond its range
    with pytest.raises(UnreachablePose, match="leaves"):
        FourierExcitation(exc.base_frequency, exc.centre, a, b).trajectory(device, dt=4e-3)
    with pytest.raises(SingularConfigurationError, match="singularity index"):
        exc.trajectory(device, dt=4e-3, min_singularity_index=0.9)
    with pytest.raises(InputError, match="rate"):
        exc.trajectory(device, dt=4e-3, max_velocity=(1e-3, 1e-3, 1e-3, 1e-4))
    with pytest.raises(InputError, match="shape"):
        FourierExcitation(0.5, np.zeros(4), np.zeros((3, 2)), np.zeros((3, 2)))
    with pytest.raises(InputError, match="harmonics"):
        optimise_excitation(ClosedChainRegressor(device), setup[1], harmonics=1)


def test_noiseless_synthetic_data_give_the_true_base_parameters(setup):
    reg, base, exc, draw = setup
    p = true_parameters(reg, draw)
    fit = weighted_least_squares(base, _exact_data(reg, exc, p))
    beta = base.of(p)
    np.testing.assert_allclose(fit.beta, beta, rtol=0, atol=1e-7 * np.abs(beta).max())
    assert np.linalg.norm(fit.beta - beta) / np.linalg.norm(beta) < 1e-8


def test_the_filtered_pipeline_recovers_a_noiseless_log(device, setup):
    """A log made from the model itself (exact positions, efforts Y p): the filter and decimation keep beta."""
    reg, base, exc, draw = setup
    p = true_parameters(reg, draw)
    p[reg.coulomb_slice] = 0.0  # no stiction in this check: a smooth model
    dt = 2e-3
    t = np.arange(int(round(exc.period / dt)) + 1) * dt
    Q = exc.configurations(device, t)
    qa, qd, qdd = exc.at(t)
    tau = np.array([reg.regressor(q, v, a) @ p for q, v, a in zip(Q, qd, qdd, strict=True)]) / \
        device.transmission.ratios
    log = ExcitationLog(dt, t, qa, tau, Q[0])
    data = identification_data(reg, log, FilterSettings(delay=0.0, min_speed=(0.0, 0.0), decimation=4, trim=0.1))
    fit = weighted_least_squares(base, data)
    beta = base.of(p)
    rms_fit, rms_true = prediction_rms(base, data, fit.beta), prediction_rms(base, data, beta)
    assert (rms_true < 2e-3 * np.abs(data.b).reshape(-1, 4).std(axis=0)).all()  # the filter's own error is small
    assert (rms_fit <= rms_true * (1 + 1e-9)).all()
    # the well-excited parameters (relative standard deviation < 1 % with this data's residual) agree
    rel_sd = np.sqrt(np.diag(fit.covariance)) / np.maximum(np.abs(beta), 1e-12)
    good = rel_sd < 1e-2
    assert good.sum() >= 10
    np.testing.assert_allclose(fit.beta[good], beta[good], rtol=0.05)


def test_the_95_percent_intervals_cover_95_percent_under_white_noise(setup):
    reg, base, exc, draw = setup
    p = true_parameters(reg, draw)
    clean = _exact_data(reg, exc, p, samples=80)
    beta = base.of(p)
    rng = np.random.default_rng(0)
    sigma = np.array([2e-3, 2e-3, 3e-3, 0.05])[clean.joint]
    hits, sigmas = [], []
    for _ in range(60):
        noisy = IdentificationData(clean.Y, clean.b + sigma * rng.normal(size=clean.b.size), clean.joint, clean.t)
        fit = weighted_least_squares(base, noisy)
        hits.append(fit.covers(beta))
        sigmas.append(fit.sigma)
    # each joint's noise level found again (on average: 80 rows per joint, 71 parameters shared unevenly)
    np.testing.assert_allclose(np.mean(sigmas, axis=0), [2e-3, 2e-3, 3e-3, 0.05], rtol=0.2)
    coverage = float(np.mean(hits))
    assert 0.92 <= coverage <= 0.98, coverage


def test_typed_errors_for_a_log_with_nans_too_short_or_rank_deficient_data(device, setup):
    reg, base, exc, draw = setup
    t = np.arange(50) * 1e-3
    qa = np.tile(device.actuated(device.home()), (50, 1))
    bad = qa.copy()
    bad[7, 2] = np.nan
    with pytest.raises(InputError, match="sample 7"):
        ExcitationLog(1e-3, t, bad, np.zeros((50, 4)), device.home())
    with pytest.raises(InputError, match="too short"):
        identification_data(reg, ExcitationLog(1e-3, t, qa, np.zeros((50, 4)), device.home()))
    p = true_parameters(reg, draw)
    data = _exact_data(reg, exc, p, samples=120)
    with pytest.raises(InputError, match="too short"):
        weighted_least_squares(base, IdentificationData(data.Y[:40], data.b[:40], data.joint[:40], data.t[:10]))
    # only theta1 moves: most base parameters are never excited
    a, b = exc.a.copy(), exc.b.copy()
    a[1:], b[1:] = 0.0, 0.0
    still = _exact_data(reg, FourierExcitation(exc.base_frequency, exc.centre, a, b), p, samples=120)
    with pytest.raises(InputError, match="rank"):
        weighted_least_squares(base, still)
    nan = IdentificationData(data.Y, np.where(np.arange(data.b.size) == 3, np.nan, data.b), data.joint, data.t)
    with pytest.raises(InputError, match="finite"):
        weighted_least_squares(base, nan)


def test_log_cholesky_to_parameters_is_pinocchios_and_its_jacobian_the_finite_differences():
    theta = np.random.default_rng(2).normal(scale=0.5, size=(3, 10))
    p, dp = log_cholesky_to_parameters(theta, jacobian=True)
    for th, row in zip(theta, p, strict=True):
        np.testing.assert_allclose(row, pin.LogCholeskyParameters(th).toDynamicParameters(), rtol=1e-12, atol=1e-14)
        assert is_physically_consistent(row)
    h = 1e-6
    for k in range(10):
        e = np.zeros(10)
        e[k] = h
        fd = (log_cholesky_to_parameters(theta + e)[0] - log_cholesky_to_parameters(theta - e)[0]) / (2 * h)
        np.testing.assert_allclose(dp[:, :, k], fd, rtol=1e-6, atol=1e-8)


def test_the_consistent_fit_is_consistent_and_its_cost_between_the_least_squares_and_the_truths(device, setup):
    reg, base, exc, draw = setup
    p = true_parameters(reg, draw)
    clean = _exact_data(reg, exc, p, samples=80)
    sigma = np.array([2e-3, 2e-3, 3e-3, 0.05])[clean.joint]
    b = clean.b + sigma * np.random.default_rng(1).normal(size=clean.b.size)
    A, bw = clean.Y / sigma[:, None], b / sigma
    ls = float(np.sum((base.reduce(A) @ np.linalg.lstsq(base.reduce(A), bw, rcond=None)[0] - bw) ** 2))
    prior = reg.parameters_of(device.model).vector()
    fit = consistent_fit(reg, A, bw, prior, 1e-3)
    P = reg.split(fit.p)
    assert all(is_physically_consistent(row) for row in P.inertial if row[0] > 0)
    assert (P.coulomb >= 0).all() and (P.viscous >= 0).all() and (P.armature >= 0).all()
    truth = float(np.sum((A @ p - bw) ** 2))  # ~ the rows (chi-square): least squares fits some of the noise
    # the stated factor: within 15 % of the least squares' cost, and never worse than the (consistent) truth's
    assert ls <= fit.cost <= min(1.15 * ls, truth)
    np.testing.assert_allclose(fit.cost, np.sum((A @ fit.p - bw) ** 2), rtol=1e-9)
    # identify() on the same data: a model file the device loads
    data = IdentificationData(clean.Y, b, clean.joint, clean.t)
    wfit, cfit, model = identify(reg, base, data, prior=False)
    assert isinstance(model, IdentifiedModel)
    w = 1.0 / wfit.sigma[clean.joint]  # the estimate is the least squares weighted by its own residual levels
    by_hand = np.linalg.lstsq(base.reduce(clean.Y) * w[:, None], b * w, rcond=None)[0]
    np.testing.assert_allclose(wfit.beta, by_hand, rtol=1e-6, atol=1e-9 * np.abs(by_hand).max())
    assert all(is_physically_consistent(row) for row in model.inertial if row[0] > 0)
    dev = nhh_pin.Device(device.design, model)
    assert np.isfinite(dev.gravity_torques(device.home())).all()


@pytest.fixture(scope=MODULE_SCOPE)
def twin_run(device, setup):
    reg, base, exc, _ = setup
    twin = SimulatedDevice(device, device.home(), held_until=0.1, errors=TwinErrors(), seed=2)
    log = run_excitation(device, twin, exc.trajectory(device, periods=2))
    return twin, log


def test_on_the_realistic_twin_the_truth_explains_the_filtered_torques_and_the_fit_is_close(setup, twin_run):
    reg, base, _, _ = setup
    twin, log = twin_run
    assert log.t.size == 4001 and np.isfinite(log.tau).all()
    data = identification_data(reg, log, torque_constant_factor=twin.twin.torque_constant_factor)
    fit = weighted_least_squares(base, data)
    beta = base.of(true_parameters(reg, twin.twin))
    rms_true = prediction_rms(base, data, beta)
    scale = np.abs(data.b).reshape(-1, 4).std(axis=0)
    assert (rms_true < 0.15 * scale).all()  # the truth explains the filtered torques to within 15 % of their spread
    assert (prediction_rms(base, data, fit.beta) <= rms_true).all()  # least squares: in-sample at most the truth's
    # the large, well-excited parameters: the stroke's friction and the motors' Coulomb friction, within 10 %
    names = np.array(base.names)[base.independent]
    for name in ("coulomb.translation", "viscous.translation", "coulomb.leg1_theta"):
        i = int(np.flatnonzero(names == name)[0])
        assert fit.beta[i] == pytest.approx(beta[i], rel=0.1), name


def test_the_covariance_is_symmetric_positive_definite_on_a_poorly_conditioned_run_and_the_posterior_takes_it(
        setup, twin_run):
    # the first 40 samples of the run: a regressor condition above 5e5. The SVD route is symmetric to the bit; inv()
    # was not (on a knee twin's fit of condition 3.7e6, 1.8e-5 of asymmetry on the correlations, beyond what
    # gaussian_posterior accepts)
    reg, base, _, _ = setup
    twin, log = twin_run
    data = identification_data(reg, log, torque_constant_factor=twin.twin.torque_constant_factor)
    k = 40
    short = IdentificationData(data.Y[:4 * k], data.b[:4 * k], data.joint[:4 * k], data.t[:k])
    fit = weighted_least_squares(base, short)
    assert fit.condition > 5e5
    C = fit.covariance
    assert np.array_equal(C, C.T)
    d = np.sqrt(np.diag(C))
    assert np.linalg.eigvalsh(C / np.outer(d, d))[0] > 0
    # the same covariance by the normal equations (a second formulation), on the well-conditioned whole run
    whole = weighted_least_squares(base, data)
    Aw = base.reduce(data.Y) / whole.sigma[data.joint][:, None]
    white = data.b / whole.sigma[data.joint] - Aw @ whole.beta
    s2 = white @ white / (Aw.shape[0] - Aw.shape[1])
    np.testing.assert_allclose(whole.covariance, whole.inflation * s2 * np.linalg.inv(Aw.T @ Aw), rtol=1e-6,
                               atol=1e-9 * np.abs(whole.covariance).max())
    mean, sigma = parameter_prior(reg)
    B = base_matrix(base)
    beta, cov = gaussian_posterior(fit.beta, C, B @ mean, (B * sigma[None] ** 2) @ B.T)
    assert np.isfinite(beta).all() and np.isfinite(cov).all()


def test_where_the_model_holds_the_posteriors_intervals_are_not_too_narrow_on_the_twin(device, setup):
    # the realistic twin with its Coulomb friction zeroed (its masses, viscous friction, torque constants, current
    # noise, DAC, delay and encoders kept): the regressor then describes the plant but for the noise. The
    # posterior's 95 % intervals must not be too narrow: cover >= 90 %, normalised squared error <= 1.6 (2.8 and
    # 0.89 coverage on the same twin with its Coulomb friction: docs/identification.md). They are conservative
    # rather than exact (0.80 here): the stated prior is wider than the twin's own spread (alone it scores 0.27).
    # And the data, not the prior, make the estimate: its error is < 1/10 of the prior mean's (measured 1/24).
    reg, base, exc, _ = setup
    errors = TwinErrors(motor_coulomb=(0.0, 0.0), passive_coulomb=(0.0, 0.0), slide_coulomb=(0.0, 0.0))
    twin = SimulatedDevice(device, device.home(), held_until=0.1, errors=errors, seed=2)
    log = run_excitation(device, twin, exc.trajectory(device, periods=2))
    data = identification_data(reg, log, torque_constant_factor=twin.twin.torque_constant_factor)
    fit = weighted_least_squares(base, data)
    mean, sigma = parameter_prior(reg)
    B = base_matrix(base)
    beta, cov = gaussian_posterior(fit.beta, fit.covariance, B @ mean, (B * sigma[None] ** 2) @ B.T)
    truth = base.of(true_parameters(reg, twin.twin))
    e = beta - truth
    assert np.mean(np.abs(e) < 1.959963984540054 * np.sqrt(np.diag(cov))) >= 0.9
    assert e @ np.linalg.solve(cov, e) / e.size <= 1.6
    assert np.linalg.norm(e) < 0.1 * np.linalg.norm(B @ mean - truth)


def test_a_run_that_trips_the_tracking_stop_is_an_error(device, setup):
    _, _, exc, _ = setup
    from nhh_pin.control import PositionLoop, PositionSettings
    twin = SimulatedDevice(device, device.home(), held_until=0.1, errors=TwinErrors(), seed=1)
    tight = PositionLoop(device, PositionSettings(tracking_bound=(1e-5, 1e-5, 1e-5, 1e-6)))
    with pytest.raises(NhhError, match="tracking stop"):
        run_excitation(device, twin, exc.trajectory(device, periods=1), tight, settle=0.05)


def test_with_the_prior_the_fit_is_the_posterior_of_the_standard_parameters_and_the_map_beats_the_truth(device, setup):
    """Second formulation: least squares over all standard parameters with the prior as pseudo-rows, projected."""
    reg, base, exc, draw = setup
    p = true_parameters(reg, draw)
    clean = _exact_data(reg, exc, p, samples=160)
    level = np.array([2e-3, 2e-3, 3e-3, 0.05])
    coloured = _filtered_noise(np.random.default_rng(4), clean.b.size // 4, 4) * level  # the pipeline's colour
    data = IdentificationData(clean.Y, clean.b + coloured.ravel(), clean.joint, clean.t)
    post, cfit, model = identify(reg, base, data)
    ls = weighted_least_squares(base, data)
    assert ls.inflation > 1.3  # coloured: the likelihood's inflation matters below
    mean, sigma = parameter_prior(reg)
    # the likelihood: each joint's residual level, the residual's colour (the least squares' inflation)
    w = 1.0 / ls.sigma[data.joint] / np.sqrt(ls.inflation)
    # the least squares' covariance carries its whitened residual's variance s2 (~1): so do the stacked rows
    s2 = float(np.sum(((base.reduce(data.Y) @ ls.beta - data.b) * w) ** 2)) / (ls.rows - base.rank) * ls.inflation
    stacked = np.vstack([data.Y * w[:, None] / np.sqrt(s2), np.diag(1.0 / sigma)])
    rhs = np.concatenate([data.b * w / np.sqrt(s2), mean / sigma])
    p_post = np.linalg.lstsq(stacked, rhs, rcond=None)[0]
    # equal to a small fraction of each posterior deviation (the normal equations' round-off: cond(A) ~ 1e6)
    z = np.abs(post.beta - base.of(p_post)) / np.sqrt(np.diag(post.covariance))
    assert z.max() < 1e-2, z.max()
    beta = base.of(p)
    err = {k: np.linalg.norm(v - beta) / np.linalg.norm(beta) for k, v in
           (("ls", ls.beta), ("post", post.beta), ("map", base.of(cfit.p)))}
    assert err["post"] < 0.5 * err["ls"] and err["map"] < 0.5 * err["ls"], err
    # the truth is consistent: the maximum a posteriori over consistent parameters scores at least as well on the
    # negative log posterior, evaluated here from the data and the prior (not the fit's own cost)
    A, b = data.Y * w[:, None], data.b * w

    def neg_log_posterior(q):
        return float(np.sum((A @ q - b) ** 2) + np.sum(((q - mean) / sigma) ** 2))

    assert neg_log_posterior(cfit.p) <= neg_log_posterior(p)
    # with the residual's colour in the likelihood: better on it than the same fit that ignores the colour
    white = 1.0 / ls.sigma[data.joint]
    blind = consistent_fit(reg, data.Y * white[:, None], data.b * white, mean, 1.0, prior_sigma=sigma)
    assert neg_log_posterior(cfit.p) < neg_log_posterior(blind.p)
    # and it is near the posterior's estimate, within a few of its deviations (the consistency constraint moves it)
    z_map = np.abs(base.of(cfit.p) - post.beta) / np.sqrt(np.diag(post.covariance))
    assert z_map.max() < 3.0, z_map.max()
    assert all(is_physically_consistent(row) for row in model.inertial if row[0] > 0)
    with pytest.raises(InputError, match="prior_sigma"):
        consistent_fit(reg, A, b, mean, 1.0, prior_sigma=np.zeros(reg.n_parameters))
    with pytest.raises(InputError, match="ParameterPrior"):
        identify(reg, base, data, 1e-3)  # the old signature's prior_weight: refused, not read as True


def _filtered_noise(rng, n, columns):
    """White noise at 1 kHz through the pipeline's own filter (4th-order Butterworth at 20 Hz, zero phase),
    decimated by 10: the colour the twin's residual has. Unit variance."""
    import scipy.signal
    bf, af = scipy.signal.butter(4, 20.0, fs=1000.0)
    x = scipy.signal.filtfilt(bf, af, rng.normal(size=(10 * n + 600, columns)), axis=0)[300:-300:10][:n]
    return x / x.std(axis=0)


def test_the_intervals_stay_honest_when_the_residual_is_coloured_by_the_filter(setup):
    """Noise of the pipeline's own colour (not an AR(1)): the factor is its long-run variance ratio, measured here
    by a second route (the variance of block means of a long realisation), and the inflated intervals cover ~95 %
    where the white-noise ones do not."""
    reg, base, exc, draw = setup
    p = true_parameters(reg, draw)
    clean = _exact_data(reg, exc, p, samples=400)
    beta = base.of(p)
    rng = np.random.default_rng(1)
    long = _filtered_noise(rng, 100_000, 1)[:, 0]
    truth = float(np.var(long.reshape(500, 200).mean(axis=1)) * 200)  # block means: the long-run variance ratio
    acf = [float(np.dot(long[k:], long[:-k]) / np.dot(long, long)) for k in range(1, 6)]
    bartlett = 1 + 2 * sum((1 - k / 6) * r for k, r in enumerate(acf, start=1))  # what a 5-lag window can see
    level = np.array([2e-3, 2e-3, 3e-3, 0.05])
    n = clean.b.size // 4
    hits, hits_white, factors = [], [], []
    for _ in range(40):
        e = _filtered_noise(rng, n, 4)
        noisy = IdentificationData(clean.Y, clean.b + (e * level).ravel(), clean.joint, clean.t)
        fit = weighted_least_squares(base, noisy)
        hits.append(fit.covers(beta))
        half = fit.interval[:, 1] - fit.beta
        hits_white.append(np.abs(fit.beta - beta) <= half / np.sqrt(fit.inflation))
        factors.append(fit.inflation)
    assert 2.0 < truth < 4.0, truth  # ~2.9: the filter's correlation, 0.78 at lag one, negative lobes after
    # 2.06 against 2.56 (2026-12-24): the residual has lost the fitted share of the noise, and its correlation
    assert np.median(factors) == pytest.approx(bartlett, rel=0.25), (np.median(factors), bartlett)
    assert 0.9 <= float(np.mean(hits)) <= 0.99, np.mean(hits)
    assert float(np.mean(hits_white)) < 0.85, np.mean(hits_white)
    assert residual_inflation(rng.normal(size=4000), np.tile(np.arange(4), 1000)) < 1.1
    assert residual_inflation(np.zeros(8), np.tile(np.arange(4), 2)) == 1.0


def test_the_inflation_reads_lags_only_between_samples_that_far_apart():
    """An AR(1) residual (rho = 0.8) with 40 % of its samples dropped: with the times, only pairs k steps apart count
    at lag k and the factor is Bartlett's sum for that process, 1 + 2 sum (1 - k/6) 0.8^k; without them the pairs
    across gaps dilute it. Bad input is refused."""
    rng = np.random.default_rng(3)
    n, rho = 20000, 0.8
    e = np.empty(n)
    e[0] = rng.normal()
    for k in range(1, n):
        e[k] = rho * e[k - 1] + np.sqrt(1 - rho ** 2) * rng.normal()
    keep = np.sort(rng.choice(n, size=int(0.6 * n), replace=False))
    t = keep * 0.01
    res = np.repeat(e[keep], 4)  # four joints, the same series, rows interleaved as in IdentificationData
    joint = np.tile(np.arange(4), keep.size)
    with_t = residual_inflation(res, joint, t)
    expected = 1 + 2 * sum((1 - k / 6) * rho ** k for k in range(1, 6))
    assert with_t == pytest.approx(expected, rel=0.08), (with_t, expected)
    assert residual_inflation(res, joint) < 0.9 * with_t
    for bad, match in (((res, joint, t[:-1]), "one per row"), ((res, joint[:-1]), "entries"),
                       ((res * np.nan, joint, t), "finite"), ((res, joint + 1, t), "0-3"),
                       ((res, joint, t[::-1]), "increasing")):
        with pytest.raises(InputError, match=match):
            residual_inflation(*bad)
