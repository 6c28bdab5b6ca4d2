"""The nHH device: Pinocchio tree model + loop closures + actuation, with ik / fk / Jacobians.

Configuration vectors: ``q`` is the Pinocchio configuration of the tree (14 joints, see
:data:`nhh_pin.kinematics.TREE_JOINTS`), ``qa = (theta1, theta2, theta3, T)`` the actuated
coordinates [rad, rad, rad, m]. Task poses are ``(psi, theta, phi, T)``: tilt-and-torsion angles
[rad] of the shaft and handle (see :mod:`nhh_pin.kinematics`) and the distance ``T`` [m] from
the pivot O to the handle centre. All placements are in the base frame (origin at O).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .closures import ClosedChain, frame_id
from .design import Design
from .direct_kinematics import rrr_forward
from .dynamics import ClosedChainDynamics
from .errors import AssemblyError, ClosureViolation, JointLimitError, SingularConfigurationError, UnreachablePose
from .kinematics import (
    ACTUATED_JOINTS,
    TREE_JOINTS,
    rotation_from_platform,
    tilt_torsion_from_rotation,
    tree_solution,
    wrap_angle,
)
from .reduced_fk import ReducedFK
from .simulation import SimulationResult, simulate
from .transmission import Transmission
from .urdf import NHH_CLOSURES, generate_urdf
from .validation import as_scalar, as_vector

CLOSURE_TOL = 1e-9  # [m, rad] largest closure residual accepted for a user-supplied q


@dataclass(frozen=True)
class Pose:
    """Task pose of the handle: tilt azimuth ``psi``, tilt ``theta``, torsion ``phi`` [rad],
    translation ``T`` [m], and ``placement`` (:class:`pinocchio.SE3`) of the ``handle`` frame in
    the base frame [m]."""

    psi: float
    theta: float
    phi: float
    T: float
    placement: pin.SE3


class Device:
    """The nHH device model. Build it with :func:`load`.

    Attributes
    ----------
    design: the :class:`~nhh_pin.Design` it was generated from.
    urdf: the URDF text of the tree.
    model, data: Pinocchio model (gravity and motor armature from the design) and a data.
    chain: the :class:`~nhh_pin.closures.ClosedChain` of the loop closures.
    q_home: the assembled configuration at ``psi = theta = phi = 0``, mid-stroke.
    """

    def __init__(self, design: Design | None = None):
        self.design = design or Design.paper()
        self.urdf = generate_urdf(self.design)
        self.model = pin.buildModelFromXML(self.urdf)
        self.model.gravity = pin.Motion(np.array(self.design.gravity), np.zeros(3))
        self._set_armature()
        self.data = self.model.createData()
        self.chain = ClosedChain(self.model, NHH_CLOSURES, ACTUATED_JOINTS)
        self.joint_q_index = {n: self.model.joints[self.model.getJointId(n)].idx_q for n in TREE_JOINTS}
        self._tree_to_q = np.argsort([self.joint_q_index[n] for n in TREE_JOINTS])  # TREE_JOINTS order -> q order
        self.actuated_idx = self.chain.actuated_idx
        self.handle_frame = frame_id(self.model, "handle")
        self.lower = self.model.lowerPositionLimit.copy()
        self.upper = self.model.upperPositionLimit.copy()
        self._lower_a = self.lower[self.actuated_idx] - 1e-9
        self._upper_a = self.upper[self.actuated_idx] + 1e-9
        self.q_home = self.ik(0.0, 0.0, 0.0, 0.5 * sum(self.design.stroke_range))
        self._reduced = ReducedFK(self.design, self.joint_q_index, self.q_home)
        self._lower_tol, self._upper_tol = self.lower - 1e-9, self.upper + 1e-9
        self.transmission = Transmission.from_design(self.design)
        self.dynamics = ClosedChainDynamics(self.chain)
        self._wrench_renderer = None

    def _set_armature(self) -> None:
        d = self.design
        for name in ACTUATED_JOINTS:
            ratio = d.translation_force_per_motor_torque if name == "translation" else d.revolute_capstan_ratio
            self.model.armature[self.model.joints[self.model.getJointId(name)].idx_v] = d.motor_rotor_inertia * ratio**2

    # ------------------------------------------------------------------ checks
    def check_q(self, q, check_closure: bool = True) -> np.ndarray:
        """``q`` as a float vector after checking shape, finiteness and (optionally) the closures."""
        q = as_vector(q, self.model.nq, "q")
        if check_closure:
            err = self.chain.residual_norm(q)
            if err > CLOSURE_TOL:
                raise ClosureViolation(f"q does not satisfy the loop closures: residual {err:.3e} > {CLOSURE_TOL:.0e} "
                                       "(assemble it with fk or ik)", residual=err)
        return q

    def _check_limits(self, values: np.ndarray, idx: np.ndarray, what: str, exc, tol: float = 1e-9):
        lo, hi = self.lower[idx], self.upper[idx]
        if (values >= lo - tol).all() and (values <= hi + tol).all():
            return
        bad = np.flatnonzero(~((values >= lo - tol) & (values <= hi + tol)))
        if bad.size:
            names = [self.model.names[self.chain._joint_of_v(int(idx[k]))] for k in bad]
            detail = ", ".join(f"{n} = {values[k]:.6g} not in [{lo[k]:.6g}, {hi[k]:.6g}]" for n, k in zip(names, bad))
            raise exc(f"{what}: {detail}")

    # ------------------------------------------------------------------ kinematics
    def ik(self, psi: float, theta: float, phi: float, T: float) -> np.ndarray:
        """Tree configuration ``q`` for the task pose (analytic inverse kinematics).

        ``psi, theta, phi`` [rad] tilt-and-torsion angles, ``T`` [m] translation. The result
        satisfies the closures to round-off. Raises :class:`UnreachablePose` (saying which leg
        or joint fails) outside the reachable set and :class:`InputError` for non-finite input.
        """
        psi, theta, phi, T = (as_scalar(v, n) for v, n in ((psi, "psi"), (theta, "theta"), (phi, "phi"), (T, "T")))
        lo, hi = self.design.stroke_range
        if not lo - 1e-12 <= T <= hi + 1e-12:
            raise UnreachablePose(f"T = {T:.6g} m is outside the stroke [{lo:.6g}, {hi:.6g}] m")
        if not 0.0 <= theta < math.pi / 2:
            raise UnreachablePose(f"tilt theta = {math.degrees(theta):.3f} deg: the shaft must point to the 3-RRR "
                                  "plane (0 <= theta < 90 deg)")
        sol = tree_solution(self.design, psi, theta, phi, T)
        if not sol.legs.reachable.all():
            legs = (np.flatnonzero(~sol.legs.reachable) + 1).tolist()
            d = self.design
            raise UnreachablePose(
                f"leg(s) {legs} cannot close at psi={math.degrees(psi):.3f}, theta={math.degrees(theta):.3f}, "
                f"phi={math.degrees(phi):.3f} deg: |C-A| = {np.round(sol.legs.distance * 1000, 3).tolist()} mm, "
                f"reach [{abs(d.L1 - d.L2) * 1000:.1f}, {(d.L1 + d.L2) * 1000:.1f}] mm")
        q = np.array([float(sol.joints[n]) for n in TREE_JOINTS])[self._tree_to_q]
        self._check_limits(q, np.arange(self.model.nq), "pose outside the joint limits", UnreachablePose)
        return q

    def fk(self, qa, q_guess=None) -> np.ndarray:
        """Tree configuration ``q`` for the actuated values ``qa = (theta1, theta2, theta3, T)``.

        With ``q_guess`` (any nearby tree configuration, e.g. the previous cycle's ``q``): Newton
        on the two independent closure equations (legs 2 and 3, :mod:`nhh_pin.reduced_fk`) from
        the guess, the other joints following analytically; if that fails (a step of more than
        0.3 rad, no convergence), Newton on the Pinocchio closure residual (2-norm below 1e-11),
        with continuation in small actuated steps for a large change. Both stay on the guess's
        assembly mode.
        Near a parallel singularity (:meth:`parallel_singularity_index` below ~1e-3) two modes
        are closer than the motion and either may be followed: check that index where it matters.
        Without a guess, or if that fails, every assembly mode in the design's working mode is
        computed (:meth:`assembly_modes`) and the one nearest the guess (default
        :attr:`q_home`) is returned. Raises :class:`JointLimitError` if ``qa`` leaves the
        actuated joint limits and :class:`AssemblyError` (with the residual) if the chain does
        not close within the joint limits.
        """
        qa = as_vector(qa, 4, "qa")
        if not ((qa >= self._lower_a).all() and (qa <= self._upper_a).all()):
            self._check_limits(qa, self.actuated_idx, "actuated values outside the joint limits", JointLimitError)
        if q_guess is not None:
            guess = as_vector(q_guess, self.model.nq, "q_guess")
            sol = self._reduced.solve(qa, *self._reduced.reduced(guess))
            if sol is not None:  # the fast path: Newton on the two independent closures
                q = self._reduced.tree(qa, *sol)
                if (q >= self._lower_tol).all() and (q <= self._upper_tol).all():
                    return q
            try:
                return self.chain.assemble(qa, guess, max_depth=3)
            except AssemblyError:
                pass
        else:
            guess = self.q_home
        modes = self.assembly_modes(qa)
        if not modes:
            raise AssemblyError(f"no assembly of the closed chain at qa = {np.round(qa, 6).tolist()} in the working "
                                f"mode {self.design.elbow_signs} within the joint limits")
        pas = self.chain.passive_idx
        return min(modes, key=lambda q: float(np.linalg.norm(q[pas] - guess[pas])))

    def assembly_modes(self, qa) -> list[np.ndarray]:
        """Every assembled configuration for ``qa`` in the design's working mode and the joint
        limits (the 3-RRR direct kinematics of :func:`~nhh_pin.direct_kinematics.rrr_forward`, each
        solution polished by Newton on the Pinocchio closures)."""
        qa = as_vector(qa, 4, "qa")
        out = []
        for P, phi_p in rrr_forward(self.design, qa[:3]):
            psi, theta, phi = tilt_torsion_from_rotation(rotation_from_platform(self.design, P, phi_p))
            sol = tree_solution(self.design, psi, theta, phi, qa[3])
            if not bool(sol.valid):
                continue
            q = np.array([float(sol.joints[n]) for n in TREE_JOINTS])[self._tree_to_q]
            if np.max(np.abs(wrap_angle(q[self.actuated_idx[:3]] - qa[:3]))) > 1e-6:
                continue  # another working mode of the legs
            try:
                q = self.chain.assemble(qa, q, max_depth=2)
            except AssemblyError:
                continue
            if not any(np.max(np.abs(q - o)) < 1e-8 for o in out):
                out.append(q)
        return out

    def actuated(self, q) -> np.ndarray:
        """Actuated coordinates ``(theta1, theta2, theta3, T)`` [rad, rad, rad, m] of ``q``."""
        return as_vector(q, self.model.nq, "q")[self.actuated_idx].copy()

    def pose(self, q, check_closure: bool = True) -> Pose:
        """Task pose of the handle at the assembled configuration ``q``."""
        q = self.check_q(q, check_closure)
        pin.forwardKinematics(self.model, self.data, q)
        M = pin.updateFramePlacement(self.model, self.data, self.handle_frame)
        psi, theta, phi = tilt_torsion_from_rotation(M.rotation)
        T = float(M.translation @ M.rotation[:, 2])
        return Pose(float(psi), float(theta), float(phi), T, pin.SE3(M))

    def frame_placement(self, q, frame: str, check_closure: bool = True) -> pin.SE3:
        """Placement of ``frame`` in the base frame at ``q`` [m]."""
        fid = frame_id(self.model, frame)
        q = self.check_q(q, check_closure)
        pin.forwardKinematics(self.model, self.data, q)
        return pin.SE3(pin.updateFramePlacement(self.model, self.data, fid))

    def velocity_map(self, q, check_closure: bool = True) -> np.ndarray:
        """``S`` (14 x 4): tree velocity ``v = S qa_dot`` of the closed chain at ``q``."""
        q = self.check_q(q, check_closure)
        return self._velocity_map(q)

    def _velocity_map(self, q: np.ndarray) -> np.ndarray:
        try:
            return self.chain.velocity_map(q)
        except np.linalg.LinAlgError as exc:
            raise SingularConfigurationError("parallel singularity: the passive joints are not determined by "
                                             "the actuated ones at this q") from exc

    def handle_jacobian(self, q, check_closure: bool = True) -> np.ndarray:
        """Jacobian (6 x 4) of the handle twist ``[v; w]`` [m/s, rad/s] in ``LOCAL_WORLD_ALIGNED``
        (origin at the handle centre, base-frame axes) with respect to ``qa_dot``."""
        q = self.check_q(q, check_closure)
        S = self._velocity_map(q)  # leaves the joint Jacobians of q in chain.data
        J = pin.getFrameJacobian(self.model, self.chain.data, self.handle_frame, pin.LOCAL_WORLD_ALIGNED)
        return J @ S

    def closure_residual(self, q) -> float:
        """Largest loop-closure residual at ``q`` [m or rad]."""
        return self.chain.residual_norm(as_vector(q, self.model.nq, "q"))

    def parallel_singularity_index(self, q, check_closure: bool = True) -> float:
        """Inverse condition number (0..1) of the passive block of the closure Jacobian at ``q``.

        0 at a parallel (Type II) singularity, where two assembly modes meet and the actuated
        values no longer determine the passive joints. Below about 1e-3 the modes are so close
        that :meth:`fk` may follow either of them.
        """
        q = self.check_q(q, check_closure)
        sv = np.linalg.svd(self.chain.jacobian(q)[:, self.chain.passive_idx], compute_uv=False)
        return float(sv[-1] / sv[0])

    def mobility(self, q) -> int:
        """Degrees of freedom of the closed chain at ``q``: nv - rank(closure Jacobian)."""
        J = self.chain.jacobian(as_vector(q, self.model.nq, "q"), full=True)
        return int(self.model.nv - np.linalg.matrix_rank(J, tol=1e-9))

    # ------------------------------------------------------------------ dynamics
    def gravity_torques(self, q, check_closure: bool = True) -> np.ndarray:
        """Actuated efforts ``(theta1, theta2, theta3 [N m], T [N])`` that hold the device static
        at ``q`` against ``design.gravity`` (virtual work: ``S^T g(q)``)."""
        q = self.check_q(q, check_closure)
        return self.dynamics.gravity(q)

    def gravity_motor_torques(self, q, check_closure: bool = True) -> np.ndarray:
        """Motor torques [N m] of the gravity compensation at ``q``, through the capstans."""
        return self.gravity_torques(q, check_closure) / self.transmission.ratios

    def apparent_inertia(self, q, check_closure: bool = True) -> np.ndarray:
        """Inertia (4 x 4) felt at the handle in its rendered directions at ``q``.

        Coordinates: handle displacements along the handle frame's ``x`` and ``y`` axes
        (perpendicular to the shaft) and along the shaft [m], and the rotation about the shaft
        [rad]: ``Lambda = Jt^-T (S^T M S) Jt^-1`` in kg (3 x 3 block) and kg m^2 (torsion),
        including the motors' reflected rotor inertia.
        """
        q = self.check_q(q, check_closure)
        J = self.handle_jacobian(q, check_closure=False)
        pin.forwardKinematics(self.model, self.data, q)
        R = pin.updateFramePlacement(self.model, self.data, self.handle_frame).rotation
        Jt = np.vstack([R[:, 0] @ J[:3], R[:, 1] @ J[:3], R[:, 2] @ J[:3], R[:, 2] @ J[3:]])
        Ma = self.dynamics.actuated_inertia(q)
        Jinv = np.linalg.inv(Jt)
        return Jinv.T @ Ma @ Jinv

    @property
    def wrench_renderer(self):
        """The device's persistent :class:`~nhh_pin.wrench.WrenchRenderer` (nominal limits), built on first use."""
        if self._wrench_renderer is None:
            from .wrench import WrenchRenderer

            self._wrench_renderer = WrenchRenderer(self)
        return self._wrench_renderer

    def torques_for_wrench(self, q, F, gravity: bool = True, full_output: bool = False):
        """Motor torques [N m] applying the wrench ``F`` [N, N m] (LWA at the handle, on the hand);
        see :mod:`nhh_pin.wrench`."""
        r = self.wrench_renderer
        return r.solve(q, F, gravity) if full_output else r.torques(q, F, gravity)

    def simulate(self, q0, v0, torque_fn, dt: float = 1e-3, duration: float = 1.0, progress: bool = False
                 ) -> SimulationResult:
        """Simulate the closed chain (see :func:`nhh_pin.simulation.simulate`); ``torque_fn(t, q, v)``
        returns the actuated efforts [N m, N m, N m, N]."""
        return simulate(self.dynamics, q0, v0, torque_fn, dt, duration, progress=progress)

    def random_pose(self, rng: np.random.Generator) -> tuple[float, float, float, float]:
        """A task pose ``(psi, theta, phi, T)`` drawn uniformly over the cone's solid angle, the
        self-rotation range and the stroke."""
        d = self.design
        cos_t = rng.uniform(math.cos(d.cone_half_angle), 1.0)
        psi = rng.uniform(-math.pi, math.pi)
        phi = rng.uniform(-d.self_rotation_max, d.self_rotation_max)
        return (psi, math.acos(cos_t), phi, rng.uniform(*d.stroke_range))


def load(design: Design | None = None) -> Device:
    """The nHH :class:`Device` for ``design`` (default: the paper's optimum)."""
    return Device(design)
