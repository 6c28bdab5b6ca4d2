"""Small input-checking helpers shared by the public API (never ``assert``)."""

from __future__ import annotations

import numpy as np

from .errors import InputError


def as_vector(value, size: int, name: str) -> np.ndarray:
    """Return ``value`` as a finite float vector of length ``size`` or raise :class:`InputError`."""
    if type(value) is np.ndarray and value.dtype == np.float64 and value.shape == (size,):
        if np.isfinite(value).all():  # fast path of the haptic loop
            return value
        raise InputError(f"{name}: expected finite values, got {value.tolist()}")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: expected {size} numbers, got {value!r}") from exc
    if arr.shape != (size,):
        raise InputError(f"{name}: expected shape ({size},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name}: expected finite values, got {arr.tolist()}")
    return arr


def as_scalar(value, name: str) -> float:
    """Return ``value`` as a finite float or raise :class:`InputError`."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: expected a number, got {value!r}") from exc
    if arr.shape != ():
        raise InputError(f"{name}: expected a scalar, got shape {arr.shape}")
    x = float(arr)
    if not np.isfinite(x):
        raise InputError(f"{name}: expected a finite number, got {x}")
    return x
