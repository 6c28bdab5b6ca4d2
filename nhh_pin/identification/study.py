"""The dynamic identification measured on realistic twins: per seed, how close, how honest, how predictive.

:func:`identification_run` does one seed on one design: an excitation optimised for the base regressor
(:func:`~nhh_pin.identification.excitation.optimise_excitation`, seed ``seed``) and a held-out one (seed
``seed + 1000``), each run on the same realistic twin (``TwinErrors()`` drawn from ``seed``) under
:class:`~nhh_pin.control.position.PositionLoop`; the identification (:func:`~nhh_pin.identification.dynamic.identify`)
on the first, the prediction on the second. It reports (:class:`RunResult`):

* ``relative_error``: ``|beta_hat - beta| / |beta|``, ``beta`` the base parameters of the twin's true standard
  parameters (:func:`~nhh_pin.identification.dynamic.true_parameters`) by the same projection, ``beta_hat`` the
  weighted least squares'; ``consistent_error`` the same for the base parameters of the consistent model;
* ``coverage``: the fraction of the base parameters whose true value lies in its 95 % interval;
* ``rms_ratio``: per joint, the held-out torque-prediction RMS of the least squares' base parameters over the RMS
  of the true ones, on the same filtered data; ``consistent_rms_ratio`` the same for the consistent model;
* ``consistent``: every massive link of the consistent fit physically consistent (pseudo-inertia positive
  definite), and the fit's data cost over the unconstrained least squares';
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
from .dynamic import FilterSettings, identification_data, identify, prediction_rms, run_excitation, true_parameters
from .excitation import optimise_excitation
from .regressor import ClosedChainRegressor

__all__ = ["RunResult", "identification_run"]

Vector = NDArray[np.float64]


@dataclass(frozen=True)
class RunResult:
    """One seed's figures (module docstring); ``rms_ratio`` (4,), the others scalars; ``model`` the identified model."""

    seed: int
    relative_error: float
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


def identification_run(device: Device, seed: int, periods: int = 2, held_out_periods: int = 1,
                       base_frequency: float = 0.2, harmonics: int = 5, max_evaluations: int = 60,
                       settings: FilterSettings | None = None, known_torque_constants: bool = True,
                       torque_constant_factor: ArrayLike | None = None) -> RunResult:
    """Identify the realistic twin of ``seed`` on ``device`` and measure it (module docstring).

    ``known_torque_constants``: the torque constants' factors are the twin's (standing for the payload
    experiment that identifies them); otherwise ``torque_constant_factor`` (default 1).
    """
    t_start = time.perf_counter()
    reg = ClosedChainRegressor(device)
    base = base_parameters(reg, "dynamic")
    exc = optimise_excitation(reg, base, base_frequency, harmonics, seed=seed, max_evaluations=max_evaluations,
                              samples=60)
    held = optimise_excitation(reg, base, base_frequency, harmonics, seed=seed + 1000, max_evaluations=0, samples=60)
    traj, traj_h = exc.trajectory(device, periods), held.trajectory(device, held_out_periods)
    twin = SimulatedDevice(device, device.home(), held_until=0.1, errors=TwinErrors(), seed=seed)
    draw = twin.twin
    assert draw is not None
    factor = draw.torque_constant_factor if known_torque_constants else \
        np.ones(4) if torque_constant_factor is None else np.asarray(torque_constant_factor, dtype=float)
    log = run_excitation(device, twin, traj)
    simulated = twin.t
    twin_h = SimulatedDevice(device, device.home(), held_until=0.1, errors=TwinErrors(), seed=seed)
    log_h = run_excitation(device, twin_h, traj_h)
    simulated += twin_h.t
    data = identification_data(reg, log, settings, factor)
    data_h = identification_data(reg, log_h, settings, factor)
    fit, cfit, model = identify(reg, base, data, torque_constant_factor=factor, source=f"twin seed {seed}")
    beta = base.of(true_parameters(reg, draw))
    w = 1.0 / fit.sigma[data.joint]
    ls_cost = float(np.sum(((base.reduce(data.Y) @ fit.beta - data.b) * w) ** 2))
    consistent = all(is_physically_consistent(row) for row in model.inertial if row[0] > 0)
    truth_rms = prediction_rms(base, data_h, beta)
    beta_c = base.of(cfit.p)
    return RunResult(seed, float(np.linalg.norm(fit.beta - beta) / np.linalg.norm(beta)),
                     float(np.linalg.norm(beta_c - beta) / np.linalg.norm(beta)), float(fit.covers(beta).mean()),
                     prediction_rms(base, data_h, fit.beta) / truth_rms, prediction_rms(base, data_h, beta_c) / truth_rms,
                     consistent, cfit.cost / ls_cost, fit.condition,
                     float(simulated), time.perf_counter() - t_start, fit.rows, model)
