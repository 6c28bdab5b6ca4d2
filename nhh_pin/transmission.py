"""Capstan transmission between the four motors and the actuated joints.

Motor ``k`` drives actuated joint ``k`` (theta1, theta2, theta3, T) with the same sign:
``tau_joint = ratio_k * tau_motor`` where ``ratio_k`` is the capstan ratio (4.1) for the three
revolute joints [N m per N m] and ``capstan ratio / drum radius`` (3.4 / 0.015 m) for the
translation [N per N m].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .design import Design
from .validation import as_vector


@dataclass(frozen=True)
class Transmission:
    """Motor <-> joint effort map and motor limits.

    ``ratios`` (4,): joint effort per motor torque [N m/(N m), N m/(N m), N m/(N m), N/(N m)];
    ``nominal``/``peak`` (4,): motor torque limits [N m].
    """

    ratios: np.ndarray
    nominal: np.ndarray
    peak: np.ndarray

    @classmethod
    def from_design(cls, design: Design) -> "Transmission":
        r = design.revolute_capstan_ratio
        ratios = np.array([r, r, r, design.translation_force_per_motor_torque])
        return cls(ratios=ratios, nominal=np.full(4, design.motor_nominal_torque),
                   peak=np.full(4, design.motor_peak_torque))

    def joint_efforts(self, motor_torques) -> np.ndarray:
        """Actuated-joint efforts [N m, N m, N m, N] produced by ``motor_torques`` [N m]."""
        return self.ratios * as_vector(motor_torques, 4, "motor_torques")

    def motor_torques(self, joint_efforts) -> np.ndarray:
        """Motor torques [N m] that produce ``joint_efforts`` [N m, N m, N m, N]."""
        return as_vector(joint_efforts, 4, "joint_efforts") / self.ratios
