"""Excitation trajectories for dynamic identification: finite Fourier series, optimised for the base regressor.

Each actuated joint ``j`` (``theta1, theta2, theta3`` [rad], ``T`` [m]) follows a finite Fourier series of
base frequency ``f`` [Hz] (``w = 2 pi f``) and ``H`` harmonics about its centre ``c_j`` (Swevers et al., 1997):

``q_j(t) = c_j + sum_l [a_jl / (w l) sin(w l t) - b_jl / (w l) cos(w l t)]``,
``qd_j = sum_l [a_jl cos(w l t) + b_jl sin(w l t)]``, ``qdd_j = sum_l w l [-a_jl sin(w l t) + b_jl cos(w l t)]``

(``a, b`` [rad/s or m/s]). The trajectory is periodic, and at rest at the start of every period
(``sum_l a_jl = 0``, ``sum_l l b_jl = 0``: the coefficients live in the null space of these two constraints),
so :class:`~nhh_pin.control.position.PositionLoop` can :meth:`~nhh_pin.control.position.PositionLoop.follow` it
from a hold. The centre is the device's mechanical home (the middle of the workspace) unless given.

:func:`optimise_excitation` chooses the coefficients (``scipy.optimize.minimize``, Nelder-Mead from the best of
a few random draws) to minimise ``log10`` of the condition number of the stacked **base** regressor over one
period (``samples`` instants; rows in motor torques [N m], the joints' efforts divided by the transmission's
ratios, so that every row carries the same current noise; columns scaled to unit norm, so that the number
measures the parameters' *relative* sensitivity, not their units), under penalties for leaving:

* the workspace: every sample must assemble (forward kinematics warm-started along the path) within the
  joint limits, with a parallel-singularity index (:meth:`~nhh_pin.Device.parallel_singularity_index`) of at
  least ``min_singularity_index`` (twice the 1e-3 the identification's position control allows, on the coarse
  samples);
* the rate and acceleration limits (4,) [rad/s x 3, m/s; rad/s^2 x 3, m/s^2];
* a fraction of the motors' nominal torque, for the CAD model's efforts (the feedback adds to it).

:meth:`FourierExcitation.trajectory` samples it every ``dt`` as a
:class:`~nhh_pin.control.trajectory.JointTrajectory` (exact rates and accelerations), every sample checked:
one that does not assemble or leaves the joint limits raises :class:`~nhh_pin.errors.UnreachablePose`, one
closer to a parallel singularity than the limit :class:`~nhh_pin.errors.SingularConfigurationError`, one
beyond the rate limits :class:`~nhh_pin.errors.InputError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.optimize
from numpy.typing import ArrayLike, NDArray

from ..control.trajectory import JointTrajectory
from ..errors import AssemblyError, InputError, JointLimitError, NhhError, SingularConfigurationError, UnreachablePose
from ..model import Device
from ..validation import as_positive, as_vector
from .base import BaseParameters
from .regressor import ClosedChainRegressor

__all__ = ["FourierExcitation", "base_condition_number", "optimise_excitation"]

Vector = NDArray[np.float64]
#: Default rate and acceleration limits of an excitation: 2/3 of position control's (3 rad/s, 30 rad/s^2, ...).
DEFAULT_MAX_VELOCITY = (2.0, 2.0, 2.0, 0.2)
DEFAULT_MAX_ACCELERATION = (20.0, 20.0, 20.0, 2.0)
_SCALE = np.array([1.0, 1.0, 1.0, 0.1])  # the stroke's coefficients in tenths of the revolute joints'


def _nullspace_bases(harmonics: int) -> tuple[Vector, Vector]:
    """Orthonormal bases (H, H - 1) of the ``a`` with ``sum a = 0`` and the ``b`` with ``sum l b_l = 0``."""
    ls = np.arange(1, harmonics + 1, dtype=float)
    return (scipy.linalg.null_space(np.ones((1, harmonics))), scipy.linalg.null_space(ls[None, :]))


@dataclass(frozen=True, eq=False)
class FourierExcitation:
    """A finite Fourier series per actuated joint (module docstring), at rest at ``t = 0`` and every period.

    Attributes
    ----------
    base_frequency : float
        ``f`` [Hz]; the period is ``1 / f``.
    centre : numpy.ndarray
        (4,) ``c`` [rad x 3, m]: each joint's mean over a period.
    a, b : numpy.ndarray
        (4, H) the coefficients [rad/s x 3, m/s] of harmonic ``l = 1 .. H``.
    """

    base_frequency: float
    centre: Vector
    a: Vector
    b: Vector

    def __post_init__(self) -> None:
        f = as_positive(self.base_frequency, "base_frequency", "Hz")
        object.__setattr__(self, "base_frequency", f)
        object.__setattr__(self, "centre", as_vector(self.centre, 4, "centre"))
        for name in ("a", "b"):
            arr = np.array(getattr(self, name), dtype=float)
            if arr.ndim != 2 or arr.shape[0] != 4 or arr.shape[1] < 1 or not np.isfinite(arr).all():
                raise InputError(f"FourierExcitation.{name}: expected finite values of shape (4, harmonics), got "
                                 f"shape {arr.shape}")
            object.__setattr__(self, name, arr)
        if self.a.shape != self.b.shape:
            raise InputError(f"FourierExcitation: a {self.a.shape} and b {self.b.shape} differ in shape")

    @property
    def harmonics(self) -> int:
        """``H``."""
        return int(self.a.shape[1])

    @property
    def period(self) -> float:
        """``1 / f`` [s]."""
        return 1.0 / self.base_frequency

    def at(self, t: ArrayLike) -> tuple[Vector, Vector, Vector]:
        """Positions, rates and accelerations (n, 4) [rad x 3, m; /s; /s^2] at the times ``t`` (n,) [s]."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        w = 2.0 * math.pi * self.base_frequency
        wl = w * np.arange(1, self.harmonics + 1)
        s, c = np.sin(np.outer(t, wl)), np.cos(np.outer(t, wl))  # (n, H)
        q = self.centre + s @ (self.a / wl).T - c @ (self.b / wl).T
        qd = c @ self.a.T + s @ self.b.T
        qdd = -s @ (self.a * wl).T + c @ (self.b * wl).T
        return q, qd, qdd

    def configurations(self, device: Device, t: ArrayLike, start: ArrayLike | None = None) -> Vector:
        """The assembled configurations (n, nq) at the times ``t`` (n,) [s], by forward kinematics along the path.

        Warm-started from ``start`` (default the mechanical home) along a straight joint-space line to the
        first sample, then from each sample to the next (the assembly mode kept).

        Raises
        ------
        UnreachablePose
            A sample that does not assemble or is outside the joint limits (the message names it).
        """
        qa, _, _ = self.at(t)
        guess = device.home() if start is None else device.check_q(start)
        a0 = device.actuated(guess)
        gap = float(np.abs((qa[0] - a0) / _SCALE).max())
        for u in np.linspace(0.0, 1.0, max(2, int(math.ceil(gap / 0.05)) + 1))[1:-1]:
            guess = self._fk(device, (1 - u) * a0 + u * qa[0], guess, -1, 0.0)
        Q = np.empty((qa.shape[0], device.model.nq))
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        for k in range(qa.shape[0]):
            guess = Q[k] = self._fk(device, qa[k], guess, k, float(tt[k]))
        lo, hi = device.lower - 1e-9, device.upper + 1e-9
        out = ~((Q >= lo) & (Q <= hi))
        if out.any():
            k, j = (int(x) for x in np.argwhere(out)[0])
            raise UnreachablePose(f"the excitation leaves the joint limits at sample {k} (t = {tt[k]:.4f} s): joint "
                                  f"{device.joint_names[j]} = {Q[k, j]:.6g} not in [{device.lower[j]:.6g}, "
                                  f"{device.upper[j]:.6g}]")
        return Q

    @staticmethod
    def _fk(device: Device, qa: Vector, guess: Vector, k: int, t: float) -> Vector:
        try:
            return device.fk(qa, q_guess=guess)
        except (AssemblyError, JointLimitError) as exc:
            where = "on the way to its start" if k < 0 else f"at sample {k} (t = {t:.4f} s)"
            raise UnreachablePose(f"the excitation leaves the workspace {where}: joints {np.round(qa, 6).tolist()}: "
                                  f"{exc}") from exc

    def trajectory(self, device: Device, periods: int = 2, dt: float = 1e-3, min_singularity_index: float = 1e-3,
                   max_velocity: ArrayLike = DEFAULT_MAX_VELOCITY,
                   max_acceleration: ArrayLike = DEFAULT_MAX_ACCELERATION) -> JointTrajectory:
        """``periods`` periods sampled every ``dt`` [s] as a :class:`~nhh_pin.control.trajectory.JointTrajectory`.

        Raises
        ------
        InputError
            Bad arguments; a sample beyond the rate or acceleration limits.
        UnreachablePose
            A sample that does not assemble or leaves the joint limits.
        SingularConfigurationError
            A sample closer to a parallel singularity than ``min_singularity_index``.
        """
        if isinstance(periods, bool) or not isinstance(periods, (int, np.integer)) or periods < 1:
            raise InputError(f"periods: expected an integer >= 1, got {periods!r}")
        dt = as_positive(dt, "dt", "s")
        limit = as_positive(min_singularity_index, "min_singularity_index", "")
        n = int(round(periods * self.period / dt)) + 1
        t = np.arange(n) * dt
        _, qd, qdd = self.at(t)
        Q = self.configurations(device, t)
        index = np.array([device.parallel_singularity_index(q, check_closure=False) for q in Q])
        k = int(np.argmin(index))
        if index[k] < limit:
            raise SingularConfigurationError(f"the excitation comes to a parallel-singularity index of {index[k]:.3g} "
                                             f"at sample {k} (t = {k * dt:.4f} s), below the limit {limit:.3g}")
        traj = JointTrajectory.from_configurations(device, Q, dt, qd, qdd)
        traj.check(max_velocity, max_acceleration)
        return traj


def base_condition_number(regressor: ClosedChainRegressor, base: BaseParameters, Q: ArrayLike, qd: ArrayLike,
                          qdd: ArrayLike) -> float:
    """The condition number of the stacked base regressor at the states ``Q`` (n, nq), ``qd``, ``qdd`` (n, 4).

    Rows in motor torques (the joints' efforts over the transmission's ratios), columns scaled to unit norm
    (module docstring); infinite when a column is zero or the matrix is rank deficient.
    """
    ratios = regressor.device.transmission.ratios
    Qa, V, Acc = (np.asarray(x, dtype=float) for x in (Q, qd, qdd))
    W = np.vstack([regressor.regressor(q, v, a) / ratios[:, None] for q, v, a in zip(Qa, V, Acc, strict=True)])
    Wb = base.reduce(W)
    norms = np.linalg.norm(Wb, axis=0)
    if not (norms > 0).all():
        return math.inf
    sv = np.linalg.svd(Wb / norms, compute_uv=False)
    return float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf


@dataclass(frozen=True)
class _Problem:
    regressor: ClosedChainRegressor
    base: BaseParameters
    frequency: float
    harmonics: int
    centre: Vector
    vmax: Vector
    amax: Vector
    min_index: float
    torque: Vector
    samples: int

    def excitation(self, x: Vector) -> FourierExcitation:
        Na, Nb = _nullspace_bases(self.harmonics)
        h = self.harmonics - 1
        X = x.reshape(4, 2 * h) * _SCALE[:, None]
        return FourierExcitation(self.frequency, self.centre, X[:, :h] @ Na.T, X[:, h:] @ Nb.T)

    def cost(self, x: Vector) -> float:
        """log10 cond + penalties (each violation's relative excess, weighted 10); 1e3 + ... when it leaves."""
        exc = self.excitation(x)
        t = np.arange(self.samples) * exc.period / self.samples
        qa, qd, qdd = exc.at(t)
        excess = max(0.0, float((np.abs(qd) / self.vmax).max()) - 1.0) + \
            max(0.0, float((np.abs(qdd) / self.amax).max()) - 1.0)
        dev = self.regressor.device
        try:
            Q = exc.configurations(dev, t)
        except NhhError:
            return 1e3 + 10.0 * excess + float(np.abs(x).sum())
        index = min(dev.parallel_singularity_index(q, check_closure=False) for q in Q)
        excess += max(0.0, 1.0 - index / self.min_index)
        try:
            cond = base_condition_number(self.regressor, self.base, Q, qd, qdd)
        except NhhError:
            return 1e3 + 10.0 * excess
        prior = self.regressor.parameters_of(dev.model).vector()
        tau = np.array([self.regressor.regressor(q, v, a) @ prior for q, v, a in zip(Q, qd, qdd, strict=True)])
        excess += max(0.0, float((np.abs(tau / dev.transmission.ratios) / self.torque).max()) - 1.0)
        # any violation costs more than a feasible excitation of condition number below 1e10
        return (math.log10(cond) if math.isfinite(cond) else 1e3) + (10.0 + 10.0 * excess if excess > 0 else 0.0)


def optimise_excitation(regressor: ClosedChainRegressor, base: BaseParameters, base_frequency: float = 0.2,
                        harmonics: int = 5, seed: int = 0, centre: ArrayLike | None = None,
                        max_velocity: ArrayLike = DEFAULT_MAX_VELOCITY,
                        max_acceleration: ArrayLike = DEFAULT_MAX_ACCELERATION, min_singularity_index: float = 2e-3,
                        torque_fraction: float = 0.6, samples: int = 100, starts: int = 8,
                        max_evaluations: int = 400) -> FourierExcitation:
    """The excitation of least base-regressor condition number within the limits (module docstring).

    Parameters
    ----------
    regressor : ClosedChainRegressor
        The device's regressor.
    base : BaseParameters
        Its dynamic base parameters (:func:`~nhh_pin.identification.base_parameters` with ``kind="dynamic"``).
    base_frequency : float
        ``f`` [Hz].
    harmonics : int
        ``H`` (>= 2: one harmonic cannot start at rest).
    seed : int
        Seed of the random starts.
    centre : array_like, optional
        (4,) each joint's mean [rad x 3, m] (default: the mechanical home's).
    max_velocity, max_acceleration : array_like
        (4,) limits [rad/s x 3, m/s; rad/s^2 x 3, m/s^2].
    min_singularity_index : float
        Smallest parallel-singularity index at the coarse samples.
    torque_fraction : float
        The CAD model's motor torques stay within this fraction of the nominal torque.
    samples : int
        Instants per period at which the regressor is stacked (>= 20).
    starts : int
        Random draws (scaled into the rate limits) the best of which starts the search.
    max_evaluations : int
        Budget of the Nelder-Mead search (cost evaluations).

    Raises
    ------
    InputError
        Bad arguments.
    UnreachablePose
        No feasible excitation was found (every draw and the search's end leave the limits).
    """
    if isinstance(harmonics, bool) or not isinstance(harmonics, (int, np.integer)) or harmonics < 2:
        raise InputError(f"harmonics: expected an integer >= 2, got {harmonics!r}")
    for name, v, low in (("samples", samples, 20), ("starts", starts, 1), ("max_evaluations", max_evaluations, 0),
                         ("seed", seed, 0)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
            raise InputError(f"{name}: expected an integer >= {low}, got {v!r}")
    if not 0 < torque_fraction <= 1:
        raise InputError(f"torque_fraction: expected a value in (0, 1], got {torque_fraction!r}")
    dev = regressor.device
    c = dev.actuated(dev.home()) if centre is None else as_vector(centre, 4, "centre")
    vmax = np.array(as_vector(max_velocity, 4, "max_velocity"))
    amax = np.array(as_vector(max_acceleration, 4, "max_acceleration"))
    if not ((vmax > 0).all() and (amax > 0).all()):
        raise InputError(f"max_velocity, max_acceleration: expected positive limits, got {vmax}, {amax}")
    prob = _Problem(regressor, base, as_positive(base_frequency, "base_frequency", "Hz"), int(harmonics), c, vmax,
                    amax, as_positive(min_singularity_index, "min_singularity_index", ""),
                    torque_fraction * dev.transmission.nominal, int(samples))
    rng = np.random.default_rng(seed)
    h = harmonics - 1
    best_x, best = np.zeros(8 * h), math.inf
    for _ in range(starts):
        x = rng.normal(size=8 * h)
        # scale into the rate limit: |qd_j| <= sum |a| + |b| over the harmonics
        exc = prob.excitation(x)
        bound = (np.abs(exc.a).sum(1) + np.abs(exc.b).sum(1)) / vmax
        x = (x.reshape(4, 2 * h) / np.maximum(bound, 1e-12)[:, None] * rng.uniform(0.5, 1.0)).ravel()
        f = prob.cost(x)
        if f < best:
            best_x, best = x, f
    if max_evaluations > 0:
        sol = scipy.optimize.minimize(prob.cost, best_x, method="Nelder-Mead",
                                      options={"maxfev": int(max_evaluations), "adaptive": True, "xatol": 1e-4,
                                               "fatol": 1e-4, "initial_simplex": None})
        if sol.fun < best:
            best_x, best = sol.x, float(sol.fun)
    if best >= 1e3 or not math.isfinite(best):
        raise UnreachablePose(f"no excitation within the workspace and limits was found ({starts} draws, "
                              f"{max_evaluations} evaluations; cost {best:.3g}): lower the limits or the frequency")
    return prob.excitation(best_x)
