"""The hand's target along the shipped surgical gesture, with a clutch phase and a contact phase.

Times in s (run time of the simulation), angles in rad, lengths in m; poses in the nHH base frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..analysis.comparison import Trajectory, load_trajectory
from ..errors import InputError
from ..kinematics import rotation_tilt_torsion

__all__ = ["GestureTarget", "Scenario"]

Vector = NDArray[np.float64]


@dataclass(frozen=True)
class Scenario:
    """Timeline [s] of a teleoperation run.

    The hand follows the gesture (``nhh_pin/data/gesture.csv`` by default, at its own speed) except
    during ``contact``: there the gesture is frozen and the hand pushes the handle along the shaft
    towards O, ramping in over ``ramp`` and out at the end (the push is sized by the simulation so
    that the instrument aims ``target_penetration`` into the tissue). During each clutch press,
    on top of the gesture, the hand **re-centres** the master by pulling the handle ``recentre``
    out along the shaft (smoothly, kept afterwards) while the slave holds: after the release the
    master has that much more stroke to insert the instrument.

    Parameters
    ----------
    duration : float
        Simulated time [s].
    clutch : tuple of (float, float)
        ``(press, release)`` intervals [s].
    contact : (float, float) or None
        ``(start, end)`` [s] of the contact phase.
    recentre : float
        [m] per clutch press.
    ramp : float
        [s] of the contact push's ramps.
    target_penetration : float
        [m] aimed into the tissue.
    gesture : Trajectory, optional
        The gesture (default: the shipped one).

    Raises
    ------
    InputError
        A non-positive duration, or a contact phase that does not fit.
    """

    duration: float = 20.0
    clutch: tuple[tuple[float, float], ...] = ((9.0, 11.0),)
    contact: tuple[float, float] | None = (14.0, 17.0)
    recentre: float = 0.04
    ramp: float = 0.5
    target_penetration: float = 0.012
    gesture: Trajectory | None = None

    def __post_init__(self) -> None:
        if not (isinstance(self.duration, (int, float)) and math.isfinite(self.duration) and self.duration > 0):
            raise InputError(f"Scenario.duration: expected a positive time [s], got {self.duration!r}")
        if self.contact is not None:
            a, b = self.contact
            if not (0 <= a and a + 2 * self.ramp < b <= self.duration):
                raise InputError(f"Scenario.contact: expected 0 <= start, start + 2 ramp < end <= duration, got "
                                 f"{self.contact!r} (ramp {self.ramp} s, duration {self.duration} s)")

    def trajectory(self) -> Trajectory:
        """The gesture (loaded on demand)."""
        return self.gesture if self.gesture is not None else load_trajectory()

    def gesture_time(self, t: float) -> float:
        """Time [s] along the gesture at run time ``t`` [s] (frozen during the contact phase)."""
        if self.contact is None or t < self.contact[0]:
            return t
        a, b = self.contact
        return a if t < b else t - (b - a)

    def push_fraction(self, t: float) -> float:
        """How far (0 to 1) the hand's contact push has ramped in at ``t`` [s] (smooth, C1)."""
        if self.contact is None:
            return 0.0
        a, b = self.contact
        if t <= a or t >= b:
            return 0.0
        x = min((t - a) / self.ramp, (b - t) / self.ramp, 1.0)
        return 0.5 - 0.5 * math.cos(math.pi * x)

    def recentred(self, t: float) -> float:
        """How far [m] the hand has pulled the handle out by the clutch phases up to ``t`` [s]."""
        out = 0.0
        for a, b in self.clutch:
            x = min(max((t - a) / (b - a), 0.0), 1.0)
            out += self.recentre * (0.5 - 0.5 * math.cos(math.pi * x))
        return out

    def steady_contact(self) -> tuple[float, float] | None:
        """The window [s] of steady contact: the hold, without its first 0.6 s of settling."""
        if self.contact is None:
            return None
        a, b = self.contact
        return (a + self.ramp + 0.6, b - self.ramp)


class GestureTarget:
    """The hand's target task pose along the gesture.

    ``(psi, theta, phi)`` [rad] and ``T`` [m], linearly interpolated (psi unwrapped), with the
    contact push (``push_depth`` [m] times :meth:`Scenario.push_fraction`) subtracted from ``T``
    and the clutch re-centring added.

    Parameters
    ----------
    scenario : Scenario
        The timeline.
    stroke : (float, float)
        The master's stroke range [m] (``Design.stroke_range``).

    Attributes
    ----------
    push_depth : float
        How far [m] the hand pushes the handle along the shaft in the contact phase (set by
        :func:`~nhh_pin.teleop.bilateral.build_tissue`).

    Raises
    ------
    InputError
        The gesture is shorter than the scenario needs, or the target leaves the stroke.
    """

    def __init__(self, scenario: Scenario, stroke: tuple[float, float]) -> None:
        tr = scenario.trajectory()
        self.scenario = scenario
        self.t = tr.t - tr.t[0]
        self.psi = np.unwrap(tr.psi)
        self.theta = tr.theta
        self.phi = tr.phi if tr.phi is not None else np.zeros_like(tr.t)
        self.T = tr.T if tr.T is not None else np.full_like(tr.t, 0.5 * sum(stroke))
        self.push_depth = 0.0
        self.stroke = stroke
        needed = scenario.gesture_time(scenario.duration)
        if needed > self.t[-1] + 1e-9:
            raise InputError(f"the gesture lasts {self.t[-1]:.2f} s, the scenario needs {needed:.2f} s of it")
        ts = np.arange(0.0, scenario.duration, 0.01)
        T_max = max(self.pose(t)[3] for t in ts)
        if T_max > stroke[1]:
            raise InputError(f"the hand's target leaves the master's stroke (T up to {T_max * 1000:.1f} mm > "
                             f"{stroke[1] * 1000:.1f} mm): use a smaller Scenario.recentre")

    def pose(self, t: float) -> tuple[float, float, float, float]:
        """Target task pose ``(psi, theta, phi, T)`` [rad, rad, rad, m] at run time ``t`` [s]."""
        g = self.scenario.gesture_time(t)
        psi, theta, phi, T = (float(np.interp(g, self.t, a)) for a in (self.psi, self.theta, self.phi, self.T))
        T += self.scenario.recentred(t) - self.push_depth * self.scenario.push_fraction(t)
        return psi, theta, phi, T

    def handle(self, t: float) -> tuple[Vector, Vector]:
        """Target handle position (3,) [m] and rotation (3, 3) in the nHH base frame at ``t`` [s]."""
        psi, theta, phi, T = self.pose(t)
        R = rotation_tilt_torsion(psi, theta, phi)
        return T * R[:, 2], R
