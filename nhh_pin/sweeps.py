"""Sweeps of the task workspace: gravity-compensation torques and apparent inertia at the handle."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from .device import Device
from .workspace import cone_grid


@dataclass(frozen=True)
class GravitySweep:
    """Gravity compensation over a grid of task poses (flattened, N poses): ``psi``, ``theta``,
    ``phi`` [rad], ``T`` [m], actuated ``efforts`` (N, 4) [N m, N m, N m, N] and ``motor`` (N, 4)
    torques [N m]."""

    psi: np.ndarray
    theta: np.ndarray
    phi: np.ndarray
    T: np.ndarray
    efforts: np.ndarray
    motor: np.ndarray

    def table(self, nominal: float) -> list[dict]:
        """Per motor: max, mean and 99th percentile of |torque| [N m], the max as % of ``nominal``,
        the share of poses above ``nominal``, and the pose of the max."""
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
                  progress: bool = False) -> GravitySweep:
    """Gravity compensation at every pose of the cone x stroke x self-rotation grid."""
    d = device.design
    psi, theta = cone_grid(d, n_psi, n_theta)
    Ts = np.linspace(*d.stroke_range, n_T)
    phis = np.linspace(-d.self_rotation_max, d.self_rotation_max, n_phi)
    P, TH, PH, TT = np.meshgrid(psi[0], theta[:, 0], phis, Ts, indexing="ij")
    P, TH, PH, TT = (x.ravel() for x in (P, TH, PH, TT))
    eff = np.empty((P.size, 4))
    for i in tqdm(range(P.size), disable=not progress, desc="gravity sweep", leave=False):
        eff[i] = device.gravity_torques(device.ik(P[i], TH[i], PH[i], TT[i]), check_closure=False)
    return GravitySweep(P, TH, PH, TT, eff, eff / device.transmission.ratios)


@dataclass(frozen=True)
class InertiaMap:
    """Apparent inertia over the cone at one ``phi`` [rad] and ``T`` [m]: grids ``psi``,
    ``theta`` (n_theta, n_psi) and per pose the smallest and largest lateral apparent mass
    [kg], the axial mass [kg] and the torsional inertia [kg m^2]."""

    psi: np.ndarray
    theta: np.ndarray
    phi: float
    T: float
    lateral_min: np.ndarray
    lateral_max: np.ndarray
    axial: np.ndarray
    torsion: np.ndarray


def inertia_map(device: Device, n_psi: int = 36, n_theta: int = 7, phi: float = 0.0, T: float | None = None,
                progress: bool = False) -> InertiaMap:
    """:meth:`Device.apparent_inertia` over the cone (eigenvalues of its lateral 2 x 2 block)."""
    d = device.design
    T = 0.5 * sum(d.stroke_range) if T is None else T
    psi, theta = cone_grid(d, n_psi, n_theta)
    out = np.empty(psi.shape + (4,))
    for idx in tqdm(list(np.ndindex(psi.shape)), disable=not progress, desc="apparent inertia", leave=False):
        Lam = device.apparent_inertia(device.ik(psi[idx], theta[idx], phi, T), check_closure=False)
        lat = np.linalg.eigvalsh(Lam[:2, :2])
        out[idx] = (lat[0], lat[1], Lam[2, 2], Lam[3, 3])
    return InertiaMap(psi, theta, float(phi), float(T), *(out[..., k] for k in range(4)))


@dataclass(frozen=True)
class CapabilityMap:
    """:func:`~nhh_pin.force_feedback.force_capability` over the cone at ``phi`` [rad] and ``T``
    [m]: ``guaranteed`` and ``best`` force [N], ``axial_torque`` [N m], grids (n_theta, n_psi)."""

    psi: np.ndarray
    theta: np.ndarray
    phi: float
    T: float
    guaranteed: np.ndarray
    best: np.ndarray
    axial_torque: np.ndarray


def capability_map(device: Device, n_psi: int = 36, n_theta: int = 7, phi: float = 0.0, T: float | None = None,
                   n_directions: int = 2000, progress: bool = False) -> CapabilityMap:
    """Force capability (gravity compensation out of the budget) over the cone."""
    from .force_feedback import force_capability

    d = device.design
    T = 0.5 * sum(d.stroke_range) if T is None else T
    psi, theta = cone_grid(d, n_psi, n_theta)
    out = np.empty(psi.shape + (3,))
    for idx in tqdm(list(np.ndindex(psi.shape)), disable=not progress, desc="force capability", leave=False):
        c = force_capability(device.wrench_renderer, device.ik(psi[idx], theta[idx], phi, T), n_directions)
        out[idx] = (c.guaranteed, c.best, c.axial_torque)
    return CapabilityMap(psi, theta, float(phi), float(T), out[..., 0], out[..., 1], out[..., 2])
