"""Sweeps of the task workspace: gravity-compensation torques and apparent inertia at the handle."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .._progress import progress
from ..model import Device
from .workspace import cone_grid

__all__ = ["GravitySweep", "InertiaMap", "gravity_sweep", "inertia_map"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class GravitySweep:
    """Gravity compensation over a grid of task poses (flattened, N poses).

    ``psi``, ``theta``, ``phi`` [rad], ``T`` [m], actuated ``efforts`` (N, 4) [N m, N m, N m, N] and
    ``motor`` (N, 4) torques [N m].
    """

    psi: Array
    theta: Array
    phi: Array
    T: Array
    efforts: Array
    motor: Array

    def table(self, nominal: float) -> list[dict[str, float]]:
        """One row per motor, for the rating ``nominal`` [N m].

        Max, mean and 99th percentile of |torque| [N m], the max as % of ``nominal``, the share
        of poses above ``nominal``, and the pose of the max.
        """
        rows = []
        for k in range(4):
            a = np.abs(self.motor[:, k])
            i = int(np.argmax(a))
            rows.append({"motor": k + 1, "max": float(a[i]), "mean": float(a.mean()), "p99": float(np.percentile(a, 99)),
                         "percent": 100 * float(a[i]) / nominal, "over_rating": float(np.mean(a > nominal)),
                         "psi_deg": math.degrees(self.psi[i]), "theta_deg": math.degrees(self.theta[i]),
                         "phi_deg": math.degrees(self.phi[i]), "T_mm": 1000 * self.T[i]})
        return rows


def gravity_sweep(device: Device, n_psi: int = 36, n_theta: int = 7, n_T: int = 3, n_phi: int = 5,
                  show_progress: bool = False) -> GravitySweep:
    """Gravity compensation at every pose of the cone x stroke x self-rotation grid."""
    d = device.design
    psi, theta = cone_grid(d.workspace, n_psi, n_theta)
    Ts = np.linspace(*d.stroke_range, n_T)
    phis = np.linspace(-d.self_rotation_max, d.self_rotation_max, n_phi)
    P, TH, PH, TT = np.meshgrid(psi[0], theta[:, 0], phis, Ts, indexing="ij")
    P, TH, PH, TT = (x.ravel() for x in (P, TH, PH, TT))
    eff = np.empty((P.size, 4))
    for i in progress(range(P.size), show_progress, "gravity sweep"):
        eff[i] = device.gravity_torques(device.ik(P[i], TH[i], PH[i], TT[i]), check_closure=False)
    return GravitySweep(P, TH, PH, TT, eff, eff / device.transmission.ratios)


@dataclass(frozen=True)
class InertiaMap:
    """Apparent inertia over the cone at one ``phi`` [rad] and ``T`` [m].

    Grids ``psi``, ``theta`` (n_theta, n_psi) and per pose the smallest and largest lateral apparent mass
    [kg], the axial mass [kg] and the torsional inertia [kg m^2].
    """

    psi: Array
    theta: Array
    phi: float
    T: float
    lateral_min: Array
    lateral_max: Array
    axial: Array
    torsion: Array


def inertia_map(device: Device, n_psi: int = 36, n_theta: int = 7, phi: float = 0.0, T: float | None = None,
                show_progress: bool = False) -> InertiaMap:
    """:meth:`Device.apparent_inertia` over the cone (eigenvalues of its lateral 2 x 2 block)."""
    d = device.design
    T = d.workspace.mid_stroke if T is None else T
    psi, theta = cone_grid(d.workspace, n_psi, n_theta)
    out = np.empty(psi.shape + (4,))
    for idx in progress(list(np.ndindex(psi.shape)), show_progress, "apparent inertia"):
        Lam = device.apparent_inertia(device.ik(float(psi[idx]), float(theta[idx]), phi, T), check_closure=False)
        lat = np.linalg.eigvalsh(Lam[:2, :2])
        out[idx] = (lat[0], lat[1], Lam[2, 2], Lam[3, 3])
    return InertiaMap(psi, theta, float(phi), float(T), *(out[..., k] for k in range(4)))
