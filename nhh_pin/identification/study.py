"""The dynamic identification measured on realistic twins: per seed, how close, how honest, how predictive.

:func:`identification_run` does one seed on one design: an excitation optimised for the base regressor
(:func:`~nhh_pin.identification.excitation.optimise_excitation`, seed ``seed``) and a held-out one (seed
``seed + 1000``), each run on the same realistic twin (``TwinErrors()`` drawn from ``seed``) under
:class:`~nhh_pin.control.position.PositionLoop`; the identification (:func:`~nhh_pin.identification.dynamic.identify`)
on the first, the prediction on the second. It reports (:class:`RunResult`):

* ``relative_error``: ``|beta_hat - beta| / |beta|``, ``beta`` the base parameters of the twin's true standard
  parameters (:func:`~nhh_pin.identification.dynamic.true_parameters`) by the same projection, ``beta_hat`` the
  weighted least squares'; ``posterior_error`` the same for the least squares combined with the stated prior
  (:func:`~nhh_pin.identification.dynamic.identify`), ``consistent_error`` for the base parameters of the
  consistent model (the maximum a posteriori one with the prior);
* ``coverage``: the fraction of the base parameters whose true value lies in its 95 % interval (the posterior's
  with the prior, the least squares' without; both carry the residual's correlation in time,
  :func:`~nhh_pin.identification.dynamic.residual_inflation`); ``normalised_error``: the same estimate's
  ``(beta_hat - beta)^T Sigma^-1 (beta_hat - beta) / rank`` (about 1 for honest intervals, above 1 for too narrow
  ones);
* ``rms_ratio``: per joint, the held-out torque-prediction RMS of the least squares' base parameters over the RMS
  of the true ones, on the same filtered data; ``consistent_rms_ratio`` the same for the consistent model;
* ``consistent``: every massive link of the consistent fit physically consistent (pseudo-inertia positive
  definite), and the fit's data cost over the unconstrained least squares' (``cost_ratio``, the same weights);
  ``solver_converged``: whether the consistent fit's solver met its tolerance within its budget (on the twins it
  stops at the budget, 200 evaluations, with an error that 1000 or 3000 evaluations do not change);
* the simulated time [s] and the compute time [s].
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..hardware import SimulatedDevice, TwinErrors
from ..model import Device, IdentifiedModel, is_physically_consistent
from .base import base_parameters
from .dynamic import (
    FilterSettings,
    identification_data,
    identify,
    prediction_rms,
    run_excitation,
    true_parameters,
    weighted_least_squares,
)
from .excitation import optimise_excitation
from .prior import ParameterPrior
from .regressor import ClosedChainRegressor

__all__ = ["RunResult", "identification_run"]

Vector = NDArray[np.float64]


@dataclass(frozen=True)
class RunResult:
    """One seed's figures (module docstring); ``rms_ratio`` (4,), the others scalars; ``model`` the identified model."""

    seed: int
    relative_error: float
    posterior_error: float
    consistent_error: float
    coverage: float
    rms_ratio: Vector
    consistent_rms_ratio: Vector
    consistent: bool
    cost_ratio: float
    condition: float
    simulated_time: float
    compute_time: float
    rows: int
    model: IdentifiedModel | None = None
    solver_converged: bool = True
    normalised_error: float = float("nan")


def identification_run(device: Device, seed: int, periods: int = 2, held_out_periods: int = 1,
                       base_frequency: float = 0.2, harmonics: int = 5, max_evaluations: int = 60,
                       settings: FilterSettings | None = None, known_torque_constants: bool = True,
                       torque_constant_factor: ArrayLike | None = None, prior: ParameterPrior | bool = True,
                       errors: TwinErrors | None = None) -> RunResult:
    """Identify the realistic twin of ``seed`` on ``device`` and measure it (module docstring).

    ``errors``: the twin's (default ``TwinErrors()``; e.g. its Coulomb friction zeroed, to see the pipeline where
    the regressor describes the plant but for the noise).

    ``known_torque_constants``: the torque constants' factors are the twin's (standing for the payload
    experiment that identifies them); otherwise ``torque_constant_factor`` (default 1). ``prior``: as
    :func:`~nhh_pin.identification.dynamic.identify`'s.
    """
    t_start = time.perf_counter()
    reg = ClosedChainRegressor(device)
    base = base_parameters(reg, "dynamic")
    exc = optimise_excitation(reg, base, base_frequency, harmonics, seed=seed, max_evaluations=max_evaluations,
                              samples=60)
    held = optimise_excitation(reg, base, base_frequency, harmonics, seed=seed + 1000, max_evaluations=0, samples=60)
    traj, traj_h = exc.trajectory(device, periods), held.trajectory(device, held_out_periods)
    errors = TwinErrors() if errors is None else errors
    twin = SimulatedDevice(device, device.home(), held_until=0.1, errors=errors, seed=seed)
    draw = twin.twin
    assert draw is not None
    factor = draw.torque_constant_factor if known_torque_constants else \
        np.ones(4) if torque_constant_factor is None else np.asarray(torque_constant_factor, dtype=float)
    log = run_excitation(device, twin, traj)
    simulated = twin.t
    twin_h = SimulatedDevice(device, device.home(), held_until=0.1, errors=errors, seed=seed)
    log_h = run_excitation(device, twin_h, traj_h)
    simulated += twin_h.t
    data = identification_data(reg, log, settings, factor)
    data_h = identification_data(reg, log_h, settings, factor)
    fit, cfit, model = identify(reg, base, data, prior, torque_constant_factor=factor, source=f"twin seed {seed}")
    ls = weighted_least_squares(base, data)
    beta = base.of(true_parameters(reg, draw))
    w = 1.0 / ls.sigma[data.joint]
    ls_cost = float(np.sum(((base.reduce(data.Y) @ ls.beta - data.b) * w) ** 2))
    consistent = all(is_physically_consistent(row) for row in model.inertial if row[0] > 0)
    truth_rms = prediction_rms(base, data_h, beta)
    beta_c = base.of(cfit.p)
    c_cost = float(np.sum(((base.reduce(data.Y) @ beta_c - data.b) * w) ** 2))  # the same weights as ls_cost
    norm = float(np.linalg.norm(beta))
    e = fit.beta - beta
    normalised = float(e @ np.linalg.solve(fit.covariance, e)) / e.size
    return RunResult(seed, float(np.linalg.norm(ls.beta - beta)) / norm, float(np.linalg.norm(fit.beta - beta)) / norm,
                     float(np.linalg.norm(beta_c - beta)) / norm, float(fit.covers(beta).mean()),
                     prediction_rms(base, data_h, ls.beta) / truth_rms, prediction_rms(base, data_h, beta_c) / truth_rms,
                     consistent, c_cost / ls_cost, fit.condition,
                     float(simulated), time.perf_counter() - t_start, fit.rows, model, cfit.converged, normalised)
