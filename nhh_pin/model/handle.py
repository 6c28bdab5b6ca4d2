"""The pose-dependent terms of the handle that every per-cycle consumer needs, from one state.

:func:`handle_terms` reads a :class:`~nhh_pin.closed_chain.ChainState` (one kinematics pass)
and returns :class:`HandleTerms`: the handle Jacobian through the closures, the map to the
rendered directions, the gravity compensation and the handle placement. The wrench renderer,
the haptic loop, the apparent inertia and the capability analysis all take these terms, so a
cycle computes them once.

Rendered directions. The device has 4 DOF about a pivot: the handle moves along the handle
frame's ``x`` and ``y`` axes (perpendicular to the shaft) and along the shaft [m], and turns
about the shaft [rad]. ``Jt`` (4 x 4) maps ``qa_dot`` to those four rates; a wrench ``F`` on the
hand is felt only through ``F_task = Jt^-T J_h^T F`` [N, N, N, N m].
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..closed_chain import ChainState

__all__ = ["HandleTerms", "handle_terms"]

Array = NDArray[np.float64]


class HandleTerms(NamedTuple):
    """The handle's terms at one configuration.

    Attributes
    ----------
    J_h : numpy.ndarray
        (6, 4) Jacobian of the handle twist ``[v; w]`` [m/s, rad/s] in ``LOCAL_WORLD_ALIGNED``
        (origin at the handle centre, base-frame axes) with respect to ``qa_dot``.
    Jt : numpy.ndarray
        (4, 4) map from ``qa_dot`` to the rendered rates: handle velocity along the handle
        frame's ``x``, ``y`` and shaft axes [m/s], angular rate about the shaft [rad/s].
    tau_g : numpy.ndarray
        (4,) actuated efforts of the gravity compensation [N m, N m, N m, N] (zeros if not asked).
    placement : pinocchio.SE3
        Placement of the ``handle`` frame in the base frame [m].
    singularity_index : float
        Estimate (Frobenius norms, between index / 10 and index) of the parallel-singularity
        index, the inverse condition number of the passive closure Jacobian: 0 where two
        assembly modes meet.
    """

    J_h: Array
    Jt: Array
    tau_g: Array
    placement: pin.SE3
    singularity_index: float

    @property
    def shaft_axis(self) -> Array:
        """Unit vector of the shaft (handle frame ``z``), from O towards the handle (3,)."""
        return self.placement.rotation[:, 2]


def handle_terms(state: ChainState, handle_frame: int, gravity: bool = True) -> HandleTerms:
    """The :class:`HandleTerms` of ``state``'s configuration.

    Parameters
    ----------
    state : ChainState
        The chain's state at the configuration.
    handle_frame : int
        Id of the handle frame.
    gravity : bool
        Compute the gravity compensation (``S^T g``); zeros otherwise.

    Raises
    ------
    SingularConfigurationError
        At a parallel singularity (the passive closure Jacobian is singular).
    """
    J_h = state.actuated_frame_jacobian(handle_frame)
    M = state.frame_placement(handle_frame)
    R = M.rotation
    Jt = np.empty((4, 4))
    Jt[:3] = R.T @ J_h[:3]
    Jt[3] = R[:, 2] @ J_h[3:]
    tau_g = state.actuated_gravity if gravity else np.zeros(4)
    return HandleTerms(J_h, Jt, tau_g, M, state.singularity_index_estimate)
