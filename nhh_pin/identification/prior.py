"""What a lab knows before the experiment: the CAD within stated tolerances, the friction's order of magnitude.

An identification experiment sees some combinations of the parameters well and others barely (the passive slide
moves at ~1 mm/s, its friction's column is noise; a 21 g body's inertia is below the torque noise). Least
squares then hands those directions the noise, and a model file says a passive joint has 35 N s/m of viscous
friction. Labs state what they knew before: the CAD to its tolerances, the bearings' friction to their
datasheets' order of magnitude. :class:`ParameterPrior` is that statement, :func:`parameter_prior` turns it into
a mean and a standard deviation per standard parameter of a :class:`ClosedChainRegressor`, independent
Gaussians, and :func:`gaussian_posterior` combines a least-squares estimate of the base parameters with it
(``beta_post = (C^-1 + P^-1)^-1 (C^-1 beta_hat + P^-1 beta_0)``, ``P = B diag(sigma^2) B^T``): what the data pin
down stays the data's, what they do not see stays near what was known.

The defaults are the tolerances the realistic twin draws its errors within (:class:`~nhh_pin.hardware.TwinErrors`:
15 % of a mass, 5 mm of a centre of mass, 20 % of a principal inertia; friction levels within the twin's ranges),
stated with a margin: a friction prior's mean is the range's middle and its standard deviation the middle
itself, so zero friction lies one deviation below and three times the middle two above.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from ..validation import as_array, as_positive, as_vector
from .regressor import ClosedChainRegressor

__all__ = ["ParameterPrior", "gaussian_posterior", "parameter_prior"]

Vector = NDArray[np.float64]


@dataclass(frozen=True)
class ParameterPrior:
    """Stated prior knowledge of the parameters (module docstring); every value > 0.

    Attributes
    ----------
    mass : float
        Relative standard deviation of each body's mass (default 0.15).
    com : float
        Standard deviation of each centre of mass's position [m] (default 5 mm).
    inertia : float
        Relative standard deviation of each body's rotational inertia about its centre of mass (default 0.2).
    armature : float
        Relative standard deviation of each motor's reflected rotor inertia (default 0.2).
    motor_coulomb, motor_viscous : float
        Typical Coulomb [N m] and viscous [N m s/rad] friction at a motor's shaft (0.02, 3e-4): the mean and the
        standard deviation at the motor's joint, through its transmission ratio ``r`` (``x r``, ``x r^2``).
    passive_coulomb, passive_viscous : float
        The same at a passive revolute joint (0.02 N m, 3e-4 N m s/rad).
    slide_coulomb, slide_viscous : float
        The same at a passive prismatic joint (0.2 N, 0.03 N s/m).
    """

    mass: float = 0.15
    com: float = 0.005
    inertia: float = 0.20
    armature: float = 0.20
    motor_coulomb: float = 0.02
    motor_viscous: float = 3e-4
    passive_coulomb: float = 0.02
    passive_viscous: float = 3e-4
    slide_coulomb: float = 0.2
    slide_viscous: float = 0.03

    def __post_init__(self) -> None:
        for f in fields(self):
            as_positive(getattr(self, f.name), f"ParameterPrior.{f.name}", "the attribute's unit")


#: the standard deviation of a rotor inertia whose CAD value is zero (a CAD without rotors) [kg m^2 at the motor's
#: shaft, reflected to the joint by the ratio squared]: the CAD does not know it; wide, about ten times the nHH's
#: rotors' (1e-5 kg m^2)
_UNKNOWN_ROTOR = 1e-4
#: the standard deviation of a massless body's ten parameters: held at zero, as consistent_fit holds them
_HELD = 1e-12


def parameter_prior(regressor: ClosedChainRegressor, prior: ParameterPrior | None = None,
                    cad: ArrayLike | None = None) -> tuple[Vector, Vector]:
    """The prior's mean and standard deviation (n_parameters,) each, in ``regressor``'s parameter order.

    Mean: the CAD's bodies and armature (``cad``, default the regressor's device), the typical friction.
    Standard deviations, per body of mass ``m``, first moment ``h = m c``, inertia ``I_c`` about its centre of
    mass (``prior`` the tolerances):

    * mass ``mass m``; first moment ``sqrt((m com)^2 + (mass |h_i|)^2)``;
    * each entry of the inertia about the body's origin, ``inertia tr(I_c) / 2`` (the largest principal moment's
      scale) plus the parallel axis's share, ``m (2 |c| com + com^2) + mass m |c|^2``;
    * armature ``armature`` times the CAD's armature; friction the typical level (mean and deviation alike, module
      docstring);

    an armature that is zero in the CAD is unknown: deviation a rotor's 1e-4 kg m^2 times the ratio squared
    (kg m^2 or kg at the joint), wide; a massless body stays at
    zero (deviations 1e-12), as :func:`~nhh_pin.identification.consistency.consistent_fit` holds it (a massive body's
    deviations are > 0 by construction: ``com`` > 0).

    Raises
    ------
    InputError
        ``cad`` not (n_parameters,) finite, with a negative mass or armature; ``prior`` not a ``ParameterPrior``.
    """
    if cad is None:
        p = regressor.parameters_of(regressor.device.model).vector()
    else:
        p = as_vector(cad, regressor.n_parameters, "cad").copy()
        if (p[regressor.inertial_slice][::10] < 0).any() or (p[regressor.armature_slice] < 0).any():
            raise InputError("parameter_prior: the CAD's masses and armatures must be >= 0")
    if prior is not None and not isinstance(prior, ParameterPrior):
        raise InputError(f"parameter_prior: expected a ParameterPrior or None, got {type(prior).__name__}")
    s = prior or ParameterPrior()
    body = p[regressor.inertial_slice].reshape(regressor.bodies, 10)
    m, h = body[:, 0], body[:, 1:4]
    c = np.divide(h, m[:, None], out=np.zeros_like(h), where=m[:, None] > 0)
    c2 = np.sum(c ** 2, axis=1)
    # the inertia about the centre of mass: I_O - m (|c|^2 1 - c c^T); its trace is the largest moment's scale
    trace_o = body[:, 4] + body[:, 6] + body[:, 9]
    trace_c = np.maximum(trace_o - 2.0 * m * c2, 0.0)
    sig = np.empty_like(body)
    sig[:, 0] = s.mass * m
    sig[:, 1:4] = np.sqrt((m[:, None] * s.com) ** 2 + (s.mass * h) ** 2)
    c_norm = np.sqrt(c2)
    sig[:, 4:] = (s.inertia * trace_c / 2.0 + m * (2.0 * c_norm * s.com + s.com ** 2) + s.mass * m * c2)[:, None]
    sig[m <= 0] = _HELD
    sigma = np.empty(regressor.n_parameters)
    sigma[regressor.inertial_slice] = sig.ravel()
    arm = s.armature * p[regressor.armature_slice]
    ratios = np.asarray(regressor.device.transmission.ratios, dtype=float)
    sigma[regressor.armature_slice] = np.where(arm > 0, arm, _UNKNOWN_ROTOR * ratios ** 2)
    coulomb = np.where(regressor.prismatic, s.slide_coulomb, s.passive_coulomb)
    viscous = np.where(regressor.prismatic, s.slide_viscous, s.passive_viscous)
    coulomb[regressor.actuated_v] = s.motor_coulomb * ratios
    viscous[regressor.actuated_v] = s.motor_viscous * ratios ** 2
    p[regressor.coulomb_slice], p[regressor.viscous_slice] = coulomb, viscous
    sigma[regressor.coulomb_slice], sigma[regressor.viscous_slice] = coulomb, viscous
    return p, sigma


def gaussian_posterior(beta: ArrayLike, covariance: ArrayLike, beta_prior: ArrayLike,
                       prior_covariance: ArrayLike) -> tuple[Vector, Vector]:
    """The posterior mean (r,) and covariance (r, r) of a measurement ``beta ~ N(truth, covariance)`` and a prior.

    ``beta`` (r,) and ``covariance`` (r, r): the measurement; ``beta_prior`` (r,) and ``prior_covariance`` (r, r):
    the prior ``N(beta_prior, prior_covariance)``; both covariances symmetric positive semi-definite, in the
    parameters' units squared. ``cov = (C^-1 + P^-1)^-1``, ``mean = cov (C^-1 beta + P^-1 beta_prior)``, with
    pseudo-inverses of the matrices scaled to a unit diagonal. A pseudo-inverse reads a covariance's null direction
    as carrying no information (zero precision), so a covariance must not be singular where it means "known
    exactly": state a small variance there. A direction that neither informs has no posterior: an error.

    Raises
    ------
    InputError
        Shapes that do not agree, non-finite values, a covariance that is not symmetric positive semi-definite, or
        a direction that neither the measurement nor the prior informs.
    """
    b = as_vector(beta, max(int(np.size(beta)), 1), "beta")
    r = b.size
    C = _covariance(covariance, r, "covariance")
    b0 = as_vector(beta_prior, r, "beta_prior")
    P = _covariance(prior_covariance, r, "prior_covariance")
    Ci, Pi = _scaled_pinv(C), _scaled_pinv(P)
    information = Ci + Pi
    d = _unit_scaling(information)
    ev = np.linalg.eigvalsh(information / np.outer(d, d))
    if ev[0] <= 1e-12 * max(ev[-1], 1e-300):
        raise InputError("gaussian_posterior: a direction of the parameters is informed neither by the measurement "
                         "nor by the prior (both covariances singular there): the posterior is improper")
    cov = _scaled_pinv(information)
    cov = 0.5 * (cov + cov.T)
    return cov @ (Ci @ b + Pi @ b0), cov


def _covariance(value: ArrayLike, r: int, name: str) -> Vector:
    """``value`` as a finite symmetric positive semi-definite (r, r) matrix, or InputError.

    To round-off: 1e-6 of asymmetry and -1e-8 of eigenvalue on its correlations (a covariance from the inverse of a
    matrix of condition ~1e6 is that far from exact).
    """
    M = as_array(value, (r, r), name)
    if (np.diag(M) < 0).any():
        raise InputError(f"gaussian_posterior: {name} has negative variances on its diagonal: {np.diag(M).tolist()}")
    d = _unit_scaling(M)
    S = M / np.outer(d, d)
    if not np.allclose(S, S.T, rtol=0.0, atol=1e-6) or np.linalg.eigvalsh(0.5 * (S + S.T))[0] < -1e-8:
        raise InputError(f"gaussian_posterior: {name} is not symmetric positive semi-definite")
    return 0.5 * (M + M.T)


def _unit_scaling(M: Vector) -> Vector:
    """The square roots of ``M``'s diagonal, 1 where it is zero: ``M / outer(d, d)`` has a unit diagonal."""
    d = np.sqrt(np.clip(np.diag(M), 0.0, None))
    return np.where(d > 0, d, 1.0)


def _scaled_pinv(M: Vector) -> Vector:
    """The pseudo-inverse of a symmetric positive semi-definite ``M``, computed on its unit-diagonal scaling.

    Variances of 1e-10 beside 1e4: the unscaled pseudo-inverse would lose the small ones to its cut-off.
    """
    d = _unit_scaling(M)
    w, V = np.linalg.eigh(0.5 * (M + M.T) / np.outer(d, d))
    # eigenvalues at or below round-off (negative ones included: PSD to round-off) carry no information
    keep = w > max(float(w[-1]), 0.0) * M.shape[0] * np.finfo(float).eps * 10
    inverse = (V[:, keep] / w[keep]) @ V[:, keep].T
    return inverse / np.outer(d, d)
