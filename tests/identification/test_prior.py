"""The stated prior: its means and deviations from the CAD by a second route, its honesty on the twin, the posterior."""

import numpy as np
import pytest

from nhh_pin.errors import InputError
from nhh_pin.hardware import TwinErrors
from nhh_pin.identification import (
    ClosedChainRegressor,
    ParameterPrior,
    base_parameters,
    gaussian_posterior,
    parameter_prior,
    true_parameters,
)
from nhh_pin.identification.pipeline import cad_prior


@pytest.fixture(scope="module")
def reg(device):
    return ClosedChainRegressor(device)


def test_the_means_are_the_cads_bodies_and_the_typical_friction_through_the_ratios(device, reg):
    mean, sigma = parameter_prior(reg)
    model = device.model
    for j in range(1, model.njoints):  # second route: Pinocchio's Inertia of each body, not the parameter vector
        body = model.inertias[j]
        m, c = body.mass, np.asarray(body.lever)
        row = slice(10 * (j - 1), 10 * j)
        np.testing.assert_allclose(mean[row][:4], [m, *(m * c)], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(sigma[row][0], 0.15 * m, rtol=1e-12)
        np.testing.assert_allclose(sigma[row][1:4], np.sqrt((m * 0.005) ** 2 + (0.15 * m * c) ** 2), rtol=1e-12,
                                   atol=1e-15)
        trace_c = float(np.trace(body.inertia))
        lever = float(np.linalg.norm(c))
        expected = 0.2 * trace_c / 2 + m * (2 * lever * 0.005 + 0.005 ** 2) + 0.15 * m * lever ** 2
        np.testing.assert_allclose(sigma[row][4:], expected, rtol=1e-9)
    ratios = device.transmission.ratios
    act = reg.actuated_v
    np.testing.assert_allclose(mean[reg.coulomb_slice][act], 0.02 * ratios)
    np.testing.assert_allclose(mean[reg.viscous_slice][act], 3e-4 * ratios ** 2)
    passive = np.setdiff1d(np.arange(reg.nv), act)
    slide = passive[reg.prismatic[passive]]
    assert slide.size == 1
    assert mean[reg.coulomb_slice][slide[0]] == 0.2 and mean[reg.viscous_slice][slide[0]] == 0.03
    np.testing.assert_allclose(mean[reg.armature_slice], model.armature[act])
    assert (sigma > 0).all()


def test_the_twins_parameters_lie_within_three_deviations_of_the_stated_prior(device, reg):
    """The default prior is honest for the realistic twin: every drawn parameter within 3 sigma, over 10 seeds."""
    mean, sigma = parameter_prior(reg)
    worst = 0.0
    for seed in range(10):
        p = true_parameters(reg, TwinErrors().draw(device, seed))
        worst = max(worst, float(np.max(np.abs(p - mean) / sigma)))
    assert worst <= 3.0, worst


def test_the_gaussian_posterior_is_the_stacked_least_squares():
    rng = np.random.default_rng(2)
    A = rng.normal(size=(30, 5))
    b = rng.normal(size=30)
    s = 0.3
    L = rng.normal(size=(5, 5)) + 3 * np.eye(5)
    P = L @ L.T
    b0 = rng.normal(size=5)
    beta_ls = np.linalg.lstsq(A, b, rcond=None)[0]
    mean, cov = gaussian_posterior(beta_ls, s ** 2 * np.linalg.inv(A.T @ A), b0, P)
    Pi_half = np.linalg.cholesky(np.linalg.inv(P)).T  # Pi = Pi_half^T Pi_half
    stacked = np.vstack([A / s, Pi_half])
    direct = np.linalg.lstsq(stacked, np.concatenate([b / s, Pi_half @ b0]), rcond=None)[0]
    np.testing.assert_allclose(mean, direct, rtol=1e-10)
    np.testing.assert_allclose(cov, np.linalg.inv(stacked.T @ stacked), rtol=1e-9)
    with pytest.raises(InputError, match="finite"):
        gaussian_posterior(beta_ls * np.nan, np.eye(5), b0, P)


def test_the_static_prior_is_the_cad_tolerances_formula_on_the_gravity_base_parameters(device, reg):
    """Second route: the static prior's own formula (15 % of each mass, 5 mm of each centre of mass), written out."""
    base = base_parameters(reg, "gravity")
    beta0, P = cad_prior(reg, base)
    B = np.array([base.of(e) for e in np.eye(reg.n_parameters)]).T
    sd = np.zeros(reg.n_parameters)
    for j in range(1, device.model.njoints):
        body = device.model.inertias[j]
        m, h = body.mass, body.mass * np.asarray(body.lever)
        sd[10 * (j - 1)] = 0.15 * m
        sd[10 * (j - 1) + 1:10 * (j - 1) + 4] = np.sqrt((m * 0.005) ** 2 + (0.15 * h) ** 2)
    assert not B[:, reg.armature_slice].any() and not B[:, reg.coulomb_slice].any()  # gravity: bodies only
    np.testing.assert_allclose(P, (B * sd ** 2) @ B.T, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(beta0, B @ reg.parameters_of(device.model).vector(), rtol=1e-12, atol=1e-15)
    with pytest.raises(InputError, match="mass_scale"):
        cad_prior(reg, base, mass_scale=0.0)


def test_what_the_cad_does_not_know_is_wide_and_a_massless_body_stays_zero(reg):
    cad = reg.parameters_of(reg.device.model).vector()
    cad[reg.armature_slice.start] = 0.0  # a CAD without the first rotor
    cad[10:20] = 0.0  # the second body massless
    cad[1:4] = 0.0  # the first body's centre of mass at its origin: still known to 5 mm
    mean, sigma = parameter_prior(reg, cad=cad)
    ratio = reg.device.transmission.ratios[0]  # unknown: a rotor of 1e-4 kg m^2 at the shaft, reflected
    assert sigma[reg.armature_slice.start] == pytest.approx(1e-4 * ratio ** 2, rel=1e-12)
    assert sigma[reg.armature_slice.start] > 5 * reg.parameters_of(reg.device.model).vector()[reg.armature_slice][0]
    np.testing.assert_array_equal(sigma[10:20], 1e-12)
    np.testing.assert_allclose(sigma[1:4], cad[0] * 0.005, rtol=1e-12)
    np.testing.assert_array_equal(mean[10:20], 0.0)
    bad = cad.copy()
    bad[0] = -0.1
    with pytest.raises(InputError, match="masses"):
        parameter_prior(reg, cad=bad)
    with pytest.raises(InputError, match="cad"):
        parameter_prior(reg, cad=cad[:-1])
    with pytest.raises(InputError, match="ParameterPrior"):
        parameter_prior(reg, prior=0.2)


def test_a_posterior_with_bad_covariances_or_no_information_is_refused():
    eye = np.eye(3)
    beta, cov = gaussian_posterior(np.ones(3), np.float32(2.0) * eye, np.zeros(3), 2.0 * eye)
    np.testing.assert_allclose(beta, 0.5)
    np.testing.assert_allclose(cov, eye)
    with pytest.raises(InputError, match="shape"):
        gaussian_posterior(np.ones(3), np.eye(2), np.zeros(3), eye)
    with pytest.raises(InputError, match="beta_prior"):
        gaussian_posterior(np.ones(3), eye, np.zeros(4), eye)
    with pytest.raises(InputError, match="negative variances"):
        gaussian_posterior(np.ones(3), np.diag([1.0, -1.0, 1.0]), np.zeros(3), eye)
    with pytest.raises(InputError, match="negative variances"):  # a tiny negative variance too: not round-off
        gaussian_posterior([1e-6, 2e-6], np.diag([1e-12, -1e-9]), [0, 0], np.diag([1e-12, 1e-12]))
    # positive semi-definite to round-off (an eigenvalue of -1e-9): the prior still informs every direction
    almost = np.array([[1.0, 1.0 + 1e-9], [1.0 + 1e-9, 1.0]])
    mean, cov = gaussian_posterior([1.0, 1.0], almost, [0.0, 0.0], np.eye(2))
    assert np.isfinite(mean).all() and (np.linalg.eigvalsh(cov) > 0).all()
    with pytest.raises(InputError):
        gaussian_posterior([], np.zeros((0, 0)), [], np.zeros((0, 0)))
    with pytest.raises(InputError, match="positive semi-definite"):
        gaussian_posterior(np.ones(3), eye + np.triu(np.ones((3, 3)), 1), np.zeros(3), eye)
    with pytest.raises(InputError, match="improper"):  # the third direction: neither source informs it
        gaussian_posterior(np.ones(3), np.diag([1.0, 1.0, 0.0]), np.zeros(3), np.diag([1.0, 0.0, 0.0]))


@pytest.mark.parametrize("field", ["mass", "com", "inertia", "armature", "motor_coulomb", "slide_viscous"])
@pytest.mark.parametrize("value", [0.0, -0.1, float("nan"), float("inf")])
def test_a_prior_that_is_not_positive_and_finite_is_refused(field, value):
    with pytest.raises(InputError, match=field):
        ParameterPrior(**{field: value})


def test_a_prior_takes_numpy_numbers_but_not_booleans_or_strings():
    assert ParameterPrior(mass=np.float64(0.1), com=np.int64(1)).mass == 0.1
    for value in (True, "0.1", None):
        with pytest.raises(InputError, match="mass"):
            ParameterPrior(mass=value)
