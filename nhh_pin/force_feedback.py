"""Force feedback checks: the handle clamped in the constrained dynamics, the paper's Table 2
experiment, and the force capability of the device over its workspace.

Wrenches are ``[f; m]`` [N, N m] applied by the device on the hand at the handle frame origin,
in base-frame axes (LOCAL_WORLD_ALIGNED), as in :mod:`nhh_pin.wrench`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .dynamics import DynamicsSettings
from .jacobians import parallel_jacobian
from .kinematics import platform_from_rotation


def clamp_wrench(device, q: np.ndarray, joint_efforts: np.ndarray, settings: DynamicsSettings | None = None):
    """Wrench the device applies on a rigid clamp holding its handle at ``q``, under the
    actuated ``joint_efforts`` [N m, N m, N m, N] and gravity (an independent measurement:
    Pinocchio's constrained dynamics with one more 6D constraint).

    Returns ``(wrench, acceleration)``: the wrench (6,) [N, N m] in LWA at the handle, and the
    largest joint acceleration left (about 0 when the clamp holds). Only its projection on the
    rendered subspace is determined: the clamp and the pivot share the other components.
    """
    model = device.model
    data = model.createData()
    s = settings or device.dynamics.settings
    cms = device.chain.rigid_constraint_models()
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


def equivalent_force(device, q: np.ndarray, wrench: np.ndarray) -> np.ndarray:
    """The pure force [N] at the handle (base-frame axes) that the device renders as ``wrench``:
    its lateral and axial components in the rendered subspace, ``R [F_task_x, F_task_y,
    F_task_axial]``. This is what a force sensor at the handle reads when the pivot takes the
    moments."""
    Jh, Jt, _ = device.wrench_renderer._cycle_terms(q, False)
    F_task = np.linalg.solve(Jt.T, Jh.T @ wrench)
    R = device.pose(q, check_closure=False).placement.rotation
    return R @ F_task[:3]


@dataclass(frozen=True)
class Table2Row:
    """One configuration of the paper's validation: platform position ``N`` [m] (the paper's
    N(Nx, Ny)), pose ``psi, theta`` [rad], handle height ``z_E`` [m], the platform force ``f``
    [N, N, N m] of Eq. 37-38, the 3-RRR torques ``tau`` [N m] (Eq. 36), the analytic handle force
    [N] and the force measured on the clamp, as the equivalent pure handle force (x component and
    the full vector, base frame)."""

    N: np.ndarray
    psi: float
    theta: float
    z_E: float
    f: np.ndarray
    tau: np.ndarray
    analytic: float
    measured_x: float
    measured: np.ndarray


def paper_table2(device, force: float = 1.0, azimuths_deg=(0.0, 90.0, 180.0, 270.0), T: float | None = None):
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
        P, phi_p, _ = platform_from_rotation(d, R)
        z_E = float(device.pose(q).placement.translation[2])
        f = np.array([force * z_E / d.H, 0.0, 0.0])
        JP = parallel_jacobian(d, P, phi_p)
        tau = np.linalg.solve(JP.T, f)
        efforts = np.r_[tau, 0.0] + device.gravity_torques(q)
        wrench, _ = clamp_wrench(device, q, efforts)
        pure = equivalent_force(device, q, wrench)
        rows.append(Table2Row(N=np.asarray(P), psi=psi, theta=theta, z_E=z_E, f=f, tau=tau, analytic=force,
                              measured_x=float(pure[0]), measured=pure))
    return rows


@dataclass(frozen=True)
class Capability:
    """Force capability at one pose, gravity compensation taken out of the motor budget:
    ``guaranteed`` [N], the largest force the handle can apply in every direction of the 3D force
    space (lateral and axial, zero torque); ``best`` [N], the largest in its best direction;
    ``axial_torque`` [N m], the largest torque about the shaft in both senses (zero force)."""

    guaranteed: float
    best: float
    axial_torque: float


def _fibonacci_sphere(n: int) -> np.ndarray:
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    r = np.sqrt(1 - z * z)
    a = math.pi * (1 + 5**0.5) * k
    return np.stack([r * np.cos(a), r * np.sin(a), z], axis=1)


def force_capability(renderer, q: np.ndarray, n_directions: int = 2000) -> Capability:
    """:class:`Capability` at ``q`` for a :class:`~nhh_pin.wrench.WrenchRenderer`'s motors and limits.

    For a task-space direction ``u`` the motor torques are linear in the magnitude, so its
    largest value is where the first motor meets its remaining budget; the minimum over
    ``n_directions`` directions (a Fibonacci sphere) estimates the guaranteed force from above.
    """
    Jh, Jt, tau_g = renderer._cycle_terms(q, True)
    lim = renderer.limits
    g_m = np.clip(tau_g / renderer.ratios, -lim, lim)
    lb, ub = -lim - g_m, lim - g_m

    def reach(U):  # U (n, 4) task wrenches of unit size -> the largest scale of each
        C = (U @ Jt) / renderer.ratios  # motor torques per unit: tau = Jt^T F_task
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(C > 0, ub / C, np.where(C < 0, lb / C, np.inf))
        return np.maximum(s.min(axis=1), 0.0)

    dirs = _fibonacci_sphere(n_directions)
    f = reach(np.hstack([dirs, np.zeros((n_directions, 1))]))
    t = reach(np.array([[0, 0, 0, 1.0], [0, 0, 0, -1.0]]))
    return Capability(guaranteed=float(f.min()), best=float(f.max()), axial_torque=float(t.min()))
