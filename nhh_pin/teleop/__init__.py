"""Teleoperation: the nHH as the master of a simulated laparoscopic tele-surgery system.

A Franka Panda (or another ``example-robot-data`` arm) carries a straight instrument through a
trocar; its differential IK keeps the remote centre of motion as a QP (``qpsolvers``, daqp);
the mapping has the fulcrum effect, motion scaling and a clutch; the tissue's force at the tip
comes back, delayed, to the nHH's haptic loop (with a time-domain passivity controller); both
sides run at 1 kHz in simulation (:func:`~nhh_pin.teleop.bilateral.simulate_teleoperation`).
The master carries a simulated IMU on its shaft. See ``docs/teleoperation.md``.
"""

from .bilateral import MASTER_STATUSES, TeleopConfig, TeleopResult, build_tissue, simulate_teleoperation
from .mapping import MAPPINGS, SlaveTarget, TeleopMapping
from .metrics import phase_masks, summary
from .rcm_ik import IkStep, RcmIkController, RcmIkSettings
from .scenario import GestureTarget, Scenario
from .slave import ARMS, SlaveRobot, TrocarUnreachable, UnknownRobotError

__all__ = [
    "ARMS", "GestureTarget", "IkStep", "MAPPINGS", "MASTER_STATUSES", "RcmIkController", "RcmIkSettings", "Scenario",
    "SlaveRobot", "SlaveTarget", "TeleopConfig", "TeleopMapping", "TeleopResult", "TrocarUnreachable",
    "UnknownRobotError", "build_tissue", "phase_masks", "simulate_teleoperation", "summary",
]
