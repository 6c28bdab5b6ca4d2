"""The same RCM differential IK written with ``pin-pink`` (the evaluation of the issue, and a second formulation).

The tests compare the hand-written QP with it. Pink's design fits the problem: the tip position
and the roll are one :class:`pink.tasks.FrameTask` on ``instrument_tip`` (position cost 1 [1/m],
orientation cost ``(0, 0, roll_weight)`` [1/rad] in the tip frame: only the rotation about the
shaft is penalised), the RCM is a custom task passed to ``solve_ik(..., constraints=[...])``
(pink 4.x, tested with 4.4, turns tasks into hard equality constraints), the joint limits are
pink's ``ConfigurationLimit`` and ``VelocityLimit``. Differences from
:class:`~nhh_pin.teleop.rcm_ik.RcmIkController`: pink's frame error is the SE(3) logarithm in the
tip frame (position and rotation coupled, equal to first order), its tasks have no feed-forward
term (a moving target is tracked with one cycle of lag), and every cycle rebuilds the problem
through Python objects (see the benchmark in ``docs/teleoperation.md``). World frame = the arm's
base, lengths in m, angles in rad.
"""

from __future__ import annotations

import time
from types import ModuleType
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ..errors import NhhError
from .rcm_ik import IkStep, RcmIkSettings, skew
from .slave import SlaveRobot, rcm_vector

__all__ = ["PinkRcmController", "make_rcm_task"]

Vector = NDArray[np.float64]


def _pink() -> ModuleType:
    try:
        import pink  # pin-pink: the optional teleop extra
    except ImportError as exc:  # pragma: no cover - optional extra
        raise NhhError("pin-pink is not installed (pip install 'nhh_pin[teleop]')") from exc
    return pink


def rcm_terms(slave: SlaveRobot, configuration: Any) -> tuple[Vector, Vector, Vector, Vector]:
    """``(R, b, z, e)`` of the shaft in a pink ``Configuration``.

    The rotation (3, 3) of ``instrument_base``, its origin ``b`` [m], the shaft axis ``z`` and the
    RCM vector ``e`` (3,) [m] (world frame).
    """
    Mb = configuration.get_transform_frame_to_world("instrument_base")
    R, b = Mb.rotation, Mb.translation
    z = R[:, 2]
    return R, b, z, rcm_vector(slave.trocar, b, z)


def make_rcm_task(slave: SlaveRobot, gain: float) -> Any:
    """A pink task for the RCM of ``slave``.

    Its error (2,) is the shaft line's offset from the trocar along the two axes normal to the
    shaft [m]; its Jacobian is that of the shaft's body point at the trocar.
    """
    from pink.tasks import Task  # pin-pink: the optional teleop extra

    class RcmTask(Task):
        def __init__(self) -> None:
            super().__init__(cost=1.0, gain=gain)

        def compute_error(self, configuration: Any) -> Vector:
            R, _, _, e = rcm_terms(slave, configuration)
            return -(R[:, :2].T @ e)

        def compute_jacobian(self, configuration: Any) -> Vector:
            R, b, z, _ = rcm_terms(slave, configuration)
            m, d = configuration.model, configuration.data
            Jb = pin.getFrameJacobian(m, d, slave.base_frame, pin.LOCAL_WORLD_ALIGNED)
            lam = float((slave.trocar - b) @ z)
            return R[:, :2].T @ (Jb[:3] - lam * skew(z) @ Jb[3:])

        def __repr__(self) -> str:
            return f"RcmTask(trocar={slave.trocar.tolist()})"

    return RcmTask()


class PinkRcmController:
    """RCM differential IK through ``pink.solve_ik``, same interface as :class:`~nhh_pin.teleop.rcm_ik.RcmIkController`.

    The gains become pink task gains ``k dt``.

    Parameters
    ----------
    slave : SlaveRobot
        The arm, instrument and trocar.
    dt : float
        The cycle [s].
    settings : RcmIkSettings, optional
        Gains and limits.

    Raises
    ------
    NhhError
        pin-pink is not installed.
    """

    def __init__(self, slave: SlaveRobot, dt: float = 1e-3, settings: RcmIkSettings | None = None) -> None:
        pink = self._pink = _pink()
        from pink.limits import ConfigurationLimit, VelocityLimit  # pin-pink: the optional teleop extra
        from pink.tasks import FrameTask, PostureTask

        self.slave, self.dt = slave, float(dt)
        self.settings = s = settings or RcmIkSettings()
        self.model = slave.model.copy()
        self.model.velocityLimit = s.velocity_fraction * slave.velocity_limit
        self.data = self.model.createData()
        self.tip_task = FrameTask("instrument_tip", position_cost=1.0, orientation_cost=[0.0, 0.0, s.roll_weight],
                                  gain=min(1.0, s.position_gain * dt))
        self.posture = PostureTask(cost=s.posture_weight, gain=s.posture_gain * dt)
        self.posture.set_target(slave.reference)
        self.rcm = make_rcm_task(slave, s.rcm_gain)
        self.limits = [ConfigurationLimit(self.model, config_limit_gain=s.limit_gain), VelocityLimit(self.model)]
        self.holds = 0
        self.solve_times: list[float] = []
        self._configuration = pink.Configuration

    def reset(self) -> None:
        """Nothing to forget (pink tasks have no feed-forward)."""

    def step(self, q: ArrayLike, position: ArrayLike, rotation: ArrayLike) -> IkStep:
        """Joint velocity [rad/s] at ``q`` [rad] towards the tip ``position`` [m] and ``rotation`` (3, 3) (world)."""
        q = np.asarray(q, dtype=float)
        p = np.asarray(position, dtype=float)
        conf = self._configuration(self.model, self.data, q, copy_data=False)
        self.tip_task.set_target(pin.SE3(np.asarray(rotation, float), p))
        tip = float(np.linalg.norm(conf.get_transform_frame_to_world("instrument_tip").translation - p))
        rcm = float(np.linalg.norm(rcm_terms(self.slave, conf)[3]))
        t0 = time.perf_counter()
        try:
            v = self._pink.solve_ik(conf, [self.tip_task, self.posture], self.dt, solver=self.settings.solver,
                                    damping=self.settings.damping * self.dt**2, limits=self.limits,
                                    constraints=[self.rcm], safety_break=False)
        except Exception:  # noqa: BLE001 - any failure ends in a safe hold
            v = None
        dt_solve = time.perf_counter() - t0
        self.solve_times.append(dt_solve)
        if v is None or not np.isfinite(v).all():
            self.holds += 1
            return IkStep(np.zeros(self.model.nv), "hold", rcm, tip, dt_solve)
        return IkStep(np.asarray(v, dtype=float), "ok", rcm, tip, dt_solve)
