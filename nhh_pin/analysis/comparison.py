"""Comparison of the nHH with a spherical parallel manipulator along a surgical gesture (paper §5, Figs.

19-22, Tables 3-5): trajectory files, dexterity of both devices, summary tables.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from ..kinematics import Geometry, rotation_tilt_torsion
from ..resources import gesture_path
from .dexterity import pose_dexterity
from .spm import SPM

__all__ = ["Comparison", "Trajectory", "TrajectoryError", "compare", "load_trajectory"]

Array = NDArray[np.float64]
_UNITS = {"time": {"s": 1.0}, "psi": {"deg": math.pi / 180, "rad": 1.0}, "theta": {"deg": math.pi / 180, "rad": 1.0},
          "phi": {"deg": math.pi / 180, "rad": 1.0}, "T": {"mm": 1e-3, "m": 1.0}}


class TrajectoryError(InputError):
    """A trajectory file is missing, malformed or physically impossible (the message says where)."""


@dataclass(frozen=True)
class Trajectory:
    """A surgical gesture.

    ``t`` [s], ``psi``, ``theta`` [rad] (tilt azimuth and tilt), optional ``phi`` [rad] and ``T``
    [m] (None when the file has no such column).
    """

    t: Array
    psi: Array
    theta: Array
    phi: Array | None = None
    T: Array | None = None


def load_trajectory(path: str | Path | None = None) -> Trajectory:
    """Read a gesture CSV (default: the shipped synthetic gesture).

    Lines starting with ``#`` are comments; the first other line is the header, with units in the
    names: ``time_s``, ``psi_deg`` or ``psi_rad``, ``theta_deg`` or ``theta_rad``, and optionally
    ``phi_deg``/``phi_rad`` and ``T_mm``/``T_m``. Raises :class:`TrajectoryError` on any problem.
    """
    if path is not None and not isinstance(path, (str, Path)):
        raise TrajectoryError(f"trajectory file: expected a path, got {path!r}")
    p = Path(path) if path is not None else gesture_path()
    if not p.is_file():
        raise TrajectoryError(f"trajectory file not found: {p}")
    try:
        text = p.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise TrajectoryError(f"{p}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    lines = [line for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")]
    try:
        rows = list(csv.reader(lines))
    except csv.Error as exc:
        raise TrajectoryError(f"{p}: not a CSV file the reader accepts ({exc})") from None
    if len(rows) < 3:
        raise TrajectoryError(f"{p}: expected a header and at least two samples, got {len(rows)} line(s)")
    header = [h.strip() for h in rows[0]]
    columns: dict[str, tuple[int, float]] = {}
    for k, name in enumerate(header):
        base, _, unit = name.rpartition("_")
        if base in columns:
            raise TrajectoryError(f"{p}: column {base!r} appears twice in the header {header}")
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
    if "phi" in data and np.any(np.abs(data["phi"]) >= math.pi):
        raise TrajectoryError(f"{p}: self-rotation phi must lie in (-180, 180) deg")
    if "T" in data and np.any((data["T"] <= 0) | (data["T"] > 2.0)):
        k = int(np.flatnonzero((data["T"] <= 0) | (data["T"] > 2.0))[0]) + 2
        raise TrajectoryError(f"{p}: data line {k}: translation T must lie in (0, 2] m (distance from the pivot "
                              f"to the handle), got {data['T'][k - 2]:.6g} m")
    return Trajectory(t=data["time"], psi=data["psi"], theta=data["theta"], phi=data.get("phi"), T=data.get("T"))


@dataclass(frozen=True)
class Comparison:
    """Dexterity of both devices along a trajectory at self-rotation ``phi`` [rad].

    ``mu`` and ``reachable`` per device (0 where not reachable).
    """

    t: Array
    phi: float
    mu_nhh: Array
    reach_nhh: NDArray[np.bool_]
    mu_spm: Array
    reach_spm: NDArray[np.bool_]

    def table(self) -> dict[str, tuple[float, float, float, int]]:
        """Device -> (max, min, mean) over the reachable samples and the count of unreachable ones."""
        out = {}
        for name, mu, r in (("SPM", self.mu_spm, self.reach_spm), ("nHH", self.mu_nhh, self.reach_nhh)):
            m = mu[r]
            stats = (float(m.max()), float(m.min()), float(m.mean())) if m.size else (0.0, 0.0, 0.0)
            out[name] = stats + (int((~r).sum()),)
        return out


def compare(geometry: Geometry, spm: SPM, traj: Trajectory, phi: float) -> Comparison:
    """Dexterity along ``traj`` with the self-rotation fixed at ``phi`` [rad].

    The nHH's 3-RRR (mu_P) and the SPM, both at the same tool orientation ``R = Rz(psi) Rx(theta) Rz(phi -
    psi)``.
    """
    phis = np.full_like(traj.psi, phi)
    dex = pose_dexterity(geometry, traj.psi, traj.theta, phis)
    mu_s, reach_s = spm.dexterity(rotation_tilt_torsion(traj.psi, traj.theta, phis))
    return Comparison(t=traj.t, phi=float(phi), mu_nhh=dex.mu_p, reach_nhh=dex.reachable, mu_spm=mu_s,
                      reach_spm=reach_s)
