"""A candidate design of the synthesis: a :class:`~nhh_pin.model.Design` not checked for reachability.

The synthesis must score designs that cannot reach their task workspace: they are infeasible, not
errors. A :class:`Candidate` is a :class:`~nhh_pin.model.Design` whose construction skips only the
reachability check (every value check still applies), so every derived quantity (``geometry``,
``workspace``, the solids of :func:`~nhh_pin.model.urdf.link_solids`, the transmission) is the
one a device built from it would have. It carries the design vector ``L = [L1, L2, L3, a, H]``
[m], the stroke offset [m] derived from ``H`` (the handle must clear the slider at full tilt)
and the translation motor's position, and takes every other field (angles, working mode, task
workspace, transmission, mass properties) from a base design. :meth:`Candidate.to_design` builds
the validated ``Design`` (raises :class:`~nhh_pin.InvalidDesignError` if the workspace is not
reachable); build a :class:`~nhh_pin.model.Device` from that, never from a candidate.

The task workspace is never narrowed: cone, stroke length and ``|phi| <= self_rotation_max``
come from the base design unchanged.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar

import numpy as np

from ..errors import InputError
from ..model import Design

__all__ = ["Candidate", "clearance_offset"]


def clearance_offset(H: float, base: Design) -> float:
    """Smallest stroke offset [m] for a 3-RRR plane at ``H`` [m] for which the handle clears the slider.

    That is ``Design.min_stroke_offset`` at ``H`` (the largest tilt, the slider and handle lengths of
    ``base``), rounded up to 1 mm and never below ``base.stroke_offset``.
    """
    clearance = H / math.cos(base.cone_half_angle) + 0.5 * (base.slider_length + base.handle_length)
    return max(base.stroke_offset, math.ceil(clearance * 1000 - 1e-9) / 1000)


class Candidate(Design):
    """A :class:`~nhh_pin.model.Design` whose construction does not check reachability.

    Build one with :meth:`from_vector` (a design vector on a base design) or :meth:`from_design`.
    """

    check_reach: ClassVar[bool] = False

    @classmethod
    def from_vector(cls, L: Any, base: Design | None = None) -> Candidate:
        """The candidate of ``L = [L1, L2, L3, a, H]`` [m] (five positive finite lengths) on ``base``.

        The stroke offset is :func:`clearance_offset` and the translation motor sits at
        ``min(base.translation_motor_offset, H / 2)`` (below the 3-RRR plane).

        Raises
        ------
        InputError
            ``L`` is not five positive finite lengths.
        InvalidDesignError
            A value check of :class:`~nhh_pin.model.Design` fails (e.g. an implausible length).
        """
        base = base if base is not None else Design()
        arr = np.asarray(L, dtype=float)
        if arr.shape != (5,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
            raise InputError(f"L: expected 5 positive finite lengths [L1, L2, L3, a, H] in m, got {L!r}")
        L1, L2, L3, a, H = (float(x) for x in arr)
        return cls._on(base, L1=L1, L2=L2, L3=L3, a=a, H=H, stroke_offset=clearance_offset(H, base),
                       translation_motor_offset=min(base.translation_motor_offset, H / 2))

    @classmethod
    def from_design(cls, design: Design) -> Candidate:
        """The candidate equal to ``design`` field by field (its own stroke offset)."""
        return cls._on(design)

    @classmethod
    def _on(cls, base: Design, **changes: Any) -> Candidate:
        values = {f.name: getattr(base, f.name) for f in dataclasses.fields(base)}
        values.update(changes)
        return cls(**values)

    def to_design(self) -> Design:
        """The validated :class:`~nhh_pin.model.Design` with the same fields.

        Raises
        ------
        InvalidDesignError
            The task workspace is not reachable.
        """
        return Design(**{f.name: getattr(self, f.name) for f in dataclasses.fields(self)})
