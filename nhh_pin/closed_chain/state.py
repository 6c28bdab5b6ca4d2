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
        self._rows_full = rows_full
        self._q = np.zeros(chain.model.nq)
        self._q.flags.writeable = False
        self._J: Vector = np.zeros((0, chain.model.nv))
        self._cache: dict[str, object] = {}
        #: the computations that have run at the current configuration, in order
        self.computed: list[str] = []
        if q is not None:
            self.update(q)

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
        chain.evaluate(self.data, self.constraint_datas, q)
        self._J = chain.closure_jacobian(self.data, self.constraint_datas, full=self._rows_full)
        self._q = q.copy()
        self._q.flags.writeable = False
        self._cache.clear()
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
        r = self._cache.get("residual")
        if r is None:
            r = self.chain.closure_residual(self.constraint_datas, full=self._rows_full)
            self._cache["residual"] = r
        return r  # type: ignore[return-value]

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
        return self._J[:, self.chain.passive_v]

    @property
    def actuated_jacobian(self) -> Vector:
        """Actuated block ``J_a`` (m, na) of the closure Jacobian."""
        return self._J[:, self.chain.actuated_v]

    @property
    def passive_inverse(self) -> Vector:
        """``J_p^-1`` (or its pseudo-inverse when ``J_p`` is not square).

        Raises
        ------
        SingularConfigurationError
            ``J_p`` is singular (a parallel singularity: two assembly modes meet).
        """
        inv = self._cache.get("passive_inverse")
        if inv is None:
            Jp = self.passive_jacobian
            try:
                inv = np.linalg.inv(Jp) if Jp.shape[0] == Jp.shape[1] else np.linalg.pinv(Jp)
            except np.linalg.LinAlgError:
                inv = None
            if inv is None or not np.all(np.isfinite(inv)):
                raise SingularConfigurationError("parallel singularity: the passive joints are not determined by the "
                                                 "actuated ones at this q (singular passive closure Jacobian)")
            self.chain.counters.factorizations += 1
            self._cache["passive_inverse"] = inv
            self.computed.append("passive_inverse")
        return inv  # type: ignore[return-value]

    @property
    def velocity_map(self) -> Vector:
        """``S`` (nv, na): the joint velocities ``v = S qa_dot`` that keep the closures.

        Raises
        ------
        SingularConfigurationError
            At a parallel singularity.
        """
        S = self._cache.get("velocity_map")
        if S is None:
            chain = self.chain
            S = np.zeros((self.model.nv, chain.n_actuated))
            S[chain.actuated_v, np.arange(chain.n_actuated)] = 1.0
            if chain.passive_v.size:
                S[chain.passive_v] = -(self.passive_inverse @ self.actuated_jacobian)
            self._cache["velocity_map"] = S
            self.computed.append("velocity_map")
        return S  # type: ignore[return-value]

    def project(self, f: Vector) -> Vector:
        """``S^T f`` (na,): the actuated efforts equivalent by virtual work to tree efforts ``f`` (nv,)."""
        chain = self.chain
        if not chain.passive_v.size:
            return f[chain.actuated_v].copy()
        y = self.passive_inverse.T @ f[chain.passive_v]
        return f[chain.actuated_v] - self.actuated_jacobian.T @ y

    @property
    def singularity_index(self) -> float:
        """Inverse condition number (0..1) of ``J_p``: 0 at a parallel singularity (exact, by SVD)."""
        idx = self._cache.get("singularity_index")
        if idx is None:
            Jp = self.passive_jacobian
            if not Jp.size:
                idx = 1.0
            else:
                sv = np.linalg.svd(Jp, compute_uv=False)
                idx = float(sv[-1] / sv[0]) if sv[0] > 0 else 0.0
            self._cache["singularity_index"] = idx
        return idx  # type: ignore[return-value]

    @property
    def singularity_index_estimate(self) -> float:
        """``1 / (|J_p|_F |J_p^-1|_F)``: a cheap estimate of :attr:`singularity_index`.

        Between ``index / n`` and ``index`` (n: the number of passive joints); 0 when ``J_p``
        is singular.
        """
        est = self._cache.get("singularity_index_estimate")
        if est is None:
            try:
                inv = self.passive_inverse
                est = 1.0 / float(np.linalg.norm(self.passive_jacobian) * np.linalg.norm(inv))
            except SingularConfigurationError:
                est = 0.0
            self._cache["singularity_index_estimate"] = est
        return est  # type: ignore[return-value]

    # ------------------------------------------------------------------ frames
    def frame_placement(self, frame: int) -> pin.SE3:
        """Placement of frame ``frame`` (id) in the world frame (a copy)."""
        return pin.SE3(self.data.oMf[frame])

    def frame_jacobian(self, frame: int, reference: pin.ReferenceFrame = pin.LOCAL_WORLD_ALIGNED) -> Vector:
        """Tree Jacobian (6, nv) of frame ``frame``'s twist ``[v; w]`` in ``reference``."""
        return pin.getFrameJacobian(self.model, self.data, frame, reference)

    def actuated_frame_jacobian(self, frame: int, reference: pin.ReferenceFrame = pin.LOCAL_WORLD_ALIGNED) -> Vector:
        """Jacobian (6, na) of frame ``frame``'s twist with respect to ``qa_dot``, through the closures."""
        chain = self.chain
        J = self.frame_jacobian(frame, reference)
        out = J[:, chain.actuated_v]
        if chain.passive_v.size:
            out = out - J[:, chain.passive_v] @ (self.passive_inverse @ self.actuated_jacobian)
        return out

    # ------------------------------------------------------------------ gravity
    @property
    def generalized_gravity(self) -> Vector:
        """Tree gravity efforts ``g(q)`` (nv,) [N m, N] (``computeGeneralizedGravity``)."""
        g = self._cache.get("gravity")
        if g is None:
            g = pin.computeGeneralizedGravity(self.model, self.data, self._q).copy()
            self._cache["gravity"] = g
            self.computed.append("computeGeneralizedGravity")
        return g  # type: ignore[return-value]

    @property
    def actuated_gravity(self) -> Vector:
        """``S^T g(q)`` (na,): the actuated efforts that hold the chain static [N m, N]."""
        return self.project(self.generalized_gravity)
