"""Master-to-slave mapping: the nHH pose about its pivot O drives the instrument about the trocar.

Master (nHH base frame, origin O): shaft axis ``s`` (unit, from O to the handle), handle distance
``T`` [m] and handle rotation ``R_m`` (its ``z`` is ``s``). Slave (its world frame): instrument axis
``d`` (unit, from the trocar into the patient), insertion depth ``l`` [m] of the tip beyond the
trocar, tip rotation ``R_s`` (its ``z`` is ``d``). At :meth:`TeleopMapping.engage` (the start, and
every clutch release) both are indexed: ``s0, T0, R_m0`` and ``d0, l0, R_s0``. The alignment ``A``
(master axes -> slave axes, default the identity) is corrected at each engagement by the smallest
rotation taking ``A s0`` to ``-d0``, so that the instrument starts as the extension of the handle
through the trocar.

* **Swing** of the shaft from ``s0`` to ``s``: angle ``theta_m`` about ``u = s0 x s / |s0 x s|``. The
  instrument swings from ``d0`` by ``theta_m / k`` about ``sigma A u``: ``sigma = +1`` is the
  laparoscopic mapping (**fulcrum effect**: a rigid instrument through the trocar, the tip moves
  opposite the hand), ``sigma = -1`` the "natural" one (the tip moves with the hand). ``k`` is the
  motion scaling (1 to 5: the slave moves 1/k of the master's angle); the azimuth of the swing is
  kept 1:1, so at ``k = 1`` with the fulcrum the instrument is exactly the rigid extension.
* **Insertion**: ``l = l0 - (T - T0) / k`` (pushing the handle towards O inserts the tool), clamped
  to ``[min_depth, max_depth]``.
* **Roll**: the master's self-rotation about ``s`` (the twist left after the swing) turns the
  instrument by the same angle about its outward axis ``-d`` (times ``roll_gain``, default 1).

The **force map** is the transpose of the velocity map of the tip target (virtual work), times the
force scaling ``k_f``: a tip force ``F`` (on the instrument, slave world) gives on the hand the
handle force ``f = (m x s) / T - k_f (F . d) / k s`` where ``m`` is the moment about O that does on
the master's shaft rotation the work ``F`` does on the tip; the torque about the shaft is 0 (a
point contact exerts no roll moment). ``F_master . twist_master = k_f F . p_dot_tip`` (tested by
finite differences).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from .slave import minimal_rotation

__all__ = ["MAPPINGS", "SlaveTarget", "TeleopMapping"]

Vector = NDArray[np.float64]
#: The mapping kinds: laparoscopic (fulcrum effect) or natural.
MAPPINGS = ("fulcrum", "natural")
_X_AXIS = np.array([1.0, 0.0, 0.0])
_X_AXIS.flags.writeable = False


class SlaveTarget(NamedTuple):
    """The instrument pose the mapping asks for (slave world frame).

    Attributes
    ----------
    position : numpy.ndarray
        The tip (3,) [m].
    rotation : numpy.ndarray
        The tip frame (3, 3).
    direction : numpy.ndarray
        Its ``z`` (3,): the instrument axis, into the patient.
    depth : float
        Depth [m] of the tip beyond the trocar.
    swing_angle : float
        The master's swing [rad] from its engaged shaft axis (what the target was mapped from).
    swing_axis : numpy.ndarray
        Its unit axis (3,) (nHH base frame).
    """

    position: Vector
    rotation: Vector
    direction: Vector
    depth: float
    swing_angle: float = 0.0
    swing_axis: Vector = _X_AXIS


def _cross(a: Vector, b: Vector) -> Vector:
    """Cross product of two 3-vectors (numpy's ``cross`` costs ~10 us a call; this ~1 us)."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def _swing(s0: Vector, s: Vector) -> tuple[float, Vector]:
    """Angle [rad] and unit axis of the smallest rotation from ``s0`` to ``s`` (an axis normal to ``s0`` if equal)."""
    a0, a1, a2 = s0.tolist()
    b0, b1, b2 = s.tolist()
    x, y, z = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    n = math.sqrt(x * x + y * y + z * z)
    angle = math.atan2(n, a0 * b0 + a1 * b1 + a2 * b2)
    if n >= 1e-12:
        return angle, np.array([x / n, y / n, z / n])
    perp = np.cross(s0, [1.0, 0.0, 0.0])
    if np.linalg.norm(perp) < 1e-6:
        perp = np.cross(s0, [0.0, 1.0, 0.0])
    return angle, perp / np.linalg.norm(perp)


class TeleopMapping:
    """Laparoscopic master-to-slave mapping with motion scaling and re-indexing (see the module).

    Parameters
    ----------
    trocar : array_like
        The trocar point (3,) [m], slave world.
    kind : {"fulcrum", "natural"}
        The mapping.
    scale : float
        Motion scaling ``k`` (1:k; the issue's range is 1:1 to 1:5; any value > 0 is accepted).
    force_scale : float
        ``k_f`` > 0, multiplies the power-consistent force map.
    alignment : array_like, optional
        Rotation (3, 3) from the master's base axes to the slave world's axes (default identity).
    roll_gain : float
        Instrument roll per master self-rotation [rad/rad].
    min_depth, max_depth : float
        Insertion limits [m] of the tip beyond the trocar.

    Raises
    ------
    InputError
        An unknown ``kind``, a scale that is not positive and finite, a bad alignment or depth limits.
    """

    def __init__(self, trocar: ArrayLike, kind: str = "fulcrum", scale: float = 2.0, force_scale: float = 1.0,
                 alignment: ArrayLike | None = None, roll_gain: float = 1.0, min_depth: float = 0.02,
                 max_depth: float = 0.25) -> None:
        if kind not in MAPPINGS:
            raise InputError(f"mapping: expected one of {MAPPINGS}, got {kind!r}")
        for name, v in (("scale", scale), ("force_scale", force_scale)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"{name}: expected a positive finite ratio (e.g. 2 for 1:2), got {v!r}")
        if not (isinstance(roll_gain, (int, float)) and math.isfinite(roll_gain)):
            raise InputError(f"roll_gain: expected a finite value, got {roll_gain!r}")
        if not (0 < min_depth < max_depth):
            raise InputError(f"depth limits: expected 0 < min_depth < max_depth [m], got {min_depth}, {max_depth}")
        A = np.eye(3) if alignment is None else np.asarray(alignment, dtype=float)
        if A.shape != (3, 3) or not np.allclose(A @ A.T, np.eye(3), atol=1e-9) or np.linalg.det(A) < 0:
            raise InputError("alignment: expected a rotation matrix (3, 3)")
        self.trocar = np.asarray(trocar, dtype=float).reshape(3)
        self.kind, self.scale, self.force_scale = kind, float(scale), float(force_scale)
        self.sigma = 1.0 if kind == "fulcrum" else -1.0
        self.alignment, self.roll_gain = A, float(roll_gain)
        self.min_depth, self.max_depth = float(min_depth), float(max_depth)
        self.engaged = False
        # the indexed poses (set by engage)
        self.Rm0: Vector = np.eye(3)
        self._Rm0T: Vector = np.eye(3)
        self.s0: Vector = np.array([0.0, 0.0, 1.0])
        self.T0 = 0.0
        self.Rs0: Vector = np.eye(3)
        self.d0: Vector = np.array([0.0, 0.0, 1.0])
        self.l0 = 0.0
        self.A: Vector = A

    # ------------------------------------------------------------------ indexing
    def engage(self, master_rotation: ArrayLike, master_T: float, slave_rotation: ArrayLike, slave_depth: float) -> None:
        """Index the mapping at the current poses.

        The master pose (handle rotation (3, 3) in the nHH base frame, distance ``master_T`` [m]
        from O) corresponds to the slave tip rotation (3, 3) (world; its ``z`` = the instrument
        axis) and depth ``slave_depth`` [m] beyond the trocar.
        """
        Rm = np.asarray(master_rotation, dtype=float)
        Rs = np.asarray(slave_rotation, dtype=float)
        self.Rm0, self.s0, self.T0 = Rm.copy(), Rm[:, 2].copy(), float(master_T)
        self._Rm0T = self.Rm0.T.copy()
        self.Rs0, self.d0, self.l0 = Rs.copy(), Rs[:, 2].copy(), float(slave_depth)
        self.A = minimal_rotation(self.alignment @ self.s0, -self.d0) @ self.alignment
        self.engaged = True

    def _check(self) -> None:
        if not self.engaged:
            raise InputError("TeleopMapping: call engage(...) before mapping a pose")

    # ------------------------------------------------------------------ motion
    def target(self, master_rotation: ArrayLike, master_T: float) -> SlaveTarget:
        """The slave target for the master handle rotation (3, 3) (nHH base) and distance ``master_T`` [m] from O.

        Raises
        ------
        InputError
            Not engaged yet.
        """
        self._check()
        Rm = np.asarray(master_rotation, dtype=float)
        s = Rm[:, 2]
        theta, u = _swing(self.s0, s)
        swing_m = pin.exp3(theta * u)
        # the rotation about s0 left after the swing, and its angle (axis-angle of a rotation about s0)
        W = swing_m.T @ Rm @ self._Rm0T
        s0 = self.s0
        sin_w = 0.5 * (s0[0] * (W[2, 1] - W[1, 2]) + s0[1] * (W[0, 2] - W[2, 0]) + s0[2] * (W[1, 0] - W[0, 1]))
        tw = math.atan2(sin_w, 0.5 * (W[0, 0] + W[1, 1] + W[2, 2] - 1.0))
        swing_s = pin.exp3(self.sigma * theta / self.scale * (self.A @ u))
        d = swing_s @ self.d0
        # roll by roll_gain * tw about -d (the outward axis), i.e. -roll_gain * tw about the tip's z
        c, sn = math.cos(self.roll_gain * tw), math.sin(self.roll_gain * tw)
        R = swing_s @ self.Rs0 @ np.array([[c, sn, 0.0], [-sn, c, 0.0], [0.0, 0.0, 1.0]])
        depth = self.l0 - (float(master_T) - self.T0) / self.scale
        depth = min(max(depth, self.min_depth), self.max_depth)
        return SlaveTarget(position=self.trocar + depth * d, rotation=R, direction=d, depth=depth, swing_angle=theta,
                           swing_axis=u)

    # ------------------------------------------------------------------ force
    def master_wrench(self, tip_force: ArrayLike, master_rotation: ArrayLike, master_T: float,
                      target: SlaveTarget | None = None) -> Vector:
        """Wrench (6,) [N, N m] the master applies on the hand for the tip force ``tip_force``.

        ``tip_force`` (3,) [N] is exerted on the instrument (slave world); the wrench is
        LOCAL_WORLD_ALIGNED at the handle (nHH base axes, as :class:`nhh_pin.HapticLoop` renders
        it), through the transpose of the tip's velocity map, times ``force_scale``. ``target``:
        :meth:`target` at the same master pose, if already computed.
        """
        self._check()
        F = np.asarray(tip_force, dtype=float).reshape(3)
        if not F.any():
            return np.zeros(6)
        s = np.asarray(master_rotation, dtype=float)[:, 2]
        T = float(master_T)
        tgt = target if target is not None else self.target(master_rotation, T)
        d, depth = tgt.direction, tgt.depth
        theta, u = tgt.swing_angle, tgt.swing_axis
        M = depth * _cross(d, F)  # moment of the tip force about the trocar
        u_s = self.sigma * (self.A @ u)
        # swing rate theta_dot = w . u moves d about u_s at theta_dot / k; azimuth rate about s0,
        # beta_dot = w . (s x u) / sin(theta), turns d about A s0 = -d0 at beta_dot
        ratio = 1.0 / self.scale if theta < 1e-6 else math.sin(theta / self.scale) / math.sin(theta)
        # d0 . (d x F) / sin(theta) without the 0/0: d = cos(a) d0 + sin(a) (u_s x d0), a = theta / k
        az = -depth * ratio * float(self.d0 @ _cross(_cross(u_s, self.d0), F))
        m = (float(u_s @ M) / self.scale) * u + az * _cross(s, u)
        depth_free = self.min_depth < depth < self.max_depth
        f_axial = -(float(F @ d) / self.scale) if depth_free else 0.0
        out = np.zeros(6)
        out[:3] = self.force_scale * (_cross(m, s) / T + f_axial * s)
        return out
