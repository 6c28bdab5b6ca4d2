"""Helpers of the physical oracles: independent re-computations from the public API only.

Everything here uses :func:`nhh_pin.load`, the :class:`~nhh_pin.Device` methods, ``Device.model``
(the Pinocchio tree) and plain Pinocchio / numpy, never the library's private members, so that the
oracles survive the package re-layout.
"""

from __future__ import annotations

import importlib
import inspect
import math

import numpy as np
import pinocchio as pin

import nhh_pin


def find_api(name: str, *modules: str):
    """``name`` from the first of ``nhh_pin`` and ``modules`` that has it (the package is being
    re-laid out into sub-packages: the analysis helpers may move)."""
    for mod in ("nhh_pin", *modules):
        try:
            obj = getattr(importlib.import_module(mod), name, None)
        except ImportError:
            continue
        if obj is not None:
            return obj
    raise ImportError(f"{name} not found in nhh_pin nor in {modules}")


def cone_map_of(design, phi: float, n_psi: int, n_theta: int):
    """The dexterity :class:`ConeMap` of ``design`` at ``phi`` [rad], whichever signature ``cone_map`` has
    (``cone_map(design, phi, ...)`` before the re-layout, ``cone_map(geometry, workspace, phi, ...)`` after)."""
    cone_map = find_api("cone_map", "nhh_pin.dexterity", "nhh_pin.analysis.dexterity", "nhh_pin.analysis")
    params = list(inspect.signature(cone_map).parameters)
    if params[0] == "design":
        return cone_map(design, phi, n_psi=n_psi, n_theta=n_theta)
    return cone_map(design.geometry, design.workspace, phi, n_psi=n_psi, n_theta=n_theta)


def assembled_poses(device, rng, n: int, min_index: float = 1e-3):
    """``n`` assembled configurations (analytic ik) at random task poses, away from parallel singularities."""
    out = []
    while len(out) < n:
        q = device.ik(*device.random_pose(rng))
        if device.parallel_singularity_index(q) > min_index:
            out.append(q)
    return out


def joint_v_index(model: pin.Model, name: str) -> int:
    return model.joints[model.getJointId(name)].idx_v


def actuated_v_indices(device) -> list[int]:
    """Velocity indices of the actuated joints ``(theta1, theta2, theta3, T)`` in ``Device.model``."""
    return [joint_v_index(device.model, n) for n in nhh_pin.ACTUATED_JOINTS]


def subtree_mass(model: pin.Model, joint: str) -> float:
    """Total mass [kg] of the bodies carried by ``joint`` (its subtree), from the model's body inertias."""
    jid = model.getJointId(joint)
    return float(sum(model.inertias[j].mass for j in model.subtrees[jid]))


def body_kinetic_energy(model: pin.Model, q: np.ndarray, v: np.ndarray) -> float:
    """Kinetic energy [J] summed body by body (``1/2 nu . I nu`` of each body's spatial velocity) plus the
    rotors' ``1/2 armature v^2``: independent of the joint-space mass matrix (CRBA)."""
    data = model.createData()
    pin.forwardKinematics(model, data, q, v)
    ke = 0.0
    for j in range(1, model.njoints):
        nu = data.v[j]
        ke += 0.5 * float(nu.vector @ (model.inertias[j].matrix() @ nu.vector))
    return ke + 0.5 * float(v @ (np.asarray(model.armature) * v))


def rendered_map(device, q: np.ndarray) -> np.ndarray:
    """``Jt`` (4 x 4): ``qa_dot`` -> handle velocity along the handle frame's x, y, z (shaft) axes [m/s]
    and rotation rate about the shaft [rad/s] (the coordinates of :meth:`Device.apparent_inertia`)."""
    J = device.handle_jacobian(q)
    R = device.pose(q).placement.rotation
    return np.vstack([R.T @ J[:3], R[:, 2] @ J[3:]])


def actuated_inertia_from_forward(device, q: np.ndarray) -> np.ndarray:
    """``M_a`` (4 x 4) measured through the constrained forward dynamics: at rest, with gravity
    compensated, a unit effort on actuator ``k`` gives ``qa_ddot = M_a^-1 e_k``."""
    dyn = device.dynamics
    zero = np.zeros(device.model.nv)
    g = device.gravity_torques(q)
    act = actuated_v_indices(device)
    cols = [dyn.forward(q, zero, g + e)[act] for e in np.eye(4)]
    Minv = np.column_stack(cols)
    return np.linalg.inv(0.5 * (Minv + Minv.T))


def shaft_axis(device, q: np.ndarray) -> np.ndarray:
    """Unit vector of the shaft (handle frame z) at ``q``."""
    return device.pose(q).placement.rotation[:, 2]


def angle_diff(a: float, b: float) -> float:
    return (a - b + math.pi) % (2 * math.pi) - math.pi
