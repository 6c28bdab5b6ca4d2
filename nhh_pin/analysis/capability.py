"""Force capability of the device over its workspace, with the motor budget left after gravity.

Wrenches are ``[f; m]`` [N, N m] on the hand at the handle centre in base-frame axes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .._progress import progress
from ..model import Device, HandleTerms
from .workspace import cone_grid

__all__ = ["Capability", "CapabilityMap", "capability_map", "force_capability"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Capability:
    """Force capability at one pose, gravity compensation taken out of the motor budget.

    ``guaranteed`` [N], the largest force the handle can apply in every direction of the 3D force space
    (lateral and axial, zero torque); ``best`` [N], the largest in its best direction; ``axial_torque`` [N
    m], the largest torque about the shaft in both senses (zero force).
    """

    guaranteed: float
    best: float
    axial_torque: float


def _fibonacci_sphere(n: int) -> Array:
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    r = np.sqrt(1 - z * z)
    a = math.pi * (1 + 5**0.5) * k
    return np.stack([r * np.cos(a), r * np.sin(a), z], axis=1)


def force_capability(terms: HandleTerms, limits: Array, ratios: Array, n_directions: int = 2000) -> Capability:
    """:class:`Capability` at a pose, for motor ``limits`` (4,) [N m] and transmission ``ratios`` (4,).

    For a task-space direction ``u`` the motor torques are linear in the magnitude, so its
    largest value is where the first motor meets its remaining budget; the minimum over
    ``n_directions`` directions (a Fibonacci sphere) estimates the guaranteed force from above.
    """
    Jt, tau_g = terms.Jt, terms.tau_g
    lim = np.asarray(limits, dtype=float)
    g_m = np.clip(tau_g / ratios, -lim, lim)
    lb, ub = -lim - g_m, lim - g_m

    def reach(U: Array) -> Array:  # U (n, 4) task wrenches of unit size -> the largest scale of each
        C = (U @ Jt) / ratios  # motor torques per unit: tau = Jt^T F_task
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(C > 0, ub / C, np.where(C < 0, lb / C, np.inf))
        return np.maximum(s.min(axis=1), 0.0)

    dirs = _fibonacci_sphere(n_directions)
    f = reach(np.hstack([dirs, np.zeros((n_directions, 1))]))
    t = reach(np.array([[0, 0, 0, 1.0], [0, 0, 0, -1.0]]))
    return Capability(guaranteed=float(f.min()), best=float(f.max()), axial_torque=float(t.min()))


@dataclass(frozen=True)
class CapabilityMap:
    """:func:`force_capability` over the cone at ``phi`` [rad] and ``T`` [m].

    ``guaranteed`` and ``best`` force [N], ``axial_torque`` [N m], grids (n_theta, n_psi).
    """

    psi: Array
    theta: Array
    phi: float
    T: float
    guaranteed: Array
    best: Array
    axial_torque: Array


def capability_map(device: Device, n_psi: int = 36, n_theta: int = 7, phi: float = 0.0, T: float | None = None,
                   n_directions: int = 2000, show_progress: bool = False) -> CapabilityMap:
    """Force capability (gravity compensation out of the budget, nominal motor limits) over the cone."""
    d = device.design
    tr = device.transmission
    T = d.workspace.mid_stroke if T is None else T
    psi, theta = cone_grid(d.workspace, n_psi, n_theta)
    out = np.empty(psi.shape + (3,))
    for idx in progress(list(np.ndindex(psi.shape)), show_progress, "force capability"):
        terms = device.terms(device.ik(float(psi[idx]), float(theta[idx]), phi, T), check_closure=False)
        c = force_capability(terms, tr.nominal, tr.ratios, n_directions)
        out[idx] = (c.guaranteed, c.best, c.axial_torque)
    return CapabilityMap(psi, theta, float(phi), float(T), out[..., 0], out[..., 1], out[..., 2])
