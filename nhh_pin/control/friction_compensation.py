"""Friction compensation at the handle: the wrench that pays the device's own joint friction along the motion.

A friction model per tree joint (Coulomb ``c`` [N m or N], viscous ``b`` [N m s/rad or N s/m]: an identification's
:class:`~nhh_pin.model.IdentifiedModel`, a twin's draw) costs, at the tree rates ``v = S qa_dot`` (``S`` the tree's
velocity map), the joint efforts ``tau_f = c tanh(v / v_c) + b v``. The motor torques that pay it are
``tau_a = S^T tau_f`` (virtual work: ``tau_a . qa_dot = tau_f . v``). :class:`FrictionCompensation` renders them as
a handle wrench, so that the loop's safety layer, fade and renderer apply to it as to any environment: in the
rendered coordinates (handle-frame lateral x, y, shaft; torsion about the shaft) the force is
``f = Jt^-T S^T tau_f`` (4,), put in the base frame at the handle centre (the two moments across the shaft are
zero: through the remote centre they do no work the motors can deliver apart from the lateral force's).

**It is positive feedback.** Compensating more viscous friction than the device has gives it negative damping, and
a Coulomb term switched by a noisy velocity chatters. ``fraction`` (default 0.8) compensates part of the model, and
``v_c`` is a smoothing velocity far above the encoder's noise (defaults: 0.05 rad/s on a revolute joint, 5 mm/s on a
prismatic one), not the plant's stiction velocity: below it the compensation fades linearly to zero. With a
:class:`~nhh_pin.control.StiffnessCap` in the safety layer, make the cap with the friction the compensation leaves
(:meth:`FrictionCompensation.remaining`): the cap counts on the device's viscous friction, which this pays back.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..closed_chain import ChainState
from ..errors import InputError, SingularConfigurationError
from ..model import Device
from .environments import Environment, HandleState

__all__ = ["FrictionCompensation", "JointFrictionLeft", "joint_friction_efforts"]

Vector = NDArray[np.float64]

#: Default smoothing velocity of the compensation's Coulomb term: revolute [rad/s], prismatic [m/s] joints.
SMOOTHING_REVOLUTE = 0.05
SMOOTHING_PRISMATIC = 5e-3


def joint_friction_efforts(v: ArrayLike, coulomb: ArrayLike, viscous: ArrayLike, smoothing: ArrayLike) -> Vector:
    """``c tanh(v / v_c) + b v`` (nv,) [N m or N] at the tree rates ``v`` (nv,) [rad/s or m/s]."""
    v = np.asarray(v, dtype=float)
    return np.asarray(coulomb) * np.tanh(v / np.asarray(smoothing)) + np.asarray(viscous) * v


def _per_joint(value: object, nv: int, name: str, unit: str, positive: bool = False) -> Vector:
    try:
        a = np.array(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: expected {nv} values [{unit}] per tree joint, got {value!r}") from exc
    if a.size == 1:
        a = np.full(nv, float(a[0]))
    if a.shape != (nv,) or not np.all(np.isfinite(a)) or np.any(a <= 0 if positive else a < 0):
        raise InputError(f"{name}: expected {nv} finite values {'> 0' if positive else '>= 0'} [{unit}] per tree "
                         f"joint, got {a.tolist()}")
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class JointFrictionLeft:
    """Friction per tree joint (nv,): ``coulomb`` [N m or N], ``viscous`` [N m s/rad or N s/m]."""

    coulomb: Vector
    viscous: Vector


class FrictionCompensation:
    """An environment plus the wrench that pays ``fraction`` of a joint friction model (module docstring).

    Parameters
    ----------
    device : Device
        The controller's model (its chain gives the velocity map, its terms ``Jt``).
    friction : object
        ``coulomb`` (nv,) [N m or N] and ``viscous`` (nv,) [N m s/rad or N s/m] per tree joint.
    environment : Environment, optional
        What else is rendered (None: free space). Its declared impedance is what the stiffness cap sees.
    fraction : float
        In [0, 1]: the part of the model compensated.
    smoothing : float or array (nv,), optional
        ``v_c`` [rad/s or m/s] of the Coulomb term (default: per joint type, module docstring).
    """

    def __init__(self, device: Device, friction: object, environment: Environment | None = None,
                 fraction: float = 0.8, smoothing: ArrayLike | None = None) -> None:
        if not isinstance(device, Device):
            raise InputError(f"device: expected an nhh_pin.Device, got {type(device).__name__}")
        model = device.model
        nv = model.nv
        self.device = device
        self.coulomb = _per_joint(getattr(friction, "coulomb", None), nv, "friction.coulomb", "N m or N")
        self.viscous = _per_joint(getattr(friction, "viscous", None), nv, "friction.viscous", "N m s/rad or N s/m")
        if smoothing is None:
            kinds = [j.shortname() for j in model.joints][1:]
            smoothing = [SMOOTHING_PRISMATIC if "P" in k.replace("JointModel", "") else SMOOTHING_REVOLUTE
                         for k in kinds]
        self.smoothing = _per_joint(smoothing, nv, "smoothing", "rad/s or m/s", positive=True)
        if isinstance(fraction, bool) or not isinstance(fraction, (int, float)) or not 0.0 <= fraction <= 1.0:
            raise InputError(f"fraction: expected a number in [0, 1], got {fraction!r}")
        self.fraction = float(fraction)
        if environment is not None and not callable(getattr(environment, "wrench", None)):
            raise InputError(f"environment: expected an Environment (a wrench(state) method) or None, got {environment!r}")
        self.environment = environment
        self._state = ChainState(device.chain)

    def __repr__(self) -> str:
        return f"FrictionCompensation({self.fraction:g} of the model, on {self.environment!r})"

    def remaining(self, friction: object | None = None) -> JointFrictionLeft:
        """The friction per tree joint left on a device whose own is ``friction`` (default: the model's).

        ``max(b - fraction b_model, 0)``, and likewise for the Coulomb terms.

        What a :class:`~nhh_pin.control.StiffnessCap` must be made with when the loop also runs this compensation:
        the viscous friction the cap counts on is the part not paid back.
        """
        nv = self.coulomb.size
        c = self.coulomb if friction is None else _per_joint(getattr(friction, "coulomb", None), nv,
                                                             "friction.coulomb", "N m or N")
        b = self.viscous if friction is None else _per_joint(getattr(friction, "viscous", None), nv,
                                                             "friction.viscous", "N m s/rad or N s/m")
        return JointFrictionLeft(np.maximum(c - self.fraction * self.coulomb, 0.0),
                                 np.maximum(b - self.fraction * self.viscous, 0.0))

    def compensation(self, q: ArrayLike, qa_dot: ArrayLike) -> Vector:
        """The compensating wrench (6,) [N, N m] (base frame, at the handle centre) at ``q`` and motor rates ``qa_dot``.

        Raises
        ------
        SingularConfigurationError
            The handle Jacobian ``Jt`` is singular at ``q``.
        """
        q = np.asarray(q, dtype=float)
        S = self._state.update(q).velocity_map
        terms = self.device.terms(q, check_closure=False, gravity=False)
        tau_a = S.T @ joint_friction_efforts(S @ np.asarray(qa_dot, dtype=float), self.coulomb, self.viscous,
                                             self.smoothing)
        try:
            f = np.linalg.solve(terms.Jt.T, tau_a)
        except np.linalg.LinAlgError as exc:
            raise SingularConfigurationError("the handle Jacobian is singular here: no friction compensation") from exc
        if not np.all(np.isfinite(f)):
            raise SingularConfigurationError("the handle Jacobian is singular here: no friction compensation")
        R = terms.placement.rotation
        return self.fraction * np.r_[R @ f[:3], f[3] * R[:, 2]]

    def wrench(self, state: HandleState) -> Vector:
        """The environment's wrench plus :meth:`compensation` at ``state`` (6,) [N, N m]."""
        F = self.compensation(state.q, state.qa_dot)
        if self.environment is not None:
            F = F + np.asarray(self.environment.wrench(state), dtype=float).reshape(6)
        return F
