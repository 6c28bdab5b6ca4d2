"""Dynamics of a closed chain (any Pinocchio tree + :class:`~nhh_pin.closed_chain.ClosedChain`).

Pinocchio's convention: ``M(q) a + b(q, v) = tau + J^T lambda`` with ``b`` the Coriolis,
centrifugal and gravity efforts and ``J a = -Jdot v`` on the closures. Efforts act on the
actuated joints only. With ``v = S qa_dot`` the velocities that keep the closures (``J S = 0``),
virtual work gives the actuated-coordinate model:

* gravity compensation ``tau_a = S^T g(q)``;
* actuated inertia ``M_a = S^T M S`` (rotor inertia included through ``model.armature``);
* inverse dynamics ``tau_a = S^T (M a + b)`` with ``a = S qa_ddot + a_c`` and ``a_c`` the passive
  acceleration that keeps ``J a = -Jdot v``.

Forward dynamics is Pinocchio's ``constraintDynamics`` on the closures' constraint models
(proximal solver: ``mu = 1e-9`` keeps the structurally zero out-of-plane rows of planar loops
regular, relative accuracy 1e-12, at most 20 iterations; its convergence is checked on every
call; Baumgarte gains off by default because the simulator projects onto the closures after
every step). :meth:`ClosedChainDynamics.forward_kkt` solves the same problem as a dense KKT
system on the independent rows: a second formulation for the tests.
All efforts in N m (revolute) and N (prismatic), accelerations in rad/s^2 and m/s^2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..errors import ConvergenceError, InputError
from ..validation import as_vector
from .closures import ClosedChain
from .state import ChainState

__all__ = ["ClosedChainDynamics", "DynamicsSettings"]

Vector = NDArray[np.float64]


@dataclass(frozen=True)
class DynamicsSettings:
    """Settings of the constrained forward dynamics.

    Parameters
    ----------
    mu : float
        Proximal regularisation of ``constraintDynamics`` (> 0).
    accuracy : float
        Relative accuracy the proximal iterations must reach (checked after every call).
    max_iter : int
        Largest number of proximal iterations.
    baumgarte_kp, baumgarte_kd : float
        Baumgarte stabilisation gains [1/s^2, 1/s] (0: off).
    """

    mu: float = 1e-9
    accuracy: float = 1e-12
    max_iter: int = 20
    baumgarte_kp: float = 0.0
    baumgarte_kd: float = 0.0

    def __post_init__(self) -> None:
        for name in ("mu", "accuracy"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"DynamicsSettings.{name}: expected a positive finite value, got {v!r}")
        if not (isinstance(self.max_iter, int) and self.max_iter >= 1):
            raise InputError(f"DynamicsSettings.max_iter: expected an integer >= 1, got {self.max_iter!r}")
        for name in ("baumgarte_kp", "baumgarte_kd"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise InputError(f"DynamicsSettings.{name}: expected a finite value >= 0, got {v!r}")


class ClosedChainDynamics:
    """Gravity, inertia, forward and inverse dynamics of a closed chain in actuated coordinates.

    Parameters
    ----------
    chain : ClosedChain
        The closed chain (its model carries gravity and the motors' reflected inertia).
    settings : DynamicsSettings, optional
        Solver settings.

    Notes
    -----
    Owns its own Pinocchio data and constraint datas (nothing else reads them); every method
    takes the configuration it works at.
    """

    def __init__(self, chain: ClosedChain, settings: DynamicsSettings | None = None) -> None:
        self.chain = chain
        self.model = chain.model
        self.data = self.model.createData()
        self.settings = settings or DynamicsSettings()
        s = self.settings
        self.constraint_models = chain.new_constraint_models()
        self.constraint_datas = pin.StdVec_RigidConstraintData()
        for cm in self.constraint_models:
            if s.baumgarte_kp or s.baumgarte_kd:
                cm.setBaumgarteCorrectorParameters(pin.BaumgarteCorrectorParameters(s.baumgarte_kp, s.baumgarte_kd))
            self.constraint_datas.append(cm.createData())
        if len(self.constraint_models):
            pin.initConstraintDynamics(self.model, self.data, self.constraint_models, self.constraint_datas)
        self._state = ChainState(chain)
        self._act = chain.actuated_v

    def _tree_effort(self, tau_a: Vector) -> Vector:
        tau = np.zeros(self.model.nv)
        tau[self._act] = as_vector(tau_a, self._act.size, "tau_a")
        return tau

    # ---------------------------------------------------------------- statics
    def gravity(self, q: Vector) -> Vector:
        """Actuated efforts (na,) [N m, N] that hold the chain static at ``q`` against gravity: ``S^T g(q)``."""
        return self._state.update(q).actuated_gravity

    def potential_energy(self, q: Vector) -> float:
        """Gravitational potential energy [J] (zero at the base-frame origin)."""
        return float(pin.computePotentialEnergy(self.model, self.data, q))

    def kinetic_energy(self, q: Vector, v: Vector) -> float:
        """Kinetic energy [J] including the motors' reflected rotor inertia (``model.armature``)."""
        return 0.5 * float(v @ self.mass_matrix(q) @ v)

    def mass_matrix(self, q: Vector) -> Vector:
        """Joint-space inertia of the tree, armature included, symmetric (nv, nv) [kg, kg m, kg m^2]."""
        M = pin.crba(self.model, self.data, q)
        return np.triu(M) + np.triu(M, 1).T

    def actuated_inertia(self, q: Vector) -> Vector:
        """``S^T M S`` (na, na): the inertia felt in actuated coordinates.

        Raises
        ------
        SingularConfigurationError
            At a parallel singularity (``S`` undefined).
        """
        S = self._state.update(q).velocity_map
        return S.T @ self.mass_matrix(q) @ S

    # ---------------------------------------------------------------- dynamics
    def forward(self, q: Vector, v: Vector, tau_a: Vector) -> Vector:
        """Tree accelerations (nv,) under actuated efforts ``tau_a`` (na,), by ``constraintDynamics``.

        Raises
        ------
        ConvergenceError
            The proximal iterations did not reach the relative accuracy of the settings.
        """
        tau = self._tree_effort(tau_a)
        if not len(self.constraint_models):
            return pin.aba(self.model, self.data, q, v, tau).copy()
        s = self.settings
        prox = pin.ProximalSettings(s.accuracy, s.mu, s.max_iter)
        a = pin.constraintDynamics(self.model, self.data, q, v, tau, self.constraint_models, self.constraint_datas,
                                   prox).copy()
        if not (prox.relative_residual <= 10 * s.accuracy) or not np.all(np.isfinite(a)):
            raise ConvergenceError(f"constrained dynamics did not converge: relative residual "
                                   f"{prox.relative_residual:.2e} after {prox.iter} iterations (accuracy {s.accuracy:.0e}); "
                                   "a singular configuration?")
        return a

    def forward_kkt(self, q: Vector, v: Vector, tau_a: Vector) -> tuple[Vector, Vector]:
        """``(a, lambda)`` from the dense KKT system on the independent closure rows (second formulation)."""
        M = self.mass_matrix(q)
        b = pin.nonLinearEffects(self.model, self.data, q, v)
        J = self._state.update(q).closure_jacobian
        gamma = self.chain.drift(self.data, q, v)
        n, m = M.shape[0], J.shape[0]
        K = np.zeros((n + m, n + m))
        K[:n, :n], K[:n, n:], K[n:, :n] = M, -J.T, J
        sol = np.linalg.solve(K, np.concatenate([self._tree_effort(tau_a) - b, -gamma]))
        return sol[:n], sol[n:]

    def constrained_acceleration(self, q: Vector, v: Vector, qa_ddot: Vector) -> Vector:
        """Tree accelerations (nv,) that give the actuated accelerations ``qa_ddot`` and keep the closures."""
        a = np.zeros(self.model.nv)
        a[self._act] = qa_ddot
        pas = self.chain.passive_v
        if pas.size:
            gamma = self.chain.drift(self.data, q, v)
            state = self._state.update(q)
            a[pas] = -(state.passive_inverse @ (gamma + state.actuated_jacobian @ qa_ddot))
        return a

    def velocity_efforts(self, q: Vector, qa_dot: Vector) -> Vector:
        """Actuated velocity-product efforts (na,) [N m, N] at ``q`` with actuated rates ``qa_dot`` (na,).

        ``C(q, qa_dot) qa_dot``: Coriolis and centrifugal terms and the closures' drift, what :meth:`inverse` gives
        at zero actuated acceleration less :meth:`gravity`, with one update of the chain's state.
        """
        state = self._state.update(q)
        v = state.velocity_map @ as_vector(qa_dot, self._act.size, "qa_dot")
        a = np.zeros(self.model.nv)
        pas = self.chain.passive_v
        if pas.size:
            a[pas] = -(state.passive_inverse @ self.chain.drift(self.data, q, v))
        return state.project(pin.rnea(self.model, self.data, q, v, a)) - state.actuated_gravity

    def inverse(self, q: Vector, v: Vector, qa_ddot: Vector) -> Vector:
        """Actuated efforts (na,) that produce ``qa_ddot`` at ``(q, v)``: ``S^T (M a + b)``."""
        qa_ddot = as_vector(qa_ddot, self._act.size, "qa_ddot")
        a = self.constrained_acceleration(q, v, qa_ddot)
        f = pin.rnea(self.model, self.data, q, v, a)
        return self._state.update(q).project(f)
