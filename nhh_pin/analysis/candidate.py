"""A candidate design of the synthesis: the design vector plus the quantities derived from it.

A :class:`Candidate` is what the vectorised metrics read. It carries the design vector
``L = [L1, L2, L3, a, H]`` [m] and the stroke offset [m] derived from ``H`` (the handle must clear
the slider at full tilt), and takes every other field (angles, working mode, task workspace,
transmission, mass properties) from a base :class:`~nhh_pin.Design`. Unlike a ``Design`` it is not
validated on construction: the synthesis must be able to score designs that cannot reach their
workspace (they are infeasible, not errors). :meth:`Candidate.to_design` builds the validated
``Design`` (raises :class:`~nhh_pin.InvalidDesignError` if the workspace is not reachable).

The task workspace is never narrowed: cone, stroke length and ``|phi| <= self_rotation_max``
come from the base design unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..design import Design
from ..errors import InputError


def clearance_offset(H: float, base: Design) -> float:
    """Smallest stroke offset [m] (rounded up to 1 mm, never below ``base.stroke_offset``) for
    which the handle clears the slider at the largest tilt, for a 3-RRR plane at ``H`` [m]."""
    clearance = H / math.cos(base.cone_half_angle) + 0.5 * (base.slider_length + base.handle_length)
    return max(base.stroke_offset, math.ceil(clearance * 1000 - 1e-9) / 1000)


@dataclass(frozen=True)
class Candidate:
    """Design vector ``L1, L2, L3, a, H`` [m], derived ``stroke_offset`` [m] and translation-motor
    position [m], every other attribute read from ``base`` (a :class:`~nhh_pin.Design`)."""

    L1: float
    L2: float
    L3: float
    a: float
    H: float
    stroke_offset: float
    translation_motor_offset: float
    base: Design = field(default_factory=Design)

    def __getattr__(self, name):  # angles, working mode, workspace, transmission, masses
        if name.startswith("__") or name == "base":  # (unpickling: base not yet set)
            raise AttributeError(name)
        return getattr(self.base, name)

    @classmethod
    def from_vector(cls, L, base: Design | None = None) -> "Candidate":
        """The candidate of ``L = [L1, L2, L3, a, H]`` [m] (five positive finite lengths)."""
        base = base or Design()
        L = np.asarray(L, dtype=float)
        if L.shape != (5,) or not np.all(np.isfinite(L)) or np.any(L <= 0):
            raise InputError(f"L: expected 5 positive finite lengths [L1, L2, L3, a, H] in m, got {L!r}")
        L1, L2, L3, a, H = (float(x) for x in L)
        return cls(L1, L2, L3, a, H, clearance_offset(H, base), min(base.translation_motor_offset, H / 2), base)

    @classmethod
    def from_design(cls, design: Design) -> "Candidate":
        """The candidate that reproduces ``design`` exactly (its own stroke offset)."""
        return cls(design.L1, design.L2, design.L3, design.a, design.H, design.stroke_offset,
                   design.translation_motor_offset, design)

    # the Design properties that depend on the overridden fields
    @property
    def design_vector(self) -> np.ndarray:
        """``[L1, L2, L3, a, H]`` [m]."""
        return np.array([self.L1, self.L2, self.L3, self.a, self.H])

    @property
    def base_radius(self) -> float:
        """Circumradius of the base joints [m] (the footprint)."""
        return self.a / math.sqrt(3.0) if self.base.base_convention == "side" else self.a

    @property
    def section_radius(self) -> float:
        """Radius of the cone's section by the 3-RRR plane [m]."""
        return self.H * math.tan(self.base.cone_half_angle)

    @property
    def stroke_range(self) -> tuple[float, float]:
        """``(T_min, T_max)`` [m]."""
        return (self.stroke_offset, self.stroke_offset + self.base.stroke)

    def to_design(self) -> Design:
        """The validated :class:`~nhh_pin.Design` (raises :class:`~nhh_pin.InvalidDesignError`)."""
        return replace(self.base, L1=self.L1, L2=self.L2, L3=self.L3, a=self.a, H=self.H,
                       stroke_offset=self.stroke_offset, translation_motor_offset=self.translation_motor_offset)
