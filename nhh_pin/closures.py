"""Generic loop-closure machinery for any Pinocchio tree model plus a list of closures.

A closed mechanism is described as a kinematic tree (URDF) and :class:`Closure` declarations:
``"point"`` closures make two frames' origins coincide (3 rows, e.g. a cut revolute joint of a
planar loop), ``"weld"`` closures make two frames coincide (6 rows). :class:`ClosedChain` turns
them into a residual, its Jacobian, a Gauss-Newton assembly for given actuated joints, the map
from actuated to full velocities and Pinocchio constraint models for the constrained dynamics.

Rows of the closure Jacobian that are zero at every configuration (the out-of-plane rows of a
planar loop closed in 3D) are detected once, on random configurations, and dropped: they carry
no information and make proximal solvers return NaN (DESIGN.md §4).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .errors import AssemblyError, InputError, UnknownFrameError

CLOSURE_KINDS = {"point": 3, "weld": 6}


@dataclass(frozen=True)
class Closure:
    """A loop closure: ``frame_a`` and ``frame_b`` coincide (``"weld"``) or share their origin
    (``"point"``). The residual is ``p_a - p_b`` [m] in the world frame (point) or
    ``log6(oMa^-1 oMb)`` [m, rad] in ``frame_a`` (weld)."""

    name: str
    kind: str
    frame_a: str
    frame_b: str

    def __post_init__(self):
        if self.kind not in CLOSURE_KINDS:
            raise InputError(f"closure {self.name!r}: kind must be one of {sorted(CLOSURE_KINDS)}, got {self.kind!r}")


def frame_id(model: pin.Model, name: str) -> int:
    """Id of frame ``name`` or :class:`UnknownFrameError` listing the known frames."""
    if not model.existFrame(name):
        known = sorted({f.name for f in model.frames})
        raise UnknownFrameError(f"unknown frame {name!r}; known frames: {known}")
    return model.getFrameId(name)


def joint_id(model: pin.Model, name: str) -> int:
    """Id of joint ``name`` or :class:`UnknownFrameError` listing the known joints."""
    if not model.existJointName(name):
        raise UnknownFrameError(f"unknown joint {name!r}; known joints: {list(model.names)[1:]}")
    return model.getJointId(name)


class ClosedChain:
    """Closures on a Pinocchio model: residual, Jacobian, assembly and velocity map.

    Parameters
    ----------
    model:
        a tree model whose joints all have ``nq == nv == 1`` (revolute / prismatic).
    closures:
        the loop closures.
    actuated:
        names of the actuated (independent) joints; the others are passive.
    """

    def __init__(self, model: pin.Model, closures: Sequence[Closure], actuated: Sequence[str], seed: int = 0):
        if model.nq != model.nv:
            raise InputError("ClosedChain needs joints with nq == nv (use revolute/prismatic, not continuous)")
        self.model = model
        self.data = model.createData()
        self.closures = tuple(closures)
        self.actuated_names = tuple(actuated)
        self.actuated_idx = np.array([model.joints[joint_id(model, n)].idx_v for n in actuated], dtype=int)
        mask = np.ones(model.nv, dtype=bool)
        mask[self.actuated_idx] = False
        self.passive_idx = np.flatnonzero(mask)
        self._frames = [(frame_id(model, c.frame_a), frame_id(model, c.frame_b)) for c in self.closures]
        self._plan = [(c.kind, fa, fb) for c, (fa, fb) in zip(self.closures, self._frames)]
        self._row_sel = [None] * len(self.closures)
        self.n_rows_full = sum(CLOSURE_KINDS[c.kind] for c in self.closures)
        self.rows = self._structural_rows(seed)
        self._select_rows()
        self._inv_cache: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        #: largest configuration change [rad, m] over which a cached Jacobian inverse is reused
        self.jacobian_reuse = 0.02
        self.lower = model.lowerPositionLimit.copy()
        self.upper = model.upperPositionLimit.copy()

    # ------------------------------------------------------------------ residual and Jacobian
    def _kinematics(self, q: np.ndarray) -> None:
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)

    def _residual_now(self, full: bool = False) -> np.ndarray:
        """Closure residual at the configuration of the last :meth:`_kinematics` call
        (structural rows, or all rows with ``full=True``)."""
        oMf = self.data.oMf
        parts = []
        for (kind, fa, fb), sel in zip(self._plan, self._row_sel):
            if kind == "point":
                v = oMf[fa].translation - oMf[fb].translation
            else:
                v = pin.log6(oMf[fa].actInv(oMf[fb])).vector
            parts.append(v if full or sel is None else v[sel])
        return np.concatenate(parts) if parts else np.zeros(0)

    def _jacobian_now(self, full: bool = False) -> np.ndarray:
        """Closure Jacobian at the configuration of the last :meth:`_kinematics` call."""
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data)
        parts = []
        for (kind, fa, fb), sel in zip(self._plan, self._row_sel):
            if kind == "point":
                Jk = (pin.getFrameJacobian(model, data, fa, pin.LOCAL_WORLD_ALIGNED)[:3]
                      - pin.getFrameJacobian(model, data, fb, pin.LOCAL_WORLD_ALIGNED)[:3])
            else:
                aMb = data.oMf[fa].actInv(data.oMf[fb])
                Ja = pin.getFrameJacobian(model, data, fa, pin.LOCAL)
                Jb = pin.getFrameJacobian(model, data, fb, pin.LOCAL)
                Jk = pin.Jlog6(aMb) @ (Jb - aMb.inverse().action @ Ja)
            parts.append(Jk if full or sel is None else Jk[sel])
        return np.concatenate(parts, axis=0) if parts else np.zeros((0, model.nv))

    def drift(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``Jdot v`` of the structural closure rows at ``(q, v)`` [m/s^2, rad/s^2]: the closure
        acceleration at zero joint acceleration, for velocities that satisfy the closures."""
        model, data = self.model, self.data
        pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
        parts = []
        for (kind, fa, fb), sel in zip(self._plan, self._row_sel):
            if kind == "point":
                g = (pin.getFrameClassicalAcceleration(model, data, fa, pin.LOCAL_WORLD_ALIGNED).linear
                     - pin.getFrameClassicalAcceleration(model, data, fb, pin.LOCAL_WORLD_ALIGNED).linear)
            else:  # coincident frames: d/dt (nu_b - nu_a) in the local frame
                g = (pin.getFrameAcceleration(model, data, fb, pin.LOCAL)
                     - pin.getFrameAcceleration(model, data, fa, pin.LOCAL)).vector
            parts.append(g if sel is None else g[sel])
        return np.concatenate(parts) if parts else np.zeros(0)

    def _structural_rows(self, seed: int) -> np.ndarray:
        """Rows of the closure Jacobian that are not identically zero (checked on random q)."""
        rng = np.random.default_rng(seed)
        lo, hi = self.model.lowerPositionLimit, self.model.upperPositionLimit
        lo = np.where(np.isfinite(lo), lo, -np.pi)
        hi = np.where(np.isfinite(hi), hi, np.pi)
        nonzero = np.zeros(self.n_rows_full, dtype=bool)
        residual_span = np.zeros(self.n_rows_full)
        for _ in range(8):
            self._kinematics(rng.uniform(lo, hi))
            r, J = self._residual_now(full=True), self._jacobian_now(full=True)
            nonzero |= np.abs(J).max(axis=1) > 1e-12
            residual_span = np.maximum(residual_span, np.abs(r))
        stuck = ~nonzero & (residual_span > 1e-9)
        if np.any(stuck):
            raise AssemblyError(f"closure rows {np.flatnonzero(stuck).tolist()} can never be satisfied: their "
                                "Jacobian is identically zero but their residual is not (frames not coplanar?)",
                                residual=float(residual_span[stuck].max()))
        return np.flatnonzero(nonzero)

    def _select_rows(self) -> None:
        """Per closure, the structural rows to keep (``None`` = all)."""
        self._row_sel, k = [], 0
        for c in self.closures:
            n = CLOSURE_KINDS[c.kind]
            keep = self.rows[(self.rows >= k) & (self.rows < k + n)] - k
            self._row_sel.append(None if keep.size == n else keep)
            k += n

    def residual(self, q: np.ndarray) -> np.ndarray:
        """Closure residual at ``q`` (structural rows only) [m, rad]."""
        self._kinematics(q)
        return self._residual_now()

    def jacobian(self, q: np.ndarray, full: bool = False) -> np.ndarray:
        """Closure Jacobian (structural rows, or all rows with ``full=True``), shape (m, nv)."""
        self._kinematics(q)
        return self._jacobian_now(full)

    def residual_norm(self, q: np.ndarray) -> float:
        """Infinity norm of the closure residual at ``q``."""
        r = self.residual(q)
        return float(np.abs(r).max()) if r.size else 0.0

    # ------------------------------------------------------------------ assembly
    def _passive_inverse(self, q: np.ndarray) -> np.ndarray:
        """(Pseudo-)inverse of the passive block of the Jacobian at the last kinematics call,
        cached with its configuration for reuse by the next solves."""
        J = self._jacobian_now()
        Jp = J[:, self.passive_idx]
        inv = np.linalg.inv(Jp) if Jp.shape[0] == Jp.shape[1] else np.linalg.pinv(Jp)
        if not np.all(np.isfinite(inv)):
            raise np.linalg.LinAlgError("singular closure Jacobian")
        # cache: the configuration, the inverse and the passive-velocity map dq_p = -G dq_a
        self._inv_cache = (q.copy(), inv, inv @ J[:, self.actuated_idx])
        return inv

    def _newton(self, q: np.ndarray, qa: np.ndarray, tol: float, max_iter: int):
        """Newton on the passive joints from ``q`` with the actuated joints set to ``qa``.

        A cached Jacobian inverse from a nearby configuration (within :attr:`jacobian_reuse`)
        gives a first-order predictor along the chain's tangent and chord steps while they
        contract fast; otherwise (and when they stop contracting) the Jacobian is refreshed.
        Returns ``(q, residual_norm, converged)``; ``q`` is a new array.
        """
        act, pas = self.actuated_idx, self.passive_idx
        q = q.copy()
        inv = None
        cache = self._inv_cache
        dqa = qa - q[act]
        if cache is not None and np.abs(cache[0] - q).max() < self.jacobian_reuse:
            inv = cache[1]
            q[pas] -= cache[2] @ dqa
        q[act] = qa
        tol2 = tol * tol
        prev2 = np.inf
        fresh = False
        for it in range(max_iter + 1):
            self._kinematics(q)
            r = self._residual_now()
            err2 = float(r @ r)
            if err2 < tol2:
                return q, math.sqrt(err2), True
            if it == max_iter or (fresh and err2 > 4.0 * prev2):
                break
            if inv is None or err2 > 2.5e-3 * prev2:  # first step, or contracting slowly: refresh
                try:
                    inv = self._passive_inverse(q)
                except np.linalg.LinAlgError:
                    break
                fresh = True
            prev2 = err2
            q[pas] -= inv @ r
        return q, math.sqrt(err2), False

    def assemble(self, qa: np.ndarray, q_guess: np.ndarray, tol: float = 1e-11, max_iter: int = 15,
                 max_actuated_step: float = 0.1, max_depth: int = 12, limit_tol: float = 1e-9) -> np.ndarray:
        """Configuration with actuated joints ``qa`` that satisfies the closures (2-norm of the
        residual below ``tol``).

        Newton on the passive joints from ``q_guess``. If the actuated change from ``q_guess``
        exceeds ``max_actuated_step`` [rad or m], or Newton fails, the change is split and
        followed by continuation from ``q_guess``, so that the solution stays on the branch
        (assembly mode) of the guess. The result must lie within the joint limits: leaving them
        means another assembly mode was reached, and raises :class:`AssemblyError`.
        """
        qa = np.asarray(qa, dtype=float)
        q = np.asarray(q_guess, dtype=float)
        delta = qa - q[self.actuated_idx]
        span = float(np.abs(delta).max()) if delta.size else 0.0
        ok = False
        if span <= max_actuated_step:
            sol, err, ok = self._newton(q, qa, tol, max_iter)
        if not ok:
            sol, err = self._continuation(q, qa, tol, max_iter, max_actuated_step, max_depth)
        if not ((sol >= self.lower - limit_tol).all() and (sol <= self.upper + limit_tol).all()):
            out = (sol < self.lower - limit_tol) | (sol > self.upper + limit_tol)
            names = [self.model.names[self._joint_of_v(i)] for i in np.flatnonzero(out)]
            raise AssemblyError(f"assembled configuration leaves the joint limits of {names}: another assembly "
                                "mode was reached or the pose is outside the modelled range", residual=err)
        return sol

    def _continuation(self, q, qa, tol, max_iter, max_actuated_step, max_depth):
        """Follow the straight actuated path from ``q`` to ``qa`` in steps, halving them on failure."""
        qa0 = q[self.actuated_idx].copy()
        delta = qa - qa0
        n = max(2, int(np.ceil(np.abs(delta).max() / max_actuated_step)))
        depth, s, err = 0, 0, np.inf
        while s < n:
            target = qa if s + 1 == n else qa0 + delta * ((s + 1) / n)
            sol, err, ok = self._newton(q, target, tol, max_iter)
            if ok:
                q, s = sol, s + 1
                continue
            depth += 1
            if depth > max_depth:
                raise AssemblyError(f"closed chain does not assemble at qa = {np.round(qa, 6).tolist()}: "
                                    f"closure residual {err:.3e} after continuation (out of reach or singular)",
                                    residual=err)
            qa0 = q[self.actuated_idx].copy()  # refine the remaining path: twice as many steps
            delta = qa - qa0
            n, s = 2 * max(1, n - s), 0
        return q, err

    def _joint_of_v(self, iv: int) -> int:
        for j in range(1, self.model.njoints):
            if self.model.joints[j].idx_v == iv:
                return j
        raise KeyError(iv)

    # ------------------------------------------------------------------ velocities
    def velocity_map(self, q: np.ndarray, J: np.ndarray | None = None) -> np.ndarray:
        """``S`` (nv x na) with ``v = S qa_dot`` for velocities that keep the closures.

        Raises :class:`numpy.linalg.LinAlgError` at a parallel singularity (callers wrap it).
        """
        if J is None:
            J = self.jacobian(q)
        Jp = J[:, self.passive_idx]
        Ja = J[:, self.actuated_idx]
        S = np.zeros((self.model.nv, self.actuated_idx.size))
        S[self.actuated_idx] = np.eye(self.actuated_idx.size)
        if self.passive_idx.size:
            S[self.passive_idx] = -np.linalg.lstsq(Jp, Ja, rcond=None)[0] if Jp.shape[0] != Jp.shape[1] \
                else -np.linalg.solve(Jp, Ja)
        return S

    def project_efforts(self, q: np.ndarray, f: np.ndarray, J: np.ndarray | None = None) -> np.ndarray:
        """``S^T f``: the actuated efforts equivalent (by virtual work) to tree efforts ``f``."""
        if not self.passive_idx.size:
            return f[self.actuated_idx].copy()
        if J is None:
            J = self.jacobian(q)
        Jp = J[:, self.passive_idx]
        y = np.linalg.solve(Jp.T, f[self.passive_idx]) if Jp.shape[0] == Jp.shape[1] \
            else np.linalg.lstsq(Jp.T, f[self.passive_idx], rcond=None)[0]
        return f[self.actuated_idx] - J[:, self.actuated_idx].T @ y

    # ------------------------------------------------------------------ Pinocchio constraint models
    def rigid_constraint_models(self) -> "pin.StdVec_RigidConstraintModel":
        """Legacy :class:`pinocchio.RigidConstraintModel` for every closure (CONTACT_3D for point,
        CONTACT_6D for weld, in the LOCAL frame of each joint placement)."""
        models = pin.StdVec_RigidConstraintModel()
        for c, (fa, fb) in zip(self.closures, self._frames):
            Fa, Fb = self.model.frames[fa], self.model.frames[fb]
            ctype = pin.ContactType.CONTACT_3D if c.kind == "point" else pin.ContactType.CONTACT_6D
            cm = pin.RigidConstraintModel(ctype, self.model, Fa.parentJoint, Fa.placement, Fb.parentJoint,
                                          Fb.placement, pin.LOCAL)
            cm.name = c.name
            models.append(cm)
        return models
