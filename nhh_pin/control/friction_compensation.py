"""Friction compensation at the handle: the wrench that pays the device's own joint friction along the motion.

A friction model per tree joint (Coulomb ``c`` [N m or N], viscous ``b`` [N m s/rad or N s/m]: an identification's
:class:`~nhh_pin.model.IdentifiedModel`, a twin's draw) costs, at the tree rates ``v = S qa_dot`` (``S`` the tree's
velocity map), the joint efforts ``tau_f = c tanh(v / v_c) + b v``. The motor torques that pay it are
``tau_a = S^T tau_f`` (virtual work: ``tau_a . qa_dot = tau_f . v``). :class:`FrictionCompensation` renders them as
a handle wrench, so that the loop's safety layer, fade and renderer apply to it as to any environment: in the
rendered coordinates (handle-frame lateral x, y, shaft; torsion about the shaft) the force is
``f = Jt^-T S^T tau_f`` (4,), put in the base frame at the handle centre (the two moments across the shaft are
zero: through the remote centre they do no work the motors can deliver apart from the lateral force's).

**It is positive feedback, and nothing here knows whether a hand holds the handle.** Paying all of the device's
friction leaves a released handle gliding; paying more (a model above the device's, or ``fraction`` too high) gives
it negative damping and a push along its motion, and it runs on to the edge of the workspace, where the loop's
range checks fault and release the motors (measured on the realistic twin by an independent review: a model 1.5x the
twin's at ``fraction`` 0.8 drove a released handle axially into the end of the stroke at 0.23 m/s; the twin's own
friction at 0.8, and the identified friction at 0.8, stop it). Hence ``fraction`` (default 0.8: the margin for the
model's error), and the compensation fades out between ``fade_speed`` and twice it (0.4-0.8 m/s at the handle;
3-6 rad/s about the shaft): it never pushes a handle faster than that. The Coulomb term is smoothed with ``v_c``
(defaults 0.05 rad/s on a revolute joint, 5 mm/s on a prismatic one), not the plant's stiction velocity (1e-4);
one encoder count through the loop's velocity filter is of that order (0.17 rad/s, 3.2 mm/s), so a hand holding
still with a 0.5 mm tremor gets up to 0.57 N of buzz (0.26 N with 0.3 rad/s and 30 mm/s, at the price of twice the
force felt in motion). With a :class:`~nhh_pin.control.StiffnessCap` in the safety layer, make the cap with the
friction the compensation leaves (:meth:`FrictionCompensation.remaining`): the cap counts on the device's viscous
friction, which this pays back. Each call costs a velocity map and the handle terms (~80 us: the loop's cycle goes
from ~20 to ~105 us median).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..closed_chain import ChainState
from ..closed_chain.friction import JointFriction, friction_arrays
from ..errors import InputError, SingularConfigurationError
from ..model import Device
from ..model.handle import handle_terms
from ..validation import as_positive, as_vector
from .environments import Environment, HandleState

__all__ = ["FrictionCompensation", "JointFrictionLeft", "joint_friction_efforts"]

Vector = NDArray[np.float64]

#: Handle speed [m/s] and rate about the shaft [rad/s] from which the compensation fades (to none at twice them).
FADE_SPEED = 0.4
FADE_RATE = 3.0
#: Default smoothing velocity of the compensation's Coulomb term: revolute [rad/s], prismatic [m/s] joints.
SMOOTHING_REVOLUTE = 0.05
SMOOTHING_PRISMATIC = 5e-3


def joint_friction_efforts(v: ArrayLike, coulomb: ArrayLike, viscous: ArrayLike, smoothing: ArrayLike) -> Vector:
    """``c tanh(v / v_c) + b v`` (nv,) [N m or N] at the tree rates ``v`` (nv,) [rad/s or m/s].

    The friction :class:`~nhh_pin.closed_chain.friction.JointFriction` opposes to ``v``, with ``v_c`` its
    regularisation velocity.
    """
    model = JointFriction(np.asarray(coulomb, dtype=float), np.asarray(viscous, dtype=float),
                          np.asarray(smoothing, dtype=float))
    return -model.efforts(np.asarray(v, dtype=float))


def rendered_force(Jt: Vector, tau_a: Vector, what: str) -> Vector:
    """``f = Jt^-T tau_a`` (4,) [N x 3, N m]: the rendered force whose motor torques are ``tau_a`` (4,).

    Raises
    ------
    SingularConfigurationError
        ``Jt`` (4, 4) is singular (the message names ``what`` is not rendered).
    """
    try:
        f = np.asarray(np.linalg.solve(Jt.T, tau_a), dtype=np.float64)
    except np.linalg.LinAlgError as exc:
        raise SingularConfigurationError(f"the handle Jacobian is singular here: no {what}") from exc
    if not np.all(np.isfinite(f)):
        raise SingularConfigurationError(f"the handle Jacobian is singular here: no {what}")
    return f


def speed_fade(Jt: Vector, qa_dot: Vector, fade_speed: float, fade_rate: float) -> float:
    """In [0, 1]: full below ``fade_speed`` [m/s] at the handle and ``fade_rate`` [rad/s] about the shaft, none at twice.

    The handle-frame velocity and the rate about the shaft are ``Jt @ qa_dot``; the two fades multiply.
    """
    rates = Jt @ qa_dot
    return (min(1.0, max(0.0, 2.0 - float(np.linalg.norm(rates[:3])) / fade_speed))
            * min(1.0, max(0.0, 2.0 - abs(float(rates[3])) / fade_rate)))


def base_frame_wrench(R: Vector, f: Vector) -> Vector:
    """The wrench (6,) [N, N m] in the base frame at the handle centre of the rendered force ``f`` (4,).

    ``f`` is the handle-frame force (lateral x, y, shaft) and the moment about the shaft; ``R`` (3, 3) the handle's
    rotation (its third column the shaft). The two moments across the shaft are zero.
    """
    return np.r_[R @ f[:3], f[3] * R[:, 2]]


def _read_only(a: Vector) -> Vector:
    a = np.array(a, dtype=np.float64)
    a.flags.writeable = False
    return a


def _smoothing(value: object, nv: int) -> Vector:
    """``v_c`` (nv,) [rad/s or m/s] from one value or one per tree joint, each finite and > 0."""
    try:
        a = np.array(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InputError(f"smoothing: expected {nv} values [rad/s or m/s] per tree joint, got {value!r}") from exc
    if a.size == 1:
        a = np.full(nv, float(a[0]))
    if a.shape != (nv,) or not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise InputError(f"smoothing: expected {nv} finite values > 0 [rad/s or m/s] per tree joint, got {a.tolist()}")
    return _read_only(a)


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
    fade_speed : float
        [m/s]: the compensation fades linearly from full at this handle speed to none at twice it.
    fade_rate : float
        [rad/s]: likewise with the handle's rate about the shaft.
    """

    def __init__(self, device: Device, friction: object, environment: Environment | None = None,
                 fraction: float = 0.8, smoothing: ArrayLike | None = None, fade_speed: float = FADE_SPEED,
                 fade_rate: float = FADE_RATE) -> None:
        if not isinstance(device, Device):
            raise InputError(f"device: expected an nhh_pin.Device, got {type(device).__name__}")
        model = device.model
        nv = model.nv
        self.device = device
        coulomb, viscous = friction_arrays(friction, nv)
        self.coulomb, self.viscous = _read_only(coulomb), _read_only(viscous)
        if smoothing is None:
            kinds = [j.shortname() for j in model.joints][1:]
            smoothing = [SMOOTHING_PRISMATIC if "P" in k.replace("JointModel", "") else SMOOTHING_REVOLUTE
                         for k in kinds]
        self.smoothing = _smoothing(smoothing, nv)
        if isinstance(fraction, bool) or not isinstance(fraction, (int, float)) or not 0.0 <= fraction <= 1.0:
            raise InputError(f"fraction: expected a number in [0, 1], got {fraction!r}")
        self.fraction = float(fraction)
        if environment is not None and not callable(getattr(environment, "wrench", None)):
            raise InputError(f"environment: expected an Environment (a wrench(state) method) or None, got {environment!r}")
        self.environment = environment
        self.fade_speed = as_positive(fade_speed, "fade_speed", "m/s")
        self.fade_rate = as_positive(fade_rate, "fade_rate", "rad/s")
        self._state = ChainState(device.chain)
        self._model = JointFriction(self.coulomb, self.viscous, self.smoothing)

    def __repr__(self) -> str:
        return f"FrictionCompensation({self.fraction:g} of the model, on {self.environment!r})"

    def remaining(self, friction: object | None = None) -> JointFrictionLeft:
        """The friction per tree joint left on a device whose own is ``friction`` (default: the model's).

        ``b - fraction b_model``, and likewise for the Coulomb terms: signed. A negative value is a joint the
        compensation makes active (it pays more than the device loses there); a
        :class:`~nhh_pin.control.StiffnessCap` made with it refuses it, as it should.

        What a :class:`~nhh_pin.control.StiffnessCap` must be made with when the loop also runs this compensation:
        the viscous friction the cap counts on is the part not paid back.
        """
        c, b = (self.coulomb, self.viscous) if friction is None else friction_arrays(friction, self.coulomb.size)
        return JointFrictionLeft(c - self.fraction * self.coulomb, b - self.fraction * self.viscous)

    def compensation(self, q: ArrayLike, qa_dot: ArrayLike) -> Vector:
        """The compensating wrench (6,) [N, N m] (base frame, at the handle centre) at ``q`` and motor rates ``qa_dot``.

        ``fraction`` of the model's, times the speed fade (:attr:`fade_speed`, :attr:`fade_rate`).

        Raises
        ------
        InputError
            ``q`` or ``qa_dot`` (4,) [rad/s x 3, m/s] not finite or of the wrong size.
        SingularConfigurationError
            The handle Jacobian ``Jt`` is singular at ``q``.
        """
        q = as_vector(q, self.device.model.nq, "q")
        qa_dot = as_vector(qa_dot, 4, "qa_dot [rad/s x 3, m/s]")
        state = self._state.update(q)   # one kinematics pass for the terms and the velocity map
        terms = handle_terms(state, self.device.handle_frame, gravity=False)
        S = state.velocity_map
        tau_a = -S.T @ self._model.efforts(S @ qa_dot)
        f = rendered_force(terms.Jt, tau_a, "friction compensation")
        fade = speed_fade(terms.Jt, qa_dot, self.fade_speed, self.fade_rate)
        return base_frame_wrench(terms.placement.rotation, self.fraction * fade * f)

    def wrench(self, state: HandleState) -> Vector:
        """The environment's wrench plus :meth:`compensation` at ``state`` (6,) [N, N m]."""
        F = self.compensation(state.q, state.qa_dot)
        if self.environment is not None:
            F = F + np.asarray(self.environment.wrench(state), dtype=float).reshape(6)
        return F
