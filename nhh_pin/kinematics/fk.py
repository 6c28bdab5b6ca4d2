"""Forward kinematics of the nHH closed chain: the tree configuration for given actuated values.

Three paths, one closure kernel (:func:`~nhh_pin.kinematics.rrr.legs23_closure`):

* **warm** (the haptic loop's, plain ``math`` on floats): Newton on the two independent closure
  equations in the reduced coordinates ``(beta1, phi_p)`` from the guess's values; every other
  joint follows analytically (:meth:`ForwardKinematics.tree`), closing the Pinocchio loops to
  round-off;
* **generic**: Newton on the passive joints of the Pinocchio closure residual
  (:class:`~nhh_pin.closed_chain.Assembler`), with continuation, when the warm step is refused
  (no convergence, or a step above 0.3 rad that would leave the guess's assembly mode);
* **cold**: every assembly mode of the 3-RRR (:func:`~nhh_pin.kinematics.rrr.rrr_assembly_modes`)
  in the design's working mode and within the joint limits, completed analytically.

No silent choice of assembly mode. A warm step is refused, not followed, when it would change the
mode: when the sign of the closure kernel's 2 x 2 Jacobian determinant changes between the guess
and the solution (:func:`~nhh_pin.kinematics.rrr.reduced_determinant`: the modes are separated by
parallel singularities, where it vanishes) or when the step exceeds ``max_step``. Without a guess
the pose is returned only when exactly one mode fits; with a shaft-orientation measurement (an IMU)
the mode it singles out is returned; otherwise :class:`~nhh_pin.AmbiguousAssembly` carries every
candidate.

Configurations are Pinocchio ``q`` vectors of the nHH tree; ``qa = (theta1, theta2, theta3, T)``
[rad, rad, rad, m].
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..closed_chain import Assembler, ClosedChain
from ..errors import AmbiguousAssembly, AssemblyError, InputError
from .compiled_warm import CompiledWarm, WarmResult, WarmStatus
from .conventions import ACTUATED_JOINTS, TREE_JOINTS, wrap_angle, wrap_scalar
from .geometry import Geometry
from .ik import TreeSolution, home_wrap_centers
from .orientation import ShaftOrientation
from .rrr import leg_ik, reduced_determinant, rrr_assembly_modes, rrr_constants, solve_reduced
from .serial import platform_from_rotation

__all__ = ["ForwardKinematics", "ModeSelection", "WarmResult", "WarmStatus"]

Vector = NDArray[np.float64]

#: A warm step may change the reduced coordinates (leg-1 distal and platform angles) by at most
#: this much [rad] from the guess.
MAX_WARM_STEP = 0.3


@dataclass(frozen=True)
class ModeSelection:
    """The assembly mode an orientation measurement singles out.

    Attributes
    ----------
    q : numpy.ndarray
        The chosen configuration (nq,).
    error : float
        Angle [rad] between the measurement and the chosen mode's shaft.
    separation : float
        Angle [rad] between the measurement and the next-best mode's shaft (``inf`` if none).
    candidates : int
        How many modes the actuated values allow.
    """

    q: Vector
    error: float
    separation: float
    candidates: int


class ForwardKinematics:
    """Forward kinematics of one nHH geometry on its Pinocchio tree.

    Parameters
    ----------
    geometry : Geometry
        The kinematic geometry.
    chain : ClosedChain
        The tree model with the nHH closures; actuated joints in the order of
        :data:`~nhh_pin.kinematics.conventions.ACTUATED_JOINTS`.

    Attributes
    ----------
    q_index : dict of str to int
        Configuration index of every tree joint.
    """

    def __init__(self, geometry: Geometry, chain: ClosedChain) -> None:
        if tuple(chain.actuated_names) != ACTUATED_JOINTS:
            raise AssemblyError(f"the chain's actuated joints must be {ACTUATED_JOINTS}, got {chain.actuated_names}")
        self.geometry = geometry
        self.chain = chain
        model = chain.model
        self.q_index = {n: int(model.joints[model.getJointId(n)].idx_q) for n in TREE_JOINTS}
        self._tree_order = np.array([self.q_index[n] for n in TREE_JOINTS])
        self._home = home_wrap_centers(geometry)
        self._k = rrr_constants(geometry)
        self._assembler = Assembler(chain)
        self._lower_tol = chain.lower - 1e-9
        self._upper_tol = chain.upper + 1e-9
        self._compiled: CompiledWarm | None = None

    # ------------------------------------------------------------------ layout
    def q_from_joints(self, joints: Mapping[str, float]) -> Vector:
        """The configuration vector (nq,) of a mapping joint name -> value [rad or m] (every tree joint).

        Raises
        ------
        InputError
            A tree joint missing from ``joints`` (all missing ones are named).
        """
        missing = [n for n in TREE_JOINTS if n not in joints]
        if missing:
            raise InputError(f"joint values: expected every tree joint, missing {missing}")
        q = np.empty(len(TREE_JOINTS))
        q[self._tree_order] = [float(joints[n]) for n in TREE_JOINTS]
        return q

    def q_from_solution(self, sol: TreeSolution, T: float) -> Vector:
        """The configuration of a scalar :class:`TreeSolution` with translation ``T`` [m]."""
        q = np.empty(len(TREE_JOINTS))
        q[self._tree_order] = [float(sol.joints[n]) if n != "translation" else T for n in TREE_JOINTS]
        return q

    # ------------------------------------------------------------------ reduced coordinates
    def reduced(self, q: Vector) -> tuple[float, float]:
        """``(beta1, phi_p)`` [rad] of a tree configuration: the leg-1 distal and the platform angle."""
        i = self.q_index
        beta1 = q[i["leg1_theta"]] + q[i["leg1_elbow"]]
        phi_p = q[i["leg1_platform"]] + beta1 - self.geometry.platform_angles[0] - math.pi
        return float(beta1), float(phi_p)

    def tree(self, qa: Vector, beta1: float, phi: float) -> Vector:
        """The tree configuration (nq,) for actuated ``qa`` and reduced coordinates ``(beta1, phi_p)``.

        The platform centre follows from leg 1, the shaft from O through it, then the
        universal joints, the self-rotation and the slide; revolute angles are wrapped around
        the home configuration's.
        """
        g, k = self.geometry, self._k
        L1, L2, L3, H = k.L1, k.L2, k.L3, g.H
        a1 = k.alpha[0]
        c1x = k.A[0][0] + L1 * math.cos(qa[0]) + L2 * math.cos(beta1)
        c1y = k.A[0][1] + L1 * math.sin(qa[0]) + L2 * math.sin(beta1)
        px, py = c1x - L3 * math.cos(phi + a1), c1y - L3 * math.sin(phi + a1)
        n = math.sqrt(px * px + py * py + H * H)
        sx, sy, sz = px / n, py / n, H / n
        cp, sp = math.cos(phi), math.sin(phi)
        mx, my = cp * sx + sp * sy, -sp * sx + cp * sy  # Rz(-phi) s
        u2 = math.asin(max(-1.0, min(1.0, mx)))
        u1 = math.atan2(-my, sz)
        c1, s1, c2, s2 = math.cos(u1), math.sin(u1), math.cos(u2), math.sin(u2)
        r00, r01 = cp * c2 - sp * s1 * s2, -sp * c1  # first row of Rz(phi) Rx(u1) Ry(u2)
        q = np.empty(len(TREE_JOINTS))
        i, home = self.q_index, self._home
        for leg in range(3):
            ax, ay = k.A[leg]
            bx, by = ax + L1 * math.cos(qa[leg]), ay + L1 * math.sin(qa[leg])
            ang = phi + k.alpha[leg]
            cx, cy = px + L3 * math.cos(ang), py + L3 * math.sin(ang)
            beta = math.atan2(cy - by, cx - bx)
            name = f"leg{leg + 1}"
            q[i[f"{name}_theta"]] = qa[leg]
            q[i[f"{name}_elbow"]] = wrap_scalar(beta - qa[leg], home[f"{name}_elbow"])
            if leg == 0:
                q[i["leg1_platform"]] = wrap_scalar(phi + a1 + math.pi - beta, home["leg1_platform"])
        q[i["platform_ux"]], q[i["platform_uy"]] = u1, u2
        q[i["cor_x"]] = math.atan2(-sy, sz)
        q[i["cor_y"]] = math.asin(max(-1.0, min(1.0, sx)))
        q[i["self_rotation"]] = math.atan2(-r01, r00)
        q[i["slide"]] = H / sz
        q[i["translation"]] = qa[3]
        return q

    def within_limits(self, q: Vector) -> bool:
        """Whether ``q`` lies within the joint limits (1e-9 tolerance)."""
        return bool((q >= self._lower_tol).all() and (q <= self._upper_tol).all())

    # ------------------------------------------------------------------ paths
    def determinant(self, q: Vector) -> float:
        """The closure kernel's determinant at configuration ``q`` (its sign names the mode's side)."""
        return reduced_determinant(self._k, q[self.chain.actuated_q[:3]], *self.reduced(q))

    def warm_checked(self, qa: Vector, q_guess: Vector, max_step: float = MAX_WARM_STEP) -> WarmResult:
        """The warm path with its verdict: Newton on the reduced closures from ``q_guess``.

        Refused (``q = None``) when Newton does not converge to 1e-14 rad within ``max_step``
        [rad] of the guess, when the kernel determinant changes sign (a mode change), or when
        the result leaves the joint limits.
        """
        beta1, phi = self.reduced(q_guess)
        det0 = reduced_determinant(self._k, qa[:3], beta1, phi)
        sol = solve_reduced(self._k, qa, beta1, phi, max_step=max_step)
        if sol is None:
            return WarmResult(None, "no_convergence", det0)
        det = reduced_determinant(self._k, qa[:3], *sol)
        if det * det0 < 0.0:
            return WarmResult(None, "mode_change", det)
        q = self.tree(qa, *sol)
        if not self.within_limits(q):
            return WarmResult(None, "limits", det)
        return WarmResult(q, "ok", det)

    def compiled_warm(self) -> CompiledWarm:
        """The compiled warm step (:class:`~nhh_pin.kinematics.compiled_warm.CompiledWarm`), built on first use."""
        if self._compiled is None:
            self._compiled = CompiledWarm(self.geometry, self.q_index, self.chain.lower, self.chain.upper)
        return self._compiled

    def warm_fast(self, qa: Vector, q_guess: Vector, max_step: float = MAX_WARM_STEP) -> WarmResult:
        """:meth:`warm_checked` in compiled code (the same operations and verdicts; float64 arrays).

        What :meth:`solve` takes; :meth:`warm_checked` is its oracle in the tests.
        """
        return self.compiled_warm().checked(qa, q_guess, max_step)

    def warm(self, qa: Vector, q_guess: Vector, max_step: float = MAX_WARM_STEP) -> Vector | None:
        """The warm path's configuration, or ``None`` if refused (see :meth:`warm_checked`)."""
        return self.warm_checked(qa, q_guess, max_step).q

    def generic(self, qa: Vector, q_guess: Vector, max_depth: int = 3) -> Vector:
        """The generic path: Newton with continuation on the Pinocchio closures from ``q_guess``.

        Raises
        ------
        AssemblyError
            No assembly within the joint limits.
        """
        return self._assembler.assemble(qa, q_guess, max_depth=max_depth)

    def assembly_modes(self, qa: Vector, starts: tuple[Vector, Vector] | None = None) -> list[Vector]:
        """Every assembled configuration for ``qa`` in the working mode and the joint limits.

        The 3-RRR modes (:func:`~nhh_pin.kinematics.rrr.rrr_assembly_modes`, closed to round-off
        by the kernel's Newton), each completed analytically (:meth:`tree`); kept when the legs are
        in the design's working mode (the analytic leg ik gives back ``qa``) and the joints within
        their limits. ``starts`` are extra Newton starts ``(beta1, phi_p)`` (see
        :meth:`seeds_from_orientation`).
        """
        g = self.geometry
        out: list[Vector] = []
        for P, phi_p, beta1 in rrr_assembly_modes(g, qa[:3], starts=starts):
            legs = leg_ik(g, P, phi_p)
            if not (legs.reachable.all() and np.max(np.abs(wrap_angle(legs.theta - qa[:3]))) < 1e-6):
                continue  # another working mode of the legs
            q = self.tree(qa, beta1, phi_p)
            if self.within_limits(q) and not any(np.max(np.abs(q - o)) < 1e-8 for o in out):
                out.append(q)
        return out

    def select_by_orientation(self, qa: Vector, measured: ShaftOrientation, tolerance: float,
                              separation: float) -> ModeSelection:
        """The assembly mode whose shaft orientation matches the measurement.

        Parameters
        ----------
        qa : numpy.ndarray
            Actuated values (4,).
        measured : ShaftOrientation
            The measurement (parsed with :func:`~nhh_pin.kinematics.orientation.parse_shaft_orientation`).
        tolerance : float
            Largest angle [rad] between the measurement and the chosen mode.
        separation : float
            Smallest angle [rad] between the measurement and any other mode: closer, the
            measurement cannot tell them apart and the choice is refused.

        Raises
        ------
        AssemblyError
            No mode at all, or none within ``tolerance`` of the measurement.
        AmbiguousAssembly
            Another mode within ``separation`` of the measurement (carries every candidate).
        """
        modes = self.assembly_modes(qa, self.seeds_from_orientation(qa, measured))
        if not modes:
            raise AssemblyError(f"no assembly of the closed chain at qa = {np.round(qa, 6).tolist()} in the working "
                                f"mode {self.geometry.elbow_signs} within the joint limits")
        errors = [measured.angle_to(self.shaft_rotation(q)) for q in modes]
        if not all(math.isfinite(e) for e in errors):
            raise AssemblyError(f"the measured shaft orientation gives non-finite angles {errors}: not usable")
        order = np.argsort(errors)
        best = float(errors[order[0]])
        second = float(errors[order[1]]) if len(modes) > 1 else math.inf
        if not best <= tolerance:
            raise AssemblyError(f"the measured shaft orientation is {math.degrees(best):.2f} deg from the nearest of the "
                                f"{len(modes)} assembly mode(s) (tolerance {math.degrees(tolerance):.2f} deg): sensors "
                                "disagree", residual=best)
        if not second >= separation:
            raise AmbiguousAssembly(f"{len(modes)} assembly modes at qa = {np.round(qa, 6).tolist()}: the measurement is "
                                    f"{math.degrees(best):.2f} and {math.degrees(second):.2f} deg from the two nearest, "
                                    f"closer than the {math.degrees(separation):.2f} deg it needs to tell them apart",
                                    modes, errors)
        return ModeSelection(modes[int(order[0])], best, second, len(modes))

    def seeds_from_orientation(self, qa: Vector, measured: ShaftOrientation) -> tuple[Vector, Vector]:
        """Newton starts ``(beta1, phi_p)`` [rad] of the reduced closures near a measured shaft.

        The shaft meets the 3-RRR plane at the platform centre; with a full orientation its roll
        gives the platform angle, with the axis alone twelve platform angles are tried; the leg-1
        distal angle follows from the platform joint C1 and the elbow B1 of ``qa``.
        """
        g, k = self.geometry, self._k
        s = measured.axis
        if s[2] <= 1e-9:
            return np.zeros(0), np.zeros(0)
        P = g.H * s[:2] / s[2]
        if measured.rotation is not None:
            phis = np.atleast_1d(platform_from_rotation(g.H, measured.rotation)[1])
        else:
            phis = np.linspace(-math.pi, math.pi, 12, endpoint=False)
        bx, by = k.A[0][0] + k.L1 * math.cos(qa[0]), k.A[0][1] + k.L1 * math.sin(qa[0])
        ang = phis + k.alpha[0]
        c1x, c1y = P[0] + k.L3 * np.cos(ang), P[1] + k.L3 * np.sin(ang)
        beta1 = np.arctan2(c1y - by, c1x - bx)
        return beta1, np.asarray(phis, dtype=float)

    def shaft_rotation(self, q: Vector) -> Vector:
        """Orientation (3, 3) of the shaft at ``q`` (``Rx(cor_x) Ry(cor_y) Rz(self_rotation)``, Eq. 2)."""
        i = self.q_index
        c1, s1 = math.cos(q[i["cor_x"]]), math.sin(q[i["cor_x"]])
        c2, s2 = math.cos(q[i["cor_y"]]), math.sin(q[i["cor_y"]])
        c3, s3 = math.cos(q[i["self_rotation"]]), math.sin(q[i["self_rotation"]])
        Rx = np.array([[1, 0, 0], [0, c1, -s1], [0, s1, c1]])
        Ry = np.array([[c2, 0, s2], [0, 1, 0], [-s2, 0, c2]])
        Rz = np.array([[c3, -s3, 0], [s3, c3, 0], [0, 0, 1]])
        return Rx @ Ry @ Rz

    def solve(self, qa: Vector, q_guess: Vector | None = None, orientation: ShaftOrientation | None = None,
              tolerance: float = math.radians(3.0), separation: float = math.radians(6.0)) -> Vector:
        """The tree configuration for ``qa``, never on a silently chosen assembly mode.

        * With ``orientation`` (a shaft measurement): :meth:`select_by_orientation`.
        * With ``q_guess``: the warm path (:meth:`warm_checked`, compiled: :meth:`warm_fast`); if Newton does not converge,
          the generic Newton with continuation from the guess; if the warm step would change
          mode, the assembly mode nearest the guess, provided it is unambiguous (the next one is
          at least twice as far in the passive joints).
        * With neither: the only assembly mode.

        Raises
        ------
        AssemblyError
            No assembly in the working mode within the joint limits.
        AmbiguousAssembly
            More than one mode fits and nothing tells them apart (carries every candidate).
        """
        if orientation is not None:
            return self.select_by_orientation(qa, orientation, tolerance, separation).q
        if q_guess is not None:
            res = self.warm_fast(qa, q_guess)
            if res.q is not None:
                return res.q
            if res.status != "mode_change":
                try:
                    return self.generic(qa, q_guess)
                except AssemblyError:
                    pass
        modes = self.assembly_modes(qa)
        if not modes:
            raise AssemblyError(f"no assembly of the closed chain at qa = {np.round(qa, 6).tolist()} in the working "
                                f"mode {self.geometry.elbow_signs} within the joint limits")
        if len(modes) == 1:
            return modes[0]
        if q_guess is not None:
            pas = self.chain.passive_q
            dist = sorted((float(np.linalg.norm(m[pas] - q_guess[pas])), k) for k, m in enumerate(modes))
            if dist[1][0] >= 2.0 * dist[0][0]:
                return modes[dist[0][1]]
        raise AmbiguousAssembly(f"{len(modes)} assembly modes fit qa = {np.round(qa, 6).tolist()} in the working mode "
                                f"{self.geometry.elbow_signs}: give a guess on the wanted mode or a shaft orientation "
                                "measurement (fk(qa, shaft_orientation=...))", modes)
