"""Dynamics of a closed chain (any Pinocchio tree + :class:`~nhh_pin.closures.ClosedChain`).

Pinocchio's convention: ``M(q) a + b(q, v) = tau + J^T lambda`` with ``b`` the Coriolis,
centrifugal and gravity efforts and ``J a = -Jdot v`` on the closures. Efforts act on the
actuated joints only. With ``v = S qa_dot`` the velocities that keep the closures (``J S = 0``),
virtual work gives the actuated-coordinate model:

* gravity compensation ``tau_a = S^T g(q)``;
* actuated inertia ``M_a = S^T M S``;
* inverse dynamics ``tau_a = S^T (M a + b)`` with ``a = S qa_ddot + a_c`` and ``a_c`` the passive
  acceleration that keeps ``J a = -Jdot v``.

Forward dynamics is Pinocchio's ``constraintDynamics`` on the closures' ``RigidConstraintModel``s
(proximal solver: ``mu = 1e-9`` keeps the structurally zero out-of-plane rows of the planar
loops regular, accuracy 1e-12, at most 20 iterations; Baumgarte gains off by default because the
simulator projects onto the closures after every step). ``forward_kkt`` solves the same problem
as a dense KKT system on the independent rows: a second formulation for the tests.
All efforts in N m (revolute) and N (prismatic), accelerations in rad/s^2 and m/s^2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .closures import ClosedChain
from .validation import as_vector


@dataclass(frozen=True)
class DynamicsSettings:
    """Proximal settings of ``constraintDynamics`` and optional Baumgarte gains [1/s^2, 1/s]."""

    mu: float = 1e-9
    accuracy: float = 1e-12
    max_iter: int = 20
    baumgarte_kp: float = 0.0
    baumgarte_kd: float = 0.0


class ClosedChainDynamics:
    """Gravity, inertia, forward and inverse dynamics of a closed chain in actuated coordinates."""

    def __init__(self, chain: ClosedChain, settings: DynamicsSettings | None = None):
        self.chain = chain
        self.model = chain.model
        self.data = self.model.createData()
        self.settings = settings or DynamicsSettings()
        s = self.settings
        self.cmodels = chain.rigid_constraint_models()
        self.cdatas = pin.StdVec_RigidConstraintData()
        for cm in self.cmodels:
            if s.baumgarte_kp or s.baumgarte_kd:
                cm.setBaumgarteCorrectorParameters(pin.BaumgarteCorrectorParameters(s.baumgarte_kp, s.baumgarte_kd))
            self.cdatas.append(cm.createData())
        if len(self.cmodels):
            pin.initConstraintDynamics(self.model, self.data, self.cmodels, self.cdatas)
        self.prox = pin.ProximalSettings(s.accuracy, s.mu, s.max_iter)
        self._act = chain.actuated_idx

    def _tree_effort(self, tau_a) -> np.ndarray:
        tau = np.zeros(self.model.nv)
        tau[self._act] = as_vector(tau_a, self._act.size, "tau_a")
        return tau

    # ---------------------------------------------------------------- statics
    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Actuated efforts that hold the chain static at ``q`` against gravity, ``S^T g(q)``."""
        g = pin.computeGeneralizedGravity(self.model, self.data, q)
        return self.chain.project_efforts(q, g)

    def potential_energy(self, q: np.ndarray) -> float:
        """Gravitational potential energy [J] (zero at the base-frame origin)."""
        return float(pin.computePotentialEnergy(self.model, self.data, q))

    def kinetic_energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """Kinetic energy [J] including the motors' reflected rotor inertia (``model.armature``)."""
        return 0.5 * float(v @ self.mass_matrix(q) @ v)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia of the tree (with armature), symmetric (nv x nv)."""
        M = pin.crba(self.model, self.data, q)
        return np.triu(M) + np.triu(M, 1).T

    # ---------------------------------------------------------------- dynamics
    def forward(self, q: np.ndarray, v: np.ndarray, tau_a: np.ndarray) -> np.ndarray:
        """Tree accelerations (nv,) under actuated efforts ``tau_a`` (Pinocchio constraintDynamics)."""
        tau = self._tree_effort(tau_a)
        if not len(self.cmodels):
            return pin.aba(self.model, self.data, q, v, tau).copy()
        return pin.constraintDynamics(self.model, self.data, q, v, tau, self.cmodels, self.cdatas, self.prox).copy()

    def forward_kkt(self, q: np.ndarray, v: np.ndarray, tau_a: np.ndarray):
        """``(a, lambda)`` from the dense KKT system on the independent closure rows (second formulation)."""
        M = self.mass_matrix(q)
        b = pin.nonLinearEffects(self.model, self.data, q, v)
        J = self.chain.jacobian(q)
        gamma = self.chain.drift(q, v)
        n, m = M.shape[0], J.shape[0]
        K = np.zeros((n + m, n + m))
        K[:n, :n], K[:n, n:], K[n:, :n] = M, -J.T, J
        sol = np.linalg.solve(K, np.concatenate([self._tree_effort(tau_a) - b, -gamma]))
        return sol[:n], sol[n:]

    def constrained_acceleration(self, q: np.ndarray, v: np.ndarray, qa_ddot: np.ndarray) -> np.ndarray:
        """Tree accelerations (nv,) that give the actuated accelerations ``qa_ddot`` and keep the closures."""
        a = np.zeros(self.model.nv)
        a[self._act] = qa_ddot
        pas = self.chain.passive_idx
        if pas.size:
            J = self.chain.jacobian(q)
            rhs = -(self.chain.drift(q, v) + J[:, self._act] @ qa_ddot)
            a[pas] = np.linalg.solve(J[:, pas], rhs) if J.shape[0] == pas.size else \
                np.linalg.lstsq(J[:, pas], rhs, rcond=None)[0]
        return a

    def inverse(self, q: np.ndarray, v: np.ndarray, qa_ddot: np.ndarray) -> np.ndarray:
        """Actuated efforts that produce ``qa_ddot`` at ``(q, v)``: ``S^T (M a + b)``."""
        qa_ddot = as_vector(qa_ddot, self._act.size, "qa_ddot")
        a = self.constrained_acceleration(q, v, qa_ddot)
        f = pin.rnea(self.model, self.data, q, v, a)
        return self.chain.project_efforts(q, f)

    def actuated_inertia(self, q: np.ndarray) -> np.ndarray:
        """``S^T M S`` (na x na): the inertia felt in actuated coordinates."""
        S = self.chain.velocity_map(q)
        return S.T @ self.mass_matrix(q) @ S
