"""Comparison of the nHH with a spherical parallel manipulator along a surgical gesture (paper §5,
Figs. 19-22, Tables 3-5): trajectory files, dexterity of both devices, summary tables."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .design import Design
from .dexterity import pose_dexterity
from .errors import InputError
from .kinematics import rotation_tilt_torsion
from .spm import SPM

GESTURE_FILE = Path(__file__).resolve().parent / "data" / "gesture.csv"
#: The paper's Tables 3-5: self-rotation [deg] -> device -> (max, min, mean) dexterity.
PAPER_TABLES = {
    0.0: {"SPM": (0.3838, 0.1258, 0.3001), "nHH": (0.5581, 0.4223, 0.5071)},
    50.0: {"SPM": (0.1455, 0.0087, 0.0924), "nHH": (0.5962, 0.4744, 0.5536)},
    -10.0: {"SPM": (0.3920, 0.1255, 0.3016), "nHH": (0.4495, 0.3412, 0.4066)},
}
_UNITS = {"time": {"s": 1.0}, "psi": {"deg": math.pi / 180, "rad": 1.0}, "theta": {"deg": math.pi / 180, "rad": 1.0},
          "phi": {"deg": math.pi / 180, "rad": 1.0}, "T": {"mm": 1e-3, "m": 1.0}}


class TrajectoryError(InputError):
    """A trajectory file is missing, malformed or physically impossible (the message says where)."""


@dataclass(frozen=True)
class Trajectory:
    """A gesture: ``t`` [s], ``psi``, ``theta`` [rad] (tilt azimuth and tilt), optional ``phi``
    [rad] and ``T`` [m] (None when the file has no such column)."""

    t: np.ndarray
    psi: np.ndarray
    theta: np.ndarray
    phi: np.ndarray | None = None
    T: np.ndarray | None = None


def load_trajectory(path: str | Path | None = None) -> Trajectory:
    """Read a gesture CSV (default: the shipped synthetic gesture).

    Lines starting with ``#`` are comments; the first other line is the header, with units in the
    names: ``time_s``, ``psi_deg`` or ``psi_rad``, ``theta_deg`` or ``theta_rad``, and optionally
    ``phi_deg``/``phi_rad`` and ``T_mm``/``T_m``. Raises :class:`TrajectoryError` on any problem.
    """
    p = Path(path) if path is not None else GESTURE_FILE
    if not p.is_file():
        raise TrajectoryError(f"trajectory file not found: {p}")
    with open(p, newline="") as f:
        rows = [r for r in csv.reader(line for line in f if line.strip() and not line.lstrip().startswith("#"))]
    if len(rows) < 3:
        raise TrajectoryError(f"{p}: expected a header and at least two samples, got {len(rows)} line(s)")
    header = [h.strip() for h in rows[0]]
    columns: dict[str, tuple[int, float]] = {}
    for k, name in enumerate(header):
        base, _, unit = name.rpartition("_")
        if base in _UNITS:
            if unit not in _UNITS[base]:
                raise TrajectoryError(f"{p}: column {name!r} has unit {unit!r}; expected one of "
                                      f"{[base + '_' + u for u in _UNITS[base]]}")
            columns[base] = (k, _UNITS[base][unit])
    missing = [c for c in ("time", "psi", "theta") if c not in columns]
    if missing:
        raise TrajectoryError(f"{p}: missing column(s) {missing}; expected time_s, psi_deg, theta_deg "
                              f"[, phi_deg, T_mm] (got {header})")
    data = {}
    for base, (k, scale) in columns.items():
        values = []
        for line_no, row in enumerate(rows[1:], start=2):
            try:
                x = float(row[k])
            except (IndexError, ValueError) as exc:
                raise TrajectoryError(f"{p}: data line {line_no}, column {header[k]!r}: expected a number, "
                                      f"got {row[k] if k < len(row) else 'nothing'!r}") from exc
            if not math.isfinite(x):
                raise TrajectoryError(f"{p}: data line {line_no}, column {header[k]!r}: non-finite value {x}")
            values.append(x * scale)
        data[base] = np.array(values)
    if np.any(np.diff(data["time"]) <= 0):
        k = int(np.flatnonzero(np.diff(data["time"]) <= 0)[0]) + 3
        raise TrajectoryError(f"{p}: time must increase strictly (data line {k})")
    if np.any((data["theta"] < 0) | (data["theta"] >= math.pi / 2)):
        raise TrajectoryError(f"{p}: tilt theta must lie in [0, 90) deg")
    return Trajectory(t=data["time"], psi=data["psi"], theta=data["theta"], phi=data.get("phi"), T=data.get("T"))


@dataclass(frozen=True)
class Comparison:
    """Dexterity of both devices along a trajectory at self-rotation ``phi`` [rad]: ``mu`` and
    ``reachable`` per device (0 where not reachable)."""

    t: np.ndarray
    phi: float
    mu_nhh: np.ndarray
    reach_nhh: np.ndarray
    mu_spm: np.ndarray
    reach_spm: np.ndarray

    def table(self) -> dict:
        """device -> (max, min, mean) over the reachable samples and the count of unreachable ones."""
        out = {}
        for name, mu, r in (("SPM", self.mu_spm, self.reach_spm), ("nHH", self.mu_nhh, self.reach_nhh)):
            m = mu[r]
            stats = (float(m.max()), float(m.min()), float(m.mean())) if m.size else (0.0, 0.0, 0.0)
            out[name] = stats + (int((~r).sum()),)
        return out


def compare(design: Design, spm: SPM, traj: Trajectory, phi: float) -> Comparison:
    """Dexterity along ``traj`` with the self-rotation fixed at ``phi`` [rad]: the nHH's 3-RRR
    (mu_P) and the SPM, both at the same tool orientation ``R = Rz(psi) Rx(theta) Rz(phi - psi)``."""
    phis = np.full_like(traj.psi, phi)
    dex = pose_dexterity(design, traj.psi, traj.theta, phis)
    mu_s, reach_s = spm.dexterity(rotation_tilt_torsion(traj.psi, traj.theta, phis))
    return Comparison(t=traj.t, phi=float(phi), mu_nhh=dex.mu_p, reach_nhh=dex.reachable, mu_spm=mu_s,
                      reach_spm=reach_s)
