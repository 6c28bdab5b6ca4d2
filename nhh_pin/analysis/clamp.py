"""The handle clamped in the constrained dynamics, and the paper's Table 2 experiment on it.

An independent measurement of what the motors render: one more 6D constraint holds the handle,
Pinocchio's constrained dynamics gives the force on that clamp. Wrenches are ``[f; m]``
[N, N m] applied by the device on the hand at the handle frame origin, in base-frame axes
(``LOCAL_WORLD_ALIGNED``), as in :mod:`nhh_pin.control.wrench`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..closed_chain import DynamicsSettings
from ..kinematics import parallel_jacobian, platform_from_rotation
from ..model import Device

__all__ = ["Table2Row", "clamp_wrench", "equivalent_force", "paper_table2"]

Array = NDArray[np.float64]


def clamp_wrench(device: Device, q: Array, joint_efforts: Array, settings: DynamicsSettings | None = None
                 ) -> tuple[Array, float]:
    """Wrench the device applies on a rigid clamp holding its handle at ``q``.

    Under the actuated ``joint_efforts`` [N m, N m, N m, N] and gravity, by Pinocchio's
    constrained dynamics with one more 6D constraint (an independent measurement).

    Returns
    -------
    wrench : numpy.ndarray
        (6,) [N, N m] in LWA at the handle. Only its projection on the rendered subspace is
        determined: the clamp and the pivot share the other components.
    acceleration : float
        The largest joint acceleration left (about 0 when the clamp holds).
    """
    model = device.model
    data = model.createData()
    s = settings or device.dynamics.settings
    cms = device.chain.new_constraint_models()
    frame = model.frames[device.handle_frame]
    pin.forwardKinematics(model, data, q)
    oMh = pin.updateFramePlacement(model, data, device.handle_frame)
    clamp = pin.RigidConstraintModel(pin.ContactType.CONTACT_6D, model, frame.parentJoint, frame.placement, 0,
                                     pin.SE3(oMh), pin.LOCAL)
    cms.append(clamp)
    cds = pin.StdVec_RigidConstraintData()
    for cm in cms:
        cds.append(cm.createData())
    pin.initConstraintDynamics(model, data, cms, cds)
    tau = np.zeros(model.nv)
    tau[device.actuated_idx] = joint_efforts
    prox = pin.ProximalSettings(s.accuracy, s.mu, 200)
    a = pin.constraintDynamics(model, data, q, np.zeros(model.nv), tau, cms, cds, prox)
    f_local = cds[len(cms) - 1].contact_force  # on the handle, from the clamp, in the handle frame
    R = oMh.rotation
    wrench = -np.concatenate([R @ f_local.linear, R @ f_local.angular])
    return wrench, float(np.abs(a).max())


def equivalent_force(device: Device, q: Array, wrench: Array) -> Array:
    """The pure force (3,) [N] at the handle (base-frame axes) that the device renders as ``wrench``.

    Its lateral and axial components in the rendered subspace, ``R [F_task_x, F_task_y,
    F_task_axial]``: what a force sensor at the handle reads when the pivot takes the moments.
    """
    terms = device.terms(q, check_closure=False, gravity=False)
    F_task = np.linalg.solve(terms.Jt.T, terms.J_h.T @ wrench)
    return terms.placement.rotation @ F_task[:3]


@dataclass(frozen=True)
class Table2Row:
    """One configuration of the paper's validation.

    Platform position ``N`` [m] (the paper's N(Nx, Ny)), pose ``psi, theta`` [rad], handle height ``z_E``
    [m], the platform force ``f`` [N, N, N m] of Eq. 37-38, the 3-RRR torques ``tau`` [N m] (Eq. 36), the
    analytic handle force [N] and the force measured on the clamp, as the equivalent pure handle force (x
    component and the full vector, base frame).
    """

    N: Array
    psi: float
    theta: float
    z_E: float
    f: Array
    tau: Array
    analytic: float
    measured_x: float
    measured: Array


def paper_table2(device: Device, force: float = 1.0, azimuths_deg: tuple[float, ...] = (0.0, 90.0, 180.0, 270.0),
                 T: float | None = None) -> list[Table2Row]:
    """The paper's force-feedback validation (§5, Table 2) at four configurations on the rim.

    For a wanted end-effector force ``F_EF = (force, 0)`` along x, Eq. 37-38 give the platform
    force ``f = (z_E / z_p) F_EF`` (moment balance about O) and Eq. 36 the 3-RRR torques. Eq. 36
    is printed ``tau = J_P^T f``; with Eq. 27's ``J_P = Jtheta^-1 Jx`` (platform rates -> actuated
    rates) virtual work gives ``tau = J_P^-T f`` instead, which is what is applied here. The torques
    (with gravity compensation, the translation motor idle) then act on the closed-loop model
    with the handle clamped, and the clamp force is read.
    """
    d = device.design
    T = d.stroke_range[1] if T is None else T
    rows = []
    for az in azimuths_deg:
        # the platform centre at azimuth az on the rim: P = H tan(theta) (sin psi, -cos psi)
        psi = math.radians(az) + math.pi / 2
        theta = d.cone_half_angle
        q = device.ik(psi, theta, 0.0, T)
        R = device.pose(q).placement.rotation
        P, phi_p, _ = platform_from_rotation(d.H, R)
        z_E = float(device.pose(q).placement.translation[2])
        f = np.array([force * z_E / d.H, 0.0, 0.0])
        JP = parallel_jacobian(d.geometry, P, phi_p)
        tau = np.linalg.solve(JP.T, f)
        efforts = np.r_[tau, 0.0] + device.gravity_torques(q)
        wrench, _ = clamp_wrench(device, q, efforts)
        pure = equivalent_force(device, q, wrench)
        rows.append(Table2Row(N=np.asarray(P), psi=psi, theta=theta, z_E=z_E, f=f, tau=tau, analytic=force,
                              measured_x=float(pure[0]), measured=pure))
    return rows
