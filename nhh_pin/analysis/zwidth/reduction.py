"""The nHH reduced to one rendered direction at one pose: the 1-DoF device of the theory.

The handle's rendered coordinates (:mod:`nhh_pin.model.handle`): displacements along the handle frame's ``x``
and ``y`` (lateral, perpendicular to the shaft) and along the shaft (axial) [m], and the rotation about the shaft
(torsion) [rad], with ``Jt`` (4 x 4) their Jacobian in the actuated rates. A motion along direction ``i`` alone
(the other three coordinates still) is ``qa_dot = Jt^-1 e_i`` per unit rate, the tree's rates ``S qa_dot``, and

* mass: ``(Jt^-T S^T M S Jt^-1)_ii`` (:meth:`Device.apparent_inertia <nhh_pin.Device.apparent_inertia>`, the
  rotor inertia included) [kg, or kg m^2 for the torsion];
* viscous friction: ``sum_j b_j (S qa_dot)_j^2`` and Coulomb friction ``sum_j c_j |(S qa_dot)_j|`` over the tree's
  joints (the twin's friction is per tree joint, the motors' reflected through the capstans): the power each
  dissipates per unit rate, and per unit rate squared;
* encoder resolution: the largest step of the direction's reading ``Jt[i] qa`` along that motion, when the
  counts of every encoder that moves change at once (encoders calibrated at the pose do: at home all three
  revolute encoders turn together in torsion), ``sum_j |Jt[i, j]| resolution_j`` over the joints with
  ``qa_dot_j != 0`` [m, or rad].

The reduction holds the other directions still; a hand that leaves them free feels a smaller mass
(``1 / (Lambda^-1)_ii``), which the full twin's maps measure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...closed_chain.friction import friction_arrays
from ...errors import InputError, SingularConfigurationError
from ...hardware.encoders import Encoders
from ...hardware.twin_errors import TwinDraw
from ...model import Device
from .one_dof import OneDofDevice

__all__ = ["DIRECTIONS", "PoseReduction", "friction_arrays", "reduce_along", "reduce_pose", "reduce_to_direction"]

#: The rendered directions and their index in the handle's coordinates.
DIRECTIONS = {"lateral": 0, "lateral_y": 1, "axial": 2, "torsion": 3}


@dataclass(frozen=True)
class PoseReduction:
    """The four rendered directions at one pose (module docstring), before a friction is chosen.

    Attributes
    ----------
    mass : numpy.ndarray
        Apparent mass per direction (4,) [kg x 3, kg m^2].
    joint_rates : numpy.ndarray
        Tree velocities per unit rate of each direction (4, nv) [rad/s or m/s per m/s or rad/s].
    resolution : numpy.ndarray
        Largest step of each direction's reading for one count of the moving encoders (4,) [m x 3, rad].
    """

    mass: NDArray[np.float64]
    joint_rates: NDArray[np.float64]
    resolution: NDArray[np.float64]


def reduce_pose(device: Device, q: ArrayLike, encoders: Encoders | None = None) -> PoseReduction:
    """The mass, the tree rates and the encoder step of every rendered direction at ``q`` (one kinematics pass).

    Raises
    ------
    SingularConfigurationError
        At a parallel or serial singularity.
    """
    terms = device.terms(q, gravity=False)
    S = device.velocity_map(q)
    try:
        rates = np.linalg.solve(terms.Jt, np.eye(4))   # column i: qa_dot of direction i
    except np.linalg.LinAlgError as exc:
        raise SingularConfigurationError("the handle Jacobian is singular here: no reduction") from exc
    res = (Encoders.for_device(device) if encoders is None else encoders).resolution
    step = np.empty(4)
    for i in range(4):
        moving = np.abs(rates[:, i]) > 1e-9 * float(np.max(np.abs(rates[:, i])))
        step[i] = float(np.sum((np.abs(terms.Jt[i]) * res)[moving]))
    return PoseReduction(np.diag(device.apparent_inertia(q)).copy(), (S @ rates).T.copy(), step)


def reduce_to_direction(device: Device, q: ArrayLike, direction: str, draw: TwinDraw,
                        encoders: Encoders | None = None) -> OneDofDevice:
    """The 1-DoF device along ``direction`` (:data:`DIRECTIONS`) at ``q``, with the friction of the twin ``draw``.

    ``encoders``: the resolutions (default :meth:`Encoders.for_device <nhh_pin.hardware.Encoders.for_device>`: 4096
    counts per motor turn). Module docstring for the formulas; the twin's inertias are not used (the device's model
    is what the controller and the maps know). ``draw`` may be any friction with per-tree-joint ``coulomb`` and
    ``viscous`` arrays (nv,) (a :class:`~nhh_pin.closed_chain.friction.JointFriction`).

    Raises
    ------
    InputError
        An unknown direction, a draw of another size.
    SingularConfigurationError
        At a parallel or serial singularity.
    """
    if direction not in DIRECTIONS:
        raise InputError(f"direction: expected one of {sorted(DIRECTIONS)}, got {direction!r}")
    return reduce_along(device, q, np.eye(4)[DIRECTIONS[direction]], draw, encoders)


def reduce_along(device: Device, q: ArrayLike, w: ArrayLike, draw: TwinDraw,
                 encoders: Encoders | None = None) -> OneDofDevice:
    """The 1-DoF device along the unit vector ``w`` (4,) of the rendered coordinates at ``q``.

    ``w``: a wall's normal in the handle frame, ``(R^T n, 0)``; ``(0, 0, 0, 1)``, the torsion; or a motion that mixes
    them (the least-dissipating motion of a wall, :func:`~nhh_pin.control.stiffness.least_friction`): its coordinate
    then counts metres and radians together, and the mass, friction and step are per unit of it.

    The module docstring's formulas with ``qa_dot = Jt^-1 w``: mass ``w^T Lambda w``, the friction of the tree rates
    ``S qa_dot``, and the step of the reading ``w . (Jt qa)``.

    Raises
    ------
    InputError
        ``w`` not a unit vector of 4; a draw of another size.
    SingularConfigurationError
        At a parallel or serial singularity.
    """
    w = np.asarray(w, dtype=float)
    if w.shape != (4,) or not np.all(np.isfinite(w)) or abs(float(np.linalg.norm(w)) - 1.0) > 1e-9:
        raise InputError(f"w: expected a unit vector of 4 (rendered coordinates), got {w.tolist()}")
    coulomb, viscous = friction_arrays(draw, device.model.nv)
    terms = device.terms(q, gravity=False)
    S = device.velocity_map(q)
    try:
        qa_dot = np.linalg.solve(terms.Jt, w)
    except np.linalg.LinAlgError as exc:
        raise SingularConfigurationError("the handle Jacobian is singular here: no reduction") from exc
    v = S @ qa_dot
    res = (Encoders.for_device(device) if encoders is None else encoders).resolution
    moving = np.abs(qa_dot) > 1e-9 * float(np.max(np.abs(qa_dot)))
    step = float(np.sum((np.abs(w @ terms.Jt) * res)[moving]))
    mass = float(w @ device.apparent_inertia(q) @ w)
    return OneDofDevice(mass, float(np.sum(viscous * v * v)), float(np.sum(coulomb * np.abs(v))), step)

