"""Kinematic calibration from static poses: the encoder offsets, the IMU's bias and mounting, the 3-RRR's geometry.

The readings at a static pose ``k`` (their model, stated):

* **encoders**: ``qa_read = Q(qa_true + delta)``, ``delta`` (4,) the encoder offsets [rad, rad, rad, m]
  and ``Q`` the encoders' quantisation: :meth:`~nhh_pin.hardware.Encoders.to_joint` of integer counts
  is the lower edge of the count's interval (``direction * resolution``, the signed ``quantum``), so
  ``qa_read + quantum / 2`` is centred on ``qa_true + delta`` (a uniform error of ``|quantum| / sqrt(12)``);
* **IMU** (:class:`~nhh_pin.hardware.SimulatedIMU`'s model): ``R_meas = Exp(b) Exp(n) R_shaft(qa_true) Exp(a)``,
  all in the base frame: ``b`` the bias (3, rotation vector [rad]) on the base side (the residual
  alignment of the IMU's reference frame to the base and its drift), ``a`` the IMU's alignment on the
  shaft (3, rotation vector [rad], shaft frame: its mounting), ``n`` white noise. The IMU has no rate
  output here (no gyro bias to estimate): its bias is an orientation bias. A base-side "alignment" and
  the base-side orientation bias are one and the same constant rotation of every reading (no
  experiment separates them): ``b`` is their product;
* ``R_shaft`` is the 3-RRR's forward kinematics for the geometry ``L1, L2, L3, a, H``, the base and
  the platform joints' angles (:class:`~nhh_pin.kinematics.Geometry`), through the serial chain (the
  shaft from the pivot O through the platform centre, its roll set by the platform's universal joint).

:func:`calibrate` fits ``delta``, ``b``, ``a`` and optionally the geometry by nonlinear least squares
(:func:`scipy.optimize.least_squares`, Levenberg-Marquardt, a central-difference Jacobian) on the
residuals ``log3(R_meas R_pred^T)`` (3 per pose, base frame [rad]). Before that it decides what the
readings can identify, in two steps:

1. **structural** (:func:`identifiability`): on a rich reference pose set of the nominal device, each
   candidate parameter in priority order is kept unless its (column-scaled) Jacobian column is a
   combination of the kept ones: no pose set can identify it. The stroke's offset (the IMU on the shaft
   does not see the stroke), the common scale of the 3-RRR's lengths (orientations do not change when
   every length scales: ``H`` fixed) and the common rotation of the base joints about the cone axis (the
   three revolute offsets and the bias about ``z`` take it up: ``base_angle1`` fixed) are found so.
   They stay at their prior values and are reported with the reason (:class:`NotIdentifiable`);
2. **the pose set**: the remaining columns' singular values at the solution; a rank-deficient pose set
   (too few distinct poses, all at one tilt, ...) raises :class:`~nhh_pin.errors.IdentifiabilityError`
   naming the unseen combination.

The 95 % intervals are ``t(0.975, dof) sigma sqrt(diag((J^T J)^-1))`` with the residuals' variance
``sigma^2 = |r|^2 / dof`` (``dof = 3 N - estimated parameters``).

:func:`pose_plan` spreads calibration poses over the workspace away from parallel singularities;
:func:`collect_readings` reads the encoders and the IMU at them on a :class:`~nhh_pin.hardware.SimulatedDevice`
(held in a fixture, or driven there and held by a :class:`~nhh_pin.control.PositionLoop`);
:func:`with_encoder_offsets` writes the result into an :class:`~nhh_pin.model.IdentifiedModel`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pinocchio as pin
import scipy.optimize
import scipy.stats
from numpy.typing import ArrayLike, NDArray

from ..control import PositionLoop, PositionSettings
from ..errors import AssemblyError, ConvergenceError, IdentifiabilityError, InputError, NhhError
from ..hardware import DeployedLoop, Encoders, Reading, SimulatedDevice
from ..kinematics import Geometry, parse_shaft_orientation
from ..kinematics.rrr import RRRConstants, reduced_determinant, solve_reduced
from ..kinematics.serial import rotation_from_platform
from ..model import Device, IdentifiedModel
from .static import EXPERIMENT_SINGULARITY_INDEX

__all__ = ["CALIBRATION_PARAMETERS", "GEOMETRY_PARAMETERS", "CalibrationReadings", "CalibrationResult", "NotIdentifiable",
           "calibrate", "collect_readings", "identifiability", "pose_plan", "with_encoder_offsets"]

Array = NDArray[np.float64]

#: The parameters always fitted: the encoder offsets [rad x 3, m], the IMU's bias [rad] (rotation vector,
#: base frame) and its alignment [rad] (rotation vector, shaft frame).
CALIBRATION_PARAMETERS = ("offset_theta1", "offset_theta2", "offset_theta3", "offset_T",
                          "imu_bias_x", "imu_bias_y", "imu_bias_z", "imu_align_x", "imu_align_y", "imu_align_z")
#: The 3-RRR's geometric parameters that may be fitted too [m x 5, rad x 6], in the priority order of the
#: structural analysis (a parameter later in the list is the one left out of a combination).
GEOMETRY_PARAMETERS = ("L1", "L2", "L3", "a", "base_angle2", "base_angle3", "platform_angle1", "platform_angle2",
                       "platform_angle3", "H", "base_angle1")
_UNITS = {**{n: "rad" for n in CALIBRATION_PARAMETERS}, "offset_T": "m", "L1": "m", "L2": "m", "L3": "m", "a": "m",
          "H": "m", **{f"{k}_angle{i}": "rad" for k in ("base", "platform") for i in (1, 2, 3)}}
#: Central-difference steps of the Jacobian, per unit.
_STEP = {"rad": 1e-6, "m": 1e-7}
#: A column whose residual after projection on the kept ones is below this fraction of its norm is a
#: combination of them (a structural non-identifiability; finite differences are good to ~1e-9).
_DEPENDENT = 1e-6
#: Singular-value ratio below which the pose set is rank-deficient.
_RANK_TOL = 1e-7
#: Fractions of a pose's tilt and self-rotation at which :func:`pose_plan` checks the way from the home.
_PATH = (0.0, 0.25, 0.5, 0.75, 1.0)
#: The position loop's settings for calibration moves: gentle (a calibration is not in a hurry).
_GENTLE = PositionSettings(handle_speed=0.05, torsion_speed=0.4, max_velocity=(1.0, 1.0, 1.0, 0.1),
                           max_acceleration=(5.0, 5.0, 5.0, 0.5), max_jerk=(100.0, 100.0, 100.0, 10.0),
                           min_singularity_index=EXPERIMENT_SINGULARITY_INDEX)
#: Residual [rad] per component given to a pose whose kinematics does not close at a trial step.
_PENALTY = 1.0


# ---------------------------------------------------------------------------- readings
@dataclass(frozen=True, eq=False)
class CalibrationReadings:
    """Encoder and IMU readings at ``N`` static poses (what :func:`calibrate` fits).

    Attributes
    ----------
    encoders : numpy.ndarray
        (N, 4) actuated joint values read [rad, rad, rad, m] (:meth:`~nhh_pin.hardware.Encoders.to_joint`;
        the mean over the pose's samples).
    imu : numpy.ndarray
        (N, 3, 3) the IMU's orientation readings, base frame (the chordal mean over the pose's samples).
    quantum : numpy.ndarray
        (4,) signed joint value of one count, ``direction * resolution`` [rad x 3, m]: a reading is the
        lower edge of its count (0: readings not quantised).
    samples : int
        Readings averaged per pose.
    q_true : numpy.ndarray, optional
        (N, nq) the plant's configurations, from a simulation (checks only: :func:`calibrate` never reads it).
    skipped : tuple of int
        Indices of the planned poses left out (:func:`collect_readings`: no move to them the position loop accepts).
    """

    encoders: Array
    imu: Array
    quantum: Array = field(default_factory=lambda: np.zeros(4))
    samples: int = 1
    q_true: Array | None = None
    skipped: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        enc = np.array(self.encoders, dtype=float)
        imu = np.array(self.imu, dtype=float)
        quantum = np.array(self.quantum, dtype=float)
        if enc.ndim != 2 or enc.shape[1] != 4:
            raise InputError(f"CalibrationReadings.encoders: expected (N, 4) joint values, got shape {enc.shape}")
        if imu.shape != (enc.shape[0], 3, 3):
            raise InputError(f"CalibrationReadings.imu: expected ({enc.shape[0]}, 3, 3) rotations, got shape {imu.shape}")
        if quantum.shape != (4,) or not np.all(np.isfinite(quantum)):
            raise InputError(f"CalibrationReadings.quantum: expected 4 finite values, got {self.quantum!r}")
        bad_enc = np.flatnonzero(~np.all(np.isfinite(enc), axis=1))
        if bad_enc.size:
            raise InputError(f"CalibrationReadings.encoders: non-finite readings at pose(s) {bad_enc.tolist()} "
                             f"(first: {enc[bad_enc[0]].tolist()})")
        bad_imu = np.flatnonzero(~np.all(np.isfinite(imu), axis=(1, 2)))
        if bad_imu.size:
            raise InputError(f"CalibrationReadings.imu: non-finite readings at pose(s) {bad_imu.tolist()}")
        for k, R in enumerate(imu):
            if not (np.abs(R.T @ R - np.eye(3)).max() <= 1e-6 and np.linalg.det(R) > 0):
                raise InputError(f"CalibrationReadings.imu: reading {k} is not a rotation matrix")
        if isinstance(self.samples, bool) or not isinstance(self.samples, (int, np.integer)) or self.samples < 1:
            raise InputError(f"CalibrationReadings.samples: expected an integer >= 1, got {self.samples!r}")
        object.__setattr__(self, "encoders", enc)
        object.__setattr__(self, "imu", imu)
        object.__setattr__(self, "quantum", quantum)
        if self.q_true is not None:
            object.__setattr__(self, "q_true", np.array(self.q_true, dtype=float))

    @property
    def n_poses(self) -> int:
        """N."""
        return int(self.encoders.shape[0])

    @property
    def centred(self) -> Array:
        """(N, 4) the readings at the centre of their counts, ``encoders + quantum / 2`` [rad x 3, m]."""
        return self.encoders + 0.5 * self.quantum


def mean_rotation(rotations: ArrayLike) -> Array:
    """The chordal mean (3, 3) of rotations (M, 3, 3): the rotation nearest their arithmetic mean."""
    U, _, Vt = np.linalg.svd(np.asarray(rotations, dtype=float).mean(axis=0))
    D = np.diag([1.0, 1.0, float(np.sign(np.linalg.det(U @ Vt)))])
    return np.asarray(U @ D @ Vt)


# ---------------------------------------------------------------------------- the model
def _geometry_values(geometry: Geometry) -> dict[str, float]:
    out = {"L1": geometry.L1, "L2": geometry.L2, "L3": geometry.L3, "a": geometry.a, "H": geometry.H}
    for i in range(3):
        out[f"base_angle{i + 1}"] = float(geometry.base_angles[i])
        out[f"platform_angle{i + 1}"] = float(geometry.platform_angles[i])
    return {k: float(v) for k, v in out.items()}


def _geometry_of(nominal: Geometry, values: dict[str, float]) -> Geometry:
    return dataclasses.replace(
        nominal, L1=values["L1"], L2=values["L2"], L3=values["L3"], a=values["a"], H=values["H"],
        base_angles=tuple(values[f"base_angle{i}"] for i in (1, 2, 3)),  # type: ignore[arg-type]
        platform_angles=tuple(values[f"platform_angle{i}"] for i in (1, 2, 3)))  # type: ignore[arg-type]


def _constants(g: Geometry) -> RRRConstants:
    """The closure kernel's constants of ``g`` (not cached: the fit visits many geometries)."""
    A = g.base_points()
    c = [(g.L3 * math.cos(a), g.L3 * math.sin(a)) for a in g.platform_angles]
    v = tuple((c[k][0] - c[0][0], c[k][1] - c[0][1]) for k in (1, 2))
    return RRRConstants(A=tuple((float(x), float(y)) for x, y in A),  # type: ignore[arg-type]
                        v=v, alpha=tuple(float(a) for a in g.platform_angles),  # type: ignore[arg-type]
                        L1=float(g.L1), L2=float(g.L2), L3=float(g.L3))


class _Model:
    """The readings' model for one pose set: parameters -> predicted IMU orientations -> residuals."""

    def __init__(self, nominal: Geometry, readings: CalibrationReadings, seeds: Array) -> None:
        self.nominal = nominal
        self.base = _geometry_values(nominal)
        self.theta = readings.centred[:, :3]
        self.R_meas = readings.imu
        self.seeds = seeds  # (N, 2) leg-1 distal and platform angles of each pose's assembly mode [rad]
        k0 = _constants(nominal)
        self.det_sign = np.array([np.sign(reduced_determinant(k0, t, b, p)) for t, (b, p) in zip(self.theta, seeds)])

    def values(self, names: tuple[str, ...], x: Array) -> dict[str, float]:
        vals = {n: 0.0 for n in CALIBRATION_PARAMETERS} | dict(self.base)
        for n, v in zip(names, x):
            vals[n] = vals[n] + float(v)
        return vals

    def predict(self, vals: dict[str, float]) -> tuple[list[Array | None], list[tuple[float, float] | None]]:
        """The shaft orientations (without the IMU's rotations) and reduced coordinates per pose (None: not closed)."""
        g = _geometry_of(self.nominal, vals)
        k = _constants(g)
        delta = np.array([vals["offset_theta1"], vals["offset_theta2"], vals["offset_theta3"]])
        rotations: list[Array | None] = []
        reduced: list[tuple[float, float] | None] = []
        for theta, (b0, p0), sign in zip(self.theta - delta, self.seeds, self.det_sign):
            sol = solve_reduced(k, theta, float(b0), float(p0))
            if sol is None or np.sign(reduced_determinant(k, theta, *sol)) != sign:
                rotations.append(None)
                reduced.append(None)
                continue
            beta1, phi = sol
            c1x = k.A[0][0] + k.L1 * math.cos(theta[0]) + k.L2 * math.cos(beta1)
            c1y = k.A[0][1] + k.L1 * math.sin(theta[0]) + k.L2 * math.sin(beta1)
            P = (c1x - k.L3 * math.cos(phi + k.alpha[0]), c1y - k.L3 * math.sin(phi + k.alpha[0]))
            rotations.append(rotation_from_platform(g.H, P, phi))
            reduced.append(sol)
        return rotations, reduced

    def residuals(self, names: tuple[str, ...], x: Array) -> Array:
        vals = self.values(names, x)
        B = pin.exp3(np.array([vals["imu_bias_x"], vals["imu_bias_y"], vals["imu_bias_z"]]))
        A = pin.exp3(np.array([vals["imu_align_x"], vals["imu_align_y"], vals["imu_align_z"]]))
        rotations, _ = self.predict(vals)
        r = np.empty((len(rotations), 3))
        for i, (R, Rm) in enumerate(zip(rotations, self.R_meas)):
            r[i] = _PENALTY if R is None else pin.log3(Rm @ (B @ R @ A).T)
        return r.ravel()

    def jacobian(self, names: tuple[str, ...], x: Array) -> Array:
        cols = []
        for j, n in enumerate(names):
            h = _STEP[_UNITS[n]]
            dx = np.zeros_like(x)
            dx[j] = h
            cols.append((self.residuals(names, x + dx) - self.residuals(names, x - dx)) / (2.0 * h))
        return np.stack(cols, axis=1)


def _seeds(device: Device, readings: CalibrationReadings, geometry: Geometry) -> Array:
    """Each pose's assembly mode (nominal model, the readings as they are): the one nearest the IMU's reading."""
    kin = device.kinematics
    out = np.empty((readings.n_poses, 2))
    for i, (qa, R) in enumerate(zip(readings.centred, readings.imu)):
        measured = parse_shaft_orientation(R, tolerance=1e-6)
        starts = kin.seeds_from_orientation(qa, measured)
        modes = kin.assembly_modes(qa, starts)
        if modes:
            errors = [measured.angle_to(kin.shaft_rotation(q)) for q in modes]
            out[i] = kin.reduced(modes[int(np.argmin(errors))])
        elif starts[0].size:  # the readings, offsets included, leave the joint limits: the IMU's platform pose
            out[i] = starts[0][0], starts[1][0]
        else:
            raise AssemblyError(f"pose {i}: the IMU's reading does not point the shaft towards the 3-RRR plane "
                                f"and the readings {np.round(qa, 6).tolist()} do not assemble the closed chain")
    return out


# ---------------------------------------------------------------------------- identifiability
@dataclass(frozen=True)
class NotIdentifiable:
    """A parameter the readings cannot identify, kept at its prior value.

    Attributes
    ----------
    name : str
        The parameter.
    combination : dict of str to float
        Its Jacobian column as a combination of the kept parameters' (unit-scaled columns; empty when no
        reading depends on it at all).
    reason : str
        Why, in words.
    """

    name: str
    combination: dict[str, float]
    reason: str


def _reason(name: str, combination: dict[str, float]) -> str:
    if name == "offset_T" and not combination:
        return ("the stroke slides the handle along the shaft without turning it: the IMU on the shaft cannot see "
                "the stroke's encoder offset (it needs a position reference: the homing fixture or an end stop); "
                "kept at its prior value")
    if not combination:
        return "no reading depends on it; kept at its prior value"
    if name == "H" and any(n in combination for n in ("L1", "L2", "L3", "a")):
        return ("the readings are orientations: scaling every length of the 3-RRR (L1, L2, L3, a, H) together changes "
                "none of them; H is kept at its nominal value and sets the scale")
    if name == "base_angle1" and any(n.startswith(("offset_theta", "base_angle")) for n in combination):
        return ("turning the whole 3-RRR about the cone axis (every base joint by the same angle) is the same as "
                "changing the three revolute offsets and the IMU's bias about z by that angle; base_angle1 is kept "
                "at its nominal value and defines the base frame's x axis")
    terms = ", ".join(f"{v:+.3g} {n}" for n, v in sorted(combination.items(), key=lambda t: -abs(t[1]))[:6])
    return f"its Jacobian column is a combination of the kept parameters' ({terms}): kept at its prior value"


def _select(J: Array, names: tuple[str, ...]) -> tuple[list[int], list[NotIdentifiable]]:
    """Greedy rank selection in ``names``' order: keep a column unless it is a combination of the kept ones."""
    norms = np.linalg.norm(J, axis=0)
    scale = max(float(norms.max()), 1e-300)
    kept: list[int] = []
    dropped: list[NotIdentifiable] = []
    for j, n in enumerate(names):
        if norms[j] <= 1e-9 * scale:
            dropped.append(NotIdentifiable(n, {}, _reason(n, {})))
            continue
        col = J[:, j] / norms[j]
        if kept:
            B = J[:, kept] / norms[kept]
            coef, *_ = np.linalg.lstsq(B, col, rcond=None)
            rel = float(np.linalg.norm(col - B @ coef))
            if rel < _DEPENDENT:
                comb = {names[kept[i]]: float(c) for i, c in enumerate(coef) if abs(c) > 1e-6}
                dropped.append(NotIdentifiable(n, comb, _reason(n, comb)))
                continue
        kept.append(j)
    return kept, dropped


def _reference_readings(device: Device, n: int = 48) -> CalibrationReadings:
    q = [device.ik(*p) for p in pose_plan(device, n, path_check=False)]
    return CalibrationReadings(np.array([device.actuated(x) for x in q]),
                               np.array([device.kinematics.shaft_rotation(x) for x in q]))


def _candidates(geometry: bool | tuple[str, ...]) -> tuple[str, ...]:
    if geometry is True:
        geo: tuple[str, ...] = GEOMETRY_PARAMETERS
    elif geometry is False:
        geo = ()
    elif isinstance(geometry, (tuple, list)) and all(isinstance(g, str) for g in geometry):
        unknown = sorted(set(geometry) - set(GEOMETRY_PARAMETERS))
        if unknown:
            raise InputError(f"geometry: unknown parameters {unknown}; expected a subset of {GEOMETRY_PARAMETERS}")
        geo = tuple(g for g in GEOMETRY_PARAMETERS if g in geometry)
    else:
        raise InputError(f"geometry: expected True, False or a tuple of names from {GEOMETRY_PARAMETERS}, got {geometry!r}")
    return CALIBRATION_PARAMETERS + geo


def identifiability(device: Device, geometry: bool | tuple[str, ...] = False
                    ) -> tuple[tuple[str, ...], tuple[NotIdentifiable, ...]]:
    """The structurally identifiable parameters, and the others with their reasons (module docstring).

    Parameters
    ----------
    device : Device
        The nominal device (its design's geometry).
    geometry : bool or tuple of str
        Also the 3-RRR's geometric parameters: all of :data:`GEOMETRY_PARAMETERS` (True), none (False) or these.

    Returns
    -------
    tuple
        ``(identifiable names, not identifiable)``, on 48 poses of :func:`pose_plan` of the nominal
        device with exact readings: what no pose set identifies.
    """
    if not isinstance(device, Device):
        raise InputError(f"device: expected an nhh_pin.Device, got {type(device).__name__}")
    names = _candidates(geometry)
    ref = _reference_readings(device)
    model = _Model(device.design.geometry, ref, _seeds(device, ref, device.design.geometry))
    J = model.jacobian(names, np.zeros(len(names)))
    kept, dropped = _select(J, names)
    return tuple(names[j] for j in kept), tuple(dropped)


# ---------------------------------------------------------------------------- the estimate
@dataclass(frozen=True, eq=False)
class CalibrationResult:
    """What :func:`calibrate` found.

    Attributes
    ----------
    names : tuple of str
        Every candidate parameter (:data:`CALIBRATION_PARAMETERS`, then the geometric ones asked for).
    units : tuple of str
        Their units ("rad" or "m").
    prior : numpy.ndarray
        Their prior values (0 for offsets and IMU rotations, the nominal geometry) [rad or m].
    values : numpy.ndarray
        The estimates (the prior for those not identifiable) [rad or m].
    half_width : numpy.ndarray
        95 % half-widths [rad or m] (``inf`` for those not identifiable: the data say nothing of them).
    estimated : numpy.ndarray
        Whether each was estimated (bool).
    not_identifiable : tuple of NotIdentifiable
        The others, each with its reason.
    correlation : numpy.ndarray
        (estimated, estimated) correlation of the estimates.
    singular_values : numpy.ndarray
        Singular values of the column-scaled Jacobian at the solution, largest first.
    sigma : float
        Residual standard deviation per component [rad], ``sqrt(|r|^2 / dof)``.
    dof : int
        ``3 N - estimated``.
    n_poses : int
        N.
    quantum : numpy.ndarray
        (4,) the readings' signed quantum [rad x 3, m].
    geometry : Geometry
        The 3-RRR geometry with the estimated parameters.
    nfev : int
        Residual evaluations of the solver (Jacobians not counted).
    compute_time : float
        Wall time of :func:`calibrate` [s].
    """

    names: tuple[str, ...]
    units: tuple[str, ...]
    prior: Array
    values: Array
    half_width: Array
    estimated: NDArray[np.bool_]
    not_identifiable: tuple[NotIdentifiable, ...]
    correlation: Array
    singular_values: Array
    sigma: float
    dof: int
    n_poses: int
    quantum: Array
    geometry: Geometry
    nfev: int
    compute_time: float

    def value(self, name: str) -> float:
        """The estimate of ``name`` [rad or m]."""
        return float(self.values[self._index(name)])

    def interval(self, name: str) -> tuple[float, float]:
        """The 95 % interval of ``name`` [rad or m] (infinite if not identifiable)."""
        i = self._index(name)
        return float(self.values[i] - self.half_width[i]), float(self.values[i] + self.half_width[i])

    def _index(self, name: str) -> int:
        if name not in self.names:
            raise InputError(f"parameter: expected one of {self.names}, got {name!r}")
        return self.names.index(name)

    @property
    def encoder_offset(self) -> Array:
        """(4,) the offsets ``delta`` [rad x 3, m]: the encoders read ``Q(true + delta)`` (the stroke's at its prior)."""
        return self.values[:4].copy()

    @property
    def reading_offset(self) -> Array:
        """(4,) what the encoders read minus the true joint value, on average [rad x 3, m]: ``delta - quantum / 2``.

        :attr:`IdentifiedModel.encoder_offset <nhh_pin.model.IdentifiedModel.encoder_offset>`'s meaning:
        ``reading - reading_offset`` is centred on the true joint value.
        """
        return self.values[:4] - 0.5 * self.quantum

    @property
    def imu_bias(self) -> Array:
        """(3,) the IMU's bias, rotation vector [rad], base frame."""
        return self.values[4:7].copy()

    @property
    def imu_alignment(self) -> Array:
        """(3,) the IMU's alignment on the shaft, rotation vector [rad], shaft frame."""
        return self.values[7:10].copy()

    def correct_imu(self, R_meas: ArrayLike) -> Array:
        """The shaft orientation (3, 3) an IMU reading ``R_meas`` (3, 3) stands for: ``Exp(-b) R_meas Exp(-a)``."""
        R = np.asarray(R_meas, dtype=float)
        return np.asarray(pin.exp3(-self.imu_bias) @ R @ pin.exp3(-self.imu_alignment))

    def summary(self) -> dict[str, object]:
        """Plain numbers (JSON-ready): estimates and half-widths per parameter, the rest in SI units."""
        est = [n for n, e in zip(self.names, self.estimated) if e]
        corr = self.correlation
        pairs = sorted(((abs(corr[i, j]), est[i], est[j], corr[i, j]) for i in range(len(est))
                        for j in range(i + 1, len(est))), reverse=True)[:5]
        return {"n_poses": self.n_poses, "sigma_rad": self.sigma, "dof": self.dof, "compute_time_s": self.compute_time,
                "estimates": {n: {"value": float(v), "half_width_95": float(h), "unit": u}
                              for n, v, h, u, e in zip(self.names, self.values, self.half_width, self.units,
                                                       self.estimated) if e},
                "not_identifiable": {x.name: x.reason for x in self.not_identifiable},
                "condition": float(self.singular_values[0] / self.singular_values[-1]),
                "largest_correlations": [(a, b, float(c)) for _, a, b, c in pairs]}


def calibrate(device: Device, readings: CalibrationReadings, geometry: bool | tuple[str, ...] = False,
              min_poses: int = 6) -> CalibrationResult:
    """Fit the encoder offsets, the IMU's bias and alignment (and the geometry) to ``readings`` (module docstring).

    Parameters
    ----------
    device : Device
        The nominal model (its design's geometry is the prior).
    readings : CalibrationReadings
        The readings at ``N`` static poses.
    geometry : bool or tuple of str
        Also fit the 3-RRR's geometric parameters (:func:`identifiability`: the structurally
        unidentifiable ones stay nominal).
    min_poses : int
        Fewest poses accepted (>= 3; the fit needs ``3 N`` > the estimated parameters too).

    Returns
    -------
    CalibrationResult

    Raises
    ------
    InputError
        Not a device or readings, or fewer poses than ``min_poses`` or than the parameters need.
    IdentifiabilityError
        The pose set's Jacobian is rank-deficient in the identifiable parameters (carries the unseen
        combinations).
    ConvergenceError
        The least squares did not converge, or a pose's kinematics does not close at the solution.
    AssemblyError
        A pose's readings do not assemble the closed chain.
    """
    t0 = time.perf_counter()
    if not isinstance(device, Device):
        raise InputError(f"device: expected an nhh_pin.Device, got {type(device).__name__}")
    if not isinstance(readings, CalibrationReadings):
        raise InputError(f"readings: expected CalibrationReadings, got {type(readings).__name__}")
    if isinstance(min_poses, bool) or not isinstance(min_poses, (int, np.integer)) or min_poses < 3:
        raise InputError(f"min_poses: expected an integer >= 3, got {min_poses!r}")
    names = _candidates(geometry)
    identifiable, dropped = identifiability(device, geometry)
    n = readings.n_poses
    if n < min_poses or 3 * n <= len(identifiable):
        raise InputError(f"readings: {n} poses, expected at least {max(min_poses, len(identifiable) // 3 + 1)} "
                         f"(3 residuals per pose for {len(identifiable)} parameters, and min_poses = {min_poses})")
    nominal = device.design.geometry
    model = _Model(nominal, readings, _seeds(device, readings, nominal))
    x0 = np.zeros(len(identifiable))
    sol = scipy.optimize.least_squares(lambda x: model.residuals(identifiable, x), x0,
                                       jac=lambda x: model.jacobian(identifiable, x), method="lm", x_scale="jac",
                                       xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=200)
    if sol.status <= 0:
        raise ConvergenceError(f"calibration: the least squares stopped without converging ({sol.message})")
    vals = model.values(identifiable, sol.x)
    rotations, _ = model.predict(vals)
    open_poses = [i for i, R in enumerate(rotations) if R is None]
    if open_poses:
        raise ConvergenceError(f"calibration: the kinematics does not close at the solution for pose(s) {open_poses}")
    r = model.residuals(identifiable, sol.x)
    J = model.jacobian(identifiable, sol.x)
    norms = np.linalg.norm(J, axis=0)
    _, s, Vt = np.linalg.svd(J / norms, full_matrices=False)
    if s[-1] < _RANK_TOL * s[0]:
        null = [dict(zip(identifiable, (float(v) for v in Vt[k]))) for k in range(len(s)) if s[k] < _RANK_TOL * s[0]]
        worst = ", ".join(f"{c:+.2f} {nm}" for nm, c in sorted(null[0].items(), key=lambda t: -abs(t[1]))[:5])
        raise IdentifiabilityError(f"calibration: the {n} poses do not identify {len(null)} combination(s) of the "
                                   f"parameters (singular values down to {s[-1] / s[0]:.1e} of the largest; first: "
                                   f"{worst}); spread the poses over the tilt, azimuth and self-rotation",
                                   null, s.tolist())
    dof = 3 * n - len(identifiable)
    sigma = float(np.sqrt(r @ r / dof))
    Js = J / norms
    cov_s = np.linalg.inv(Js.T @ Js)
    cov = sigma ** 2 * cov_s / np.outer(norms, norms)
    sd = np.sqrt(np.diag(cov))
    t = float(scipy.stats.t.ppf(0.975, dof))
    prior = np.array([model.values((), np.zeros(0))[nm] for nm in names])
    values = np.array([vals[nm] for nm in names])
    half = np.full(len(names), math.inf)
    estimated = np.array([nm in identifiable for nm in names])
    for k, nm in enumerate(identifiable):
        half[names.index(nm)] = t * sd[k]
    corr = cov / np.outer(sd, sd)
    quantum = readings.quantum.copy()
    return CalibrationResult(names, tuple(_UNITS[nm] for nm in names), prior, values, half, estimated, dropped, corr,
                             s, sigma, dof, n, quantum, _geometry_of(nominal, vals), int(sol.nfev),
                             time.perf_counter() - t0)


def with_encoder_offsets(model: IdentifiedModel, result: CalibrationResult) -> IdentifiedModel:
    """A copy of ``model`` with :attr:`CalibrationResult.reading_offset` as its ``encoder_offset`` [rad x 3, m].

    The stroke's offset, which orientation readings cannot identify, is its prior (0) less half a quantum.
    """
    if not isinstance(model, IdentifiedModel):
        raise InputError(f"model: expected an IdentifiedModel, got {type(model).__name__}")
    if not isinstance(result, CalibrationResult):
        raise InputError(f"result: expected a CalibrationResult, got {type(result).__name__}")
    note = f"encoder offsets: kinematic calibration on {result.n_poses} static poses"
    return dataclasses.replace(model, encoder_offset=result.reading_offset,
                               source=f"{model.source}; {note}" if model.source else note)


# ---------------------------------------------------------------------------- the experiment
def pose_plan(device: Device, n: int, min_index: float = 1e-2, tilt_share: float = 0.9, phi_share: float = 0.8,
              seed: int = 0, path_check: bool = True) -> list[tuple[float, float, float, float]]:
    """``n`` static task poses ``(psi, theta, phi, T)`` [rad, rad, rad, m] spread over the workspace.

    Shaft directions on a sunflower spiral over the cone up to ``tilt_share`` of its half-angle (equal
    solid angle per pose), the self-rotation by a van der Corput sequence over ``+-phi_share`` of its
    range, ``T`` mid-stroke (the readings do not depend on it). A pose is kept if every pose
    ``(psi, s1 theta, s2 phi)``, ``s1, s2`` in ``0, 0.25, ..., 1``, is at least ``min_index`` from a parallel
    singularity (:meth:`~nhh_pin.Device.parallel_singularity_index`): the pose and any monotone move to it
    from the home are clear (``path_check=False``: the pose alone, enough for a fixture). Otherwise it is
    replaced by a random one of the same tilt (``seed``).
    """
    if not isinstance(device, Device):
        raise InputError(f"device: expected an nhh_pin.Device, got {type(device).__name__}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= 10_000:
        raise InputError(f"n: expected an integer in [1, 10000], got {n!r}")
    for name, v in (("tilt_share", tilt_share), ("phi_share", phi_share)):
        if not (isinstance(v, (int, float)) and not isinstance(v, bool) and 0 < v <= 1):
            raise InputError(f"{name}: expected a value in (0, 1], got {v!r}")
    w = device.design.workspace
    rng = np.random.default_rng(seed)
    cos_max = math.cos(tilt_share * w.cone_half_angle)
    golden = math.pi * (3.0 - math.sqrt(5.0))
    out = []
    for k in range(n):
        theta = math.acos(1.0 - (k + 0.5) / n * (1.0 - cos_max))
        psi = (k * golden) % (2 * math.pi) - math.pi
        x, f, i = 0.0, 0.5, k + 1
        while i:
            x, i, f = x + f * (i & 1), i >> 1, f / 2
        phi = phi_share * w.self_rotation_max * (2.0 * x - 1.0)
        for _ in range(100):
            grid = [(s1, s2) for s1 in _PATH for s2 in _PATH][::-1] if path_check else [(1.0, 1.0)]
            if all(device.parallel_singularity_index(device.ik(psi, s1 * theta, s2 * phi, w.mid_stroke),
                                                     check_closure=False) >= min_index for s1, s2 in grid):
                break
            psi, phi = rng.uniform(-math.pi, math.pi), rng.uniform(-1, 1) * phi_share * w.self_rotation_max
        else:
            raise InputError(f"pose_plan: no pose at tilt {math.degrees(theta):.1f} deg clear of min_index = {min_index}")
        out.append((psi, theta, phi, w.mid_stroke))
    return out


def _rotation(imu: object) -> Array:
    """The rotation (3, 3) of an IMU reading (a rotation or a quaternion)."""
    R = parse_shaft_orientation(imu, tolerance=1e-6).rotation
    if R is None:
        raise InputError("collect_readings: the IMU gave a shaft axis, expected a full orientation")
    return R


def _plan_legs(loop: PositionLoop, pose: tuple[float, float, float, float], home: tuple[float, float, float, float]
               ) -> list[tuple[tuple[float, float, float, float], str]] | None:
    """The moves to ``pose``: directly (handle space, else joint space), else through the home; None if none plans.

    Only the first leg of a way is planned here (the next ones start where it ends); a later leg the loop
    refuses then is tried in the other space when it comes.
    """
    for way in ([pose], [home, pose]):
        for space in ("handle", "joint"):
            try:
                loop.move_to(way[0], space)
            except NhhError:  # near a singularity, beyond a rate limit, out of reach on the way
                continue
            return [(way[0], space)] + [(g, "handle") for g in way[1:]]
    return None


class _Recorder:
    """A driver that passes through to ``sim`` and keeps its last reading."""

    def __init__(self, sim: SimulatedDevice) -> None:
        self.sim = sim
        self.last: Reading | None = None

    def read(self) -> Reading:
        self.last = self.sim.read()
        return self.last

    def write(self, currents: ArrayLike) -> None:
        self.sim.write(currents)


def collect_readings(sim: SimulatedDevice, poses: list[tuple[float, float, float, float]], samples: int = 100,
                     mode: Literal["fixture", "position"] = "fixture", settle: float = 0.3,
                     encoders: Encoders | None = None, settings: PositionSettings | None = None) -> CalibrationReadings:
    """Encoder and IMU readings of ``sim`` at ``poses`` (task poses [rad, rad, rad, m]), ``samples`` cycles each.

    Parameters
    ----------
    sim : SimulatedDevice
        The plant, with an IMU giving full orientations (rotation or quaternion output).
    poses : list of tuple
        Where to read.
    samples : int
        Cycles read per pose (averaged: the encoders' joint values, the IMU's chordal mean).
    mode : {"fixture", "position"}
        "fixture": a calibration fixture holds the plant at each pose (its configuration is set there, at
        rest, and held: the clock advances, the motion does not). "position": the device is homed
        (:meth:`~nhh_pin.hardware.DeployedLoop.home`: ``sim`` must start held at its home), then a
        :class:`~nhh_pin.control.PositionLoop` moves it to each pose (through the home, the way
        :func:`pose_plan` checks, when the direct move is refused) and holds it there; the readings are
        taken over the last ``samples`` cycles after ``settle`` [s].
    settle : float
        Time [s] the position loop holds a pose before the readings.
    encoders : Encoders, optional
        Counts -> joint values for the calibration (default ``sim.encoders``: the twin's offsets are
        stated against them).
    settings : PositionSettings, optional
        The position loop's (default: the defaults with gentle moves: the handle at 0.05 m/s, the torsion at
        0.4 rad/s, the joints at 1 rad/s, 5 rad/s^2, 100 rad/s^3, a tenth of that in m for the stroke).

    Returns
    -------
    CalibrationReadings
        With ``q_true``, the plant's mean configuration at each pose, and ``skipped``: the poses no move
        reaches (position mode: left out).

    Raises
    ------
    InputError
        Bad arguments, or an IMU that does not give full orientations.
    ConvergenceError
        The position loop stopped (a tracking stop or a fault) on the way.
    """
    if not isinstance(sim, SimulatedDevice):
        raise InputError(f"sim: expected a SimulatedDevice, got {type(sim).__name__}")
    if sim.imu is None or sim.imu.output == "axis":
        raise InputError("sim: expected an IMU giving full orientations (SimulatedIMU with output 'rotation' or "
                         "'quaternion'); the shaft axis alone cannot identify the IMU's rotations")
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise InputError(f"samples: expected an integer >= 1, got {samples!r}")
    if mode not in ("fixture", "position"):
        raise InputError(f"mode: expected 'fixture' or 'position', got {mode!r}")
    if not (isinstance(settle, (int, float)) and not isinstance(settle, bool) and math.isfinite(settle) and settle >= 0):
        raise InputError(f"settle: expected a time >= 0 [s], got {settle!r}")
    enc = encoders if encoders is not None else sim.encoders
    if not isinstance(enc, Encoders):
        raise InputError(f"encoders: expected Encoders, got {type(enc).__name__}")
    dev = sim.device
    driver = _Recorder(sim)
    loop: PositionLoop | None = None
    deployed: DeployedLoop | None = None
    if mode == "position":
        loop = PositionLoop(dev, settings or _GENTLE)
        deployed = DeployedLoop(loop, Encoders.for_device(dev), sim.drive)
        deployed.home(driver)
        sim.held_until = sim.t  # the fixture lets go
    rows_qa, rows_R, rows_q = [], [], []
    skipped: list[int] = []
    for k, pose in enumerate(poses):
        qa_s, R_s, q_s = [], [], []
        if loop is None or deployed is None:
            sim.q, sim.v = dev.ik(*pose), np.zeros(dev.model.nv)
            sim.held_until = math.inf
            for _ in range(samples):
                reading = driver.read()
                qa_s.append(enc.to_joint(reading.counts))
                R_s.append(_rotation(reading.imu))
                q_s.append(sim.q.copy())
                driver.write(np.zeros(4))
            sim.held_until = sim.t
        else:
            legs = _plan_legs(loop, pose, dev.design.home_pose)
            if legs is None:  # no move the loop accepts reaches it: left out
                skipped.append(k)
                continue
            for j, (goal, space) in enumerate(legs):
                try:
                    plan = loop.move_to(goal, space)
                except NhhError:
                    plan = loop.move_to(goal, "joint")
                cycles = plan.samples + int(round(settle / sim.dt))
                last = j == len(legs) - 1
                for c in range(cycles + (samples if last else 0)):
                    deployed.cycle(driver)
                    if loop.stop is not None or loop.fault is not None:
                        raise ConvergenceError(f"collect_readings: the position loop stopped on the way to pose {k} "
                                               f"({loop.stop or loop.fault})")
                    if last and c >= cycles and driver.last is not None:
                        qa_s.append(enc.to_joint(driver.last.counts))
                        R_s.append(_rotation(driver.last.imu))
                        q_s.append(sim.q.copy())
        rows_qa.append(np.mean(qa_s, axis=0))
        rows_R.append(mean_rotation(R_s))
        rows_q.append(np.mean(q_s, axis=0))
    quantum = np.asarray(enc.direction, dtype=float) * enc.resolution
    return CalibrationReadings(np.array(rows_qa), np.array(rows_R), quantum, int(samples), np.array(rows_q),
                               tuple(skipped))
