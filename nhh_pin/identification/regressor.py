"""The closed chain's dynamics as a linear function of its parameters: the regressor ``tau_a = Y(q, qa_dot, qa_ddot) p``.

The tree's inverse dynamics is linear in each body's ten standard parameters
``[m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]`` (inertia about the body frame's origin, body
frame; Pinocchio's ``Inertia.toDynamicParameters``): ``tau = Y_tree(q, v, a) theta`` with ``Y_tree`` from
``pinocchio.computeJointTorqueRegressor``. The closed chain adds the projection its dynamics uses
(:mod:`nhh_pin.closed_chain.dynamics`): with the velocities ``v = S qa_dot`` and accelerations
``a = S qa_ddot + a_c`` that keep the closures, the actuated efforts are ``tau_a = S^T tau``. So

``tau_a = S^T Y_tree theta + diag(qa_ddot) r + S^T [diag(tanh(w / v_s)) c + diag(w) b]``

with, after the 10 x (bodies) inertial columns,

* one **armature** column per motor (``r``: the rotor inertia reflected at the joint, ``model.armature``)
  [kg m^2 or kg]: its effort is ``r_k qa_ddot_k`` on the motor's own joint;
* one **Coulomb** column per tree joint (``c`` [N m or N]: regularised, ``tanh(w / v_s)``, ``v_s`` the
  regressor's :attr:`~ClosedChainRegressor.friction_velocity`) and one **viscous** column (``b``
  [N m s/rad or N s/m]), ``w = v`` the joint's velocity; the friction of passive joints reaches the motors
  through ``S^T`` (virtual work).

Efforts [N m, N] on ``(theta1, theta2, theta3, T)``; the parameter vector's entries are named by
:attr:`ClosedChainRegressor.names` (``"<joint>.m"``, ``"<joint>.mx"``, ... , ``"armature.<joint>"``,
``"coulomb.<joint>"``, ``"viscous.<joint>"``; a body is named by the joint that carries it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ..closed_chain import ChainState
from ..errors import InputError
from ..model import Device
from ..validation import as_vector

__all__ = ["INERTIAL_NAMES", "ClosedChainRegressor", "ModelParameters"]

Vector = NDArray[np.float64]
#: The ten standard parameters of a body, in Pinocchio's order (``Inertia.toDynamicParameters``).
INERTIAL_NAMES = ("m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")


@dataclass(frozen=True, eq=False)
class ModelParameters:
    """A full parameter vector, split: what :class:`ClosedChainRegressor` multiplies.

    Attributes
    ----------
    inertial : numpy.ndarray
        (bodies, 10) standard parameters [kg, kg m, kg m^2] of each body (joint 1 ... njoints - 1).
    armature : numpy.ndarray
        (4,) rotor inertia at each actuated joint [kg m^2, kg].
    coulomb, viscous : numpy.ndarray
        (nv,) friction of each tree joint [N m or N], [N m s/rad or N s/m].
    """

    inertial: Vector
    armature: Vector
    coulomb: Vector
    viscous: Vector

    def vector(self) -> Vector:
        """The parameters as one vector, in :attr:`ClosedChainRegressor.names`'s order."""
        return np.concatenate([self.inertial.ravel(), self.armature, self.coulomb, self.viscous])

    def inertias(self) -> list[pin.Inertia]:
        """The bodies as Pinocchio inertias (``Inertia.FromDynamicParameters``)."""
        return [pin.Inertia.FromDynamicParameters(np.asarray(row, dtype=float)) for row in self.inertial]


class ClosedChainRegressor:
    """The actuated efforts' regressor of a :class:`~nhh_pin.Device`'s closed chain (module docstring).

    Parameters
    ----------
    device : Device
        The device: its tree, closures, motors (the structure; the regressor does not read its inertias).
    friction_velocity : tuple of float
        Regularisation velocity ``v_s`` of the Coulomb columns at revolute joints [rad/s] and prismatic
        joints [m/s] (> 0).

    Notes
    -----
    Owns its Pinocchio data and chain state (one work space: not for concurrent use from several threads).
    """

    def __init__(self, device: Device, friction_velocity: tuple[float, float] = (1e-3, 1e-4)) -> None:
        if not isinstance(device, Device):
            raise InputError(f"device: expected an nhh_pin.Device, got {type(device).__name__}")
        fv = as_vector(friction_velocity, 2, "friction_velocity")
        if np.any(fv <= 0):
            raise InputError(f"friction_velocity: expected two positive velocities [rad/s, m/s], got {fv.tolist()}")
        self.device = device
        model = device.model
        self.model = model
        self._data = model.createData()
        self._state = ChainState(device.chain)
        self.bodies = model.njoints - 1
        self.nv = model.nv
        self.actuated_v = device.chain.actuated_v.copy()
        joints = [model.names[j] for j in range(1, model.njoints)]
        by_v = [""] * model.nv
        prismatic = np.zeros(model.nv, dtype=bool)
        for j in range(1, model.njoints):
            jm = model.joints[j]
            by_v[jm.idx_v] = model.names[j]
            prismatic[jm.idx_v] = jm.shortname().startswith("JointModelP")
        #: velocity index -> the joint's name
        self.joint_of_v = tuple(by_v)
        #: regularisation velocity of each tree joint's Coulomb column [rad/s or m/s]
        self.friction_velocity = np.where(prismatic, fv[1], fv[0])
        #: which tree joints (by velocity index) are prismatic
        self.prismatic = prismatic
        self.n_inertial = 10 * self.bodies
        self.n_parameters = self.n_inertial + 4 + 2 * model.nv
        self.names: tuple[str, ...] = (
            tuple(f"{j}.{p}" for j in joints for p in INERTIAL_NAMES)
            + tuple(f"armature.{by_v[i]}" for i in self.actuated_v)
            + tuple(f"coulomb.{n}" for n in by_v) + tuple(f"viscous.{n}" for n in by_v))
        #: slices of the parameter vector
        self.inertial_slice = slice(0, self.n_inertial)
        self.armature_slice = slice(self.n_inertial, self.n_inertial + 4)
        self.coulomb_slice = slice(self.n_inertial + 4, self.n_inertial + 4 + model.nv)
        self.viscous_slice = slice(self.n_inertial + 4 + model.nv, self.n_parameters)

    # ------------------------------------------------------------------ parameters
    def parameters_of(self, model: pin.Model, coulomb: ArrayLike | None = None,
                      viscous: ArrayLike | None = None) -> ModelParameters:
        """The parameters of a tree with this device's structure (its inertias and armature) and friction (nv,)."""
        if model.njoints != self.model.njoints or model.nv != self.nv:
            raise InputError(f"model: expected {self.bodies} bodies and {self.nv} velocities, got "
                             f"{model.njoints - 1} and {model.nv}")
        inertial = np.array([model.inertias[j].toDynamicParameters() for j in range(1, model.njoints)])
        zero = np.zeros(self.nv)
        return ModelParameters(inertial, np.asarray(model.armature)[self.actuated_v].copy(),
                               zero.copy() if coulomb is None else as_vector(coulomb, self.nv, "coulomb"),
                               zero.copy() if viscous is None else as_vector(viscous, self.nv, "viscous"))

    def split(self, p: ArrayLike) -> ModelParameters:
        """A parameter vector (n_parameters,) as :class:`ModelParameters`."""
        p = as_vector(p, self.n_parameters, "p")
        return ModelParameters(p[self.inertial_slice].reshape(self.bodies, 10).copy(), p[self.armature_slice].copy(),
                               p[self.coulomb_slice].copy(), p[self.viscous_slice].copy())

    # ------------------------------------------------------------------ regressors
    def _state_at(self, q: ArrayLike) -> ChainState:
        q = as_vector(q, self.model.nq, "q")
        return self._state.update(q)

    def regressor(self, q: ArrayLike, qa_dot: ArrayLike, qa_ddot: ArrayLike) -> Vector:
        """The regressor ``Y`` (4, n_parameters) of the actuated efforts: ``tau_a = Y p`` [N m, N].

        At an assembled configuration ``q`` (nq,) with actuated rates ``qa_dot`` (4,) [rad/s, m/s] and
        accelerations ``qa_ddot`` (4,) [rad/s^2, m/s^2].

        Raises
        ------
        InputError
            A wrong shape or a non-finite value.
        SingularConfigurationError
            At a parallel singularity (the velocities that keep the closures are undefined).
        """
        state = self._state_at(q)
        qa_dot = as_vector(qa_dot, 4, "qa_dot")
        qa_ddot = as_vector(qa_ddot, 4, "qa_ddot")
        S = state.velocity_map
        v = S @ qa_dot
        a = self.device.dynamics.constrained_acceleration(state.q, v, qa_ddot)
        Y_tree = pin.computeJointTorqueRegressor(self.model, self._data, state.q, v, a)
        Y = np.zeros((4, self.n_parameters))
        Y[:, self.inertial_slice] = S.T @ Y_tree
        Y[:, self.armature_slice] = np.diag(qa_ddot)
        Y[:, self.coulomb_slice] = S.T * np.tanh(v / self.friction_velocity)
        Y[:, self.viscous_slice] = S.T * v
        return Y

    def gravity_regressor(self, q: ArrayLike) -> Vector:
        """``Y`` (4, n_parameters) at rest (``qa_dot = qa_ddot = 0``): ``tau_a = Y p`` holds the chain against gravity.

        Only the inertial columns are non-zero (the centre-of-mass terms ``m``, ``m c``).
        """
        state = self._state_at(q)
        zero = np.zeros(self.nv)
        Y_tree = pin.computeJointTorqueRegressor(self.model, self._data, state.q, zero, zero)
        Y = np.zeros((4, self.n_parameters))
        Y[:, self.inertial_slice] = state.velocity_map.T @ Y_tree
        return Y

    def friction_efforts(self, params: ModelParameters, q: ArrayLike, qa_dot: ArrayLike) -> Vector:
        """The actuated efforts (4,) [N m, N] that overcome the friction of ``params`` at ``(q, qa_dot)``."""
        state = self._state_at(q)
        v = state.velocity_map @ as_vector(qa_dot, 4, "qa_dot")
        return state.velocity_map.T @ (params.coulomb * np.tanh(v / self.friction_velocity) + params.viscous * v)
