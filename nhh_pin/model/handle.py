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

Near a parallel singularity. The gravity compensation ``S^T g`` grows without bound and changes
sign across a singular root (``S`` involves the inverse of the passive closure Jacobian). With a
:class:`SingularityBlend`, the compensation blends smoothly from the exact one (index above
``full``) into its damped-least-squares version (index at or below ``zero``), which stays bounded
and continuous across the root: the command cannot flip between opposite limits between two
nearby poses. ``HandleTerms.fade`` is the same smooth factor, 1 above ``full`` and 0 at ``zero``,
by which the loop scales the rendered wrench.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..closed_chain import ChainState
from ..errors import InputError

__all__ = ["HandleTerms", "SingularityBlend", "handle_terms", "smoothstep"]

Array = NDArray[np.float64]


def smoothstep(x: float) -> float:
    """``3 x^2 - 2 x^3`` on [0, 1], 0 below, 1 above: a C1 ramp."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    return x * x * (3.0 - 2.0 * x)


@dataclass(frozen=True)
class SingularityBlend:
    """How the handle terms behave near a parallel singularity (indices: the Frobenius estimate).

    Parameters
    ----------
    zero : float
        Index at and below which ``fade = 0`` and the gravity compensation is the damped one.
    full : float
        Index at and above which ``fade = 1`` and the compensation is exact.
    damping : float
        Relative damping of the damped least squares (``lambda = damping |J_p|_F``).
    """

    zero: float = 2e-4
    full: float = 2e-3
    damping: float = 2e-3

    def __post_init__(self) -> None:
        if not (0.0 <= self.zero < self.full and math.isfinite(self.full) and self.damping > 0):
            raise InputError(f"SingularityBlend: expected 0 <= zero < full and damping > 0, got {self}")

    def fade(self, index: float) -> float:
        """The smooth factor in [0, 1] at a singularity index ``index``."""
        return smoothstep((index - self.zero) / (self.full - self.zero))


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
    fade : float
        The rendering factor in [0, 1] of the :class:`SingularityBlend` (1 without one).
    """

    J_h: Array
    Jt: Array
    tau_g: Array
    placement: pin.SE3
    singularity_index: float
    fade: float = 1.0

    @property
    def shaft_axis(self) -> Array:
        """Unit vector of the shaft (handle frame ``z``), from O towards the handle (3,)."""
        return self.placement.rotation[:, 2]


def handle_terms(state: ChainState, handle_frame: int, gravity: bool = True,
                 blend: SingularityBlend | None = None) -> HandleTerms:
    """The :class:`HandleTerms` of ``state``'s configuration.

    Parameters
    ----------
    state : ChainState
        The chain's state at the configuration.
    handle_frame : int
        Id of the handle frame.
    gravity : bool
        Compute the gravity compensation (``S^T g``); zeros otherwise.
    blend : SingularityBlend, optional
        Blend the compensation into its damped version near parallel singularities and report
        the rendering ``fade`` (module docstring); without it the compensation is exact.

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
    index = state.singularity_index_estimate
    fade = 1.0 if blend is None else blend.fade(index)
    if not gravity:
        tau_g = np.zeros(4)
    elif blend is None or fade >= 1.0:
        tau_g = state.actuated_gravity
    else:
        g = state.generalized_gravity
        damped = state.damped_project(g, blend.damping)
        tau_g = damped if fade <= 0.0 else fade * state.actuated_gravity + (1.0 - fade) * damped
    return HandleTerms(J_h, Jt, tau_g, M, index, fade)
