"""Input checks shared by the public API: real, finite numbers of the expected shape (never ``assert``)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import InputError

__all__ = ["as_array", "as_positive", "as_scalar", "as_vector"]

_REAL_KINDS = "fiu"  # float, signed and unsigned integers; never bool, complex, strings or objects


def _real_array(value: Any, name: str, expected: str) -> NDArray[np.float64]:
    if isinstance(value, (str, bytes)):
        raise InputError(f"{name}: expected {expected}, got the string {value!r}")
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: expected {expected}, got {value!r}") from exc
    if raw.dtype.kind not in _REAL_KINDS:
        raise InputError(f"{name}: expected {expected} (real numbers), got {raw.dtype.name} values {value!r}")
    if isinstance(value, (list, tuple)) and any(isinstance(x, (bool, np.bool_)) for x in np.asarray(value, dtype=object)
                                                .ravel()):
        raise InputError(f"{name}: expected {expected} (real numbers), got booleans in {value!r}")
    return raw.astype(float, copy=False)


def as_vector(value: Any, size: int, name: str) -> NDArray[np.float64]:
    """Return ``value`` as a finite float vector of length ``size``.

    Parameters
    ----------
    value : array_like
        Real numbers (int or float; booleans, complex numbers and strings are refused).
    size : int
        Expected length.
    name : str
        Name of the argument, for the error message.

    Returns
    -------
    numpy.ndarray
        ``value`` itself when it already is a finite float64 vector of that length (the fast
        path of the haptic loop: no copy), otherwise a new float64 array.

    Raises
    ------
    InputError
        Wrong type, shape, or non-finite values.
    """
    if type(value) is np.ndarray and value.dtype == np.float64 and value.shape == (size,):
        if np.isfinite(value).all():
            return value
        raise InputError(f"{name}: expected finite values, got {value.tolist()}")
    arr = _real_array(value, name, f"{size} numbers")
    if arr.shape != (size,):
        raise InputError(f"{name}: expected shape ({size},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name}: expected finite values, got {arr.tolist()}")
    return arr


def as_array(value: Any, shape: tuple[int, ...], name: str) -> NDArray[np.float64]:
    """Return ``value`` as a finite float array of exactly ``shape`` (else :class:`InputError`)."""
    arr = _real_array(value, name, f"an array of shape {shape}")
    if arr.shape != shape:
        raise InputError(f"{name}: expected shape {shape}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name}: expected finite values, got {arr.tolist()}")
    return arr


def as_scalar(value: Any, name: str) -> float:
    """Return ``value`` as a finite float (int or float accepted; bool, complex and strings refused)."""
    if isinstance(value, float) and math.isfinite(value):
        return value
    arr = _real_array(value, name, "a number")
    if arr.shape != ():
        raise InputError(f"{name}: expected a scalar, got shape {arr.shape}")
    x = float(arr)
    if not math.isfinite(x):
        raise InputError(f"{name}: expected a finite number, got {x}")
    return x


def as_positive(value: Any, name: str, unit: str) -> float:
    """Return ``value`` as a finite float > 0 [``unit``] (else :class:`InputError`)."""
    x = as_scalar(value, name)
    if not x > 0:
        raise InputError(f"{name}: expected a positive value [{unit}], got {x!r}")
    return x
