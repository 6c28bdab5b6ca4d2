"""Differential inverse kinematics of the slave under a remote-centre-of-motion constraint: a QP per cycle.

The QP is solved every cycle through ``qpsolvers`` (default backend daqp).

Decision variable: the joint velocity ``v`` [rad/s] over one cycle ``dt`` [s]. At the
configuration ``q`` (world frame = the arm's base, LOCAL_WORLD_ALIGNED Jacobians):

* **tip position task** (cost): ``J_tip v = p_dot* + k_p (p* - p)``;
* **roll task** (cost, weight ``roll_weight`` [m/rad]): ``z^T J_w v = rho_dot* + k_r e_roll`` with
  ``z`` the shaft axis and ``e_roll = z . log3(R* R^T)`` the rotation error about the shaft;
* **RCM constraint** (equality, 2 rows): the shaft's body point closest to the trocar, at
  ``lambda = (c - b) . z`` from the shaft base ``b``, moves so that the perpendicular error
  ``e = c - r`` (trocar minus closest point of the shaft line) decays by ``rcm_gain`` per cycle:
  ``N (J_b - lambda [z]x J_bw) v = (rcm_gain / dt) N e`` with ``N = [x; y]`` the two axes normal to
  the shaft (the distance from the trocar point to the shaft line, linearised each cycle);
* **joint limits** (bounds): ``max(-v_max, g (q_min - q) / dt) <= v <= min(v_max, g (q_max - q) / dt)``
  (``g = limit_gain`` < 1: the next command stays within the limits), ``v_max`` the URDF speed
  limits times ``velocity_fraction``;
* Tikhonov ``damping`` and a weak posture task towards the reference configuration (it picks the
  redundant motion of a 7-DOF arm).

The feed-forward ``p_dot*``, ``rho_dot*`` are the targets' differences between consecutive cycles.
If the solver fails or returns a velocity that violates the constraints, the controller returns
``v = 0`` (**the slave holds its joints**) with ``status = "hold"`` and counts it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import NamedTuple

import daqp
import numpy as np
import pinocchio as pin
import qpsolvers
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from .slave import SlaveRobot

__all__ = ["SOLVERS", "IkStep", "QPProblem", "RcmIkController", "RcmIkSettings", "feasible", "skew"]

Vector = NDArray[np.float64]
#: The ``qpsolvers`` backends the benchmark tries (those installed).
SOLVERS = ("daqp", "proxqp", "osqp", "quadprog", "clarabel", "piqp", "highs")


@dataclass(frozen=True)
class RcmIkSettings:
    """Gains, weights and limits of :class:`RcmIkController` (SI units).

    Parameters
    ----------
    position_gain, roll_gain : float
        Task feedback gains [1/s].
    rcm_gain : float
        Share of the RCM error removed per cycle, in (0, 1].
    roll_weight : float
        [m/rad]: 1 rad of roll error costs as much as ``roll_weight`` m of tip error.
    damping : float
        Tikhonov damping [m^2/rad^2].
    posture_weight : float
        [m/rad], with ``posture_gain`` [1/s]: the weak posture task towards the reference configuration.
    posture_gain : float
        [1/s].
    limit_gain : float
        In (0, 1]: share of the distance to a joint limit allowed per cycle.
    velocity_fraction : float
        In (0, 1]: share of the URDF speed limits allowed.
    solver : str
        A ``qpsolvers`` backend.
    feedforward : bool
        Use the targets' rates.

    Raises
    ------
    InputError
        A value out of its range, or a backend ``qpsolvers`` does not offer.
    """

    position_gain: float = 300.0
    roll_gain: float = 100.0
    rcm_gain: float = 0.5
    roll_weight: float = 0.05
    damping: float = 1e-8
    posture_weight: float = 1e-3
    posture_gain: float = 1.0
    limit_gain: float = 0.5
    velocity_fraction: float = 0.9
    solver: str = "daqp"
    feedforward: bool = True

    def __post_init__(self) -> None:
        for name in ("position_gain", "roll_gain", "roll_weight", "damping", "posture_weight", "posture_gain"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise InputError(f"RcmIkSettings.{name}: expected a finite value >= 0, got {v!r}")
        for name in ("rcm_gain", "limit_gain", "velocity_fraction"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0 < v <= 1):
                raise InputError(f"RcmIkSettings.{name}: expected a value in (0, 1], got {v!r}")
        if self.solver not in qpsolvers.available_solvers:
            raise InputError(f"RcmIkSettings.solver: {self.solver!r} is not available; qpsolvers offers "
                             f"{sorted(qpsolvers.available_solvers)}")


class QPProblem(NamedTuple):
    """One cycle's QP: minimise ``v^T P v / 2 + c^T v`` s.t. ``A v = b``, ``lb <= v <= ub`` (``v`` [rad/s])."""

    P: Vector
    c: Vector
    A: Vector
    b: Vector
    lb: Vector
    ub: Vector


@dataclass(frozen=True)
class IkStep:
    """One cycle of the controller.

    Attributes
    ----------
    v : numpy.ndarray
        Joint velocity [rad/s] over the cycle.
    status : {"ok", "hold"}
        ``"hold"``: the QP failed, ``v = 0``.
    rcm_error, tip_error : float
        RCM error and tip position error [m] at the input configuration.
    solve_time : float
        The QP's own solve [s] (wall clock).
    """

    v: Vector
    status: str
    rcm_error: float
    tip_error: float
    solve_time: float


def skew(z: Vector) -> Vector:
    """The cross-product matrix (3, 3) of ``z`` (3,): ``skew(z) @ x = z x x``."""
    return np.array([[0.0, -z[2], z[1]], [z[2], 0.0, -z[0]], [-z[1], z[0], 0.0]])


class RcmIkController:
    """Persistent RCM differential-IK controller of a :class:`~nhh_pin.teleop.slave.SlaveRobot`.

    Build once, call :meth:`step` every ``dt`` (module docstring).

    Parameters
    ----------
    slave : SlaveRobot
        The arm, instrument and trocar.
    dt : float
        The cycle [s].
    settings : RcmIkSettings, optional
        Gains and limits.

    Attributes
    ----------
    holds : int
        Cycles that ended in a hold (``v = 0``).
    solve_times : list of float
        The QP solve time [s] of every cycle.
    v_max : numpy.ndarray
        The joint speed bounds [rad/s].
    """

    def __init__(self, slave: SlaveRobot, dt: float = 1e-3, settings: RcmIkSettings | None = None) -> None:
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise InputError(f"dt: expected a positive cycle time [s], got {dt!r}")
        self.slave, self.dt = slave, float(dt)
        self.settings = settings or RcmIkSettings()
        self.model, self.data = slave.model, slave.model.createData()
        self.v_max: Vector = self.settings.velocity_fraction * slave.velocity_limit
        self.holds = 0
        self.solve_times: list[float] = []
        self._prev_target: tuple[Vector, Vector] | None = None
        s = self.settings
        nv = self.model.nv
        self._P0 = (s.damping + s.posture_weight**2) * np.eye(nv)  # constant part of the Hessian
        self._posture_k = s.posture_weight**2 * s.posture_gain
        self._length = slave.instrument.shaft_length
        self._skew = np.zeros((3, 3))
        self._tasks, self._ref = np.zeros((4, nv)), np.zeros(4)
        g = s.limit_gain / self.dt
        self._g_lower, self._g_upper, self._v_lo = g * slave.lower, g * slave.upper, -self.v_max
        # daqp's constraint vectors: nv simple bounds, then the 2 RCM rows as equalities (sense 5)
        self._upper, self._lower = np.zeros(nv + 2), np.zeros(nv + 2)
        self._sense = np.zeros(nv + 2, dtype=np.intc)
        self._sense[nv:] = 5

    def reset(self) -> None:
        """Forget the previous target (no feed-forward on the next cycle)."""
        self._prev_target = None

    def remember(self, position: Vector, rotation: Vector) -> None:
        """Take the tip target ``position`` [m], ``rotation`` (3, 3) as the previous one (the feed-forward's reference)."""
        self._prev_target = (np.array(position, dtype=float), np.array(rotation, dtype=float))

    def build(self, q: Vector, position: Vector, rotation: Vector) -> tuple[QPProblem, float, float]:
        """The QP of one cycle at ``q`` [rad] for the tip target ``position`` [m] and ``rotation`` (3, 3) (world).

        Returns the problem and the RCM and tip position errors [m] at ``q``. One Pinocchio pass
        (joint Jacobians) and one frame Jacobian: the tip and the shaft's point at the trocar are
        on the same body as ``instrument_base``, so their Jacobians are ``J_v - d [z]x J_w`` with
        ``d`` their distance along the shaft.
        """
        s, m, d, dt = self.settings, self.model, self.data, self.dt
        slave = self.slave
        pin.computeJointJacobians(m, d, q)
        Mb = pin.updateFramePlacement(m, d, slave.base_frame)
        Jb = pin.getFrameJacobian(m, d, slave.base_frame, pin.LOCAL_WORLD_ALIGNED)
        R = Mb.rotation
        z, b = R[:, 2], Mb.translation
        z0, z1, z2 = z.tolist()
        K = self._skew  # [z]x
        K[0, 1], K[0, 2], K[1, 0], K[1, 2], K[2, 0], K[2, 1] = -z2, z1, z2, -z0, -z1, z0
        Jv, Jw = Jb[:3], Jb[3:]
        S = K @ Jw  # moves a point of the shaft at unit distance along z: J_point = Jv - dist S
        # the weighted task rows: tip position (3), roll about the shaft (1; the tip frame has the base's rotation)
        W, ref = self._tasks, self._ref
        W[:3] = Jv - self._length * S
        W[3] = s.roll_weight * (z @ Jw)
        e_p = position - (b + self._length * z)
        e_r = float(z @ pin.log3(rotation @ R.T))
        if s.feedforward and self._prev_target is not None:
            ref[:3] = (position - self._prev_target[0]) * (1.0 / dt) + s.position_gain * e_p
            ref[3] = s.roll_weight * (float(z @ pin.log3(rotation @ self._prev_target[1].T)) / dt + s.roll_gain * e_r)
        else:
            ref[:3] = s.position_gain * e_p
            ref[3] = s.roll_weight * s.roll_gain * e_r
        WT = W.T
        P = WT @ W + self._P0
        c = self._posture_k * (q - slave.reference) - WT @ ref
        # RCM equality
        r = slave.trocar - b
        lam = float(r @ z)
        e = r - lam * z
        N = R[:, :2].T
        A = N @ (Jv - lam * S)
        bb = (s.rcm_gain / dt) * (N @ e)
        # joint limits
        gq = (s.limit_gain / dt) * q
        lb = np.maximum(self._v_lo, self._g_lower - gq)
        ub = np.minimum(self.v_max, self._g_upper - gq)
        return QPProblem(P, c, A, bb, lb, ub), math.sqrt(float(e @ e)), math.sqrt(float(e_p @ e_p))

    def solve(self, qp: QPProblem) -> Vector | None:
        """The QP's solution [rad/s], or None if the backend fails.

        daqp is called directly (the bounds as simple bounds, the RCM rows as equalities: the same
        call ``qpsolvers`` makes, without its problem checks); any other backend through
        ``qpsolvers.solve_qp``.
        """
        if self.settings.solver == "daqp":
            nv = qp.lb.size
            upper, lower = self._upper, self._lower
            upper[:nv], upper[nv:] = qp.ub, qp.b
            lower[:nv], lower[nv:] = qp.lb, qp.b
            x, _, exitflag, _ = daqp.solve(qp.P, qp.c, qp.A, upper, lower, self._sense)
            return np.asarray(x, dtype=float) if exitflag == 1 else None
        v = qpsolvers.solve_qp(qp.P, qp.c, A=qp.A, b=qp.b, lb=qp.lb, ub=qp.ub, solver=self.settings.solver)
        return None if v is None else np.asarray(v, dtype=float)

    def step(self, q: ArrayLike, position: ArrayLike, rotation: ArrayLike) -> IkStep:
        """Joint velocity [rad/s] for this cycle at ``q`` [rad] towards the tip ``position`` [m] and ``rotation`` (world).

        ``v = 0`` (a hold, counted in :attr:`holds`) if the target is not finite, the QP fails, or
        its solution violates the constraints.
        """
        q = np.asarray(q, dtype=float)
        position = np.asarray(position, dtype=float)
        rotation = np.asarray(rotation, dtype=float)
        if not (np.isfinite(q).all() and np.isfinite(position).all() and np.isfinite(rotation).all()):
            self.holds += 1
            return IkStep(np.zeros(self.model.nv), "hold", float("nan"), float("nan"), 0.0)
        qp, rcm, tip = self.build(q, position, rotation)
        self._prev_target = (position.copy(), rotation.copy())
        t0 = time.perf_counter()
        try:
            v = self.solve(qp)
        except Exception:  # noqa: BLE001 - any solver failure must end in a safe hold
            v = None
        dt_solve = time.perf_counter() - t0
        self.solve_times.append(dt_solve)
        if v is None or not feasible(v, qp):
            self.holds += 1
            return IkStep(np.zeros(self.model.nv), "hold", rcm, tip, dt_solve)
        v = np.minimum(np.maximum(v, qp.lb), qp.ub)  # solver round-off only: the limits hold exactly
        return IkStep(v, "ok", rcm, tip, dt_solve)


def feasible(v: Vector, qp: QPProblem, tol: float = 1e-5) -> bool:
    """Whether ``v`` is finite and meets the equality (relative ``tol``) and the bounds (``tol`` [rad/s]) of ``qp``."""
    r = qp.A @ v - qp.b
    scale = 1.0 + float(np.abs(qp.b).max(initial=0.0))
    bounds = min(float((v - qp.lb).min()), float((qp.ub - v).min()))
    return bool(float(np.abs(r).max()) <= tol * scale and bounds >= -tol)  # NaN compares False: refused
