"""The static-pose identification: the gravity fit, the payload's torque constants, the completion, the experiment.

The truth is the twin's plant (its own drawn inertias, through its constrained dynamics' gravity), never the
regressor that the fit uses.
"""

import numpy as np
import pytest

import nhh_pin
from nhh_pin.errors import IdentificationError, InputError
from nhh_pin.hardware import Payload, SimulatedDevice, TwinErrors
from nhh_pin.identification import (
    ClosedChainRegressor,
    StaticLog,
    base_parameters,
    complete_consistent,
    crossing,
    fit_gravity,
    fit_with_payload,
    frozen_friction_from,
    identified_model,
    run_on_twin,
    static_plan,
)
from nhh_pin.identification.static import DEFAULT_DELTA
from nhh_pin.model import IdentifiedModel


@pytest.fixture(scope="module")
def regressor(device):
    return ClosedChainRegressor(device)


@pytest.fixture(scope="module")
def base(regressor):
    return base_parameters(regressor, "gravity")


@pytest.fixture(scope="module")
def plan(device):
    return static_plan(device, 12, seed=5)


def _truth(device, regressor, base, seed):
    sim = SimulatedDevice(device, device.q_home, errors=TwinErrors(), seed=seed)
    beta = base.of(regressor.parameters_of(sim.twin.plant_model(device)).vector())
    return sim, beta


def _log(device, plan, torques, payload=None):
    """A log of exact poses (both sides the same reading) and given motor torques (N, 2, 4)."""
    qa = np.array([device.actuated(q) for q in plan.configurations])
    n = plan.n
    return StaticLog(device.design.design_vector, plan.poses, np.repeat(qa[:, None], 2, axis=1), torques,
                     np.zeros((n, 2, 4)), np.zeros((n, 2)), 0.1, payload=payload)


def _commands(device, sim, plan, rng, noise, friction=0.0):
    """What the twin's motors are commanded to hold its plant still, through its torque constants, +- friction."""
    out = np.empty((plan.n, 2, 4))
    f = sim.twin.torque_constant_factor
    for k, q in enumerate(plan.configurations):
        hold = sim.plant.gravity(q) / device.transmission.ratios / f
        band = friction * rng.uniform(0.5, 1.0, 4)
        out[k, 0] = hold + band + noise * rng.normal(size=4)   # arrived from below: friction held part of the load
        out[k, 1] = hold - band + noise * rng.normal(size=4)
    return out


def test_the_fit_recovers_the_twins_gravity_base_parameters(device, regressor, base, plan):
    rng = np.random.default_rng(0)
    sim, beta = _truth(device, regressor, base, 3)
    f = sim.twin.torque_constant_factor
    exact = fit_gravity(_log(device, plan, _commands(device, sim, plan, rng, 0.0)), regressor, base, f)
    np.testing.assert_allclose(exact.beta, beta, rtol=0, atol=1e-9 * np.abs(beta).max())
    # noisy torques: the intervals cover the truth about as often as they claim (over 40 draws x 8 parameters)
    covered, errors = [], []
    for _ in range(40):
        fit = fit_gravity(_log(device, plan, _commands(device, sim, plan, rng, 5e-4)), regressor, base, f)
        covered.append(fit.covers(beta))
        errors.append(fit.relative_error(beta))
    assert 0.9 <= np.mean(covered) <= 0.99
    assert np.median(errors) < 0.05
    assert fit.rows == 4 * plan.n and fit.dof == 4 * plan.n - base.rank


def test_the_robust_fit_resists_one_bad_pose(device, regressor, base, plan):
    rng = np.random.default_rng(9)
    sim, beta = _truth(device, regressor, base, 3)
    torques = _commands(device, sim, plan, rng, 2e-4)
    torques[3] += 0.01  # one pose 10 mN m off on every motor (a friction residual 50x the others)
    log = _log(device, plan, torques)
    f = sim.twin.torque_constant_factor
    plain = fit_gravity(log, regressor, base, f)
    robust = fit_gravity(log, regressor, base, f, robust=True)
    assert robust.relative_error(beta) < 0.3 * plain.relative_error(beta)


def test_the_both_side_average_removes_the_coulomb_bias(device, regressor, base, plan):
    rng = np.random.default_rng(1)
    sim, beta = _truth(device, regressor, base, 4)
    log = _log(device, plan, _commands(device, sim, plan, rng, 2e-4, friction=0.02))
    f = sim.twin.torque_constant_factor
    both = fit_gravity(log, regressor, base, f)
    single = fit_gravity(log, regressor, base, f, both_sides=False)
    assert both.relative_error(beta) < 0.1 * single.relative_error(beta)
    assert single.relative_error(beta) > 0.2  # the friction band is larger than the gravity torques


def test_the_payload_estimator_recovers_the_torque_constant_factors(device, regressor, base, plan):
    rng = np.random.default_rng(2)
    P = Payload(0.5)
    sim, beta = _truth(device, regressor, base, 5)
    loaded = SimulatedDevice(device, device.q_home, errors=TwinErrors(), seed=5, payload=P)
    f = sim.twin.torque_constant_factor
    assert np.abs(f - 1).max() > 0.01  # a twin whose constants are off
    log0 = _log(device, plan, _commands(device, sim, plan, rng, 0.0))
    log1 = _log(device, plan, _commands(device, loaded, plan, rng, 0.0), payload=P)
    exact = fit_with_payload(log0, log1, regressor, base)
    np.testing.assert_allclose(exact.torque_constant_factor, f, rtol=1e-9)
    np.testing.assert_allclose(exact.beta, beta, rtol=0, atol=1e-8 * np.abs(beta).max())
    noisy = fit_with_payload(_log(device, plan, _commands(device, sim, plan, rng, 2e-4)),
                             _log(device, plan, _commands(device, loaded, plan, rng, 2e-4), payload=P), regressor, base)
    assert np.abs(noisy.torque_constant_factor / f - 1).max() < 0.01
    assert np.all(np.abs(noisy.torque_constant_factor - f) <= 1.5 * noisy.factor_half_width + 1e-12)
    # without the payload's rows the nominal-constant fit is biased by the factors
    assert fit_gravity(log0, regressor, base).relative_error(beta) > 10 * exact.relative_error(beta) + 1e-6
    with pytest.raises(InputError, match="payload"):
        fit_with_payload(log1, log0, regressor, base)


def test_bad_logs_are_typed_errors(device, regressor, base, plan):
    rng = np.random.default_rng(3)
    sim, _ = _truth(device, regressor, base, 3)
    torques = _commands(device, sim, plan, rng, 1e-4)
    bad = torques.copy()
    bad[2, 1, 0] = np.nan
    with pytest.raises(InputError, match="non-finite values at pose 2"):
        fit_gravity(_log(device, plan, bad), regressor, base)
    log = _log(device, plan, torques)
    with pytest.raises(IdentificationError, match="rows for 8"):
        fit_gravity(log.select([0]), regressor, base)
    same = log.select([4] * plan.n)  # every pose the same: rank 4 at most
    with pytest.raises(IdentificationError, match="rank-deficient"):
        fit_gravity(same, regressor, base)
    with pytest.raises(IdentificationError, match="degree of freedom|rank-deficient"):
        fit_gravity(log.select([0, 1]), regressor, base)
    with pytest.raises(InputError, match="shape"):
        StaticLog(device.design.design_vector, plan.poses, np.zeros((3, 2, 4)), torques, torques, np.zeros((plan.n, 2)), 0.1)


def test_the_completion_is_consistent_and_the_device_it_loads_holds_the_plant(device, regressor, base, plan, tmp_path):
    sim, beta = _truth(device, regressor, base, 6)
    p = complete_consistent(regressor, base, beta)
    np.testing.assert_allclose(base.of(p), beta, rtol=0, atol=1e-12)
    ident = identified_model(device, regressor, p, sim.twin.torque_constant_factor, "test")
    path = tmp_path / "twin.identified.toml"
    ident.save(path)
    dev = nhh_pin.load(identified=IdentifiedModel.load(path))
    scale = np.abs(sim.plant.gravity(device.q_home)).max()
    for q in plan.configurations[:4]:
        # the identified gravity equals the plant's (its own inertias) to rounding; the CAD's does not
        np.testing.assert_allclose(dev.gravity_torques(q), sim.plant.gravity(q), rtol=0, atol=1e-9 * scale)
        assert np.abs(device.gravity_torques(q) - sim.plant.gravity(q)).max() > 1e-4 * scale
    np.testing.assert_array_equal(dev.identified.torque_constant_factor, sim.twin.torque_constant_factor)


def test_a_crossing_is_straight_at_constant_rate_between_its_ramps(device, plan):
    a, b = plan.approach[0]
    traj = crossing(device, a, b, 0.5, 0.05)
    qa0, qa1 = device.actuated(a), device.actuated(b)
    np.testing.assert_allclose(traj.q[-1], qa1, atol=1e-9)
    np.testing.assert_allclose(traj.q[0], qa0, atol=1e-12)
    mid = traj.qd[60:-60]
    np.testing.assert_allclose(mid, np.broadcast_to(mid[0], mid.shape), rtol=1e-9)
    # the rates integrate to the positions (a second formulation: the trapezoid rule)
    np.testing.assert_allclose(traj.q[0] + np.cumsum((traj.qd[1:] + traj.qd[:-1]) / 2 * traj.dt, axis=0), traj.q[1:],
                               atol=1e-9)
    with pytest.raises(InputError, match="duration > 2 ramp"):
        crossing(device, a, b, 0.1, 0.05)


def test_the_experiment_on_the_twin_averages_the_coulomb_friction_away(device):
    """A short run: per pose, the both-side torque is much nearer the plant's holding torque than either side."""
    plan = static_plan(device, 2, seed=11)
    log, sim = run_on_twin(device, plan, seed=3)
    assert log.duration < 8.0 and log.n == 2
    f = sim.twin.torque_constant_factor
    qa, both = log.both_sides()
    for k in range(log.n):
        q = device.fk(qa[k], q_guess=plan.configurations[k])
        truth = sim.plant.gravity(q) / device.transmission.ratios / f
        single = np.abs(log.torque[k] - truth).max(axis=1)
        assert np.abs(both[k] - truth).max() < 0.25 * single.min()
        assert single.min() > 5e-3  # the friction band: several mN m each side
    assert np.all(log.torque_std > 0)
    # the band is the plant's friction against the crossing's motion, paid by the motors: S^T c sign(S qa_dot)
    band = log.friction_band()
    for k in range(log.n):
        q = device.fk(qa[k], q_guess=plan.configurations[k])
        S = device.velocity_map(q)
        paid = S.T @ (sim.twin.coulomb * np.sign(S @ DEFAULT_DELTA)) / device.transmission.ratios / f
        np.testing.assert_allclose(band[k], np.abs(paid), rtol=0.12, atol=1e-3)
        assert band[k, 3] * device.transmission.ratios[3] > 2.0  # the shaft's 2-7 N
    ff = frozen_friction_from(log, device)
    np.testing.assert_allclose(ff, 1.25 * device.transmission.ratios * band.max(axis=0), rtol=1e-12)
    for margin in (0.0, 0.9, float("nan")):
        with pytest.raises(InputError, match="margin"):
            frozen_friction_from(log, device, margin=margin)
    with pytest.raises(InputError, match="at least 2 poses"):
        frozen_friction_from(log.select([0]), device)
    with pytest.raises(InputError, match="expected a Device"):
        frozen_friction_from(log, None)
    torque = log.torque.copy()
    torque[1, 0, 2] = np.nan
    bad = StaticLog(log.design_vector, log.poses, log.qa, torque, log.torque_std, log.t, log.window)
    with pytest.raises(InputError, match="non-finite values at pose 1"):
        frozen_friction_from(bad, device)
    with pytest.raises(InputError, match="measured on the design"):
        frozen_friction_from(log, nhh_pin.load(nhh_pin.Design(a=0.05)))
