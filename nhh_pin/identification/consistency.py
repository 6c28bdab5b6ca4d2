"""Physically consistent least squares: every body's pseudo-inertia positive definite, by construction.

A body's ten standard parameters ``p`` are physically consistent (some non-negative mass density
produces them) if and only if its pseudo-inertia ``J = [[Sigma_O, m c], [m c^T, m]]`` is positive
definite (Wensing, Kim, Slotine, IEEE RA-L 2018). The **log-Cholesky parameters** ``theta`` (Rutledge
and Wensing, ICRA 2020; Pinocchio's ``LogCholeskyParameters``) write ``J = U U^T`` with
``U = e^alpha [[e^d1, s12, s13, t1], [0, e^d2, s23, t2], [0, 0, e^d3, t3], [0, 0, 0, 1]]``: every real
``theta`` gives a consistent body and every consistent body has one ``theta`` (:func:`log_cholesky`).

:func:`consistent_fit` minimises ``|A p(x) - b|^2 + w^2 |D (p(x) - p_prior)|^2`` over ``x``: the massive
bodies' ``theta`` (free), the armature and friction (bounded >= 0); bodies of zero mass stay zero. The
prior (the CAD, weighted by ``w``, per-parameter scales ``D``) chooses among the parameters the data
cannot tell apart (the null space of the base parameters). With ``w`` small (the default 1e-3) it pulls
those and barely touches what the data identify; with the prior's standard deviations as ``1 / D``, ``w = 1``
and whitened data, the cost is the negative log posterior and the fit its maximum over consistent parameters.

Fast: the data are reduced once by a QR of ``[A b]`` (``|A p - b|^2 = |R [p; -1]|^2``, at most n + 1 rows
whatever the log's length); the map ``theta -> p`` and its Jacobian are evaluated for every body at once
(:func:`log_cholesky_to_parameters`, numpy, no per-body call); the solver (Levenberg-Marquardt with the exact
Jacobian, MINPACK's, the friction and armature >= 0 as squares) starts from the better of the prior and the **consistent
projection** of the unconstrained regularised solution ``argmin |A p - b|^2 + w^2 |D (p - p_prior)|^2``
(each body's pseudo-inertia with its eigenvalues raised to a floor, friction and armature clipped at 0):
when the data's own optimum is consistent it starts there and ends there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import scipy.linalg
import scipy.optimize
from numpy.typing import ArrayLike, NDArray

from ..errors import ConvergenceError, InputError
from ..model import is_physically_consistent
from ..validation import as_vector
from .regressor import ClosedChainRegressor

__all__ = ["ConsistentFit", "consistent_fit", "log_cholesky", "log_cholesky_to_parameters", "parameter_scales"]

Vector = NDArray[np.float64]
_FLIP = np.eye(4)[::-1]


def log_cholesky(params: ArrayLike) -> Vector:
    """The log-Cholesky parameters (10,) of a physically consistent body's standard parameters (10,).

    Raises
    ------
    InputError
        The body is not physically consistent (its pseudo-inertia is not positive definite).
    """
    p = as_vector(params, 10, "params")
    if not is_physically_consistent(p):
        raise InputError(f"log_cholesky: the body {p.tolist()} is not physically consistent")
    J = pin.PseudoInertia.FromDynamicParameters(p).toMatrix()
    L = np.linalg.cholesky(_FLIP @ (0.5 * (J + J.T)) @ _FLIP)
    U = _FLIP @ L @ _FLIP  # upper triangular, U U^T = J
    ea = U[3, 3]
    V = U / ea
    return np.array([np.log(ea), np.log(V[0, 0]), np.log(V[1, 1]), np.log(V[2, 2]), V[0, 1], V[1, 2], V[0, 2],
                     V[0, 3], V[1, 3], V[2, 3]])


def parameter_scales(regressor: ClosedChainRegressor, p: ArrayLike) -> Vector:
    """Typical magnitudes (n_parameters,) of each parameter near ``p``: ``|p_i|`` plus a floor per kind.

    Floors: 10 g, 0.1 g m, 1e-6 kg m^2 (inertial); 1e-6 (armature); the friction's are infinite (no prior:
    every friction column is identifiable on its own, and the CAD knows no friction).
    """
    p = as_vector(p, regressor.n_parameters, "p")
    floor = np.empty(regressor.n_parameters)
    inertial = np.tile([1e-2, 1e-4, 1e-4, 1e-4] + [1e-6] * 6, regressor.bodies)
    floor[regressor.inertial_slice] = inertial
    floor[regressor.armature_slice] = 1e-6
    floor[regressor.coulomb_slice] = np.inf
    floor[regressor.viscous_slice] = np.inf
    return np.abs(p) + floor


@dataclass(frozen=True, eq=False)
class ConsistentFit:
    """The result of :func:`consistent_fit`.

    Attributes
    ----------
    p : numpy.ndarray
        The fitted standard parameters (n_parameters,): every massive body physically consistent.
    cost : float
        ``|A p - b|^2`` at the fit (the data's part of the objective).
    prior_cost : float
        ``w^2 |D (p - p_prior)|^2``.
    iterations : int
        Function evaluations of the solver.
    converged : bool
        False when the budget ran out first (the fit is still consistent, its cost not yet the least).
    """

    p: Vector
    cost: float
    prior_cost: float
    iterations: int
    converged: bool = True


# p = M vec(J): the ten standard parameters of a pseudo-inertia J = [[Sigma, h], [h^T, m]] (I = tr(Sigma) 1 - Sigma)
_J_TO_P = np.zeros((10, 16))
for _row, _terms in enumerate([[(3, 3, 1)], [(0, 3, 1)], [(1, 3, 1)], [(2, 3, 1)], [(1, 1, 1), (2, 2, 1)], [(0, 1, -1)],
                               [(0, 0, 1), (2, 2, 1)], [(0, 2, -1)], [(1, 2, -1)], [(0, 0, 1), (1, 1, 1)]]):
    for _i, _j, _c in _terms:
        _J_TO_P[_row, 4 * _i + _j] = _c
# the entries of U (upper triangular, U[3, 3] = 1 before the scale e^alpha) that theta 4..9 set
_OFF = ((0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3))


def log_cholesky_to_parameters(theta: ArrayLike, jacobian: bool = False) -> tuple[Vector, Vector | None]:
    """The standard parameters (bodies, 10) of log-Cholesky parameters ``theta`` (bodies, 10), all bodies at once.

    ``theta = [alpha, d1, d2, d3, s12, s23, s13, t1, t2, t3]`` (Pinocchio's ``LogCholeskyParameters`` order);
    with ``jacobian``, also ``dp / dtheta`` (bodies, 10, 10). Every ``theta`` gives a consistent body.
    """
    th = np.asarray(theta, dtype=float).reshape(-1, 10)
    nb = th.shape[0]
    ea = np.exp(th[:, 0])
    V = np.zeros((nb, 4, 4))
    for k in range(3):
        V[:, k, k] = np.exp(th[:, 1 + k])
    for k, (i, j) in enumerate(_OFF):
        V[:, i, j] = th[:, 4 + k]
    V[:, 3, 3] = 1.0
    U = ea[:, None, None] * V
    J = U @ U.transpose(0, 2, 1)
    p = J.reshape(nb, 16) @ _J_TO_P.T
    if not jacobian:
        return p, None
    dU = np.zeros((nb, 10, 4, 4))
    dU[:, 0] = U
    for k in range(3):
        dU[:, 1 + k, k, k] = U[:, k, k]
    for k, (i, j) in enumerate(_OFF):
        dU[:, 4 + k, i, j] = ea
    dJ = dU @ U[:, None].transpose(0, 1, 3, 2)
    dJ = dJ + dJ.transpose(0, 1, 3, 2)
    dp = (dJ.reshape(nb, 10, 16) @ _J_TO_P.T).transpose(0, 2, 1)  # (nb, 10 parameters, 10 theta)
    return p, dp


def _consistent_projection(p: Vector, floor: float) -> Vector:
    """The body ``p`` (10,) with its pseudo-inertia's eigenvalues raised to at least ``floor`` times the largest."""
    J = pin.PseudoInertia.FromDynamicParameters(p).toMatrix()
    w, V = np.linalg.eigh(0.5 * (J + J.T))
    w = np.maximum(w, floor * max(float(w[-1]), 1e-12))
    Jc = (V * w) @ V.T
    return Jc.reshape(16) @ _J_TO_P.T


def consistent_fit(regressor: ClosedChainRegressor, A: ArrayLike, b: ArrayLike, prior: ArrayLike,
                   prior_weight: float = 1e-3, start: ArrayLike | None = None, fixed: ArrayLike | None = None,
                   max_evaluations: int = 200, prior_sigma: ArrayLike | None = None) -> ConsistentFit:
    """Physically consistent least squares of ``A p = b`` near ``prior`` (module docstring).

    Parameters
    ----------
    regressor : ClosedChainRegressor
        Whose parameter vector ``p`` is fitted.
    A : array_like
        (rows, n_parameters) the (weighted) stacked regressor.
    b : array_like
        (rows,) the (weighted) measured efforts.
    prior : array_like
        (n_parameters,) a consistent parameter vector (the CAD's): the prior, and a start.
    prior_weight : float
        ``w`` (>= 0): the prior's weight on scaled parameters (``D = 1 / parameter_scales``, or ``1 / prior_sigma``).
    start : array_like, optional
        A consistent start (default: the better of the projected regularised solution and the prior's bodies
        with that solution's friction and armature).
    fixed : array_like of bool, optional
        (n_parameters,) parameters held at the start's value (e.g. the friction in a static fit).
    max_evaluations : int
        The solver's budget.
    prior_sigma : array_like, optional
        (n_parameters,) the prior's standard deviations, > 0, in each parameter's own units (kg, kg m, kg m^2,
        N m, N m s/rad, ...; :func:`~nhh_pin.identification.prior.parameter_prior`): ``D = 1 / prior_sigma``.
        With ``A``, ``b`` whitened by the measurements' deviations and ``prior_weight = 1``, the fit is the maximum
        a posteriori estimate. Default: ``parameter_scales``.

    Raises
    ------
    InputError
        Wrong shapes, non-finite data, an inconsistent prior.
    ConvergenceError
        The solver failed (non-finite values); a budget that runs out is not an error (``converged`` False).
    """
    n = regressor.n_parameters
    A = np.asarray(A, dtype=float)
    b = np.asarray(b, dtype=float).ravel()
    if A.ndim != 2 or A.shape[1] != n or b.shape != (A.shape[0],):
        raise InputError(f"consistent_fit: expected A (rows, {n}) and b (rows,), got {A.shape} and {b.shape}")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
        raise InputError("consistent_fit: A and b must be finite (a log with NaNs?)")
    prior = as_vector(prior, n, "prior")
    fix = np.zeros(n, dtype=bool) if fixed is None else np.asarray(fixed, dtype=bool).reshape(n)
    if not (np.isfinite(prior_weight) and prior_weight >= 0):
        raise InputError(f"prior_weight: expected a finite value >= 0, got {prior_weight!r}")
    if prior_sigma is None:
        scales = parameter_scales(regressor, prior)
    else:
        scales = as_vector(prior_sigma, n, "prior_sigma")
        if not (scales > 0).all():
            raise InputError("prior_sigma: expected standard deviations > 0")
    D = float(prior_weight) / scales
    # reduce the data: [A b] = Q R gives |A p - b|^2 = |R [p; -1]|^2 exactly
    Ar, br = A, b
    if A.shape[0] > n + 1:
        R = scipy.linalg.qr(np.column_stack([A, b]), mode="r")[0][: n + 1]
        Ar, br = R[:, :n], R[:, n]
    nb = regressor.bodies
    prior_bodies = prior[regressor.inertial_slice].reshape(nb, 10)
    for i in range(nb):
        if prior_bodies[i, 0] > 0 and not is_physically_consistent(prior_bodies[i]):
            raise InputError(f"consistent_fit: the prior's body {i + 1} is not physically consistent")

    Dfin = np.where(np.isfinite(D), D, 0.0)

    def data_cost(p: Vector) -> float:
        return float(np.sum((Ar @ p - br) ** 2))

    def cost(p: Vector) -> float:  # the objective: the data's and the prior's
        return data_cost(p) + float(np.sum((Dfin * (p - prior)) ** 2))

    if start is not None:
        x0p = as_vector(start, n, "start")
    else:  # the better of the prior and the consistent projection of the regularised optimum
        free = ~fix
        M = np.vstack([Ar[:, free], np.diag(Dfin[free])])
        rhs = np.concatenate([br - Ar[:, fix] @ prior[fix], Dfin[free] * prior[free]])
        x0p = prior.copy()
        x0p[free] = np.linalg.lstsq(M, rhs, rcond=None)[0]
        for i in range(nb):
            sl = slice(10 * i, 10 * i + 10)
            x0p[sl] = _consistent_projection(x0p[sl], 1e-6) if prior_bodies[i, 0] > 0 and not fix[sl].all() \
                else prior[sl]
        rest_all = np.arange(regressor.n_inertial, n)
        x0p[rest_all] = np.maximum(x0p[rest_all], 0.0)
        alt = prior.copy()  # the prior's bodies with the regularised solution's friction and armature
        alt[rest_all] = x0p[rest_all]
        if cost(x0p) > cost(alt):
            x0p = alt
    inertial = x0p[regressor.inertial_slice].reshape(nb, 10)
    massive = np.array([i for i in range(nb) if prior_bodies[i, 0] > 0 and not fix[10 * i: 10 * i + 10].all()],
                       dtype=int)
    for i in massive:
        if not is_physically_consistent(inertial[i]):
            raise InputError(f"consistent_fit: the start's body {i + 1} is not physically consistent")
    rest = np.flatnonzero(~fix[regressor.n_inertial:]) + regressor.n_inertial
    cols = (10 * massive[:, None] + np.arange(10)).ravel()  # the massive bodies' parameter indices
    m = 10 * massive.size
    # the residual [Ar p - br; D (p - prior)] and its Jacobian, with p(x) block-diagonal in the bodies
    Am = Ar[:, cols].reshape(Ar.shape[0], massive.size, 10)
    Dm = Dfin[cols].reshape(massive.size, 10)

    def unpack(x: Vector) -> tuple[Vector, Vector | None]:
        p = x0p.copy()
        pb, dpb = log_cholesky_to_parameters(x[:m].reshape(-1, 10), True)
        p[cols] = pb.ravel()
        p[rest] = x[m:]
        return p, dpb

    def evaluate(x: Vector, jac: bool) -> tuple[Vector, Vector, Vector]:
        p, dpb = unpack(x)
        assert dpb is not None
        r = np.concatenate([Ar @ p - br, Dfin * (p - prior)])
        if not jac:
            return p, r, r
        Jx = np.zeros((r.size, x.size))
        Jx[: Ar.shape[0], :m] = np.einsum("rbi,bij->rbj", Am, dpb).reshape(Ar.shape[0], m)
        Jx[: Ar.shape[0], m:] = Ar[:, rest]
        prior_rows = Ar.shape[0] + cols.reshape(-1, 10)
        for k in range(massive.size):  # D dp for each body's ten rows
            Jx[prior_rows[k], 10 * k: 10 * k + 10] = Dm[k][:, None] * dpb[k]
        Jx[Ar.shape[0] + rest, m + np.arange(rest.size)] = Dfin[rest]
        return p, r, Jx

    # the friction and armature (>= 0) as squares: an unconstrained problem for MINPACK's Levenberg-Marquardt
    z0 = np.sqrt(np.maximum(x0p[rest], 0.0))
    z0 = np.where(z0 > 0, z0, 1e-6)
    x0 = np.concatenate([log_cholesky(inertial[i]) for i in massive] + [z0])

    def squared(x: Vector) -> Vector:
        return np.concatenate([x[:m], x[m:] ** 2])

    def residual(x: Vector) -> Vector:
        _, r, _ = evaluate(squared(x), jac=False)
        return r

    def jacobian(x: Vector) -> Vector:
        _, _, Jx = evaluate(squared(x), jac=True)
        Jx[:, m:] *= 2.0 * x[m:]
        return Jx

    with np.errstate(over="ignore", invalid="ignore"):
        sol = scipy.optimize.least_squares(residual, x0, jac=jacobian, method="lm", x_scale=1.0,
                                           max_nfev=max_evaluations, xtol=1e-10, ftol=1e-12, gtol=1e-12)
    if sol.status < 0 or not np.all(np.isfinite(sol.x)):
        raise ConvergenceError(f"consistent_fit: the solver failed ({sol.message}) after {sol.nfev} evaluations")
    p, _, _ = evaluate(squared(sol.x), jac=False)
    sol_iterations, converged = int(sol.nfev), bool(sol.status > 0)
    return ConsistentFit(p, data_cost(p), float(np.sum((Dfin * (p - prior)) ** 2)), sol_iterations, converged)
