"""The design's mass model in actuated coordinates, vectorised over poses.

The bodies are the links of the generated URDF tree with the mass properties of their solid
primitives, taken from the same functions that write the URDF (:func:`nhh_pin.model.link_solids`
for the solids, :func:`nhh_pin.model.tree_joints` for the joint placements and axes), so any
change to the mass model (e.g. which solids a link carries: the slider is one bored part, its
shell on the platform and its sleeve on the slide) is followed here. The motors' rotor inertia is
reflected on the actuated joints (:attr:`nhh_pin.model.Transmission.reflected_inertia`), as the
Pinocchio model's armature.

With every tree joint's rate ``q_dot = S qa_dot`` (:mod:`nhh_pin.analysis.chain_kinematics`), a
body's centre-of-mass velocity and angular velocity are ``Jv S qa_dot`` and ``Jw S qa_dot`` with the
tree's geometric Jacobian columns (``a_j x (c - o_j)``, ``a_j`` for a revolute joint ``j`` on its
path, ``a_j``, ``0`` for a prismatic one). Virtual work then gives the actuated efforts that hold
the chain against gravity, ``tau = sum_b m_b (Jv_b S)^T (-g)`` [N m, N m, N m, N] (= ``S^T g(q)``
of :meth:`nhh_pin.Device.gravity_torques`) and the actuated inertia ``M_a = sum_b m_b (Jv S)^T (Jv S)
+ (Jw S)^T I_b (Jw S) + diag(armature)`` (= ``S^T M S``).

Links fixed to the base (no movable joint on their path) and links without mass are left out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..model import Design, Transmission, combine, link_solids, tree_joints
from .chain_kinematics import JOINT_INDEX, ChainKinematics

__all__ = ["Body", "BodyJacobians", "MassModel", "TreeJoint", "actuated_gravity", "actuated_inertia",
           "body_jacobians", "mass_model"]

Array = NDArray[np.float64]


def _rpy(rpy: Any) -> Array:
    """Rotation matrix of URDF fixed-axis roll, pitch, yaw [rad]: ``Rz(y) Ry(p) Rx(r)``."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return (np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]]) @ np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
            @ np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]]))


def _axis_rotation(axis: Array, q: Array) -> Array:
    """Rotations (N, 3, 3) by the angles ``q`` (N,) about the unit ``axis`` (Rodrigues)."""
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    c, s = np.cos(q)[:, None, None], np.sin(q)[:, None, None]
    return np.eye(3) + s * K + (1 - c) * (K @ K)


@dataclass(frozen=True)
class Body:
    """A moving link.

    ``mass`` [kg], centre of mass ``com`` [m] and inertia about it [kg m^2] in the link frame (and
    its symmetric square root ``inertia_sqrt``), and the movable tree joints on its path from the base.
    """

    name: str
    mass: float
    com: Array
    inertia: Array
    inertia_sqrt: Array
    path: tuple[str, ...]


@dataclass(frozen=True)
class TreeJoint:
    """A joint of the tree.

    ``name``, ``kind`` (``"revolute"``, ``"prismatic"``, ``"fixed"``), ``parent``
    and ``child`` links, origin rotation ``rotation`` (3, 3) and position ``xyz`` (3,) [m] in the
    parent frame, unit ``axis`` (3,) in the joint frame.
    """

    name: str
    kind: str
    parent: str
    child: str
    rotation: Array
    xyz: Array
    axis: Array

    @property
    def identity(self) -> bool:
        """The origin rotation is the identity (no product needed)."""
        return bool(np.array_equal(self.rotation, np.eye(3)))

    @property
    def unit_axis(self) -> int:
        """0, 1 or 2 when ``axis`` is the joint frame's x, y or z axis, else -1."""
        hits = np.flatnonzero(np.abs(self.axis) == 1.0)
        return int(hits[0]) if hits.size == 1 and self.axis[hits[0]] == 1.0 else -1


@dataclass(frozen=True)
class MassModel:
    """The moving bodies of a design, its tree joints and the reflected rotor inertia ``armature``.

    ``armature`` (4,) [kg m^2, kg m^2, kg m^2, kg] of the actuated joints.
    """

    bodies: tuple[Body, ...]
    joints: tuple[TreeJoint, ...]
    armature: Array

    @property
    def moving_mass(self) -> float:
        """Sum of the moving bodies' masses [kg] (rotor inertia not included)."""
        return float(sum(b.mass for b in self.bodies))


def mass_model(design: Design) -> MassModel:
    """:class:`MassModel` of a :class:`~nhh_pin.Design` or :class:`~nhh_pin.analysis.candidate.Candidate`."""
    solids = link_solids(design)
    joints = []
    path: dict[str, tuple[str, ...]] = {"base": ()}
    for jt in tree_joints(design):
        axis = np.asarray(jt["axis"], dtype=float)
        joints.append(TreeJoint(jt["name"], jt["type"], jt["parent"], jt["child"], _rpy(jt["rpy"]),
                                np.asarray(jt["xyz"], dtype=float), axis / np.linalg.norm(axis)))
        path[jt["child"]] = path[jt["parent"]] + ((jt["name"],) if jt["type"] != "fixed" else ())
    bodies = []
    for link, items in solids.items():
        if not path.get(link) or not any(s.mass > 0 for s in items):
            continue  # fixed to the base (or no mass)
        m, com, inertia = combine(items)
        w, V = np.linalg.eigh(inertia)
        sqrt = (V * np.sqrt(np.maximum(w, 0.0))) @ V.T
        bodies.append(Body(link, float(m), np.asarray(com), np.asarray(inertia), sqrt, path[link]))
    armature = Transmission.from_design(design).reflected_inertia
    return MassModel(bodies=tuple(bodies), joints=tuple(joints), armature=armature)


@dataclass(frozen=True)
class BodyJacobians:
    """Per body ``b``: its centre of mass, rotation and Jacobians per actuated rate.

    ``com[b]`` (N, 3) [m], ``R[b]`` (N, 3, 3), the Jacobians of its COM velocity ``Jv[b]`` (N, 3, 4)
    [m/s] and angular velocity ``Jw[b]`` (N, 3, 4) [rad/s], base frame.
    """

    com: list[Array]
    R: list[Array]
    Jv: list[Array]
    Jw: list[Array]


def _cross_mat(r: Array, J: Array) -> Array:
    """``r x J[:, :, k]`` for every column ``k``: (N, 3) x (N, 3, m) -> (N, 3, m)."""
    out = np.empty_like(J)
    out[:, 0] = r[:, 1, None] * J[:, 2] - r[:, 2, None] * J[:, 1]
    out[:, 1] = r[:, 2, None] * J[:, 0] - r[:, 0, None] * J[:, 2]
    out[:, 2] = r[:, 0, None] * J[:, 1] - r[:, 1, None] * J[:, 0]
    return out


def body_jacobians(model: MassModel, kin: ChainKinematics) -> BodyJacobians:
    """Forward kinematics of the tree at ``kin.joints`` and each body's Jacobians through ``kin.S``.

    The usual recursion from the base: ``w_child = w_parent (+ a S_j)``,
    ``v_child = v_parent + w_parent x (p_child - p_parent) (+ a S_j for a prismatic joint)``.
    """
    n = kin.joints.shape[0]
    # (R, p, v, w) of each link; v, w None while identically zero (links near the base)
    place: dict[str, tuple[Array, Array, Array | None, Array | None]] = {
        "base": (np.broadcast_to(np.eye(3), (n, 3, 3)), np.zeros((n, 3)), None, None)}
    for jt in model.joints:
        name, kind, parent, child, Ro, xyz, axis = jt.name, jt.kind, jt.parent, jt.child, jt.rotation, jt.xyz, jt.axis
        Rp, pp, vp, wp = place[parent]
        Rj = Rp if jt.identity else Rp @ Ro
        moved = bool(np.any(xyz))
        pj = pp + Rp @ xyz if moved else pp
        vj = vp
        if wp is not None and moved:
            cross = _cross_mat(pj - pp, wp)  # w x d = -d x w
            vj = -cross if vp is None else vp - cross
        if kind == "fixed":
            place[child] = (Rj, pj, vj, wp)
            continue
        q = kin.joints[:, JOINT_INDEX[name]]
        a = Rj[:, :, jt.unit_axis] if jt.unit_axis >= 0 else Rj @ axis
        aS = a[:, :, None] * kin.S[:, JOINT_INDEX[name], None, :]
        if kind == "revolute":
            place[child] = (Rj @ _axis_rotation(axis, q), pj, vj, aS if wp is None else wp + aS)
        else:
            d = a * q[:, None]
            vc = aS if vj is None else vj + aS
            if wp is not None:
                vc = vc - _cross_mat(d, wp)
            place[child] = (Rj, pj + d, vc, wp)
    zero = np.zeros((n, 3, 4))
    out = BodyJacobians([], [], [], [])
    for b in model.bodies:
        Rb, pb, vb, wb = place[b.name]
        vb, wb = (zero if vb is None else vb), (zero if wb is None else wb)
        r = Rb @ b.com
        out.com.append(pb + r)
        out.R.append(Rb)
        out.Jv.append(vb - _cross_mat(r, wb))  # v_c = v_o + w x r = v_o - r x w
        out.Jw.append(wb)
    return out


def actuated_gravity(model: MassModel, jac: BodyJacobians, gravity: ArrayLike) -> Array:
    """Actuated efforts (N, 4) [N m, N m, N m, N] that hold the chain static against ``gravity`` [m/s^2].

    ``sum_b m_b (Jv_b S)^T (-g)``, ``gravity`` in the base frame.
    """
    g = -np.asarray(gravity, dtype=float)
    total = np.zeros_like(jac.Jv[0])
    for b, Jv in zip(model.bodies, jac.Jv):
        total += b.mass * Jv
    return np.einsum("nij,i->nj", total, g)


def actuated_inertia(model: MassModel, jac: BodyJacobians) -> Array:
    """Actuated inertia ``S^T M S`` (N, 4, 4) [kg m^2 / kg], rotor inertia included.

    ``Y^T Y`` with ``Y`` the stack of ``sqrt(m_b) Jv_b`` and ``I_b^(1/2) R_b^T Jw_b`` over the bodies.
    """
    rows = []
    for b, Rb, Jv, Jw in zip(model.bodies, jac.R, jac.Jv, jac.Jw):
        rows.append(math.sqrt(b.mass) * Jv)
        rows.append(b.inertia_sqrt @ (np.swapaxes(Rb, -1, -2) @ Jw))
    Y = np.concatenate(rows, axis=1)
    return np.swapaxes(Y, -1, -2) @ Y + np.diag(model.armature)
