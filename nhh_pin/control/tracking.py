"""Tracking the pose of the nHH from its encoders and an optional IMU: never wrong about the handle.

The encoders alone do not determine the pose: the 3-RRR has several assembly modes for the same
actuated angles (up to three inside the joint limits here), and near a parallel singularity two of
them are closer than a cycle's motion. :class:`PoseTracker` keeps the loop's belief honest:

* **unhomed** until seeded by :meth:`PoseTracker.start` (a known pose: the mechanical home of
  the design, see :meth:`~nhh_pin.Design.home_pose`) or established from an IMU measurement of
  the shaft (:meth:`~nhh_pin.kinematics.ForwardKinematics.select_by_orientation`: the mode within
  ``imu_tolerance`` of the measurement, provided no other is within ``imu_separation``);
* **tracking**: every cycle a warm Newton step from the last pose
  (:meth:`~nhh_pin.kinematics.ForwardKinematics.warm_checked`), refused when it would change the
  assembly mode (the closure kernel's determinant changes sign) or exceed ``max_step``; with an
  IMU, the pose must also stay within ``imu_tolerance`` of the measured shaft;
* **uncertain** while the estimated parallel-singularity index is below ``uncertain_below``: the
  warm step may follow either of two nearly coincident modes, so nothing is rendered (the loop
  keeps the continuous gravity compensation only); once the index is back above
  ``certain_above`` (hysteresis), the mode is re-established from the IMU before rendering again;
* a refused warm step near a parallel singularity (where two modes meet, Newton cannot continue
  on the branch it followed: the device crossed the fold) keeps the loop **uncertain** on the
  IMU's nearest candidate when the IMU cannot yet tell the two apart, until it can;
* losing the pose (a refused step away from singularities, an IMU disagreement, or leaving an
  uncertain stretch without an IMU to confirm the mode) makes it **unhomed** again: a watchdog
  fault ("pose_lost") that renders nothing until the pose is re-established (from the IMU, tried
  every ``reestablish_period``, or by :meth:`PoseTracker.start`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from ..errors import AmbiguousAssembly, AssemblyError, InputError
from ..kinematics import ForwardKinematics, ModeSelection, ShaftOrientation, WarmResult

__all__ = ["PoseTracker", "TrackingSettings", "TrackingStatus"]

Vector = NDArray[np.float64]
TrackingStatus = Literal["unhomed", "tracking", "uncertain"]


@dataclass(frozen=True)
class TrackingSettings:
    """How the pose is tracked (module docstring).

    Parameters
    ----------
    max_step : float
        Largest change [rad] of the reduced coordinates (leg-1 distal and platform angles) in
        one cycle; a larger warm step is refused (at 1 kHz, 0.1 rad is 100 rad/s).
    imu_tolerance : float
        Largest angle [rad] between the measured shaft and the tracked pose (default 3 deg: a
        1 deg bias plus 3 sigma of 0.5 deg noise, with margin).
    imu_separation : float
        Smallest angle [rad] between the measurement and any other assembly mode for the IMU to
        single out one (default 6 deg).
    uncertain_below, certain_above : float
        Estimated parallel-singularity index entering and leaving the uncertain zone.
    reestablish_period : float
        Smallest time [s] between two attempts to establish the pose from the IMU (an attempt
        enumerates the assembly modes: ~8 ms, so it is never made every cycle).
    imu_max_age : float
        An IMU slower than the loop: leaving a near-singular zone on a cycle without a fresh
        sample, the loop stays uncertain if the last sample is at most this old [s], and loses
        the pose otherwise (no IMU).
    jump_timeout : float
        Readings that keep jumping away from the tracked pose (``encoder_jump``) for this long [s]
        lose the pose. Keep it short (default 50 ms): the impossible-motion bound grows with the
        time since the last accepted reading, so with a timeout of seconds a slipped reading is
        eventually within it and followed (measured: a motor turn slipped near the rim, no IMU,
        accepted after ~0.8 s).
    """

    max_step: float = 0.1
    imu_tolerance: float = math.radians(3.0)
    imu_separation: float = math.radians(6.0)
    uncertain_below: float = 2e-4
    certain_above: float = 4e-4
    reestablish_period: float = 0.05
    imu_max_age: float = 0.05
    jump_timeout: float = 0.05

    def __post_init__(self) -> None:
        for name in ("max_step", "imu_tolerance", "imu_separation", "uncertain_below", "certain_above",
                     "reestablish_period", "imu_max_age", "jump_timeout"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0):
                raise InputError(f"TrackingSettings.{name}: expected a positive finite value, got {v!r}")
        if self.imu_separation <= self.imu_tolerance:
            raise InputError(f"TrackingSettings: imu_separation {self.imu_separation} must exceed imu_tolerance "
                             f"{self.imu_tolerance}")
        if self.certain_above <= self.uncertain_below:
            raise InputError(f"TrackingSettings: certain_above {self.certain_above} must exceed uncertain_below "
                             f"{self.uncertain_below} (hysteresis)")


class PoseTracker:
    """The pose belief of a haptic loop (module docstring).

    Parameters
    ----------
    kinematics : ForwardKinematics
        The device's forward kinematics.
    settings : TrackingSettings
        Thresholds.
    warm : callable, optional
        The warm step ``warm(qa, q_guess, max_step) -> WarmResult`` (default
        ``kinematics.warm_checked``; the haptic loop passes its compiled kernel's, which gives the
        same results).

    Attributes
    ----------
    status : {"unhomed", "tracking", "uncertain"}
        The belief.
    q : numpy.ndarray or None
        The tracked configuration (None while unhomed).
    """

    def __init__(self, kinematics: ForwardKinematics, settings: TrackingSettings,
                 warm: Callable[[Vector, Vector, float], WarmResult] | None = None) -> None:
        self.kinematics = kinematics
        self.settings = settings
        self._warm = warm if warm is not None else kinematics.warm_checked
        self.status: TrackingStatus = "unhomed"
        self.q: Vector | None = None
        #: the IMU's best candidate when it could not tell two modes apart (held, not rendered on)
        self.provisional: Vector | None = None
        self._last_attempt = -math.inf

    def start(self, q0: Vector) -> None:
        """Track from the known configuration ``q0`` (assembled, of this device)."""
        self.q = np.array(q0, dtype=float)
        self.status = "tracking"

    def lose(self) -> None:
        """Forget the pose: unhomed until re-established."""
        self.q = None
        self.status = "unhomed"

    def warm(self, qa: Vector) -> tuple[Vector | None, str]:
        """The warm step from the tracked pose: ``(q, "ok")`` or ``(None, why it was refused)``."""
        if self.q is None:
            return None, "unhomed"
        res = self._warm(qa, self.q, self.settings.max_step)
        if res.q is None:
            why = {"no_convergence": f"the warm step did not converge within {self.settings.max_step:.2g} rad",
                   "mode_change": "the warm step would change the assembly mode",
                   "limits": "the warm step leaves the joint limits"}[res.status]
            return None, why
        return res.q, "ok"

    def may_attempt(self, t: float) -> bool:
        """Whether an IMU attempt is due at time ``t`` [s] (at most one per ``reestablish_period``)."""
        return t - self._last_attempt >= self.settings.reestablish_period

    def establish(self, qa: Vector, measured: ShaftOrientation, t: float) -> tuple[ModeSelection | None, str]:
        """The mode the IMU singles out: ``(selection, "ok")``, or ``(None, why not)``.

        When the IMU cannot tell two modes apart, :attr:`provisional` is set to the candidate
        nearest the measurement (a pose to hold, never to render on); otherwise it is cleared.
        """
        self._last_attempt = t
        self.provisional = None
        s = self.settings
        try:
            sel = self.kinematics.select_by_orientation(qa, measured, s.imu_tolerance, s.imu_separation)
        except AmbiguousAssembly as exc:
            if exc.candidates and exc.errors:
                self.provisional = exc.candidates[int(np.argmin(exc.errors))]
            return None, f"ambiguous: {exc}"
        except AssemblyError as exc:
            return None, str(exc)
        return sel, "ok"

    def imu_error(self, measured: ShaftOrientation, R: Vector) -> float:
        """Angle [rad] between the measurement and the shaft orientation ``R`` of the tracked pose."""
        return measured.angle_to(R)
