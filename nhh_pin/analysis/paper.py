"""Every number published in the paper that this library compares with, in one place.

Meskini et al., "Design and analysis of a novel hybrid haptic device (nHH) for laparoscopic
surgery", Robotica 2023 (the paper). Units as printed there (mm, degrees, N, m); each entry says
where it comes from. The errata found while reproducing them are in ``docs/paper-errata.md``.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "CONE_HALF_ANGLE_DEG", "PAPER_OPTIMUM_MM", "PUBLISHED_DEVICES", "SECTION_RADIUS_MM", "SPM_TABLES", "STROKE_MM",
    "TABLE1_LOWER_MM", "TABLE1_UPPER_MM", "TABLE2",
]

#: The optimal design ``L_op = [L1, L2, L3, a, H]`` [mm] (§4).
PAPER_OPTIMUM_MM = np.array([80.0, 80.0, 70.0, 215.0, 125.0])
#: Table 1's bounds of the design vector [mm], its UB/LB rows swapped back (erratum).
TABLE1_LOWER_MM = np.array([10.0, 10.0, 20.0, 100.0, 100.0])
TABLE1_UPPER_MM = np.array([100.0, 100.0, 70.0, 300.0, 250.0])
#: The task workspace: cone half-angle [deg] and stroke [mm] (§2); section radius ``H tan 26`` [mm] (Eq. 1).
CONE_HALF_ANGLE_DEG = 26.0
STROKE_MM = 112.0
SECTION_RADIUS_MM = 61.0
#: Table 2 (force-feedback validation): ``(Nx [m], Ny [m], analytic F [N], simulated F [N])`` per configuration.
TABLE2 = ((0.121, 0.030, 1.0, 0.98), (0.121, 0.083, 1.0, 1.0065), (0.140, 0.075, 1.0, 1.021), (0.095, 0.075, 1.0, 0.94))
#: Tables 3-5 (dexterity along the recorded gesture): self-rotation [deg] -> device -> (max, min, mean).
SPM_TABLES = {
    0.0: {"SPM": (0.3838, 0.1258, 0.3001), "nHH": (0.5581, 0.4223, 0.5071)},
    50.0: {"SPM": (0.1455, 0.0087, 0.0924), "nHH": (0.5962, 0.4744, 0.5536)},
    -10.0: {"SPM": (0.3920, 0.1255, 0.3016), "nHH": (0.4495, 0.3412, 0.4066)},
}
#: Commercial haptic devices the force capability is compared with (manufacturers' data sheets).
PUBLISHED_DEVICES = (("Force Dimension omega.7", "12 N continuous", "-"), ("Force Dimension sigma.7", "12 N", "0.2 N m"),
                     ("3D Systems Touch", "3.3 N (max)", "-"))
