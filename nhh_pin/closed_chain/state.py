"""The kinematic state of a closed chain at one configuration, computed once and read many times.

A :class:`ChainState` owns a Pinocchio ``Data`` and the constraint datas of its chain. One call
to :meth:`ChainState.update` runs the kinematics (joint placements and Jacobians, frame
placements, constraint placements and the closure Jacobian); everything else is derived from
those results on first access and kept until the next update: the passive inverse, the velocity
map ``S`` (``v = S qa_dot``), frame Jacobians through ``S``, the generalised gravity and its
projection ``S^T g``, the parallel-singularity index. :attr:`ChainState.computed` lists what ran
(after pink's ``Configuration``). Nothing else reads or writes its data: a consumer that needs
the state of a configuration takes the state, so one kinematics pass serves a whole cycle.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..errors import SingularConfigurationError
from ..validation import as_vector
from .closures import ClosedChain

__all__ = ["ChainState"]

Vector = NDArray[np.float64]


class ChainState:
    """Kinematics of a :class:`~nhh_pin.closed_chain.ClosedChain` at one configuration ``q``.

    Parameters
    ----------
    chain : ClosedChain
        The closed chain.
    q : numpy.ndarray, optional
        Configuration (nq,) to compute at once; otherwise call :meth:`update` before reading.
    rows_full : bool
        Keep every closure row (including the structurally zero ones) in
        :attr:`closure_residual` and :attr:`closure_jacobian`; used to find those rows.

    Notes
    -----
    Quantities are in the units of the model: [m] and [rad] for placements and residuals,
    Jacobians map joint velocities [rad/s, m/s] to twists ``[v; w]`` [m/s, rad/s].
    """

    def __init__(self, chain: ClosedChain, q: Vector | None = None, rows_full: bool = False) -> None:
        self.chain = chain
        self.model = chain.model
        self.data = chain.model.createData()
        self.constraint_datas = chain.create_constraint_datas()
        self._datas = list(self.constraint_datas)  # element references, built once
        self._rows_full = rows_full
        self._act, self._pas = chain.actuated_v, chain.passive_v
        self._q = np.zeros(chain.model.nq)
        self._q.flags.writeable = False
        self._J: Vector = np.zeros((0, chain.model.nv))
        self._clear()
        #: the computations that have run at the current configuration, in order
        self.computed: list[str] = []
        if q is not None:
            self.update(q)

    def _clear(self) -> None:
        self._residual: Vector | None = None
        self._Jp: Vector | None = None
        self._Ja: Vector | None = None
        self._inverse: Vector | None = None
        self._rate: Vector | None = None  # J_p^-1 J_a: passive velocities are -rate qa_dot
        self._velocity_map: Vector | None = None
        self._gravity: Vector | None = None
        self._index: float | None = None
        self._index_estimate: float | None = None

    # ------------------------------------------------------------------ update
    def update(self, q: Vector) -> ChainState:
        """Recompute the kinematics at ``q`` (nq,) in place and return ``self``.

        Raises
        ------
        InputError
            ``q`` of the wrong shape or not finite.
        """
        q = as_vector(q, self.model.nq, "q")
        chain = self.chain
        chain.evaluate(self.data, self._datas, q)
        self._J = chain.closure_jacobian(self.data, self.constraint_datas, full=self._rows_full)
        self._q = q.copy()
        self._q.flags.writeable = False
        self._clear()
        self.computed = ["computeJointJacobians", "updateFramePlacements", "RigidConstraintModel.calc",
                         "getConstraintsJacobian"]
        return self

    @property
    def q(self) -> Vector:
        """The configuration (nq,), read-only."""
        return self._q

    # ------------------------------------------------------------------ closures
    @property
    def closure_residual(self) -> Vector:
        """Closure residual [m, rad] (structural rows, or all rows with ``rows_full``)."""
        if self._residual is None:
            self._residual = self.chain.closure_residual(self._datas, full=self._rows_full)
        return self._residual

    @property
    def residual_norm(self) -> float:
        """Largest absolute closure residual [m or rad]."""
        r = self.closure_residual
        return float(np.abs(r).max()) if r.size else 0.0

    @property
    def closure_jacobian(self) -> Vector:
        """Closure Jacobian (m, nv): ``J v`` is the closures' velocity error."""
        return self._J

    def full_closure_jacobian(self) -> Vector:
        """The closure Jacobian with every row, structurally zero ones included (a new array)."""
        return self.chain.closure_jacobian(self.data, self.constraint_datas, full=True).copy()

    @property
    def passive_jacobian(self) -> Vector:
        """Passive block ``J_p`` (m, n_passive) of the closure Jacobian."""
        if self._Jp is None:
            self._Jp = self._J[:, self._pas]
        return self._Jp

    @property
    def actuated_jacobian(self) -> Vector:
        """Actuated block ``J_a`` (m, na) of the closure Jacobian."""
        if self._Ja is None:
            self._Ja = self._J[:, self._act]
        return self._Ja

    @property
    def passive_inverse(self) -> Vector:
        """``J_p^-1`` (or its pseudo-inverse when ``J_p`` is not square).

        Raises
        ------
        SingularConfigurationError
            ``J_p`` is singular (a parallel singularity: two assembly modes meet).
        """
        inverse = self._inverse
        if inverse is None:
            Jp = self.passive_jacobian
            try:
                inv: Vector | None = np.asarray(np.linalg.inv(Jp) if Jp.shape[0] == Jp.shape[1] else np.linalg.pinv(Jp),
                                                dtype=np.float64)
            except np.linalg.LinAlgError:
                inv = None
            if inv is None or not np.isfinite(inv).all():
                raise SingularConfigurationError("parallel singularity: the passive joints are not determined by the "
                                                 "actuated ones at this q (singular passive closure Jacobian)")
            self.chain.counters.factorizations += 1
            inverse = self._inverse = inv
            self.computed.append("passive_inverse")
        return inverse

    @property
    def passive_rate(self) -> Vector:
        """``G = J_p^-1 J_a`` (n_passive, na): passive velocities are ``-G qa_dot``."""
        rate = self._rate
        if rate is None:
            rate = self._rate = np.matmul(self.passive_inverse, self.actuated_jacobian)
        return rate

    @property
    def velocity_map(self) -> Vector:
        """``S`` (nv, na): the joint velocities ``v = S qa_dot`` that keep the closures.

        Raises
        ------
        SingularConfigurationError
            At a parallel singularity.
        """
        if self._velocity_map is None:
            n = self.chain.n_actuated
            S = np.zeros((self.model.nv, n))
            S[self._act, np.arange(n)] = 1.0
            if self._pas.size:
                S[self._pas] = -self.passive_rate
            self._velocity_map = S
            self.computed.append("velocity_map")
        return self._velocity_map

    def project(self, f: Vector) -> Vector:
        """``S^T f`` (na,): the actuated efforts equivalent by virtual work to tree efforts ``f`` (nv,)."""
        if not self._pas.size:
            return f[self._act].copy()
        return f[self._act] - self.passive_rate.T @ f[self._pas]

    def damped_passive_rate(self, damping: float) -> Vector:
        """``G_d = (J_p^T J_p + lambda^2 I)^-1 J_p^T J_a``: the passive rate by damped least squares.

        ``lambda = damping * |J_p|_F`` (``damping`` relative, dimensionless). Bounded and
        continuous across a parallel singularity (where :attr:`passive_rate` grows without bound
        and changes sign); equal to it up to ``O((lambda / sigma_min)^2)`` away from one.
        """
        Jp, Ja = self.passive_jacobian, self.actuated_jacobian
        lam2 = (damping * damping) * float(np.vdot(Jp, Jp))
        JtJ = Jp.T @ Jp
        JtJ[np.diag_indices_from(JtJ)] += lam2
        return np.asarray(np.linalg.solve(JtJ, Jp.T @ Ja), dtype=np.float64)

    def damped_project(self, f: Vector, damping: float) -> Vector:
        """``S_d^T f``: :meth:`project` through :meth:`damped_passive_rate` (bounded at singularities)."""
        if not self._pas.size:
            return f[self._act].copy()
        return f[self._act] - self.damped_passive_rate(damping).T @ f[self._pas]

    @property
    def singularity_index(self) -> float:
        """Inverse condition number (0..1) of ``J_p``: 0 at a parallel singularity (exact, by SVD)."""
        if self._index is None:
            Jp = self.passive_jacobian
            if not Jp.size:
                self._index = 1.0
            else:
                sv = np.linalg.svd(Jp, compute_uv=False)
                self._index = float(sv[-1] / sv[0]) if sv[0] > 0 else 0.0
        return self._index

    @property
    def singularity_index_estimate(self) -> float:
        """``1 / (|J_p|_F |J_p^-1|_F)``: a cheap estimate of :attr:`singularity_index`.

        Between ``index / n`` and ``index`` (n: the number of passive joints); 0 when ``J_p``
        is singular.
        """
        if self._index_estimate is None:
            try:
                inv = self.passive_inverse
            except SingularConfigurationError:
                self._index_estimate = 0.0
            else:
                Jp = self.passive_jacobian
                self._index_estimate = 1.0 / math.sqrt(float(np.vdot(Jp, Jp)) * float(np.vdot(inv, inv)))
        return self._index_estimate

    # ------------------------------------------------------------------ frames
    def frame_placement(self, frame: int) -> pin.SE3:
        """Placement of frame ``frame`` (id) in the world frame (a copy)."""
        return pin.SE3(self.data.oMf[frame])

    def frame_jacobian(self, frame: int, reference: pin.ReferenceFrame = pin.LOCAL_WORLD_ALIGNED) -> Vector:
        """Tree Jacobian (6, nv) of frame ``frame``'s twist ``[v; w]`` in ``reference``."""
        return pin.getFrameJacobian(self.model, self.data, frame, reference)

    def actuated_frame_jacobian(self, frame: int, reference: pin.ReferenceFrame = pin.LOCAL_WORLD_ALIGNED) -> Vector:
        """Jacobian (6, na) of frame ``frame``'s twist with respect to ``qa_dot``, through the closures."""
        J = self.frame_jacobian(frame, reference)
        if not self._pas.size:
            return J[:, self._act]
        return J[:, self._act] - J[:, self._pas] @ self.passive_rate

    # ------------------------------------------------------------------ gravity
    @property
    def generalized_gravity(self) -> Vector:
        """Tree gravity efforts ``g(q)`` (nv,) [N m, N] (``computeGeneralizedGravity``)."""
        if self._gravity is None:
            self._gravity = pin.computeGeneralizedGravity(self.model, self.data, self._q).copy()
            self.computed.append("computeGeneralizedGravity")
        return self._gravity

    @property
    def actuated_gravity(self) -> Vector:
        """``S^T g(q)`` (na,): the actuated efforts that hold the chain static [N m, N]."""
        return self.project(self.generalized_gravity)
