"""The real-time control path: wrench rendering, the safety layer, the haptic loop, environments, position control."""

from .cache import clear_caches
from .environments import (
    ConstantWrench,
    Environment,
    HandleState,
    Spring,
    TorsionWall,
    VirtualTrocar,
    VirtualWall,
    ViscousField,
)
from .filters import LowPassFilter
from .friction_compensation import FrictionCompensation, JointFrictionLeft, joint_friction_efforts
from .inertia_compensation import InertiaCompensation
from .loop import NORMAL_STATUSES, STAGES, HapticLoop
from .passivity import PassiveEnvironment, PassivityController
from .position import POSITION_FAULT_KINDS, POSITION_STATUSES, PositionLoop, PositionSettings
from .qp import BoxLeastSquares, QPResult, QPStatus
from .safety import (
    DRIVE_FAULT_KINDS,
    FAULT_KINDS,
    DriveFault,
    Event,
    FaultKind,
    FaultMode,
    SafetySettings,
    Watchdog,
    limit_wrench,
    slew_limit,
)
from .stiffness import StiffnessCap, WallImpedance, declared_impedance, handle_damping
from .tracking import PoseTracker, TrackingSettings, TrackingStatus
from .trajectory import JointTrajectory, handle_move, handle_trajectory, joint_move, task_poses, time_scaled_path
from .wrench import (
    RenderCommand,
    RenderStatus,
    WrenchBudget,
    WrenchRenderer,
    WrenchResult,
    solve_wrench,
    torques_for_wrench,
    uniform_scaling,
)

__all__ = ["ConstantWrench", "PassiveEnvironment", "PassivityController",
    "FAULT_KINDS", "NORMAL_STATUSES", "PoseTracker", "STAGES", "TrackingSettings", "TrackingStatus", "Watchdog",
    "slew_limit", "BoxLeastSquares", "clear_caches", "Environment", "Event", "FaultKind", "FaultMode", "HandleState",
    "HapticLoop", "LowPassFilter", "QPResult", "QPStatus", "RenderCommand", "RenderStatus", "SafetySettings", "Spring",
    "TorsionWall",
    "VirtualTrocar", "VirtualWall", "ViscousField", "WrenchBudget", "WrenchRenderer", "WrenchResult", "limit_wrench",
    "solve_wrench", "torques_for_wrench", "uniform_scaling",
    "POSITION_FAULT_KINDS", "POSITION_STATUSES", "PositionLoop", "PositionSettings", "JointTrajectory", "handle_move",
    "handle_trajectory", "joint_move", "task_poses", "time_scaled_path", "StiffnessCap", "WallImpedance",
    "declared_impedance", "handle_damping", "FrictionCompensation", "JointFrictionLeft", "joint_friction_efforts",
    "InertiaCompensation",
    "DRIVE_FAULT_KINDS", "DriveFault",
]
