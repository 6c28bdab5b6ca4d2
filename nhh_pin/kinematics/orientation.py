"""Orientation measurements of the shaft (an IMU on the serial part) and their distance to a pose.

A measurement is one of: a rotation matrix (3, 3) of the shaft frame in the base frame; a unit
quaternion ``(w, x, y, z)`` (scalar first, as IMUs report it) or a :class:`pinocchio.Quaternion`;
or the shaft axis alone, a unit vector (3,) from O towards the handle (an accelerometer's tilt, for
instance). :func:`parse_shaft_orientation` turns any of them into a :class:`ShaftOrientation`;
:meth:`ShaftOrientation.angle_to` is the angle [rad] between the measurement and a shaft
rotation: the geodesic angle of ``R_meas^T R`` for a full orientation, the angle between axes for
an axis alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..errors import InputError

__all__ = ["ShaftOrientation", "parse_shaft_orientation"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ShaftOrientation:
    """A measured shaft orientation: ``axis`` (3,) unit vector, and ``rotation`` (3, 3) if measured."""

    axis: Array
    rotation: Array | None = None

    def angle_to(self, R: Array) -> float:
        """Angle [rad] between this measurement and the shaft rotation ``R`` (3, 3)."""
        if self.rotation is not None:
            return float(np.linalg.norm(pin.log3(self.rotation.T @ R)))
        c = float(np.clip(self.axis @ R[:, 2], -1.0, 1.0))
        return math.acos(c)


def parse_shaft_orientation(value: Any, tolerance: float = 1e-6) -> ShaftOrientation:
    """A :class:`ShaftOrientation` from a rotation matrix, a unit quaternion or a unit axis.

    Raises
    ------
    InputError
        Not one of those shapes, not finite, not unit within ``tolerance``, or not a rotation.
    """
    if isinstance(value, ShaftOrientation):
        if value.rotation is not None:
            parsed = parse_shaft_orientation(value.rotation, tolerance)
            if not np.allclose(parsed.axis, value.axis, atol=max(tolerance, 1e-12)):
                raise InputError("shaft orientation: the axis is not the rotation's z column")
            return value
        parse_shaft_orientation(value.axis, tolerance)
        return value
    if isinstance(value, pin.Quaternion):
        value = np.array([value.w, value.x, value.y, value.z])
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"shaft orientation: expected a rotation (3, 3), a quaternion (w, x, y, z) or an axis (3,), "
                         f"got {value!r}") from exc
    if not np.all(np.isfinite(arr)):
        raise InputError(f"shaft orientation: expected finite values, got {arr.tolist()}")
    if arr.shape == (3, 3):
        with np.errstate(over="ignore", invalid="ignore"):
            not_rotation = not (np.abs(arr.T @ arr - np.eye(3)).max() <= tolerance and np.linalg.det(arr) > 0)
        if not_rotation:
            raise InputError("shaft orientation: the (3, 3) matrix is not a rotation")
        return ShaftOrientation(arr[:, 2].copy(), arr.copy())
    if arr.shape in ((4,), (3,)):
        with np.errstate(over="ignore", invalid="ignore"):
            n = float(np.linalg.norm(arr))
    if arr.shape == (4,):
        if abs(n - 1.0) > tolerance:
            raise InputError(f"shaft orientation: expected a unit quaternion (w, x, y, z), got norm {n:.6g}")
        w, x, y, z = arr / n
        R = np.array(pin.Quaternion(w, x, y, z).toRotationMatrix())
        return ShaftOrientation(R[:, 2].copy(), R)
    if arr.shape == (3,):
        if abs(n - 1.0) > tolerance:
            raise InputError(f"shaft orientation: expected a unit shaft axis, got norm {n:.6g}")
        return ShaftOrientation(arr / n, None)
    raise InputError(f"shaft orientation: expected shape (3, 3), (4,) or (3,), got {arr.shape}")
