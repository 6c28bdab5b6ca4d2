"""Loop closures on any Pinocchio tree model: one definition, Pinocchio's constraint models.

A closed mechanism is a kinematic tree (URDF) plus :class:`Closure` declarations: ``"point"``
closures make two frames' origins coincide (3 rows, e.g. a cut revolute joint of a planar loop),
``"weld"`` closures make two frames coincide (6 rows). :class:`ClosedChain` turns each into one
Pinocchio :class:`pinocchio.RigidConstraintModel` (``CONTACT_3D`` / ``CONTACT_6D``, expressed in
the ``LOCAL`` frame of ``frame_a``). Those models are the only definition of the closures: the
residual is read from their placements after ``calc``, the Jacobian is
``pinocchio.getConstraintsJacobian``, and the constrained dynamics uses the same objects.

Sign convention (Pinocchio's): with ``c1`` the frame of ``frame_a`` and ``c2`` that of
``frame_b``, the residual is the placement of ``c1`` relative to ``c2`` seen from ``c1``,
``r = -c1Mc2.translation`` (point) or ``r = -log6(c1Mc2)`` (weld) [m, rad], and the closure
Jacobian ``J`` is its derivative: ``J v`` is the velocity of ``c1`` relative to ``c2`` in ``c1``.

Rows of ``J`` that are zero at every configuration (the out-of-plane rows of a planar loop
closed in 3D) are detected once, on random configurations, and dropped: they carry no
information and make proximal solvers return NaN.

Configurations follow Pinocchio: ``q`` (nq) and velocities ``v`` (nv) may differ in size
(updates go through ``pinocchio.integrate``); actuated joints must be one-dimensional
(revolute or prismatic), so that ``qa`` has one value per actuated joint.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..errors import AssemblyError, InputError, UnknownFrameError

__all__ = ["CLOSURE_KINDS", "ChainCounters", "ClosedChain", "Closure", "ClosureKind", "frame_id", "joint_id"]

ClosureKind = Literal["point", "weld"]
#: Residual rows of each closure kind.
CLOSURE_KINDS: dict[str, int] = {"point": 3, "weld": 6}

Vector = NDArray[np.float64]


@dataclass(frozen=True)
class Closure:
    """A loop closure between two frames of a tree model.

    Parameters
    ----------
    name : str
        Name of the closure (also the name of its Pinocchio constraint model).
    kind : {"point", "weld"}
        ``"point"``: the frames' origins coincide; ``"weld"``: the frames coincide.
    frame_a, frame_b : str
        Names of the two frames.
    """

    name: str
    kind: ClosureKind
    frame_a: str
    frame_b: str

    def __post_init__(self) -> None:
        if self.kind not in CLOSURE_KINDS:
            raise InputError(f"closure {self.name!r}: kind must be one of {sorted(CLOSURE_KINDS)}, got {self.kind!r}")


@dataclass
class ChainCounters:
    """How often the expensive steps ran since the last :meth:`reset` (for benchmarks and tests).

    ``kinematics``: Pinocchio kinematics passes of a :class:`~nhh_pin.closed_chain.ChainState`
    (forward kinematics, joint Jacobians, constraint placements and Jacobian);
    ``newton_iterations``: Newton steps of :meth:`ClosedChain.assemble`;
    ``factorizations``: inversions of the passive closure Jacobian.
    """

    kinematics: int = 0
    newton_iterations: int = 0
    factorizations: int = 0

    def reset(self) -> None:
        """Set every counter back to 0."""
        self.kinematics = self.newton_iterations = self.factorizations = 0


def frame_id(model: pin.Model, name: str) -> int:
    """Id of frame ``name`` in ``model``, or :class:`UnknownFrameError` listing the known frames."""
    if not model.existFrame(name):
        known = sorted({f.name for f in model.frames})
        raise UnknownFrameError(f"unknown frame {name!r}; known frames: {known}")
    return int(model.getFrameId(name))


def joint_id(model: pin.Model, name: str) -> int:
    """Id of joint ``name`` in ``model``, or :class:`UnknownFrameError` listing the known joints."""
    if not model.existJointName(name):
        raise UnknownFrameError(f"unknown joint {name!r}; known joints: {list(model.names)[1:]}")
    return int(model.getJointId(name))


class ClosedChain:
    """Loop closures on a Pinocchio tree model: their constraint models and the actuated/passive split.

    Parameters
    ----------
    model : pinocchio.Model
        The tree model. Actuated joints must be one-dimensional (revolute or prismatic).
    closures : sequence of Closure
        The loop closures.
    actuated : sequence of str
        Names of the actuated (independent) joints, in the order of ``qa``; the other joints
        are passive.
    seed : int
        Seed of the random configurations used to find the structurally zero rows.

    Attributes
    ----------
    constraint_models : pinocchio.StdVec_RigidConstraintModel
        One constraint model per closure: the definition of the closures.
    rows : numpy.ndarray
        Indices of the kept (structural) rows among all rows of the closures.
    actuated_v, actuated_q : numpy.ndarray
        Velocity and configuration indices of the actuated joints.
    passive_v, passive_q : numpy.ndarray
        Velocity and configuration indices of the passive joints.
    lower, upper : numpy.ndarray
        Configuration limits of the model (nq,).
    counters : ChainCounters
        How often the expensive steps ran.

    Raises
    ------
    UnknownFrameError
        A closure frame or an actuated joint not in the model.
    InputError
        An actuated joint that is not one-dimensional, or fewer structural closure rows than
        passive velocities (the actuated joints cannot determine the passive ones).
    AssemblyError
        A closure row whose Jacobian is identically zero but whose residual is not.
    """

    def __init__(self, model: pin.Model, closures: Sequence[Closure], actuated: Sequence[str], seed: int = 0) -> None:
        self.model = model
        self.closures = tuple(closures)
        #: kind of each closure, in order
        self.kinds: tuple[str, ...] = tuple(c.kind for c in self.closures)
        self.actuated_names = tuple(actuated)
        ids = [joint_id(model, n) for n in self.actuated_names]
        for n, j in zip(self.actuated_names, ids, strict=True):
            if model.joints[j].nq != 1 or model.joints[j].nv != 1:
                raise InputError(f"actuated joint {n!r}: expected a one-dimensional joint (revolute or prismatic), "
                                 f"got nq = {model.joints[j].nq}, nv = {model.joints[j].nv}")
        self.actuated_v = np.array([model.joints[j].idx_v for j in ids], dtype=int)
        self.actuated_q = np.array([model.joints[j].idx_q for j in ids], dtype=int)
        mask = np.ones(model.nv, dtype=bool)
        mask[self.actuated_v] = False
        self.passive_v = np.flatnonzero(mask)
        qmask = np.ones(model.nq, dtype=bool)
        qmask[self.actuated_q] = False
        self.passive_q = np.flatnonzero(qmask)
        self._frames = [(frame_id(model, c.frame_a), frame_id(model, c.frame_b)) for c in self.closures]
        self.constraint_models = self.new_constraint_models()
        # Python references to the elements: iterating a StdVec builds a new wrapper per element
        # (~2 us each), these are built once
        self._model_list = list(self.constraint_models)
        self.n_rows_full = sum(CLOSURE_KINDS[c.kind] for c in self.closures)
        self.lower = model.lowerPositionLimit.copy()
        self.upper = model.upperPositionLimit.copy()
        self.counters = ChainCounters()
        self.rows = np.arange(self.n_rows_full)
        self._row_sel: list[NDArray[np.int_] | None] = [None] * len(self.closures)
        self._set_rows(self._structural_rows(seed))
        if self.rows.size < self.passive_v.size:
            raise InputError(f"closed chain: {self.passive_v.size} passive velocities but {self.rows.size} closure rows "
                             f"that are not identically zero: the actuated joints {list(self.actuated_names)} cannot "
                             "determine the passive ones (a closure or an actuated joint is missing)")

    # ------------------------------------------------------------------ definition
    def new_constraint_models(self) -> pin.StdVec_RigidConstraintModel:
        """A new instance of the closures' constraint models (for a solver that sets its own options)."""
        models = pin.StdVec_RigidConstraintModel()
        for c, (fa, fb) in zip(self.closures, self._frames, strict=True):
            Fa, Fb = self.model.frames[fa], self.model.frames[fb]
            ctype = pin.ContactType.CONTACT_3D if c.kind == "point" else pin.ContactType.CONTACT_6D
            cm = pin.RigidConstraintModel(ctype, self.model, Fa.parentJoint, Fa.placement, Fb.parentJoint,
                                          Fb.placement, pin.LOCAL)
            cm.name = c.name
            models.append(cm)
        return models

    def create_constraint_datas(self) -> pin.StdVec_RigidConstraintData:
        """A fresh ``StdVec_RigidConstraintData`` matching :attr:`constraint_models`.

        Pass it to :meth:`evaluate` and the readers as ``list(datas)`` (element references built
        once; iterating the vector itself costs a new wrapper per element and call).
        """
        datas = pin.StdVec_RigidConstraintData()
        for cm in self.constraint_models:
            datas.append(cm.createData())
        return datas

    @property
    def n_actuated(self) -> int:
        """Number of actuated joints."""
        return int(self.actuated_v.size)

    def joint_name_of_v(self, iv: int) -> str:
        """Name of the joint owning velocity index ``iv``."""
        for j in range(1, self.model.njoints):
            jm = self.model.joints[j]
            if jm.idx_v <= iv < jm.idx_v + jm.nv:
                return str(self.model.names[j])
        raise InputError(f"velocity index {iv}: expected 0 <= iv < nv = {self.model.nv}")

    def joint_name_of_q(self, iq: int) -> str:
        """Name of the joint owning configuration index ``iq``."""
        for j in range(1, self.model.njoints):
            jm = self.model.joints[j]
            if jm.idx_q <= iq < jm.idx_q + jm.nq:
                return str(self.model.names[j])
        raise InputError(f"configuration index {iq}: expected 0 <= iq < nq = {self.model.nq}")

    def _set_rows(self, rows: NDArray[np.int_]) -> None:
        """Keep ``rows`` (indices among all rows) and precompute each closure's selection."""
        self.rows = rows
        self._row_sel, k = [], 0
        for c in self.closures:
            n = CLOSURE_KINDS[c.kind]
            keep = rows[(rows >= k) & (rows < k + n)] - k
            self._row_sel.append(None if keep.size == n else keep)
            k += n

    def _structural_rows(self, seed: int) -> NDArray[np.int_]:
        """Rows of the closure Jacobian that are not identically zero (checked on random q)."""
        rng = np.random.default_rng(seed)
        lo, hi = self.model.lowerPositionLimit, self.model.upperPositionLimit
        lo = np.where(np.isfinite(lo), lo, -np.pi)
        hi = np.where(np.isfinite(hi), hi, np.pi)
        nonzero = np.zeros(self.n_rows_full, dtype=bool)
        residual_span = np.zeros(self.n_rows_full)
        data, datas = self.model.createData(), self.create_constraint_datas()
        items = list(datas)
        for _ in range(8):
            q = pin.randomConfiguration(self.model, lo, hi) if self.model.nq != self.model.nv else rng.uniform(lo, hi)
            self.evaluate(data, items, q)
            J = self.closure_jacobian(data, datas, full=True)
            nonzero |= np.abs(J).max(axis=1, initial=0.0) > 1e-12
            residual_span = np.maximum(residual_span, np.abs(self.closure_residual(items, full=True)))
        stuck = ~nonzero & (residual_span > 1e-9)
        if np.any(stuck):
            raise AssemblyError(f"closure rows {np.flatnonzero(stuck).tolist()} can never be satisfied: their "
                                "Jacobian is identically zero but their residual is not (frames not coplanar?)",
                                residual=float(residual_span[stuck].max()))
        return np.flatnonzero(nonzero)

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, data: pin.Data, datas: Sequence[pin.RigidConstraintData], q: Vector) -> None:
        """Run the kinematics the closures need at ``q`` on ``data``/``datas`` (a list of the datas).

        One pass: joint placements and Jacobians (``computeJointJacobians``), frame
        placements, and each constraint's placements (``calc``). Afterwards
        :meth:`closure_residual` and :meth:`closure_jacobian` read the results.
        """
        model = self.model
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        for cm, cd in zip(self._model_list, datas):
            cm.calc(model, data, cd)
        self.counters.kinematics += 1

    def closure_residual(self, datas: Sequence[pin.RigidConstraintData], full: bool = False) -> Vector:
        """Closure residual [m, rad] after :meth:`evaluate`: structural rows, or all with ``full=True``."""
        parts = []
        for kind, cd, sel in zip(self.kinds, datas, self._row_sel, strict=True):
            M = cd.c1Mc2
            r = -M.translation if kind == "point" else -pin.log6(M).vector
            parts.append(r if full or sel is None else r[sel])
        return np.concatenate(parts) if parts else np.zeros(0)

    def closure_jacobian(self, data: pin.Data, datas: pin.StdVec_RigidConstraintData, full: bool = False) -> Vector:
        """Closure Jacobian (m, nv) after :meth:`evaluate` (``pinocchio.getConstraintsJacobian``)."""
        if not self.closures:
            return np.zeros((0, self.model.nv))
        J = pin.getConstraintsJacobian(self.model, data, self.constraint_models, datas)
        return J if full or self.rows.size == self.n_rows_full else J[self.rows]

    def drift(self, data: pin.Data, q: Vector, v: Vector) -> Vector:
        """``Jdot v`` of the structural closure rows at ``(q, v)`` [m/s^2, rad/s^2], computed on ``data``.

        The closure acceleration at zero joint acceleration, for velocities that satisfy the
        closures (``J v = 0``), in the convention of :attr:`constraint_models`: for a point
        closure the classical acceleration of ``frame_a``'s origin minus that of ``frame_b``'s,
        in ``frame_a``'s axes; for a weld the spatial acceleration of ``frame_a`` minus that of
        ``frame_b`` (coincident frames), in ``frame_a``.
        """
        model = self.model
        pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
        pin.updateFramePlacements(model, data)
        parts = []
        for kind, (fa, fb), sel in zip(self.kinds, self._frames, self._row_sel, strict=True):
            if kind == "point":
                R = data.oMf[fa].rotation
                g = R.T @ (pin.getFrameClassicalAcceleration(model, data, fa, pin.LOCAL_WORLD_ALIGNED).linear
                           - pin.getFrameClassicalAcceleration(model, data, fb, pin.LOCAL_WORLD_ALIGNED).linear)
            else:
                g = (pin.getFrameAcceleration(model, data, fa, pin.LOCAL)
                     - pin.getFrameAcceleration(model, data, fb, pin.LOCAL)).vector
            parts.append(g if sel is None else g[sel])
        return np.concatenate(parts) if parts else np.zeros(0)
