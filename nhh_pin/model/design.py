"""Design parameters of the nHH device (SI units), with the paper's optimum as default.

Everything the model is generated from lives in one frozen dataclass, :class:`Design`:
the 3-RRR geometry, the serial chain, the task workspace, the transmission and the mass
properties. Values the paper does not give are assumptions, marked "assumed" below and
collected in the README.

Conventions (``docs/conventions.md``): base frame at the remote centre of rotation O, ``z``
along the cone axis (vertical, up by default), the 3-RRR plane is ``z = H``; the geometry the
kinematics reads is :attr:`Design.geometry` (:class:`~nhh_pin.kinematics.Geometry`) and the task
workspace :attr:`Design.workspace` (:class:`~nhh_pin.kinematics.TaskWorkspace`).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from ..errors import InvalidDesignError
from ..kinematics.geometry import BASE_CONVENTIONS, Geometry, TaskWorkspace
from ..kinematics.ik import workspace_reach_report

__all__ = ["Design"]

_DEG = math.pi / 180.0
#: Plausibility bounds of the design values (a desktop haptic device): fields, [low, high], unit.
_PLAUSIBLE = (
    ("L1 L2 L3 a H stroke stroke_offset link_width link_thickness platform_thickness joint_block_size slider_radius "
     "slider_length shaft_radius handle_radius handle_length translation_motor_radius translation_motor_length",
     (1e-4, 2.0), "m"),
    ("translation_motor_offset", (-2.0, 2.0), "m"),
    ("translation_drum_radius", (1e-3, 0.5), "m"),
    ("revolute_capstan_ratio translation_capstan_ratio", (0.1, 1000.0), "(ratio)"),
    ("motor_nominal_torque motor_peak_torque", (1e-4, 100.0), "N m"),
    ("motor_rotor_inertia", (0.0, 0.01), "kg m^2"),
    ("density", (100.0, 30000.0), "kg/m^3"),
    ("handle_mass translation_motor_mass", (1e-4, 100.0), "kg"),
    ("gravity", (0.0, 100.0), "m/s^2 per component"),
)


def _three(x: object, name: str) -> tuple[float, float, float]:
    """Three floats from ``x``, or :class:`InvalidDesignError` naming the field."""
    try:
        vals = tuple(float(v) for v in x)  # type: ignore[attr-defined]
    except (TypeError, ValueError) as exc:
        raise InvalidDesignError(f"{name}: expected three numbers, got {x!r}") from exc
    if len(vals) != 3:
        raise InvalidDesignError(f"{name}: expected three numbers, got {len(vals)}: {x!r}")
    return vals[0], vals[1], vals[2]


@dataclass(frozen=True)
class Design:
    """Geometry, workspace, transmission and mass properties of an nHH device [SI units].

    Geometry [m, rad]
        ``L1`` proximal link, ``L2`` distal link, ``L3`` platform circumradius (centre to
        platform joint), ``a`` base dimension (see ``base_convention``), ``H`` distance from the
        pivot O to the 3-RRR plane. ``base_convention="side"`` reads ``a`` as the side of the
        equilateral triangle of base joints (circumradius ``a/sqrt(3)``); ``"circumradius"``
        reads it as the circumradius itself. The paper leaves ``a`` undefined; only the
        "side" reading makes its 61 mm workspace reachable with L1 = L2 = 80 mm.
    Task workspace [rad, m]
        ``cone_half_angle`` (26 deg), ``stroke`` (112 mm) of the translation ``T`` (distance
        from O to the handle centre along the shaft) starting at ``stroke_offset`` (assumed
        220 mm: the handle clears the slider at the largest tilt), and the self-rotation range
        ``|phi| <= self_rotation_max`` (50 deg, the largest the paper uses).
    Transmission
        capstan ratios 4.1 (three revolute actuators) and 3.4 (translation); the translation
        capstan drum drives the handle carriage with radius ``translation_drum_radius``
        (assumed 15 mm, not in the paper), so ``F = tau_motor * 3.4 / 0.015``; motor nominal
        torque 0.8 N m, ``motor_peak_torque`` (assumed equal to the nominal) and rotor inertia
        (assumed 1e-5 kg m^2, a 35-40 mm brushed DC motor), reflected through the ratios.
    Mass properties (assumed, not in the paper)
        aluminium (``density`` 2700 kg/m^3) links of ``link_width`` x ``link_thickness``
        section, a platform disc of radius ``L3``, joint blocks of ``joint_block_size`` edge,
        a slider bushing, an aluminium shaft rod of radius ``shaft_radius``, the translation
        motor carried by the shaft (``translation_motor_mass`` at ``translation_motor_offset``
        along the shaft from O, i.e. below the pivot, partly balancing the shaft) and a handle
        of ``handle_mass``.
    Dynamics
        ``gravity`` [m/s^2] in the base frame; default ``(0, 0, -9.81)``: the device stands on
        a table with the cone opening upwards and the handle above the pivot.
    """

    # geometry
    L1: float = 0.080
    L2: float = 0.080
    L3: float = 0.070
    a: float = 0.215
    H: float = 0.125
    base_convention: str = "side"
    base_angles: tuple[float, float, float] = (90 * _DEG, 210 * _DEG, 330 * _DEG)
    platform_angles: tuple[float, float, float] = (90 * _DEG, 210 * _DEG, 330 * _DEG)
    elbow_signs: tuple[int, int, int] = (1, 1, 1)
    # task workspace
    cone_half_angle: float = 26 * _DEG
    stroke: float = 0.112
    stroke_offset: float = 0.220
    self_rotation_max: float = 50 * _DEG
    # transmission
    revolute_capstan_ratio: float = 4.1
    translation_capstan_ratio: float = 3.4
    translation_drum_radius: float = 0.015
    motor_nominal_torque: float = 0.8
    motor_peak_torque: float = 0.8
    motor_rotor_inertia: float = 1.0e-5
    # mass properties
    density: float = 2700.0
    link_width: float = 0.020
    link_thickness: float = 0.008
    platform_thickness: float = 0.005
    joint_block_size: float = 0.020
    slider_radius: float = 0.015
    slider_length: float = 0.040
    shaft_radius: float = 0.006
    handle_mass: float = 0.150
    handle_radius: float = 0.0125
    handle_length: float = 0.100
    translation_motor_mass: float = 0.300
    translation_motor_radius: float = 0.020
    translation_motor_length: float = 0.060
    translation_motor_offset: float = -0.050
    # dynamics
    gravity: tuple[float, float, float] = field(default=(0.0, 0.0, -9.81))

    #: Construction checks that the task workspace is reachable (raises :class:`InvalidDesignError`
    #: otherwise). A subclass that must represent designs a device could not have, the synthesis'
    #: :class:`~nhh_pin.analysis.candidate.Candidate`, turns it off; every value check still applies.
    check_reach: ClassVar[bool] = True

    # ------------------------------------------------------------------ construction
    def __post_init__(self) -> None:
        object.__setattr__(self, "base_angles", _three(self.base_angles, "base_angles"))
        object.__setattr__(self, "platform_angles", _three(self.platform_angles, "platform_angles"))
        object.__setattr__(self, "gravity", _three(self.gravity, "gravity"))
        try:
            raw = tuple(self.elbow_signs)
        except TypeError as exc:
            raise InvalidDesignError(f"elbow_signs: expected three of +1/-1, got {self.elbow_signs!r}") from exc
        if len(raw) != 3 or any(isinstance(x, bool) or x not in (1, -1) for x in raw):
            raise InvalidDesignError(f"elbow_signs: expected three of +1/-1 (exactly), got {self.elbow_signs!r}")
        object.__setattr__(self, "elbow_signs", tuple(int(x) for x in raw))
        self._check_values()
        problem = workspace_reach_report(self.geometry, self.workspace) if self.check_reach else ""
        if problem:
            raise InvalidDesignError(f"task workspace not reachable: {problem}")

    @classmethod
    def paper(cls) -> Design:
        """The paper's optimum L = [80, 80, 70, 215, 125] mm with the assumptions above."""
        return cls()

    def with_lengths(self, L1: float, L2: float, L3: float, a: float, H: float) -> Design:
        """A copy with the design vector ``[L1, L2, L3, a, H]`` [m] replaced."""
        return dataclasses.replace(self, L1=L1, L2=L2, L3=L3, a=a, H=H)

    def __repr__(self) -> str:
        L = [round(x * 1000, 1) for x in (self.L1, self.L2, self.L3, self.a, self.H)]
        lo, hi = self.stroke_range
        changed = [f.name for f in dataclasses.fields(self)
                   if f.name not in ("L1", "L2", "L3", "a", "H") and getattr(self, f.name) != f.default]
        extra = f"; also non-default: {', '.join(changed)}" if changed else ""
        return (f"Design(L = [L1, L2, L3, a, H] = {L} mm, a read as the base {self.base_convention}, cone "
                f"{math.degrees(self.cone_half_angle):.0f} deg, stroke {lo * 1000:.0f}-{hi * 1000:.0f} mm, |phi| <= "
                f"{math.degrees(self.self_rotation_max):.0f} deg, motors {self.motor_nominal_torque} N m{extra})")

    # ------------------------------------------------------------------ derived values
    @cached_property
    def geometry(self) -> Geometry:
        """The kinematic geometry (lengths, angles, base convention, working mode)."""
        return Geometry(L1=self.L1, L2=self.L2, L3=self.L3, a=self.a, H=self.H,
                        base_convention=self.base_convention,  # type: ignore[arg-type]
                        base_angles=self.base_angles, platform_angles=self.platform_angles,
                        elbow_signs=self.elbow_signs)

    @cached_property
    def workspace(self) -> TaskWorkspace:
        """The task workspace (cone, stroke, self-rotation range)."""
        return TaskWorkspace(cone_half_angle=self.cone_half_angle, stroke=self.stroke,
                             stroke_offset=self.stroke_offset, self_rotation_max=self.self_rotation_max)

    @property
    def home_pose(self) -> tuple[float, float, float, float]:
        """The mechanical home ``(psi, theta, phi, T)`` [rad, rad, rad, m] used for homing.

        The handle upright on the cone axis (``theta = 0``, hence ``psi`` irrelevant), no
        self-rotation, the translation at mid-stroke: the pose a homing fixture holds while the
        encoder offsets are calibrated. Every joint is then away from its limits, so the first
        readings after the fixture lets go (the device settles by a few encoder counts while the
        gravity compensation comes in at the slew limit) stay inside the joint range.
        """
        return (0.0, 0.0, 0.0, self.workspace.mid_stroke)

    @property
    def design_vector(self) -> NDArray[np.float64]:
        """``[L1, L2, L3, a, H]`` [m]."""
        return np.array([self.L1, self.L2, self.L3, self.a, self.H])

    @property
    def base_radius(self) -> float:
        """Circumradius of the base joints ``A_i`` [m] (depends on ``base_convention``)."""
        return self.geometry.base_radius

    @property
    def stroke_range(self) -> tuple[float, float]:
        """``(T_min, T_max)`` [m]: distance from O to the handle centre along the shaft."""
        return self.workspace.stroke_range

    @property
    def section_radius(self) -> float:
        """Radius of the cone's section by the 3-RRR plane, ``r = H tan(alpha)`` [m] (Eq. 1)."""
        return self.workspace.section_radius(self.H)

    @property
    def min_stroke_offset(self) -> float:
        """Smallest ``stroke_offset`` [m] for which the handle clears the slider at full tilt."""
        return self.H / math.cos(self.cone_half_angle) + 0.5 * (self.slider_length + self.handle_length)

    # ------------------------------------------------------------------ validation
    def _check_values(self) -> None:
        def bad(name: str, expected: str, got: object) -> InvalidDesignError:
            return InvalidDesignError(f"{name}: expected {expected}, got {got!r}")

        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name in ("base_convention", "elbow_signs"):
                continue
            vals = v if isinstance(v, tuple) else (v,)
            for x in vals:
                if not isinstance(x, (int, float)) or isinstance(x, bool) or not math.isfinite(x):
                    raise bad(f.name, "finite number(s)", v)
        positive = (
            "L1 L2 L3 a H stroke stroke_offset revolute_capstan_ratio translation_capstan_ratio "
            "translation_drum_radius motor_nominal_torque motor_peak_torque density link_width "
            "link_thickness platform_thickness joint_block_size slider_radius slider_length "
            "shaft_radius handle_mass handle_radius handle_length translation_motor_mass "
            "translation_motor_radius translation_motor_length"
        ).split()
        for name in positive:
            if getattr(self, name) <= 0:
                raise bad(name, "a positive value (SI units)", getattr(self, name))
        for names, (lo, hi), unit in _PLAUSIBLE:
            for name in names.split():
                v = getattr(self, name)
                values = v if isinstance(v, tuple) else (v,)
                size = max(abs(x) for x in values) if name == "gravity" else v
                if not lo <= size <= hi:
                    hint = " (lengths are in metres: millimetres given?)" if unit == "m" and size > hi else ""
                    raise bad(name, f"a plausible value in [{lo:g}, {hi:g}] {unit}{hint}", v)
        if self.motor_rotor_inertia < 0:
            raise bad("motor_rotor_inertia", "a value >= 0 [kg m^2]", self.motor_rotor_inertia)
        if self.base_convention not in BASE_CONVENTIONS:
            raise bad("base_convention", f"one of {BASE_CONVENTIONS}", self.base_convention)
        if any(s not in (1, -1) for s in self.elbow_signs) or len(self.elbow_signs) != 3:
            raise bad("elbow_signs", "three of +1/-1", self.elbow_signs)
        if not 0 < self.cone_half_angle < 80 * _DEG:
            raise bad("cone_half_angle", "a value in (0, 80 deg) [rad]", self.cone_half_angle)
        if not 0 <= self.self_rotation_max < 120 * _DEG:
            raise bad("self_rotation_max", "a value in [0, 120 deg) [rad]", self.self_rotation_max)
        if self.motor_peak_torque < self.motor_nominal_torque:
            raise bad("motor_peak_torque", f">= motor_nominal_torque = {self.motor_nominal_torque}",
                      self.motor_peak_torque)
        if self.shaft_radius >= self.slider_radius:
            raise bad("shaft_radius", f"< slider_radius = {self.slider_radius}", self.shaft_radius)
        if self.stroke_offset < self.min_stroke_offset:
            raise bad("stroke_offset", f">= {self.min_stroke_offset:.4f} m (handle clear of the slider "
                      "at full tilt)", self.stroke_offset)
        if not self.translation_motor_offset < self.H - 0.5 * self.translation_motor_length:
            raise bad("translation_motor_offset", "a position below the 3-RRR plane [m]",
                      self.translation_motor_offset)

    # ------------------------------------------------------------------ TOML io
    def to_toml(self) -> str:
        """TOML text of every field, in SI units (m, rad, kg, N m, m/s^2)."""
        lines = ["# nhh_pin Design, SI units (m, rad, kg, N m, m/s^2)"]
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, str):
                text = f'"{v}"'
            elif isinstance(v, tuple):
                text = "[" + ", ".join(repr(x) for x in v) + "]"
            else:
                text = repr(v)
            lines.append(f"{f.name} = {text}")
        return "\n".join(lines) + "\n"

    def save(self, path: str | Path) -> None:
        """Write :meth:`to_toml` to ``path``."""
        Path(path).write_text(self.to_toml())

    @classmethod
    def from_toml(cls, text: str) -> Design:
        """Parse TOML text (SI units); missing keys take the defaults, unknown keys are errors.

        Raises
        ------
        InvalidDesignError
            Not text, not TOML, nested beyond the parser's recursion, unknown keys, or values
            of the wrong type or out of range (the message names the field).
        """
        if not isinstance(text, str):
            raise InvalidDesignError(f"design TOML: expected text, got {type(text).__name__}")
        text = text.removeprefix("\ufeff")  # a UTF-8 byte-order mark, as some editors write
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise InvalidDesignError(f"design TOML does not parse: {exc}") from exc
        except RecursionError:
            raise InvalidDesignError("design TOML does not parse: nested too deeply") from None
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise InvalidDesignError(f"unknown design keys {unknown}; expected a subset of {sorted(known)}")
        try:
            return cls(**data)
        except InvalidDesignError:
            raise
        except (TypeError, ValueError, OverflowError) as exc:  # anything the checks above did not name
            raise InvalidDesignError(f"design TOML: {exc}") from exc

    @classmethod
    def load(cls, path: str | Path) -> Design:
        """Read a design TOML file, UTF-8 with or without a byte-order mark (see :meth:`from_toml`).

        Raises
        ------
        InvalidDesignError
            Not a path, no such file, not UTF-8, or an invalid design.
        """
        if not isinstance(path, (str, Path)):
            raise InvalidDesignError(f"design file: expected a path, got {path!r}")
        p = Path(path)
        if not p.is_file():
            raise InvalidDesignError(f"design file not found: {p}")
        try:
            text = p.read_bytes().decode("utf-8-sig")
        except UnicodeDecodeError as exc:
            raise InvalidDesignError(f"design file {p}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
        return cls.from_toml(text)
