"""Time simulation of a closed chain: RK4 on the constrained dynamics, projected on the closures.

Each step of ``dt`` holds the actuated efforts returned by ``torque_fn(t, q, v)`` (a zero-order
hold, as a digital controller does), integrates ``(q, v)`` with classical RK4 on
:meth:`~nhh_pin.closed_chain.ClosedChainDynamics.forward` (configurations advance through
``pinocchio.integrate``), then projects: the passive joints are re-assembled for the new
actuated values (Newton) and the velocity is replaced by ``S(q) qa_dot``. The closures therefore
hold to the assembly tolerance at every sample.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from .._progress import progress as _progress
from ..errors import ClosureViolation, InputError
from ..validation import as_scalar, as_vector
from .assembly import Assembler
from .closures import ClosedChain
from .dynamics import ClosedChainDynamics
from .state import ChainState

__all__ = ["Integrator", "SimulationResult", "TorqueFunction", "check_initial_state", "simulate"]

Vector = NDArray[np.float64]
#: ``torque_fn(t [s], q (nq,), v (nv,)) -> actuated efforts (na,) [N m, N]``
TorqueFunction = Callable[[float, Vector, Vector], Vector]


@dataclass(frozen=True)
class SimulationResult:
    """Samples of a simulation.

    Attributes
    ----------
    t : numpy.ndarray
        Sample times (N,) [s].
    q, v : numpy.ndarray
        Configurations (N, nq) and velocities (N, nv).
    tau : numpy.ndarray
        Actuated efforts (N, na) [N m, N] applied over the following step.
    residual : numpy.ndarray
        Largest closure residual (N,) [m or rad].
    energy : numpy.ndarray
        Kinetic + potential energy (N,) [J].
    """

    t: Vector
    q: Vector
    v: Vector
    tau: Vector
    residual: Vector
    energy: Vector


class Integrator:
    """One step at a time: RK4 on the constrained dynamics with a zero-order hold, then projection.

    Parameters
    ----------
    dyn : ClosedChainDynamics
        The dynamics of the chain.
    project : bool
        Re-assemble the passive joints and project the velocity after every step.

    Notes
    -----
    Owns an :class:`~nhh_pin.closed_chain.Assembler` and a :class:`~nhh_pin.closed_chain.ChainState`
    (its work space): :meth:`step` is what :func:`simulate` runs, exposed for simulators that
    interleave other computations (a controller, a hand, sensors) with the dynamics.
    """

    def __init__(self, dyn: ClosedChainDynamics, project: bool = True) -> None:
        self.dyn = dyn
        self.project = project
        self._assembler = Assembler(dyn.chain)
        self._state = ChainState(dyn.chain)

    def step(self, q: Vector, v: Vector, tau_a: Vector, dt: float) -> tuple[Vector, Vector]:
        """``(q, v)`` after ``dt`` [s] under the actuated efforts ``tau_a`` (na,) held constant."""
        dyn, model, chain = self.dyn, self.dyn.model, self.dyn.chain

        def f(qq: Vector, vv: Vector) -> Vector:
            return dyn.forward(qq, vv, tau_a)

        k1v = f(q, v)
        k1q = v
        k2q = v + 0.5 * dt * k1v
        k2v = f(pin.integrate(model, q, 0.5 * dt * k1q), k2q)
        k3q = v + 0.5 * dt * k2v
        k3v = f(pin.integrate(model, q, 0.5 * dt * k2q), k3q)
        k4q = v + dt * k3v
        k4v = f(pin.integrate(model, q, dt * k3q), k4q)
        q = pin.integrate(model, q, dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q))
        v = v + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        if self.project and chain.rows.size:
            q = self._assembler.assemble(q[chain.actuated_q], q, limit_tol=np.inf)
            v = self._state.update(q).velocity_map @ v[chain.actuated_v]
        return q, v


def check_initial_state(chain: ClosedChain, q0: Vector, v0: Vector) -> tuple[Vector, Vector]:
    """``(q0, v0)`` as float vectors, checked: ``q0`` closes the loops, ``v0`` keeps them.

    Raises
    ------
    ClosureViolation, InputError
        An inconsistent initial state.
    """
    model = chain.model
    q = as_vector(q0, model.nq, "q0").copy()
    v = as_vector(v0, model.nv, "v0").copy()
    state = ChainState(chain, q)
    res0 = state.residual_norm
    if res0 > 1e-9:
        raise ClosureViolation(f"q0 does not satisfy the closures (residual {res0:.2e})", residual=res0)
    if chain.rows.size:
        vres = float(np.abs(state.closure_jacobian @ v).max())
        if vres > 1e-9:
            raise InputError(f"v0 violates the closures: |J v0| = {vres:.2e}; use S(q0) qa_dot")
    return q, v


def simulate(dyn: ClosedChainDynamics, q0: Vector, v0: Vector, torque_fn: TorqueFunction, dt: float, duration: float,
             project: bool = True, progress: bool = False) -> SimulationResult:
    """Simulate from ``(q0, v0)`` for ``duration`` [s] with step ``dt`` [s].

    Parameters
    ----------
    dyn : ClosedChainDynamics
        The dynamics of the chain.
    q0 : numpy.ndarray
        Initial configuration (nq,); must satisfy the closures.
    v0 : numpy.ndarray
        Initial velocity (nv,); must be compatible with them (``J v0 = 0``).
    torque_fn : callable
        ``torque_fn(t, q, v)`` returns the actuated efforts (na,) [N m / N].
    dt, duration : float
        Step and length of the simulation [s].
    project : bool
        Re-assemble and project the velocity after every step.
    progress : bool
        Show a progress bar.

    Returns
    -------
    SimulationResult
        The samples at ``t = 0, dt, ..., duration``.

    Raises
    ------
    ClosureViolation, InputError
        Inconsistent initial state or a bad ``torque_fn`` output.
    """
    chain, model = dyn.chain, dyn.model
    dt, duration = as_scalar(dt, "dt"), as_scalar(duration, "duration")
    if dt <= 0 or duration <= 0:
        raise InputError(f"dt and duration: expected positive values [s], got {dt}, {duration}")
    q, v = check_initial_state(chain, q0, v0)
    integrator = Integrator(dyn, project)
    state = ChainState(chain)
    n = int(round(duration / dt))
    act = chain.actuated_v
    T: Vector = np.arange(n + 1, dtype=np.float64) * np.float64(dt)
    Q, V = np.empty((n + 1, model.nq)), np.empty((n + 1, model.nv))
    TAU = np.empty((n + 1, act.size))
    RES, E = np.empty(n + 1), np.empty(n + 1)
    for k in _progress(range(n + 1), progress, "simulate"):
        Q[k], V[k] = q, v
        RES[k] = state.update(q).residual_norm
        E[k] = dyn.kinetic_energy(q, v) + dyn.potential_energy(q)
        tau = as_vector(torque_fn(float(T[k]), q, v), act.size, f"torque_fn output at t = {T[k]:.4f} s")
        TAU[k] = tau
        if k == n:
            break
        q, v = integrator.step(q, v, tau, dt)
    return SimulationResult(t=T, q=Q, v=V, tau=TAU, residual=RES, energy=E)
