"""nhh_pin: model, analysis and control of the nHH hybrid haptic device, built on Pinocchio.

The nHH (Meskini et al., Robotica 2023) is a 4-DOF master for laparoscopic tele-surgery with a
remote centre of rotation. Packages, bottom to top (every import points down):

* :mod:`nhh_pin.closed_chain`: generic loop closures on any Pinocchio tree, per-configuration
  state, assembly, constrained dynamics, simulation;
* :mod:`nhh_pin.kinematics`: conventions, geometry, the 3-RRR kernel, ik and fk of the nHH;
* :mod:`nhh_pin.model`: the design, mass model, transmission, URDF and the :class:`Device` facade;
* :mod:`nhh_pin.control`: the real-time path: wrench rendering, safety layer, haptic loop;
* :mod:`nhh_pin.analysis`: offline studies (dexterity, workspace, synthesis, capability, SPM, figures);
* :mod:`nhh_pin.viz` (meshcat) and :mod:`nhh_pin.cli` (the command-line jobs).
"""

from . import jit_cache  # noqa: F401 - first: drops stale caches of the compiled laws before any is loaded
from .closed_chain import ChainState, ClosedChain, ClosedChainDynamics, Closure, DynamicsSettings, SimulationResult
from .control import (
    Environment,
    HandleState,
    HapticLoop,
    SafetySettings,
    Spring,
    TrackingSettings,
    VirtualTrocar,
    VirtualWall,
    ViscousField,
    WrenchRenderer,
    WrenchResult,
    clear_caches,
    solve_wrench,
    torques_for_wrench,
)
from .errors import (
    AmbiguousAssembly,
    AssemblyError,
    ClosureViolation,
    ConvergenceError,
    DeviceChangedError,
    HomingError,
    InputError,
    InvalidDesignError,
    JointLimitError,
    NhhError,
    SingularConfigurationError,
    UnknownFrameError,
    UnreachablePose,
)
from .kinematics import ACTUATED_JOINTS, TREE_JOINTS, Geometry, TaskWorkspace
from .model import NHH_CLOSURES, Design, Device, HandleTerms, Pose, Transmission, generate_urdf, joint_limits, load

__version__ = "0.2.0"

__all__ = [
    "ACTUATED_JOINTS", "AmbiguousAssembly", "AssemblyError", "ChainState", "ClosedChain", "ClosedChainDynamics",
    "Closure", "ClosureViolation", "ConvergenceError", "Design", "Device", "DeviceChangedError", "DynamicsSettings",
    "Environment",
    "Geometry", "HandleState", "HandleTerms", "HapticLoop", "HomingError", "InputError", "InvalidDesignError",
    "JointLimitError",
    "NHH_CLOSURES", "NhhError", "Pose", "SafetySettings", "SimulationResult", "SingularConfigurationError",
    "Spring", "TREE_JOINTS", "TaskWorkspace", "TrackingSettings", "Transmission", "UnknownFrameError",
    "UnreachablePose", "VirtualTrocar", "VirtualWall", "ViscousField", "WrenchRenderer", "WrenchResult",
    "__version__", "clear_caches", "generate_urdf", "joint_limits", "load", "solve_wrench", "torques_for_wrench",
]
