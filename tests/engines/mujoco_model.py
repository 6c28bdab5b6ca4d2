"""The nHH in MuJoCo, built from ``Device.urdf`` plus the closures as equality constraints.

* the URDF tree is imported by MuJoCo's own parser (``MjSpec.from_string``) with
  ``fusestatic="false"`` (the closure frames are massless child links of fixed joints: they must stay
  bodies) and ``discardvisual="true"``; the link inertials are read from the URDF;
* each closure of :data:`nhh_pin.NHH_CLOSURES` becomes a site-based equality: ``connect`` for a point
  closure (the two site origins coincide), ``weld`` for a weld (the two site frames coincide);
* joint armature from ``Device.model.armature`` (the motors' reflected rotor inertia), gravity from
  the design, no contacts, no joint limits, no damping or friction (the URDF has none), dense
  Jacobians and the Newton solver at tight tolerance;
* MuJoCo >= 4.0 (the ``test`` extra): its equality rows' reference acceleration ``efc_aref`` includes
  ``-Jdot v``, which the projected comparison of the tests relies on;
* the equality constraints are as stiff as MuJoCo allows: impedance ``d = 0.9999`` (``mjMAXIMP``), so
  the regulariser is ``R = (1 - d) / d * diag(A)`` ~ 1e-4 of the constraint-space inertia.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

import nhh_pin

#: the stiffest impedance MuJoCo accepts (mjMAXIMP); width, midpoint, power as MuJoCo's defaults
SOLIMP = (0.9999, 0.9999, 0.001, 0.5, 2.0)
SOLREF = (0.02, 1.0)  # Baumgarte-like time constant [s] and damping ratio: acts on the residual only
KIND = {"point": mujoco.mjtEq.mjEQ_CONNECT, "weld": mujoco.mjtEq.mjEQ_WELD}


@dataclass
class MjDevice:
    """A compiled MuJoCo model of a device, its data, and the index maps between the two engines."""

    model: mujoco.MjModel
    data: mujoco.MjData
    pin_of_mj: np.ndarray  # (nv,): Pinocchio velocity index of MuJoCo dof i (both have 1-dof joints only)

    def set_state(self, q_pin, v_pin, tau_pin=None):
        d = self.data
        d.qpos[:] = np.asarray(q_pin)[self.pin_of_mj]
        d.qvel[:] = np.asarray(v_pin)[self.pin_of_mj]
        d.qfrc_applied[:] = 0.0 if tau_pin is None else np.asarray(tau_pin)[self.pin_of_mj]
        mujoco.mj_forward(self.model, d)

    def to_pin(self, x_mj) -> np.ndarray:
        """A MuJoCo dof-space vector in Pinocchio's ordering."""
        out = np.empty(len(self.pin_of_mj))
        out[self.pin_of_mj] = x_mj
        return out

    def mass_matrix(self) -> np.ndarray:
        """``mj_fullM`` in Pinocchio's ordering."""
        nv = self.model.nv
        M = np.zeros((nv, nv))
        try:
            mujoco.mj_fullM(self.model, self.data, M)  # MuJoCo >= 4: (m, d, dst)
        except TypeError:
            mujoco.mj_fullM(self.model, M, self.data.qM)  # MuJoCo 3: (m, dst, qM)
        out = np.empty_like(M)
        out[np.ix_(self.pin_of_mj, self.pin_of_mj)] = M
        return out

    def constraint(self):
        """``(J, R, aref)`` of the equality rows, ``J`` (nefc x nv) in Pinocchio's ordering."""
        d, n = self.data, self.data.nefc
        J = np.zeros((n, self.model.nv))
        J[:, self.pin_of_mj] = d.efc_J[: n * self.model.nv].reshape(n, self.model.nv)
        return J, d.efc_R[:n].copy(), d.efc_aref[:n].copy()


def build(device, closures=nhh_pin.NHH_CLOSURES, solimp=SOLIMP, solref=SOLREF) -> MjDevice:
    head = '<robot name="nhh">'
    assert head in device.urdf
    urdf = device.urdf.replace(head, head + '\n  <mujoco><compiler fusestatic="false" discardvisual="true" '
                               'balanceinertia="false"/></mujoco>', 1)
    spec = mujoco.MjSpec.from_string(urdf)
    for c in closures:
        for frame in (c.frame_a, c.frame_b):
            if spec.site(f"{frame}__site") is None:
                spec.body(frame).add_site(name=f"{frame}__site")  # at the link origin = the Pinocchio frame
        eq = spec.add_equality(type=KIND[c.kind], objtype=mujoco.mjtObj.mjOBJ_SITE, name=c.name,
                               name1=f"{c.frame_a}__site", name2=f"{c.frame_b}__site")
        eq.solimp, eq.solref = list(solimp), list(solref)
    pm = device.model
    for j in spec.joints:
        j.armature = float(pm.armature[pm.joints[pm.getJointId(j.name)].idx_v])
        j.limited = mujoco.mjtLimited.mjLIMITED_FALSE
    o = spec.option
    o.gravity = np.array(device.design.gravity, dtype=float)
    o.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_LIMIT
    o.jacobian = mujoco.mjtJacobian.mjJAC_DENSE
    o.solver = mujoco.mjtSolver.mjSOL_NEWTON
    o.tolerance, o.iterations, o.ls_tolerance = 1e-15, 100, 1e-12
    model = spec.compile()
    assert model.nv == pm.nv and model.njnt == pm.njoints - 1
    assert not np.any(model.dof_damping) and not np.any(model.dof_frictionloss)
    names = [model.joint(i).name for i in range(model.njnt)]
    assert all(model.jnt_dofadr[i] == i for i in range(model.njnt))
    pin_of_mj = np.array([pm.joints[pm.getJointId(n)].idx_v for n in names])
    return MjDevice(model, mujoco.MjData(model), pin_of_mj)
