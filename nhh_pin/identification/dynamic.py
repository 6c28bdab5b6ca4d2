"""Dynamic identification from an excitation run: the log, its filtering, weighted least squares, the model.

**The run** (:func:`run_excitation`): a device behind the driver protocol (:class:`~nhh_pin.hardware.SimulatedDevice`:
the realistic twin) under :class:`~nhh_pin.control.position.PositionLoop`, homed, moved to the excitation's
start, settled, then following it; every cycle logs the encoders' joint values [rad x 3, m] and the motor
torques the loop **commanded** [N m] (:class:`ExcitationLog`). Nothing of the plant is read.

**The filtering** (:class:`FilterSettings`, :func:`identification_data`), stated:

* the positions: a Butterworth low-pass of order ``order`` at ``cutoff`` [Hz], zero-phase
  (``scipy.signal.filtfilt``: forward and backward, so the amplitude response is squared and there is no lag);
  rates and accelerations by central differences (``numpy.gradient``) of the filtered positions;
* the torques: the commanded motor torques times the torque constants' factors (identified elsewhere, e.g. by
  a payload experiment; default 1) and the transmission's ratios [N m x 3, N], shifted by the drive's latency
  ``delay`` [cycles] (one cycle of actuation delay plus half a cycle of the zero-order hold: 1.5), then the
  **same** filter (parallel filtering: what it does to the torques it does to the regressor's columns, which are
  filtered too, so the Coulomb columns' steps at velocity reversals are smoothed alike on both sides);
* decimation by ``decimation`` (100 Hz from 1 kHz, above twice the cutoff) after trimming ``trim`` [s] at both
  ends (the filter's edges).

**The estimate** (:func:`weighted_least_squares`): ordinary least squares on the base regressor, then weighted
least squares with each joint's rows divided by its residual standard deviation (two passes), the covariance
``kappa s^2 (A^T A)^-1`` of the weighted problem and 95 % confidence intervals ``beta_hat +- 1.96 sigma``. The
factor ``kappa`` >= 1 (:func:`residual_inflation`) is the residual's correlation in time: the filter colours
whatever the model leaves (noise, the friction's shape near a reversal), and the independent-noise covariance would
claim 1.3-2.4 times too little variance on the twins (their residuals' long-run variance ratios). A log with
non-finite values, or an excitation too short (fewer rows than parameters) or rank deficient raises
:class:`~nhh_pin.errors.InputError`.

**The model** (:func:`identify`): the estimate combined with the stated prior
(:class:`~nhh_pin.identification.prior.ParameterPrior`: the CAD within its tolerances, the friction's order of
magnitude; :func:`~nhh_pin.identification.prior.gaussian_posterior`), and the physically consistent parameters
that maximise the same posterior (:func:`~nhh_pin.identification.consistency.consistent_fit` on the whitened
data, weight 1), as an :class:`~nhh_pin.model.IdentifiedModel`.

**The truth** (:func:`true_parameters`): the realistic twin's plant inertias (:attr:`TwinDraw.inertias`), the
armature (the plant keeps the model's), its Coulomb and viscous friction per tree joint, at the joints (motor
friction reflected), in the regressor's parameter vector. The twin's Coulomb friction is ``c tanh(w / v_s)``
with ``v_s`` = 1e-4 rad/s (1e-5 m/s); the regressor's is the same function with its own ``v_s`` (1e-3 rad/s,
1e-4 m/s): the columns differ only while a joint turns slower than a few ``v_s``, a few milliseconds per
reversal, and the parameters ``c`` and ``b`` are the same numbers.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from ..control import JointTrajectory, PositionLoop, PositionSettings
from ..errors import InputError, NhhError
from ..hardware import DeployedLoop, Encoders, SimulatedDevice, TwinDraw
from ..model import Device, IdentifiedModel
from ..validation import as_positive, as_vector
from .base import BaseParameters
from .consistency import ConsistentFit, consistent_fit
from .gravity import base_matrix
from .prior import ParameterPrior, gaussian_posterior, parameter_prior
from .regressor import ClosedChainRegressor
from .static import EXPERIMENT_SINGULARITY_INDEX

__all__ = ["INFLATION_LAGS", "DynamicFit", "ExcitationLog", "FilterSettings", "IdentificationData", "identification_data",
           "identify", "prediction_rms", "residual_inflation", "run_excitation", "true_parameters",
           "weighted_least_squares"]

Vector = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class ExcitationLog:
    """What an excitation run recorded, one row per cycle from the trajectory's start.

    Attributes
    ----------
    dt : float
        The cycle [s].
    t : numpy.ndarray
        (n,) time stamps [s] from the trajectory's start.
    qa : numpy.ndarray
        (n, 4) the encoders' joint values ``(theta1, theta2, theta3, T)`` [rad x 3, m].
    tau : numpy.ndarray
        (n, 4) the commanded motor torques [N m].
    start : numpy.ndarray
        (nq,) the reference's configuration at the start (a warm start for the forward kinematics).
    """

    dt: float
    t: Vector
    qa: Vector
    tau: Vector
    start: Vector

    def __post_init__(self) -> None:
        object.__setattr__(self, "dt", as_positive(self.dt, "dt", "s"))
        n = np.shape(self.t)[0] if np.ndim(self.t) == 1 else -1
        for name, shape in (("qa", (n, 4)), ("tau", (n, 4))):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != shape:
                raise InputError(f"ExcitationLog.{name}: expected shape {shape}, got {a.shape}")
            bad = np.argwhere(~np.isfinite(a))
            if bad.size:
                k, j = (int(x) for x in bad[0])
                raise InputError(f"ExcitationLog.{name}: sample {k} joint {j} is not finite ({a[k, j]!r}): the log "
                                 "has a gap or a fault; cut it out before identifying")


@dataclass(frozen=True)
class FilterSettings:
    """The stated filtering (module docstring).

    Butterworth of ``order`` at ``cutoff`` [Hz], zero-phase, on positions and torques alike; ``decimation``
    (samples); ``trim`` [s] at each end; the drive's ``delay`` [cycles]; samples where an actuated joint turns
    slower than ``min_speed`` [rad/s, m/s] left out (stiction near reversals: the Coulomb friction there is
    anywhere between its two levels, not the model's sign).
    """

    cutoff: float = 20.0
    order: int = 4
    decimation: int = 10
    trim: float = 0.3
    delay: float = 1.5
    min_speed: tuple[float, float] = (0.05, 0.02)

    def __post_init__(self) -> None:
        as_positive(self.cutoff, "FilterSettings.cutoff", "Hz")
        for name, low in (("order", 1), ("decimation", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
                raise InputError(f"FilterSettings.{name}: expected an integer >= {low}, got {v!r}")
        if not (isinstance(self.min_speed, tuple) and len(self.min_speed) == 2
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0
                        for v in self.min_speed)):
            raise InputError(f"FilterSettings.min_speed: expected (rad/s, m/s) >= 0, got {self.min_speed!r}")
        for name in ("trim", "delay"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0):
                raise InputError(f"FilterSettings.{name}: expected a finite value >= 0, got {v!r}")


@dataclass(frozen=True, eq=False)
class IdentificationData:
    """Filtered, decimated rows (module docstring): ``b = Y p`` with ``Y`` the (full) regressor.

    Attributes
    ----------
    Y : numpy.ndarray
        (rows, n_parameters) the filtered regressor, 4 rows per kept sample (joints in order).
    b : numpy.ndarray
        (rows,) the filtered joint efforts [N m x 3, N].
    joint : numpy.ndarray
        (rows,) the joint (0-3) of each row.
    t : numpy.ndarray
        (samples,) the kept samples' times [s].
    """

    Y: Vector
    b: Vector
    joint: NDArray[np.int_]
    t: Vector


def run_excitation(device: Device, twin: SimulatedDevice, trajectory: JointTrajectory, loop: PositionLoop | None = None,
                   settle: float = 0.3) -> ExcitationLog:
    """Home ``twin``, move to ``trajectory``'s start, settle ``settle`` [s], follow it, logging every cycle.

    ``loop``: default position control with plans allowed to
    :data:`~nhh_pin.identification.static.EXPERIMENT_SINGULARITY_INDEX` (the excitations are designed for twice it
    on their coarse samples, :func:`~nhh_pin.identification.optimise_excitation`).

    Raises
    ------
    NhhError
        The homing failed, the trajectory was refused, or the tracking stop tripped (the message says when).
    """
    loop = loop or PositionLoop(device, PositionSettings(min_singularity_index=EXPERIMENT_SINGULARITY_INDEX))
    deployed = DeployedLoop(loop, Encoders.for_device(device), twin.drive)
    deployed.home(twin)
    first = device.pose(trajectory.configurations[0])
    plan = loop.move_to((first.psi, first.theta, first.phi, first.T))
    for _ in range(plan.samples + int(round(settle / trajectory.dt))):
        deployed.cycle(twin)
    loop.follow(trajectory)
    t0 = twin.t
    t, qa, tau = np.empty(trajectory.samples), np.empty((trajectory.samples, 4)), np.empty((trajectory.samples, 4))
    for k in range(trajectory.samples):
        reading = twin.read()
        t[k] = reading.t - t0
        qa[k] = deployed.encoders.to_joint(reading.counts)
        tau[k] = loop.step(qa[k], reading.t, reading.imu)
        twin.write(twin.drive.currents(tau[k]))
        if loop.stop is not None:
            raise NhhError(f"the excitation tripped the tracking stop at t = {t[k]:.3f} s: {loop.stop.message}")
    return ExcitationLog(trajectory.dt, t, qa, tau, trajectory.configurations[0].copy())


def identification_data(regressor: ClosedChainRegressor, log: ExcitationLog, settings: FilterSettings | None = None,
                        torque_constant_factor: ArrayLike = (1.0, 1.0, 1.0, 1.0)) -> IdentificationData:
    """The filtered, decimated regressor and efforts of ``log`` (module docstring).

    Raises
    ------
    InputError
        A log too short for the filter, bad settings or factors.
    UnreachablePose
        A filtered sample that does not assemble.
    """
    s = settings or FilterSettings()
    factor = as_vector(torque_constant_factor, 4, "torque_constant_factor")
    if not (factor > 0).all():
        raise InputError(f"torque_constant_factor: expected positive factors, got {factor.tolist()}")
    dt, n = log.dt, log.t.size
    if s.cutoff >= 0.5 / dt:
        raise InputError(f"FilterSettings.cutoff: {s.cutoff} Hz is not below the Nyquist frequency {0.5 / dt:.0f} Hz")
    bf, af = scipy.signal.butter(s.order, s.cutoff, fs=1.0 / dt)
    pad = 3 * (max(len(af), len(bf)) - 1)
    edge = int(round(s.trim / dt))
    if n <= max(pad, 2 * edge + 3):
        raise InputError(f"the log has {n} samples: too short for the filter (order {s.order}) and the trim "
                         f"({edge} samples at each end)")
    dev = regressor.device
    qf = scipy.signal.filtfilt(bf, af, log.qa, axis=0)
    qd = np.gradient(qf, dt, axis=0, edge_order=2)
    qdd = np.gradient(qd, dt, axis=0, edge_order=2)
    idx = np.arange(n, dtype=float)
    shifted = np.column_stack([np.interp(idx - s.delay, idx, log.tau[:, j]) for j in range(4)])
    efforts = scipy.signal.filtfilt(bf, af, shifted * factor * dev.transmission.ratios, axis=0)
    guess = log.start
    Y = np.empty((n, 4, regressor.n_parameters))
    for k in range(n):
        guess = dev.fk(qf[k], q_guess=guess)
        Y[k] = regressor.regressor(guess, qd[k], qdd[k])
    Yf = scipy.signal.filtfilt(bf, af, Y, axis=0)
    keep = np.arange(edge, n - edge, s.decimation)
    floor = np.array([s.min_speed[0]] * 3 + [s.min_speed[1]])
    keep = keep[(np.abs(qd[keep]) > floor).all(axis=1)]  # no sample near a reversal (stiction)
    return IdentificationData(Yf[keep].reshape(-1, regressor.n_parameters), efforts[keep].ravel(),
                              np.tile(np.arange(4), keep.size), log.t[keep].copy())


@dataclass(frozen=True, eq=False)
class DynamicFit:
    """The weighted least squares on the base parameters (module docstring).

    Attributes
    ----------
    beta : numpy.ndarray
        (rank,) the base parameters' estimate.
    covariance : numpy.ndarray
        (rank, rank) its covariance.
    sigma : numpy.ndarray
        (4,) each joint's residual standard deviation [N m x 3, N] (the weights' inverse).
    condition : float
        Condition number of the weighted base regressor, its columns divided by the unweighted ones' norms.
    rows : int
        Rows fitted.
    inflation : float
        The factor (>= 1) the least squares' covariance carries for the residual's correlation in time
        (:func:`residual_inflation`; a posterior's covariance, :func:`identify`, is built from that one).
    """

    beta: Vector
    covariance: Vector
    sigma: Vector
    condition: float
    rows: int
    inflation: float = 1.0

    @property
    def interval(self) -> Vector:
        """(rank, 2) the 95 % confidence intervals ``beta +- 1.96 sqrt(diag(covariance))``."""
        half = 1.959963984540054 * np.sqrt(np.clip(np.diag(self.covariance), 0.0, None))
        return np.column_stack([self.beta - half, self.beta + half])

    def covers(self, beta: ArrayLike) -> NDArray[np.bool_]:
        """Which of the base parameters ``beta`` (rank,) lie inside their interval."""
        b = as_vector(beta, self.beta.size, "beta")
        return (b >= self.interval[:, 0]) & (b <= self.interval[:, 1])


def weighted_least_squares(base: BaseParameters, data: IdentificationData, passes: int = 2) -> DynamicFit:
    """WLS of ``data`` on ``base``'s base regressor, weights from each joint's residual std (module docstring).

    Raises
    ------
    InputError
        Non-finite data, fewer rows than base parameters, or a rank-deficient base regressor (an excitation too
        short or too poor: the message gives the rank).
    """
    A = base.reduce(data.Y)
    b = np.asarray(data.b, dtype=float)
    if not (np.isfinite(A).all() and np.isfinite(b).all()):
        raise InputError("weighted_least_squares: the data are not finite (a log with NaNs?)")
    rows, r = A.shape
    if rows < 2 * r:
        raise InputError(f"weighted_least_squares: {rows} rows for {r} base parameters: the excitation is too short "
                         f"(at least {2 * r} rows needed)")
    norms = np.linalg.norm(A, axis=0)
    sv = np.linalg.svd(A / np.where(norms > 0, norms, 1.0), compute_uv=False)
    rank = int(np.sum(sv > 1e-10 * sv[0])) if norms.min() > 0 else int(np.sum(norms > 0))
    if rank < r:
        raise InputError(f"weighted_least_squares: the base regressor has rank {rank} < {r}: the excitation does not "
                         "excite every base parameter (longer, richer trajectory needed)")
    w = np.ones(rows)
    sigma = np.ones(4)
    for _ in range(max(1, int(passes))):
        beta = np.linalg.lstsq(A * w[:, None], b * w, rcond=None)[0]
        res = b - A @ beta
        dof = 1.0 - r / rows  # each joint's share of the residual's degrees of freedom (unbiased variance)
        sigma = np.array([np.sqrt(np.mean(res[data.joint == j] ** 2) / dof) for j in range(4)])
        sigma = np.maximum(sigma, 1e-12 * max(float(sigma.max()), 1e-300))
        w = 1.0 / sigma[data.joint]
    Aw, bw = A * w[:, None], b * w
    beta = np.linalg.lstsq(Aw, bw, rcond=None)[0]
    white = bw - Aw @ beta
    s2 = float(np.sum(white ** 2)) / (rows - r)
    inflation = residual_inflation(white, data.joint, data.t)
    # (A^T A)^-1 = V diag(1 / s^2) V^T from the SVD of the column-scaled rows: symmetric to the bit and positive
    # (semi-)definite to round-off, where inv() of the normal matrix was not (a knee twin's fit of regressor
    # condition 3.7e6: 1.8e-5 of asymmetry on the correlations, which the posterior refused)
    _, svw, Vt = np.linalg.svd(Aw / norms, full_matrices=False)
    X = Vt.T / svw
    cov = inflation * s2 * (X @ X.T) / np.outer(norms, norms)
    cov = 0.5 * (cov + cov.T)
    return DynamicFit(beta, cov, sigma, float(svw[0] / svw[-1]), rows, inflation)


#: the long-run variance's window [samples]: the filtered residual's correlation has died out by then (the 20 Hz
#: zero-phase filter at 100 Hz: 0.78, 0.30, -0.08, -0.16 at lags 1-4 for white noise through it)
INFLATION_LAGS = 5


def residual_inflation(residual: ArrayLike, joint: ArrayLike, t: ArrayLike | None = None,
                       lags: int = INFLATION_LAGS) -> float:
    """The variance factor (>= 1) of a least-squares estimate whose residuals are correlated in time.

    ``residual`` (rows,): the weighted residual, each joint's rows in time order (``joint`` (rows,), 0-3). Per
    joint, its long-run variance ratio ``1 + 2 sum_k (1 - k / (L + 1)) rho_k`` over lags ``k = 1..L``
    (``L = lags``, Bartlett's weights, Newey and West 1987), at least 1: the factor by which a sum over
    correlated samples varies more than over as many independent ones, which is the factor of a coefficient's
    variance when the regressor's columns vary slowly against the correlation's length (a band-limited
    excitation's do). Pooled over the joints by their rows; ~1 for white residuals.

    ``t`` (samples,) [s], optional: the samples' times, every joint having one row per sample
    (:class:`IdentificationData`). Then a pair counts at lag ``k`` only if it is ``k`` median steps apart (to half
    a step): where samples were dropped, the rows on either side of the gap are not neighbours. Without ``t`` the
    rows are taken as evenly spaced.

    Raises
    ------
    InputError
        Non-finite residuals or times, joints outside 0-3, ``joint`` not the residual's size, ``t`` not one time per
        row of each joint or not increasing, ``lags`` < 1.
    """
    e = np.asarray(residual, dtype=float).ravel()
    j = np.asarray(joint).ravel()
    if j.shape != e.shape:
        raise InputError(f"residual_inflation: joint has {j.size} entries for {e.size} residuals")
    if not np.isfinite(e).all():
        raise InputError("residual_inflation: the residual is not finite")
    if j.size and not np.isin(j, np.arange(4)).all():
        raise InputError(f"residual_inflation: joints must be 0-3, got {sorted(set(j.tolist()) - {0, 1, 2, 3})}")
    if int(lags) < 1:
        raise InputError(f"residual_inflation: lags must be >= 1, got {lags!r}")
    L = int(lags)
    tt = None
    if t is not None:
        tt = np.asarray(t, dtype=float).ravel()
        if any(int(np.sum(j == k)) not in (0, tt.size) for k in range(4)):
            raise InputError(f"residual_inflation: t has {tt.size} times, not one per row of each joint")
        if not np.isfinite(tt).all() or (tt.size > 1 and not (np.diff(tt) > 0).all()):
            raise InputError("residual_inflation: t must be finite and increasing")
    factor, rows = 0.0, 0
    for k in range(4):
        x = e[j == k]
        if x.size < 3 or not np.any(x):
            continue
        x = x - x.mean()
        if tt is None:
            steps = np.arange(x.size, dtype=float)
        else:
            steps = tt / float(np.median(np.diff(tt)))
        ratio = 1.0
        for lag in range(1, min(L, x.size - 1) + 1):
            pair = np.abs(steps[lag:] - steps[:-lag] - lag) < 0.5
            a, b = x[:-lag][pair], x[lag:][pair]
            power = 0.5 * float(np.dot(a, a) + np.dot(b, b))
            if power > 0:
                ratio += 2.0 * (1.0 - lag / (L + 1)) * float(np.dot(a, b)) / power
        factor += x.size * max(ratio, 1.0)
        rows += x.size
    return factor / rows if rows else 1.0


def prediction_rms(base: BaseParameters, data: IdentificationData, beta: ArrayLike) -> Vector:
    """Per joint (4,) RMS [N m x 3, N] of ``data``'s efforts minus the base model ``beta``'s prediction."""
    res = data.b - base.reduce(data.Y) @ as_vector(beta, base.rank, "beta")
    return np.array([np.sqrt(np.mean(res[data.joint == j] ** 2)) for j in range(4)])


def true_parameters(regressor: ClosedChainRegressor, draw: TwinDraw) -> Vector:
    """The realistic twin's parameter vector (n_parameters,) in the regressor's order (module docstring)."""
    model = draw.plant_model(regressor.device)
    return regressor.parameters_of(model, draw.coulomb, draw.viscous).vector()


def identify(regressor: ClosedChainRegressor, base: BaseParameters, data: IdentificationData,
             prior: ParameterPrior | bool = True, torque_constant_factor: ArrayLike = (1.0, 1.0, 1.0, 1.0),
             source: str = "") -> tuple[DynamicFit, ConsistentFit, IdentifiedModel]:
    """The base parameters with their intervals, the consistent model, as an :class:`~nhh_pin.model.IdentifiedModel`.

    ``prior`` (default ``True``: :class:`~nhh_pin.identification.prior.ParameterPrior`'s defaults; or a
    ``ParameterPrior``): the weighted least squares combined with the stated prior
    (:func:`~nhh_pin.identification.prior.gaussian_posterior`: the returned fit's ``beta``, ``covariance`` and
    ``interval`` are the posterior's), and the consistent fit is the maximum a posteriori estimate over physically
    consistent parameters (:func:`~nhh_pin.identification.consistency.consistent_fit` on the data whitened by each
    joint's residual level and the fit's :attr:`DynamicFit.inflation`, the same likelihood as the posterior's; the
    prior's standard deviations, weight 1). ``prior=False``: the least squares alone, and the consistent fit pulled
    towards the CAD with weight 1e-3 only (the prior then only chooses in the base parameters' null space).

    Raises
    ------
    InputError
        ``prior`` neither a bool nor a ``ParameterPrior``; data that :func:`weighted_least_squares` refuses.
    """
    if not isinstance(prior, (ParameterPrior, bool, np.bool_)):
        raise InputError(f"identify: prior must be True, False or a ParameterPrior, got {prior!r}")
    if not isinstance(prior, ParameterPrior):
        prior = bool(prior)
    fit = weighted_least_squares(base, data)
    w = 1.0 / fit.sigma[data.joint]
    dev = regressor.device
    if prior is False:
        mean = regressor.parameters_of(dev.model).vector()
        cfit = consistent_fit(regressor, data.Y * w[:, None], data.b * w, mean, 1e-3)
    else:
        stated = prior if isinstance(prior, ParameterPrior) else ParameterPrior()
        mean, sigma = parameter_prior(regressor, stated)
        B = base_matrix(base)
        beta, cov = gaussian_posterior(fit.beta, fit.covariance, B @ mean, (B * sigma[None] ** 2) @ B.T)
        fit = dataclasses.replace(fit, beta=beta, covariance=cov)  # its interval follows (a property)
        # the same likelihood as the posterior's: the whitened rows, their variance inflated like the covariance
        wl = w / math.sqrt(fit.inflation)
        cfit = consistent_fit(regressor, data.Y * wl[:, None], data.b * wl, mean, 1.0, prior_sigma=sigma)
    P = regressor.split(cfit.p)
    inertial = P.inertial.copy()
    inertial[inertial[:, 0] <= 0] = 0.0
    model = IdentifiedModel(dev.design.design_vector, inertial, np.maximum(P.armature, 0.0),
                            np.maximum(P.coulomb, 0.0), np.maximum(P.viscous, 0.0), regressor.friction_velocity.copy(),
                            as_vector(torque_constant_factor, 4, "torque_constant_factor"), np.zeros(4), source)
    return fit, cfit, model
