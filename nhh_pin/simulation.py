"""Time simulation of a closed chain: RK4 on the constrained dynamics, projected on the closures.

Each step of ``dt`` holds the actuated efforts returned by ``torque_fn(t, q, v)`` (a zero-order
hold, as a digital controller does), integrates ``(q, v)`` with classical RK4 on
:meth:`~nhh_pin.dynamics.ClosedChainDynamics.forward`, then projects: the passive joints are
re-assembled for the new actuated values (Newton) and the velocity is replaced by
``S(q) qa_dot``. The closures therefore hold to the assembly tolerance at every sample.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from .dynamics import ClosedChainDynamics
from .errors import ClosureViolation, InputError
from .validation import as_scalar, as_vector


@dataclass(frozen=True)
class SimulationResult:
    """Samples at ``t`` (N,) [s]: ``q`` (N, nq), ``v`` (N, nv), ``tau`` (N, na) actuated efforts
    applied over the following step, ``residual`` (N,) closure residual, ``energy`` (N,) kinetic
    + potential [J]."""

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    residual: np.ndarray
    energy: np.ndarray


def simulate(dyn: ClosedChainDynamics, q0, v0, torque_fn: Callable, dt: float, duration: float,
             project: bool = True, progress: bool = False) -> SimulationResult:
    """Simulate from ``(q0, v0)`` for ``duration`` [s] with step ``dt`` [s].

    ``q0`` must satisfy the closures and ``v0`` be compatible with them (``J v0 = 0``);
    ``torque_fn(t, q, v)`` returns the actuated efforts [N m / N].
    """
    chain, model = dyn.chain, dyn.model
    dt, duration = as_scalar(dt, "dt"), as_scalar(duration, "duration")
    if dt <= 0 or duration <= 0:
        raise InputError(f"dt and duration: expected positive values [s], got {dt}, {duration}")
    q = as_vector(q0, model.nq, "q0").copy()
    v = as_vector(v0, model.nv, "v0").copy()
    res0 = chain.residual_norm(q)
    if res0 > 1e-9:
        raise ClosureViolation(f"q0 does not satisfy the closures (residual {res0:.2e})", residual=res0)
    if chain.rows.size:
        vres = float(np.abs(chain.jacobian(q) @ v).max())
        if vres > 1e-9:
            raise InputError(f"v0 violates the closures: |J v0| = {vres:.2e}; use S(q0) qa_dot")
    n = int(round(duration / dt))
    act = chain.actuated_idx
    T = np.arange(n + 1) * dt
    Q, V = np.empty((n + 1, model.nq)), np.empty((n + 1, model.nv))
    TAU = np.empty((n + 1, act.size))
    RES, E = np.empty(n + 1), np.empty(n + 1)
    for k in tqdm(range(n + 1), disable=not progress, desc="simulate", leave=False):
        Q[k], V[k] = q, v
        RES[k] = chain.residual_norm(q)
        E[k] = dyn.kinetic_energy(q, v) + dyn.potential_energy(q)
        tau = as_vector(torque_fn(T[k], q, v), act.size, f"torque_fn output at t = {T[k]:.4f} s")
        TAU[k] = tau
        if k == n:
            break

        def f(qq, vv, tau=tau):
            return vv, dyn.forward(qq, vv, tau)

        k1q, k1v = f(q, v)
        k2q, k2v = f(q + 0.5 * dt * k1q, v + 0.5 * dt * k1v)
        k3q, k3v = f(q + 0.5 * dt * k2q, v + 0.5 * dt * k2v)
        k4q, k4v = f(q + dt * k3q, v + dt * k3v)
        q = q + dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
        v = v + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        if project and chain.rows.size:
            q = chain.assemble(q[act], q, limit_tol=np.inf)
            v = chain.velocity_map(q) @ v[act]
    return SimulationResult(t=T, q=Q, v=V, tau=TAU, residual=RES, energy=E)
