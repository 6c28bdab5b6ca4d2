"""Differential inverse kinematics of the slave under a remote-centre-of-motion constraint, solved
as a QP every cycle through ``qpsolvers``.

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

import numpy as np
import pinocchio as pin
import qpsolvers

from .. import InputError
from .slave import SlaveRobot, rcm_vector

SOLVERS = ("daqp", "proxqp", "osqp", "quadprog", "clarabel", "piqp", "highs")


@dataclass(frozen=True)
class RcmIkSettings:
    """Gains [1/s], weights and limits of :class:`RcmIkController` (SI units).

    ``position_gain``, ``roll_gain``: task feedback gains [1/s]; ``rcm_gain``: share of the RCM
    error removed per cycle (0..1]; ``roll_weight`` [m/rad]: 1 rad of roll error costs as much as
    ``roll_weight`` m of tip error; ``damping`` [m^2/rad^2]; ``posture_weight`` [m/rad] and
    ``posture_gain`` [1/s]; ``limit_gain`` (0..1); ``velocity_fraction`` of the URDF speed limits;
    ``solver``: a ``qpsolvers`` backend; ``feedforward``: use the targets' rates.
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

    def __post_init__(self):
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


@dataclass(frozen=True)
class IkStep:
    """One cycle of the controller: joint velocity ``v`` [rad/s], ``status`` (``"ok"`` or ``"hold"``),
    the RCM error [m] and tip position error [m] at the input ``q``, the QP's own ``solve_time`` [s]."""

    v: np.ndarray
    status: str
    rcm_error: float
    tip_error: float
    solve_time: float


def _skew(z: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -z[2], z[1]], [z[2], 0.0, -z[0]], [-z[1], z[0], 0.0]])


class RcmIkController:
    """Persistent RCM differential-IK controller of a :class:`~nhh_pin.teleop.slave.SlaveRobot`
    (build once, call :meth:`step` every ``dt`` [s])."""

    def __init__(self, slave: SlaveRobot, dt: float = 1e-3, settings: RcmIkSettings | None = None):
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise InputError(f"dt: expected a positive cycle time [s], got {dt!r}")
        self.slave, self.dt = slave, float(dt)
        self.settings = settings or RcmIkSettings()
        self.model, self.data = slave.model, slave.model.createData()
        self.v_max = self.settings.velocity_fraction * slave.velocity_limit
        self.holds = 0
        self.solve_times: list[float] = []
        self._prev_target: tuple[np.ndarray, np.ndarray] | None = None
        s = self.settings
        self._P0 = (s.damping + s.posture_weight**2) * np.eye(self.model.nv)  # constant part of the Hessian

    def reset(self) -> None:
        """Forget the previous target (no feed-forward on the next cycle)."""
        self._prev_target = None

    def build(self, q: np.ndarray, position: np.ndarray, rotation: np.ndarray):
        """The QP ``(P, c, A, b, lb, ub)`` of one cycle at ``q`` for the tip target ``position`` [m]
        and ``rotation`` (3, 3) (world), plus the RCM and tip errors [m]."""
        s, m, d, dt = self.settings, self.model, self.data, self.dt
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        Mb = d.oMf[self.slave.base_frame]
        Mt = d.oMf[self.slave.tip_frame]
        Jb = pin.getFrameJacobian(m, d, self.slave.base_frame, pin.LOCAL_WORLD_ALIGNED)
        Jt = pin.getFrameJacobian(m, d, self.slave.tip_frame, pin.LOCAL_WORLD_ALIGNED)
        R = Mb.rotation
        z, b, p = R[:, 2], Mb.translation, Mt.translation
        # tasks
        ff_p = np.zeros(3)
        ff_r = 0.0
        if s.feedforward and self._prev_target is not None:
            ff_p = (position - self._prev_target[0]) / dt
            ff_r = float(z @ pin.log3(rotation @ self._prev_target[1].T)) / dt
        e_p = position - p
        e_r = float(z @ pin.log3(rotation @ Mt.rotation.T))
        ref_p = ff_p + s.position_gain * e_p
        ref_r = ff_r + s.roll_gain * e_r
        Jr = z @ Jt[3:]
        wr2 = s.roll_weight**2
        wp2 = s.posture_weight**2
        Jp = Jt[:3]
        P = Jp.T @ Jp + wr2 * (Jr[:, None] * Jr[None, :]) + self._P0
        c = -(Jp.T @ ref_p + wr2 * ref_r * Jr + wp2 * s.posture_gain * (self.slave.reference - q))
        # RCM equality
        e = rcm_vector(self.slave.trocar, b, z)
        lam = float((self.slave.trocar - b) @ z)
        J_pt = Jb[:3] - lam * _skew(z) @ Jb[3:]
        N = R[:, :2].T
        A = N @ J_pt
        bb = (s.rcm_gain / dt) * (N @ e)
        # joint limits
        g = s.limit_gain / dt
        lb = np.maximum(-self.v_max, g * (self.slave.lower - q))
        ub = np.minimum(self.v_max, g * (self.slave.upper - q))
        return (P, c, A, bb, lb, ub), math.sqrt(float(e @ e)), math.sqrt(float(e_p @ e_p))

    def step(self, q, position, rotation) -> IkStep:
        """Joint velocity [rad/s] for this cycle at ``q`` towards the tip ``position`` [m] and
        ``rotation`` (world); ``v = 0`` (hold) if the QP fails."""
        q = np.asarray(q, dtype=float)
        position = np.asarray(position, dtype=float)
        rotation = np.asarray(rotation, dtype=float)
        if not (np.isfinite(q).all() and np.isfinite(position).all() and np.isfinite(rotation).all()):
            self.holds += 1
            return IkStep(np.zeros(self.model.nv), "hold", float("nan"), float("nan"), 0.0)
        (P, c, A, b, lb, ub), rcm, tip = self.build(q, position, rotation)
        self._prev_target = (position.copy(), rotation.copy())
        t0 = time.perf_counter()
        try:
            v = qpsolvers.solve_qp(P, c, A=A, b=b, lb=lb, ub=ub, solver=self.settings.solver)
        except Exception:  # noqa: BLE001 - any solver failure must end in a safe hold
            v = None
        dt_solve = time.perf_counter() - t0
        self.solve_times.append(dt_solve)
        if v is None or not np.isfinite(v).all() or not self._feasible(v, A, b, lb, ub):
            self.holds += 1
            return IkStep(np.zeros(self.model.nv), "hold", rcm, tip, dt_solve)
        v = np.minimum(np.maximum(v, lb), ub)  # solver round-off only: the limits hold exactly
        return IkStep(v, "ok", rcm, tip, dt_solve)

    @staticmethod
    def _feasible(v, A, b, lb, ub, tol: float = 1e-5) -> bool:
        scale = 1.0 + float(np.abs(b).max(initial=0.0))
        return bool(np.abs(A @ v - b).max() <= tol * scale and (v >= lb - tol).all() and (v <= ub + tol).all())
