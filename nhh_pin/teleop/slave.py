"""The slave surgical robot: an ``example-robot-data`` arm carrying a straight laparoscopic instrument through a trocar.

Frames (all placements in the slave's world frame, the arm's base, metres):

* ``instrument_base``: the instrument's mounting point, at the arm's flange, its ``z`` axis along
  the shaft towards the tip;
* ``instrument_tip``: the end of the shaft, ``shaft_length`` from ``instrument_base`` along ``z``,
  same orientation. Its ``z`` axis is the instrument's axis, pointing into the patient; the roll of
  the instrument is the rotation of this frame about its own ``z``.

Assumptions: the instrument is rigid, coaxial with the flange's ``z`` axis (for the Panda, it
replaces the hand: the finger joints are locked and the hand's geometry is not shown), massless
for the controller (the arm is position-controlled, see :mod:`nhh_pin.teleop.servo`); its
diameter only matters for the viewer. The trocar is a point: the remote centre of motion through
which the shaft line must pass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError, NhhError
from ..resources import example_robot_file

__all__ = ["ARMS", "ArmSpec", "Instrument", "SlaveRobot", "TrocarUnreachable", "UnknownRobotError",
           "minimal_rotation", "rcm_vector"]

Vector = NDArray[np.float64]


class UnknownRobotError(InputError):
    """The requested slave robot is not one of :data:`ARMS`."""


class TrocarUnreachable(NhhError):
    """The arm cannot insert the instrument through the requested trocar point."""


@dataclass(frozen=True)
class Instrument:
    """A straight laparoscopic instrument.

    Parameters
    ----------
    shaft_length : float
        From the flange to the tip [m].
    diameter : float
        Shaft diameter [m] (the viewer only).
    """

    shaft_length: float = 0.35
    diameter: float = 0.005

    def __post_init__(self) -> None:
        for name in ("shaft_length", "diameter"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"Instrument.{name}: expected a positive length [m], got {v!r}")


@dataclass(frozen=True)
class ArmSpec:
    """How to load one ``example-robot-data`` arm.

    Parameters
    ----------
    urdf : str
        The URDF, relative to the package's ``robots`` folder.
    flange : str
        The frame the instrument is mounted on.
    reference : tuple of float
        A reference configuration [rad] with the flange pointing down over the default trocar
        (the Newton start of the insertion and the posture task's target).
    trocar : tuple of float
        The default trocar position (3,) [m] in the arm's base frame.
    locked : tuple of str
        Joints locked at 0 (grippers).
    hidden_links : tuple of str
        Links whose visual geometry is removed (the hand the instrument replaces).
    """

    urdf: str
    flange: str
    reference: tuple[float, ...]
    trocar: tuple[float, float, float]
    locked: tuple[str, ...] = ()
    hidden_links: tuple[str, ...] = ()


#: The arms of ``example-robot-data`` the slave can be (same code for each).
ARMS = {
    "panda": ArmSpec("panda_description/urdf/panda.urdf", "panda_link8",
                     reference=(0.0, 0.1, 0.0, -2.2, 0.0, 2.3, 0.785), trocar=(0.5, 0.0, 0.15),
                     locked=("panda_finger_joint1", "panda_finger_joint2"),
                     hidden_links=("panda_hand", "panda_leftfinger", "panda_rightfinger")),
    "ur5": ArmSpec("ur_description/urdf/ur5_robot.urdf", "tool0",
                   reference=(0.0, -1.9, 1.9, -1.57, -1.57, 0.0), trocar=(0.45, 0.1, 0.0)),
    "ur10": ArmSpec("ur_description/urdf/ur10_robot.urdf", "tool0",
                    reference=(0.0, -1.9, 1.9, -1.57, -1.57, 0.0), trocar=(0.6, 0.15, 0.0)),
}


def _robots_share() -> str:
    """The ``share`` folder holding ``example-robot-data/robots`` (the URDFs' ``package://`` root)."""
    panda = example_robot_file(ARMS["panda"].urdf)
    return str(panda.parents[4])


def _cylinder(radius: float, length: float) -> object:
    """A collision cylinder (coal, or hppfcl for older Pinocchio wheels)."""
    try:
        import coal as fcl
    except ImportError:  # pragma: no cover - older Pinocchio wheels
        import hppfcl as fcl
    return fcl.Cylinder(radius, length)


class SlaveRobot:
    """An arm of ``example-robot-data`` with the instrument and the trocar.

    Parameters
    ----------
    robot : str
        A key of :data:`ARMS` (``"panda"``, ``"ur5"``, ``"ur10"``).
    trocar : array_like, optional
        The trocar point (3,) [m] in the arm's base frame (default: the arm's :attr:`ArmSpec.trocar`).
    insertion : float
        Initial depth [m] of the tip beyond the trocar, along ``direction``.
    direction : array_like, optional
        Initial instrument axis (world, unit after normalisation; default straight down).
    instrument : Instrument, optional
        The instrument.

    Attributes
    ----------
    model : pinocchio.Model
        The arm (locked joints removed) with the frames ``instrument_base`` and ``instrument_tip``.
    data : pinocchio.Data
        A data of :attr:`model` (used by :meth:`tip`, :meth:`shaft`).
    visual_model : pinocchio.GeometryModel
        The visual geometries, with the shaft as a cylinder (for the viewer).
    base_frame, tip_frame : int
        Frame ids of ``instrument_base`` and ``instrument_tip``.
    q0 : numpy.ndarray
        The inserted configuration [rad]: tip at ``trocar + insertion * direction``, shaft through
        the trocar (to 1e-9 m), found by damped Newton from the arm's reference configuration.
    lower, upper, velocity_limit : numpy.ndarray
        Joint position [rad] and speed [rad/s] limits of the URDF.
    reference : numpy.ndarray
        The reference configuration [rad].

    Raises
    ------
    UnknownRobotError
        ``robot`` is not in :data:`ARMS`.
    TrocarUnreachable
        The instrument cannot be inserted through ``trocar`` within the joint limits.
    InputError
        A non-finite trocar or direction, or an insertion outside ``(0, shaft_length)``.
    """

    def __init__(self, robot: str = "panda", trocar: ArrayLike | None = None, insertion: float = 0.08,
                 direction: ArrayLike = (0.0, 0.0, -1.0), instrument: Instrument | None = None) -> None:
        if robot not in ARMS:
            raise UnknownRobotError(f"unknown slave robot {robot!r}: expected one of {sorted(ARMS)}")
        self.robot = robot
        self.spec = spec = ARMS[robot]
        self.instrument = instrument or Instrument()
        raw = spec.trocar if trocar is None else trocar
        self.trocar: Vector = np.array(raw, dtype=float).reshape(-1)
        if self.trocar.shape != (3,) or not np.isfinite(self.trocar).all():
            raise InputError(f"trocar: expected a finite point (3,) [m], got {raw!r}")
        d = np.array(direction, dtype=float).reshape(-1)
        if d.shape != (3,) or not np.isfinite(d).all() or np.linalg.norm(d) < 1e-9:
            raise InputError(f"direction: expected a finite non-zero vector (3,), got {direction!r}")
        self.direction: Vector = d / np.linalg.norm(d)
        L = self.instrument.shaft_length
        if not (isinstance(insertion, (int, float)) and 0.0 < insertion < L):
            raise InputError(f"insertion: expected a depth in (0, {L}) m (the shaft length), got {insertion!r}")
        self.insertion = float(insertion)
        self._build_model()
        self.q0 = self._insert()

    # ------------------------------------------------------------------ model
    def _build_model(self) -> None:
        spec = self.spec
        urdf = str(example_robot_file(spec.urdf))
        model, _, visual = pin.buildModelsFromUrdf(urdf, package_dirs=[_robots_share()],
                                                   geometry_types=[pin.GeometryType.COLLISION,
                                                                   pin.GeometryType.VISUAL])
        if spec.locked:
            ids = [model.getJointId(n) for n in spec.locked]
            model, visual = pin.buildReducedModel(model, visual, ids, pin.neutral(model))
        names = [str(g.name) for g in visual.geometryObjects]
        for name in names:
            if any(name == h or name.startswith(h + "_") for h in spec.hidden_links):
                visual.removeGeometryObject(name)
        if not model.existFrame(spec.flange):
            raise NhhError(f"{spec.urdf} has no frame {spec.flange!r}")
        flange = model.frames[model.getFrameId(spec.flange)]
        L = self.instrument.shaft_length
        base = pin.Frame("instrument_base", flange.parentJoint, flange.placement, pin.FrameType.OP_FRAME)
        tip_placement = flange.placement * pin.SE3(np.eye(3), np.array([0.0, 0.0, L]))
        tip = pin.Frame("instrument_tip", flange.parentJoint, tip_placement, pin.FrameType.OP_FRAME)
        self.base_frame: int = model.addFrame(base)
        self.tip_frame: int = model.addFrame(tip)
        shaft_pose = flange.placement * pin.SE3(np.eye(3), np.array([0.0, 0.0, L / 2]))
        shaft = pin.GeometryObject("instrument_shaft", flange.parentJoint, shaft_pose,
                                   _cylinder(self.instrument.diameter / 2, L))
        shaft.meshColor = np.array([0.1, 0.8, 0.2, 1.0])
        visual.addGeometryObject(shaft)
        self.model, self.visual_model = model, visual
        self.data = model.createData()
        self.lower: Vector = model.lowerPositionLimit.copy()
        self.upper: Vector = model.upperPositionLimit.copy()
        self.velocity_limit: Vector = model.velocityLimit.copy()
        if model.nq != model.nv:
            raise NhhError(f"{self.robot}: only arms with 1-DOF revolute/prismatic joints are supported")
        self.reference: Vector = np.array(spec.reference, dtype=float)

    # ------------------------------------------------------------------ kinematics
    def tip(self, q: Vector) -> pin.SE3:
        """Placement of ``instrument_tip`` in the world at the joint configuration ``q`` [rad] (metres)."""
        pin.forwardKinematics(self.model, self.data, q)
        return pin.SE3(pin.updateFramePlacement(self.model, self.data, self.tip_frame))

    def shaft(self, q: Vector) -> tuple[Vector, Vector]:
        """The shaft's start point at the flange (3,) [m] and its unit axis (3,), world frame."""
        pin.forwardKinematics(self.model, self.data, q)
        M = pin.updateFramePlacement(self.model, self.data, self.base_frame)
        return M.translation.copy(), M.rotation[:, 2].copy()

    def rcm_error(self, q: Vector) -> Vector:
        """Vector (3,) [m] from the shaft line's point closest to the trocar to the trocar.

        Its norm is the RCM error (of the line, not the segment), world frame.
        """
        b, z = self.shaft(q)
        return rcm_vector(self.trocar, b, z)

    def insertion_depth(self, q: Vector) -> float:
        """Signed depth [m] of the tip beyond the trocar, along the shaft."""
        b, z = self.shaft(q)
        return float((b + self.instrument.shaft_length * z - self.trocar) @ z)

    def within_limits(self, q: Vector, tol: float = 1e-9) -> bool:
        """Whether ``q`` [rad] lies within the joint position limits (up to ``tol``)."""
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))

    # ------------------------------------------------------------------ insertion
    def _insert(self, iterations: int = 200) -> Vector:
        """Damped Newton on the tip placement within the joint limits.

        The target: the position at the insertion depth, ``z`` along ``direction``, the roll of
        the reference configuration.
        """
        model, data = self.model, self.data
        q = np.clip(self.reference, self.lower, self.upper)
        R_ref = self.tip(q).rotation
        target = pin.SE3(minimal_rotation(R_ref[:, 2], self.direction) @ R_ref,
                         self.trocar + self.insertion * self.direction)
        err = np.inf
        for _ in range(iterations):
            M = self.tip(q)
            e = pin.log6(M.actInv(target)).vector  # local error
            err = float(np.linalg.norm(e))
            if err < 1e-11:
                break
            pin.computeJointJacobians(model, data, q)
            J = pin.getFrameJacobian(model, data, self.tip_frame, pin.LOCAL)
            J = pin.Jlog6(M.actInv(target)) @ J
            dq = J.T @ np.linalg.solve(J @ J.T + 1e-8 * np.eye(6), e)
            step = min(1.0, 0.3 / max(float(np.abs(dq).max()), 1e-12))
            q = np.clip(q + step * dq, self.lower, self.upper)
        rcm = float(np.linalg.norm(self.rcm_error(q)))
        if err > 1e-7 or rcm > 1e-9:
            raise TrocarUnreachable(
                f"{self.robot}: cannot insert the instrument {self.insertion * 1000:.0f} mm through the trocar at "
                f"{np.round(self.trocar, 4).tolist()} m along {np.round(self.direction, 3).tolist()} within the joint "
                f"limits (tip placement error {err:.2e}, RCM error {rcm * 1000:.3f} mm): move the trocar within reach")
        return q


def rcm_vector(trocar: Vector, base: Vector, axis: Vector) -> Vector:
    """Vector (3,) [m] from the closest point of the line ``base + s axis`` (unit ``axis``) to ``trocar``."""
    r = trocar - base
    return r - axis * float(r @ axis)


def minimal_rotation(a: Vector, b: Vector) -> Vector:
    """The smallest rotation (3, 3) taking the unit vector ``a`` to the unit vector ``b``.

    A half turn about an axis perpendicular to ``a`` when they are opposite.
    """
    axis = np.cross(a, b)
    s, c = float(np.linalg.norm(axis)), float(a @ b)
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        perp = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(perp) < 1e-6:
            perp = np.cross(a, [0.0, 1.0, 0.0])
        return np.asarray(pin.exp3(math.pi * perp / np.linalg.norm(perp)))
    return np.asarray(pin.exp3(axis / s * math.atan2(s, c)))
