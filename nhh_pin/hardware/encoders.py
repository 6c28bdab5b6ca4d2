"""Encoders of the four motors, read through the capstans as actuated joint values [rad, m].

Joint ``k`` moves by ``1 / ratio_k`` of its motor's angle (the transmission's ratios: 4.1 for the
revolute joints, ``3.4 / 0.015 m`` for the translation), so, with ``cpr`` counts per motor
revolution (after quadrature) and ``direction`` +-1 (how the count grows with the joint):

    qa_k = home_k + direction_k (counts_k - home_counts_k) (2 pi / cpr_k) / ratio_k

``home`` and ``home_counts`` come from :meth:`Encoders.calibrated` with the device held at its
mechanical home (:meth:`nhh_pin.Device.home`). Revolute values are unwrapped into the joint-limit
branch (home +- pi): counts off by whole joint turns give the same joint angle (and the haptic
loop does the same for joint angles delivered in any 2 pi branch, e.g. [-180, 180) deg).

The counts must be multi-turn: a hardware counter that overflows (16 or 32 bits) wraps by a whole
number of *motor* turns, which is not a whole joint turn through the 4.1 capstan. Extend it first
with :class:`CounterExtender`, which follows the overflow from one reading to the next.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from ..model import Device
from ..validation import as_vector

__all__ = ["CounterExtender", "Encoders"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Encoders:
    """Counts of the four motor encoders <-> actuated joint values (module docstring).

    Parameters
    ----------
    ratios : tuple of float
        Motor angle per joint unit [rad/rad x 3, rad/m] (the transmission's ratios).
    counts_per_rev : tuple of int
        Counts per motor revolution, after quadrature (default 4096: a 1024-line encoder).
    direction : tuple of int
        +1 where the count grows with the joint value, -1 otherwise.
    home : tuple of float
        Joint values at the calibration pose [rad x 3, m].
    home_counts : tuple of float
        Counts there.
    """

    ratios: tuple[float, float, float, float]
    counts_per_rev: tuple[int, int, int, int] = (4096, 4096, 4096, 4096)
    direction: tuple[int, int, int, int] = (1, 1, 1, 1)
    home: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    home_counts: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    _arrays: tuple[Array, Array, Array, Array, Array] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("ratios", "home", "home_counts"):
            as_vector(getattr(self, name), 4, f"Encoders.{name}")  # 4 finite real numbers, no booleans
        if not all(r > 0 for r in self.ratios):
            raise InputError(f"Encoders.ratios: expected 4 positive ratios, got {self.ratios!r}")
        for name in ("counts_per_rev", "direction"):
            v = getattr(self, name)
            if not (isinstance(v, (tuple, list)) and len(v) == 4
                    and all(isinstance(c, (int, np.integer)) and not isinstance(c, (bool, np.bool_)) for c in v)):
                raise InputError(f"Encoders.{name}: expected 4 integers, got {v!r}")
        if not all(c > 0 for c in self.counts_per_rev):
            raise InputError(f"Encoders.counts_per_rev: expected 4 positive integers, got {self.counts_per_rev!r}")
        if any(d not in (1, -1) for d in self.direction):
            raise InputError(f"Encoders.direction: expected 4 values +1 or -1, got {self.direction!r}")
        # the per-cycle arrays, built once (the fields stay the tuples they are)
        object.__setattr__(self, "_arrays", (np.asarray(self.home), np.asarray(self.direction),
                                             np.asarray(self.home_counts), self.resolution,
                                             np.asarray(self.home[:3])))

    @classmethod
    def for_device(cls, device: Device, counts_per_rev: int = 4096, direction: tuple[int, int, int, int] = (1, 1, 1, 1)
                   ) -> Encoders:
        """Encoders through ``device``'s transmission, not yet calibrated."""
        r = device.transmission.ratios
        return cls(ratios=(float(r[0]), float(r[1]), float(r[2]), float(r[3])),
                   counts_per_rev=(counts_per_rev, counts_per_rev, counts_per_rev, counts_per_rev), direction=direction)

    @property
    def resolution(self) -> Array:
        """Joint value of one count (4,) [rad x 3, m]."""
        return 2.0 * math.pi / (np.asarray(self.counts_per_rev, dtype=float) * np.asarray(self.ratios))

    def calibrated(self, counts_at_home: ArrayLike, qa_home: ArrayLike) -> Encoders:
        """A copy calibrated with the counts read while the device is held at ``qa_home`` (4,)."""
        c = as_vector(counts_at_home, 4, "counts_at_home")
        h = as_vector(qa_home, 4, "qa_home")
        return Encoders(self.ratios, self.counts_per_rev, self.direction,
                        (float(h[0]), float(h[1]), float(h[2]), float(h[3])),
                        (float(c[0]), float(c[1]), float(c[2]), float(c[3])))

    def to_joint(self, counts: ArrayLike) -> Array:
        """Actuated joint values (4,) [rad, rad, rad, m] of ``counts`` (4,), revolute ones home +- pi."""
        if type(counts) is np.ndarray and counts.shape == (4,) and counts.dtype.kind in "iu":
            c = counts.astype(np.float64)  # integer counts (a driver's): finite, no checks needed
        else:
            c = as_vector(counts, 4, "counts")
        home, direction, home_counts, resolution, h = self._arrays
        qa = home + direction * (c - home_counts) * resolution
        qa[:3] = h - ((h - qa[:3] + math.pi) % (2.0 * math.pi) - math.pi)
        return qa

    def to_counts(self, qa: ArrayLike) -> NDArray[np.int64]:
        """The integer counts (4,) an encoder reads at the joint values ``qa`` (quantised, floor)."""
        q = as_vector(qa, 4, "qa")
        c = np.asarray(self.home_counts) + np.asarray(self.direction) * (q - np.asarray(self.home)) / self.resolution
        return np.floor(c + 1e-9).astype(np.int64)


class CounterExtender:
    """Multi-turn counts from hardware counters of ``bits`` bits that overflow (per-cycle state).

    Each reading is compared with the previous one modulo ``2**bits``: the change is taken as the
    one of smallest magnitude, so the counter must move by less than half its range between two
    readings (for 16 bits and 4096 counts per revolution: 8 motor revolutions per cycle).

    Parameters
    ----------
    bits : int
        Width of the counters (1 to 63).
    """

    def __init__(self, bits: int = 16) -> None:
        if isinstance(bits, bool) or not isinstance(bits, int) or not 1 <= bits <= 63:
            raise InputError(f"CounterExtender.bits: expected an integer in [1, 63], got {bits!r}")
        self.modulus = 1 << bits
        self._raw: NDArray[np.int64] | None = None
        self._extended: NDArray[np.int64] | None = None

    def extend(self, raw: ArrayLike) -> NDArray[np.int64]:
        """The multi-turn counts (4,) for the raw counter values ``raw`` (4,) in ``[0, 2**bits)``."""
        r = np.asarray(raw)
        if r.shape != (4,) or not np.issubdtype(r.dtype, np.integer) or np.any(r < 0) or np.any(r >= self.modulus):
            raise InputError(f"raw counts: expected 4 integers in [0, {self.modulus}), got {raw!r}")
        r = r.astype(np.int64)
        if self._raw is None or self._extended is None:
            self._extended = r.copy()
        else:
            half = self.modulus // 2
            step = (r - self._raw + half) % self.modulus - half
            self._extended = self._extended + step
        self._raw = r
        return self._extended.copy()

    def reset(self) -> None:
        """Forget the history: the next reading is taken as it is."""
        self._raw = self._extended = None
