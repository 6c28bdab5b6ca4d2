"""From the static experiment's logs to the identified model, in one call: what ``nhh-identify`` and the studies run.

:func:`identify_static`: the torque-constant factors and the gravity base parameters from a log without and
one with a known payload (:func:`~nhh_pin.identification.payload.fit_with_payload`), their physically
consistent completion near the CAD (:func:`~nhh_pin.identification.gravity.complete_consistent`), and the
:class:`~nhh_pin.model.IdentifiedModel` that :class:`~nhh_pin.Device` loads. :func:`predicted_torques` gives
the motor torques [N m] a model predicts at a log's poses (the figure of measured against predicted).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import scipy.stats
from numpy.typing import ArrayLike, NDArray

from ..errors import IdentificationError, InputError
from ..model import Device, IdentifiedModel
from ..validation import as_positive
from .base import BaseParameters, base_parameters
from .gravity import GravityFit, base_matrix, complete_consistent, gravity_rows, identified_model
from .payload import fit_with_payload, payload_torques
from .prior import ParameterPrior, gaussian_posterior, parameter_prior
from .regressor import ClosedChainRegressor
from .static import StaticLog

__all__ = ["StaticIdentification", "cad_prior", "identify_static", "predicted_torques", "with_prior"]

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class StaticIdentification:
    """What :func:`identify_static` found.

    Attributes
    ----------
    fit : GravityFit
        The gravity base parameters [kg m; kg for a mass] and torque-constant factors with their 95 % intervals
        (with the CAD's prior unless ``prior=False``).
    model : IdentifiedModel
        Their consistent completion (the file ``Device`` loads).
    base : BaseParameters
        The gravity base parameters' definition (names: :meth:`BaseParameters.describe`).
    regressor : ClosedChainRegressor
        The device's regressor.
    least_squares : GravityFit
        The least squares alone (the data's estimate, before the prior).
    """

    fit: GravityFit
    model: IdentifiedModel
    base: BaseParameters
    regressor: ClosedChainRegressor
    least_squares: GravityFit


def cad_prior(regressor: ClosedChainRegressor, base: BaseParameters, mass_scale: float = 0.15,
              com_scale: float = 0.005) -> tuple[Array, Array]:
    """The CAD's gravity base parameters (rank,) and their prior covariance (rank, rank) [kg^2 m^2, kg^2].

    Each body's mass independently uncertain by ``mass_scale`` of the CAD's, each first moment ``m c`` by
    ``sqrt((m com_scale)^2 + (mass_scale |m c|)^2)`` (a centre of mass known to ``com_scale`` [m]): the
    tolerances a lab would state for a CAD, here the realistic twin's stated errors (``TwinErrors``' 15 %,
    5 mm). Through the base parameters' combinations: ``Sigma = B diag(sigma^2) B^T``
    (:func:`~nhh_pin.identification.prior.parameter_prior`).

    Raises
    ------
    InputError
        ``mass_scale`` or ``com_scale`` not a finite number > 0 (a zero tolerance would read as "unknown" to the
        posterior's pseudo-inverse, not as "exact").
    """
    as_positive(mass_scale, "cad_prior: mass_scale", "relative")
    as_positive(com_scale, "cad_prior: com_scale", "m")
    p, sigma = parameter_prior(regressor, ParameterPrior(mass=mass_scale, com=com_scale))
    B = base_matrix(base)
    return B @ p, (B * sigma[None] ** 2) @ B.T


def with_prior(fit: GravityFit, beta_prior: ArrayLike, prior_covariance: ArrayLike, confidence: float = 0.95) -> GravityFit:
    """The fit combined with a Gaussian prior on the base parameters: the posterior mean, covariance, intervals.

    The least-squares estimate is a measurement ``beta_hat ~ N(beta, C)``; with the prior ``N(beta_0, P)``,
    ``beta_post = (C^-1 + P^-1)^-1 (C^-1 beta_hat + P^-1 beta_0)``. What the data pin down (``C`` small) stays the
    data's; what they barely see (``cor_x.mz``, ``platform_ux.mz`` from static poses: intervals of ~1e-2 kg m for
    values of ~1e-5) stays near the CAD instead of taking the noise. Intervals: normal quantile.
    """
    beta, cov = gaussian_posterior(fit.beta, fit.covariance, beta_prior, prior_covariance)
    z = float(scipy.stats.norm.ppf(0.5 + confidence / 2))
    return dataclasses.replace(fit, beta=beta, covariance=cov, half_width=z * np.sqrt(np.clip(np.diag(cov), 0, None)))


def identify_static(device: Device, log: StaticLog, loaded: StaticLog, source: str = "",
                    guesses: ArrayLike | None = None, prior: bool = True) -> StaticIdentification:
    """The identified model of ``device`` from a static log ``log`` and one with a payload, ``loaded``.

    Parameters
    ----------
    device : Device
        The CAD model the experiment was planned on (its design must be the logs').
    log, loaded : StaticLog
        Without and with a known payload (``loaded.payload``).
    source : str
        Free text stored in the model (how it was obtained).
    guesses : array_like, optional
        (N, nq) configurations near each pose of ``log`` (the assembly mode; default the poses' inverse kinematics).
    prior : bool
        Combine the least squares with the CAD's prior (:func:`cad_prior`, :func:`with_prior`; default) or
        take the least squares alone (:attr:`StaticIdentification.least_squares` is always the latter).

    Raises
    ------
    InputError
        Logs of another design, with NaNs, without (or both with) a payload.
    IdentificationError
        Too few poses, a rank-deficient experiment, or a model outside the CAD's plausible bounds
        (:meth:`~nhh_pin.model.IdentifiedModel.check_plausible`: the data did not pin it down).
    """
    if not isinstance(device, Device):
        raise InputError(f"device: expected an nhh_pin.Device, got {type(device).__name__}")
    for name, lg in (("log", log), ("loaded", loaded)):
        if not isinstance(lg, StaticLog):
            raise InputError(f"{name}: expected a StaticLog, got {type(lg).__name__}")
        lg.check_device(device, name)
    reg = ClosedChainRegressor(device)
    base = base_parameters(reg, "gravity")
    ls = fit_with_payload(log, loaded, reg, base, guesses=guesses)
    fit = with_prior(ls, *cad_prior(reg, base)) if prior else ls
    p = complete_consistent(reg, base, fit.beta)
    model = identified_model(device, reg, p, fit.torque_constant_factor, source)
    try:
        model.check_plausible([device.model.inertias[j] for j in range(1, device.model.njoints)],
                              device.transmission.reflected_inertia)
    except InputError as exc:
        raise IdentificationError(f"identify_static: the experiment's model is not plausible ({exc}); the "
                                  f"{log.n} poses do not pin the base parameters down (their 95 % half-widths: "
                                  f"{np.round(fit.half_width, 6).tolist()}): more poses") from exc
    return StaticIdentification(fit, model, base, reg, ls)


def predicted_torques(identification: StaticIdentification, log: StaticLog, beta: ArrayLike,
                      torque_constant_factor: ArrayLike) -> Array:
    """The motor torque commands (N, 4) [N m] that base parameters ``beta`` and factors predict at ``log``'s poses.

    What the controller commands (nominal torque constants) to hold the chain, and the log's payload if it
    carried one, at the encoders' two-side mean readings: ``(Y_g beta + payload) / f``.
    """
    reg, base = identification.regressor, identification.base
    b = np.asarray(beta, dtype=float).reshape(base.rank)
    f = np.asarray(torque_constant_factor, dtype=float).reshape(4)
    qa, _ = log.both_sides()
    guesses = np.array([reg.device.ik(*p) for p in log.poses])
    tau = gravity_rows(reg, base, qa, guesses) @ b
    if log.payload is not None:
        tau = tau + payload_torques(reg, log.payload, qa, guesses)
    return np.asarray(tau / f[None], dtype=float)
