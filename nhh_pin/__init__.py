"""nhh_pin: model, analysis and control of the nHH hybrid haptic device, built on Pinocchio."""

from .closures import ClosedChain, Closure
from .design import Design
from .device import Device, Pose, load
from .dynamics import ClosedChainDynamics, DynamicsSettings
from .environments import HandleState, Spring, VirtualTrocar, VirtualWall, ViscousField
from .errors import (
    AssemblyError,
    ClosureViolation,
    InputError,
    InvalidDesignError,
    JointLimitError,
    NhhError,
    SingularConfigurationError,
    UnknownFrameError,
    UnreachablePose,
)
from .haptics import HapticLoop, SafetySettings
from .kinematics import ACTUATED_JOINTS, TREE_JOINTS
from .simulation import SimulationResult, simulate
from .transmission import Transmission
from .urdf import NHH_CLOSURES, generate_urdf, joint_limits
from .wrench import WrenchRenderer, WrenchResult, torques_for_wrench

__version__ = "0.1.0"

__all__ = [
    "ACTUATED_JOINTS", "AssemblyError", "ClosedChain", "ClosedChainDynamics", "Closure", "ClosureViolation", "Design",
    "Device", "DynamicsSettings", "SimulationResult", "Transmission", "simulate",
    "InputError", "InvalidDesignError", "JointLimitError", "NHH_CLOSURES", "NhhError", "Pose",
    "SingularConfigurationError", "TREE_JOINTS", "UnknownFrameError", "UnreachablePose", "__version__",
    "HandleState", "HapticLoop", "SafetySettings", "Spring", "ViscousField", "VirtualTrocar", "VirtualWall",
    "WrenchRenderer", "WrenchResult", "generate_urdf", "joint_limits", "load", "torques_for_wrench",
]
