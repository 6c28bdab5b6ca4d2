"""Kinematics of the nHH: conventions, geometry, the 3-RRR kernel, the serial chain, ik and fk.

Everything here works on plain geometry (:class:`Geometry`, :class:`TaskWorkspace`); only
:mod:`~nhh_pin.kinematics.fk` needs the Pinocchio tree (through :mod:`nhh_pin.closed_chain`).
"""

from .conventions import (
    ACTUATED_JOINTS,
    TREE_JOINTS,
    rotation_tilt_torsion,
    rotation_zxz,
    tilt_torsion_from_rotation,
    wrap_angle,
)
from .fk import ForwardKinematics, ModeSelection, WarmResult
from .geometry import BASE_CONVENTIONS, Geometry, TaskWorkspace
from .ik import TreeSolution, task_grid, tree_solution, workspace_reach_report
from .orientation import ShaftOrientation, parse_shaft_orientation
from .rrr import LegSolution, leg_ik, parallel_jacobian, platform_points, rrr_assembly_modes, rrr_jacobians
from .serial import platform_from_rotation, rotation_from_platform, serial_angles, serial_jacobian

__all__ = [
    "ACTUATED_JOINTS", "BASE_CONVENTIONS", "ForwardKinematics", "Geometry", "LegSolution", "ModeSelection",
    "ShaftOrientation", "TREE_JOINTS", "WarmResult", "parse_shaft_orientation",
    "TaskWorkspace", "TreeSolution", "leg_ik", "parallel_jacobian", "platform_from_rotation", "platform_points",
    "rotation_from_platform", "rotation_tilt_torsion", "rotation_zxz", "rrr_assembly_modes", "rrr_jacobians",
    "serial_angles", "serial_jacobian", "task_grid", "tilt_torsion_from_rotation", "tree_solution", "wrap_angle",
    "workspace_reach_report",
]
