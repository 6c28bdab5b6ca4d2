"""Capstan transmission between the four motors and the actuated joints: every ratio lives here.

Motor ``k`` drives actuated joint ``k`` (theta1, theta2, theta3, T) with the same sign:
``tau_joint = ratio_k * tau_motor``, where ``ratio_k`` is the capstan ratio (4.1) for the three
revolute joints [N m per N m] and ``capstan ratio / drum radius`` (3.4 / 0.015 m) for the
translation [N per N m]. The same ratios reflect each motor's rotor inertia onto its joint:
``I_joint = I_rotor * ratio_k^2`` [kg m^2 for the revolute joints, kg for the translation],
which the Pinocchio model carries as ``armature``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from ..validation import as_vector
from .design import Design

__all__ = ["Transmission"]

Vector = NDArray[np.float64]


@dataclass(frozen=True)
class Transmission:
    """Motor <-> joint effort map, motor limits and reflected rotor inertia.

    Attributes
    ----------
    ratios : numpy.ndarray
        (4,) joint effort per motor torque [N m/(N m) x 3, N/(N m)].
    nominal, peak : numpy.ndarray
        (4,) motor torque limits [N m].
    rotor_inertia : float
        Inertia of each motor's rotor [kg m^2].

    Notes
    -----
    The arrays are read-only (positive values, checked): to change a limit, replace the device's
    transmission (``dev.transmission = dataclasses.replace(dev.transmission, nominal=...)``);
    objects built for the old one notice (:class:`~nhh_pin.errors.DeviceChangedError`).
    """

    ratios: Vector
    nominal: Vector
    peak: Vector
    rotor_inertia: float

    def __post_init__(self) -> None:
        for name in ("ratios", "nominal", "peak"):  # immutable: a renderer's copy can never silently go stale
            base = np.array(as_vector(getattr(self, name), 4, f"Transmission.{name}"), dtype=float)
            if not (base > 0).all():
                raise InputError(f"Transmission.{name}: expected 4 positive values, got {base.tolist()}")
            base.flags.writeable = False
            view = base.view()  # a view of a read-only array cannot be made writable again
            view.flags.writeable = False
            object.__setattr__(self, name, view)
        if not (isinstance(self.rotor_inertia, (int, float)) and math.isfinite(self.rotor_inertia)
                and self.rotor_inertia >= 0):
            raise InputError(f"Transmission.rotor_inertia: expected a finite value >= 0 [kg m^2], got "
                             f"{self.rotor_inertia!r}")

    @classmethod
    def from_design(cls, design: Design) -> Transmission:
        """The transmission of ``design``: capstans 4.1 / 3.4, drum radius, motor values."""
        r = design.revolute_capstan_ratio
        ratios = np.array([r, r, r, design.translation_capstan_ratio / design.translation_drum_radius])
        return cls(ratios=ratios, nominal=np.full(4, design.motor_nominal_torque),
                   peak=np.full(4, design.motor_peak_torque), rotor_inertia=float(design.motor_rotor_inertia))

    @property
    def translation_force_per_motor_torque(self) -> float:
        """Handle force along the shaft per translation-motor torque [N / (N m)]."""
        return float(self.ratios[3])

    @property
    def reflected_inertia(self) -> Vector:
        """Rotor inertia seen at each actuated joint, ``I_rotor ratio^2`` (4,) [kg m^2 x 3, kg]."""
        return self.rotor_inertia * self.ratios**2

    @property
    def peak_joint_efforts(self) -> Vector:
        """Largest joint efforts the motors can give, ``ratio * peak`` (4,) [N m x 3, N]."""
        return self.ratios * self.peak

    def joint_efforts(self, motor_torques: ArrayLike) -> Vector:
        """Actuated-joint efforts [N m, N m, N m, N] produced by ``motor_torques`` (4,) [N m]."""
        return self.ratios * as_vector(motor_torques, 4, "motor_torques")

    def motor_torques(self, joint_efforts: ArrayLike) -> Vector:
        """Motor torques (4,) [N m] that produce ``joint_efforts`` [N m, N m, N m, N]."""
        return as_vector(joint_efforts, 4, "joint_efforts") / self.ratios
